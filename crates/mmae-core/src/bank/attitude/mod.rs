//! The attitude-level hypothesis filter: each hypothesis (Q_i, R_i) is a full multiplicative
//! attitude EKF ([`crate::attitude::AttitudeEkf`]: attitude error + gyro bias), all fed the same gyro and
//! star-tracker samples and weighted by the Gaussian likelihood of their star-tracker innovations
//! (3-D, `-1/2 (3 ln 2 pi + ln det S + nu' S^-1 nu)`, the paper's Eq. 4 with m = 3), in the log domain,
//! with the bank's block semantics, posterior moments, MAP and posterior (module docs of [`super`]).
//!
//! Unlike the bias channel (which needs the true rate, or rest), this needs only what a spacecraft has:
//! the gyro and the star tracker. What the innovations see is the *effective* gyro noise of the whole
//! error budget (scale factor, misalignment, timing), which is what the attitude filter should be tuned to.
//!
//! Engines: [`reference::AttitudeReferenceEngine`] (f64, the pipeline's own EKF per hypothesis, rayon
//! over hypotheses: the oracle), [`fast::AttitudeFastEngine`] (f64, SoA tiles, vectorised, no
//! trigonometry in the common case), and with the `gpu` feature `bank::gpu::AttitudeGpuEngine` (f32, the WGSL kernel
//! `shaders/attitude/step.wgsl`). Each has the calibrated filters too ([`AttitudeStart::calibration`]):
//! [`reference::AttitudeReferenceEngine::calibrated`], [`fast_calibrated`] and, on the GPU,
//! `shaders/attitude/calibrated.wgsl`; [`crate::bank::Backend::attitude_engine`] picks by the start.
pub mod fast;
pub mod fast_calibrated;
pub mod reference;

use super::types::BankSample;
use crate::attitude::Quat;

/// One gyro sample of the attitude bank: at this sample each filter first takes the star-tracker reading
/// (if any), then propagates with `gyro` over `dt` to the next sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSample {
    /// Gyro reading [rad/s].
    pub gyro: [f64; 3],
    /// Interval to the next sample \[s\] (0 for the last sample: no propagation).
    pub dt: f64,
    /// Star-tracker reading q_ref<-body at this sample.
    pub star: Option<Quat>,
}

impl BankSample for AttitudeSample {
    fn invalid(&self) -> Option<String> {
        if !(self.gyro.iter().all(|v| v.is_finite()) && self.dt.is_finite() && self.dt >= 0.0) {
            return Some(format!("non-finite gyro {:?} or interval {}", self.gyro, self.dt));
        }
        match self.star {
            Some(q) if !(q.w.is_finite() && q.i.is_finite() && q.j.is_finite() && q.k.is_finite()) => {
                Some("non-finite star-tracker quaternion".into())
            }
            _ => None,
        }
    }
}

/// How an innovation weighs a hypothesis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InnovationLikelihood {
    /// The paper's Gaussian density (Eq. 4 with m = 3).
    Gaussian,
    /// A multivariate Student-t density with `nu` degrees of freedom and the EKF's S as its scale matrix:
    /// ln G((nu+3)/2) - ln G(nu/2) - 3/2 ln(nu pi) - 1/2 ln det S - (nu+3)/2 ln(1 + nu' S^-1 nu / nu).
    /// Heavy tails: an innovation many sigmas out (a burst of fast motion whose gyro errors the model
    /// lacks) costs a hypothesis its logarithm, not its square, so a few bursts do not drag the whole
    /// posterior to a noise level that only they need (Lange, Little & Taylor, JASA 84:881, 1989; nu = 4
    /// is their recommended default). Only the weighting changes: each hypothesis' EKF is unchanged.
    #[allow(missing_docs)]
    StudentT { nu: f64 },
}

impl InnovationLikelihood {
    /// The default: Student-t with nu = 4 (measured against the Gaussian on BROAD: ARCHITECTURE.md).
    pub const DEFAULT: InnovationLikelihood = InnovationLikelihood::StudentT { nu: 4.0 };

    /// The log-density of an innovation \[nats\].
    pub fn log_density(&self, inn: &crate::attitude::Innovation) -> f64 {
        match *self {
            InnovationLikelihood::Gaussian => inn.log_density,
            InnovationLikelihood::StudentT { nu } => {
                let c: f64 = 1.0;
                ln_gamma(0.5 * (nu + 3.0))
                    - ln_gamma(0.5 * nu)
                    - 1.5 * (nu * std::f64::consts::PI).ln()
                    - 0.5 * (inn.ln_det_s + 3.0 * c.ln())
                    - 0.5 * (nu + 3.0) * (inn.nis / c / nu).ln_1p()
            }
        }
    }
}

pub use crate::stats::special::ln_gamma;

/// An attitude-bank engine, boxed.
pub type AttitudeEngine = Box<dyn super::types::Engine<AttitudeSample>>;

/// The filters' common start: the first star reading and the priors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeStart {
    /// Initial attitude (the first star reading) q_ref<-body.
    pub q0: Quat,
    /// Star-tracker noise, 1 sigma per axis \[rad\] (also the initial attitude uncertainty).
    pub sigma_star: f64,
    /// Initial bias uncertainty, 1 sigma [rad/s] (initial bias 0).
    pub sigma_b0: f64,
    /// How innovations weigh the hypotheses.
    pub likelihood: InnovationLikelihood,
    /// The gyro calibration every filter estimates ([`crate::attitude::calibrated`]); `None`: the paper's
    /// 6-state filter.
    pub calibration: Option<crate::attitude::Calibration>,
}

/// The attitude bank's samples from the first star reading on (the filters start there: [`crate::attitude::steps::steps`]), their
/// gyro sample indices, and their start. `stars` on the gyro's clock.
pub fn samples(
    rec: &crate::model::Recording,
    stars: &[crate::model::simulate::StarReading],
    sigma_star: f64,
    sigma_b0: f64,
    likelihood: InnovationLikelihood,
) -> (Vec<AttitudeSample>, Vec<usize>, AttitudeStart) {
    let st = crate::attitude::steps::steps(&rec.t, stars);
    let out = st.iter().map(|s| AttitudeSample { gyro: rec.gyro[s.k], dt: s.dt, star: s.star }).collect();
    (out, st.iter().map(|s| s.k).collect(), AttitudeStart { q0: stars[0].q, sigma_star, sigma_b0, likelihood, calibration: None })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_known_values() {
        let pi = std::f64::consts::PI;
        for (x, v) in [
            (1.0, 0.0),
            (2.0, 0.0),
            (0.5, 0.5 * pi.ln()),
            (3.5, (15.0 / 8.0 * pi.sqrt()).ln()),
            (10.0, 362880f64.ln()),
            (0.1, 2.252_712_651_734_206),
        ] {
            assert!((ln_gamma(x) - v).abs() < 1e-12 * v.abs().max(1.0), "ln_gamma({x}) = {} vs {v}", ln_gamma(x));
        }
    }

    /// The Student-t density integrates to 1 over the 3-D innovation (radial integral of the density with
    /// S = s I: 4 pi r^2 f(r) dr), and is heavier-tailed than the Gaussian of the same S.
    #[test]
    fn student_t_is_a_density_with_heavier_tails() {
        let s: f64 = 2e-6;
        let ln_det_s = 3.0 * s.ln();
        let lik = InnovationLikelihood::StudentT { nu: 4.0 };
        let f = |r: f64| {
            let nis = r * r / s;
            let inn =
                crate::attitude::Innovation { nis, log_density: -0.5 * (3.0 * crate::bank::likelihood::LN_2PI + ln_det_s + nis), ln_det_s };
            (lik.log_density(&inn), inn.log_density)
        };
        let (h, n) = (s.sqrt() * 1e-3, 400_000);
        let total: f64 = (0..n).map(|i| (i as f64 + 0.5) * h).map(|r| 4.0 * std::f64::consts::PI * r * r * f(r).0.exp() * h).sum();
        assert!((total - 1.0).abs() < 2e-3, "integral {total}");
        let r10 = 10.0 * s.sqrt();
        assert!(f(r10).0 > f(r10).1 + 30.0, "t {} vs Gaussian {} at 10 sigma", f(r10).0, f(r10).1);
    }
}
