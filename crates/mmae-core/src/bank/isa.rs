//! The instruction set the fast CPU engines' tiles are compiled for (`#[target_feature]` copies of the
//! same Rust), chosen once at run time: the one place that detects the CPU's features, for the bias,
//! attitude and composite engines alike.

/// An instruction set a fast engine's tiles can run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512 F, DQ and VL with FMA: what the `avx512` copies enable.
    Avx512,
    /// AVX2 with FMA: what the `avx2` copies enable.
    Avx2,
    /// Whatever the build targets (no run-time features).
    Portable,
}

impl Isa {
    /// The CPU reports every feature this instruction set's copies enable, so calling them is sound.
    pub fn available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512dq")
                    && is_x86_feature_detected!("avx512vl")
                    && is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// `self` where the CPU runs it, else the error a caller that forces it reports.
    pub fn require(self) -> Result<Isa, String> {
        if self.available() {
            Ok(self)
        } else {
            Err(format!("this CPU cannot run the {self:?} tiles"))
        }
    }

    /// Every instruction set this CPU runs, fastest first ([`Isa::Portable`] always): the tests run each
    /// against the reference engines.
    pub fn all_available() -> Vec<Isa> {
        [Isa::Avx512, Isa::Avx2, Isa::Portable].into_iter().filter(|i| i.available()).collect()
    }
}

/// The fastest instruction set this CPU runs, or [`Isa::Portable`] when the environment sets
/// `MMAE_PORTABLE` (to time or debug the portable code on a machine with the others).
pub fn detect_isa() -> Isa {
    if std::env::var_os("MMAE_PORTABLE").is_some() {
        return Isa::Portable;
    }
    Isa::all_available()[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The portable code always runs, and the list is ordered fastest first without repeats.
    #[test]
    fn portable_is_always_available_and_last() {
        let all = Isa::all_available();
        assert_eq!(all.last(), Some(&Isa::Portable));
        assert!(all.iter().all(|i| i.available()));
        #[cfg(target_arch = "x86_64")]
        assert_eq!(Isa::Avx2.available(), std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma"));
    }
}
