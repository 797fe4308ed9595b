//! Will a bank fit? Checked before anything is allocated, with overflow-safe arithmetic, so an oversized
//! grid is refused in milliseconds with the memory it would need and the largest grid that fits, instead
//! of an allocation abort or the kernel's out-of-memory killer minutes later.
use super::backend::Backend;
use super::types::BankError;

/// Fraction of the available memory a bank may take (the rest: the data, the histories, the OS).
pub const BUDGET_FRACTION: f64 = 0.8;

/// Hypotheses index the GPU's arrays with u32.
pub const MAX_GPU_HYPOTHESES: u64 = u32::MAX as u64;

/// Memory the system can give this process without swapping \[bytes\]: `MemAvailable` of /proc/meminfo
/// (Linux); `None` where that is unknown (no check is then made beyond overflow).
pub fn available_bytes() -> Option<u64> {
    if let Ok(v) = std::env::var("MMAE_MEMORY_LIMIT_BYTES") {
        // for tests and for users who want to keep a bank smaller than the machine
        return v.trim().parse().ok();
    }
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// Human-readable bytes (GiB / MiB / kB).
pub fn human(bytes: u128) -> String {
    let b = bytes as f64;
    if b >= 1024f64.powi(3) {
        format!("{:.1} GiB", b / 1024f64.powi(3))
    } else if b >= 1024f64.powi(2) {
        format!("{:.1} MiB", b / 1024f64.powi(2))
    } else {
        format!("{:.1} kB", b / 1024.0)
    }
}

/// Bytes a bank of `n` hypotheses of `each` bytes needs, plus `extra` (histories), without overflow.
pub fn needed_bytes(n: u64, each: u64, extra: u64) -> u128 {
    n as u128 * each as u128 + extra as u128
}

/// The largest number of hypotheses of `each` bytes that fits `budget` bytes after `extra`.
pub fn largest_fitting(budget: u64, each: u64, extra: u64) -> u64 {
    budget.saturating_sub(extra) / each
}

/// Refuses a bank of `n` hypotheses (a `what` such as "grid 20000x20000" for the message) that would
/// not fit: more than [`BUDGET_FRACTION`] of [`available_bytes`], or more than the GPU can index.
pub fn check_named(what: &str, n: u64, backend: Backend, extra: u64) -> Result<(), BankError> {
    if matches!(backend, Backend::Gpu) && n > MAX_GPU_HYPOTHESES {
        return Err(BankError::TooLarge(format!(
            "{what}: {n} hypotheses exceed the GPU engine's limit of {MAX_GPU_HYPOTHESES} (u32 indices)"
        )));
    }
    check_bytes(what, n, backend.host_bytes_per_hypothesis(), backend.name(), extra)
}

/// [`check_named`] for a bank whose hypotheses take `each` bytes (on the backend called `label`).
pub fn check_bytes(what: &str, n: u64, each: u64, label: &str, extra: u64) -> Result<(), BankError> {
    check_bytes_in(what, n, each, label, extra, 2)
}

/// [`check_bytes`] for a grid of `dims` parameters: the message's example of a grid that fits has that
/// many (a composite model's `--model-points` per parameter).
pub fn check_bytes_in(what: &str, n: u64, each: u64, label: &str, extra: u64, dims: u32) -> Result<(), BankError> {
    let Some(avail) = available_bytes() else { return Ok(()) };
    let budget = (avail as f64 * BUDGET_FRACTION) as u64;
    let need = needed_bytes(n, each, extra);
    if need <= budget as u128 {
        return Ok(());
    }
    let fit = largest_fitting(budget, each, extra);
    let example = match dims {
        2 => {
            let side = (fit as f64).sqrt().floor() as u64;
            format!("a {side}x{side} grid")
        }
        d => format!("{} points on each of {d} parameters", (fit as f64).powf(1.0 / d.max(1) as f64).floor() as u64),
    };
    Err(BankError::TooLarge(format!(
        "{what}: {n} hypotheses need {} of memory on the {} backend ({} B each{}), but {} is available ({}% of it usable); \
         the largest bank that fits has {fit} hypotheses, e.g. {example}",
        human(need),
        label,
        each,
        if extra > 0 { format!(", plus {} of histories", human(extra as u128)) } else { String::new() },
        human(avail as u128),
        (BUDGET_FRACTION * 100.0) as u32,
    )))
}

/// [`check_named`] for a bank of `n` hypotheses.
pub fn check(n: u64, backend: Backend, extra: u64) -> Result<(), BankError> {
    check_named("bank", n, backend, extra)
}

/// The hypothesis count of an `nq x nr` grid, or an error when it overflows.
pub fn grid_count(nq: usize, nr: usize) -> Result<u64, BankError> {
    (nq as u64)
        .checked_mul(nr as u64)
        .filter(|&n| usize::try_from(n).is_ok())
        .ok_or_else(|| BankError::TooLarge(format!("grid {nq}x{nr}: the number of hypotheses overflows")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_do_not_overflow_and_the_suggestion_fits() {
        assert!(grid_count(usize::MAX, 2).is_err());
        assert_eq!(grid_count(20000, 20000).unwrap(), 400_000_000);
        let each = Backend::Cpu.host_bytes_per_hypothesis();
        let need = needed_bytes(u64::MAX, each, u64::MAX);
        assert!(need > u64::MAX as u128);
        let budget = 1u64 << 30;
        let fit = largest_fitting(budget, each, 1 << 20);
        assert!(needed_bytes(fit, each, 1 << 20) <= budget as u128);
        assert!(needed_bytes(fit + 1, each, 1 << 20) > budget as u128);
    }
}
