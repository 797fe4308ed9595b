//! The attitude-level hypothesis filter (issue 9): each hypothesis (Q_i, R_i) is a full multiplicative
//! attitude EKF ([`crate::attitude::AttitudeEkf`]: attitude error + gyro bias), all fed the same gyro and
//! star-tracker samples and weighted by the Gaussian likelihood of their star-tracker innovations
//! (3-D, `-1/2 (3 ln 2 pi + ln det S + nu' S^-1 nu)`, the paper's Eq. 4 with m = 3), in the log domain,
//! with the bank's block semantics, posterior moments, MAP and posterior (module docs of [`super`]).
//!
//! Unlike the bias channel (which needs the true rate, or rest), this needs only what a spacecraft has:
//! the gyro and the star tracker. What the innovations see is the *effective* gyro noise of the whole
//! error budget (scale factor, misalignment, timing), which is what the attitude filter should be tuned to.
//!
//! Engines: [`reference::AttitudeReferenceEngine`] (f64, rayon over hypotheses). A fast SIMD engine and a
//! GPU kernel are not built yet.
pub mod reference;

use super::types::BankSample;
use crate::attitude::Quat;

/// One gyro sample of the attitude bank: at this sample each filter first takes the star-tracker reading
/// (if any), then propagates with `gyro` over `dt` to the next sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSample {
    /// Gyro reading [rad/s].
    pub gyro: [f64; 3],
    /// Interval to the next sample [s] (0 for the last sample: no propagation).
    pub dt: f64,
    /// Star-tracker reading q_ref<-body at this sample.
    pub star: Option<Quat>,
}

impl BankSample for AttitudeSample {
    fn invalid(&self) -> Option<String> {
        if !self.gyro.iter().all(|v| v.is_finite()) || !(self.dt.is_finite() && self.dt >= 0.0) {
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

/// The filters' common start: the first star reading and the priors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeStart {
    /// Initial attitude (the first star reading) q_ref<-body.
    pub q0: Quat,
    /// Star-tracker noise, 1 sigma per axis [rad] (also the initial attitude uncertainty).
    pub sigma_star: f64,
    /// Initial bias uncertainty, 1 sigma [rad/s] (initial bias 0).
    pub sigma_b0: f64,
}
