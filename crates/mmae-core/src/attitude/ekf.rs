//! Multiplicative attitude EKF: 3 attitude-error + 3 gyro-bias states, star-tracker updates
//! (paper Sec. II.C; Lefferts, Markley & Shuster 1982; Markley & Crassidis 2014, Ch. 6).
//!
//! Error state `x = [dtheta; db]`, `dtheta` the body-frame rotation vector with
//! `q_true = q_est (x) exp(dtheta/2)` and `db = b_true - b_est` [rad/s]. With `w_hat = w~ - b_est` the error
//! dynamics are `dtheta' = -[w_hat x] dtheta - db - eta_v`, `db' = eta_u`, i.e. the paper's `F` and `G` with
//! `dtheta = 2 delta_alpha` (the paper's -1/2 blocks become -1 here).
//!
//! Gyro noise enters as the paper's per-step variances: `sigma_v^2 = R dt`, `sigma_u^2 = Q / dt`
//! (see [`crate::model::units`]).
#![allow(non_snake_case)]
use super::quat::{self, Quat};
use nalgebra::{Matrix3, Matrix3x6, Matrix6, Vector3, Vector6};

/// Gyro noise for the EKF in the paper's discrete units [(rad/s)^2 per step].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroNoise {
    /// Bias random-walk variance per step, Q [(rad/s)^2].
    pub q: f64,
    /// White rate-noise variance per sample, R [(rad/s)^2].
    pub r: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
/// Why an EKF update was refused.
pub enum EkfError {
    #[error("innovation covariance is not positive definite")]
    /// The innovation covariance S lost positive definiteness (Cholesky failed): the update is skipped.
    NotPositiveDefinite,
}

/// The cross-product matrix [w x]: `skew(w) * v = w x v`.
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The coefficients of the closed-form error-state transition over `dt` for rate `w`:
/// `a = sin(|w|dt)/|w|`, `b = (1 - cos(|w|dt))/|w|^2`, `c = (|w|dt - sin(|w|dt))/|w|^3`,
/// by their Taylor series (to th^4) when `th = |w| dt < 1e-2`, where the closed forms cancel badly.
pub fn transition_coefficients(wn: f64, dt: f64) -> (f64, f64, f64) {
    let th = wn * dt;
    if th < 1e-2 {
        let t2 = th * th;
        (
            dt * (1.0 - t2 / 6.0 + t2 * t2 / 120.0),
            dt * dt * (0.5 - t2 / 24.0 + t2 * t2 / 720.0),
            dt * dt * dt * (1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0),
        )
    } else {
        (th.sin() / wn, (1.0 - th.cos()) / (wn * wn), (th - th.sin()) / (wn * wn * wn))
    }
}

/// Closed-form transition matrix Phi = exp(F dt) for F = [[-[w x], -I], [0, 0]]
/// (Markley & Crassidis 2014, Sec. 6.2.4):
/// Phi11 = I - a [w x] + b [w x]^2,  Phi12 = b [w x] - I dt - c [w x]^2.
pub fn transition(w: &Vector3<f64>, dt: f64) -> Matrix6<f64> {
    let W = skew(w);
    let W2 = W * W;
    let (a, b, c) = transition_coefficients(w.norm(), dt);
    let I = Matrix3::identity();
    let mut phi = Matrix6::identity();
    phi.fixed_view_mut::<3, 3>(0, 0).copy_from(&(I - W * a + W2 * b));
    phi.fixed_view_mut::<3, 3>(0, 3).copy_from(&(W * b - I * dt - W2 * c));
    phi
}

/// Discrete process noise for ARW `sigma_v^2 = R dt` and RRW `sigma_u^2 = Q/dt`
/// (Markley & Crassidis 2014, Sec. 6.2.4, the standard small-rotation form):
/// [[(sigma_v^2 dt + sigma_u^2 dt^3/3) I, -(sigma_u^2 dt^2/2) I], [-(sigma_u^2 dt^2/2) I, sigma_u^2 dt I]].
pub fn process_noise(n: GyroNoise, dt: f64) -> Matrix6<f64> {
    let sv2 = n.r * dt;
    let su2 = n.q / dt;
    let I = Matrix3::identity();
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(I * (sv2 * dt + su2 * dt * dt * dt / 3.0)));
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(I * (-su2 * dt * dt / 2.0)));
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(I * (-su2 * dt * dt / 2.0)));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(I * (su2 * dt)));
    m
}

/// What a star-tracker update saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation {
    /// Normalised innovation squared y^T S^-1 y.
    pub nis: f64,
    /// Gaussian log-density of the innovation \[nats\].
    pub log_density: f64,
    /// ln det S of the innovation covariance.
    pub ln_det_s: f64,
}

/// The filter: attitude estimate q_ref<-body, bias estimate [rad/s], error covariance.
#[derive(Debug, Clone)]
pub struct AttitudeEkf {
    /// Attitude estimate q_ref<-body.
    pub q: Quat,
    /// Gyro bias estimate [rad/s].
    pub b: Vector3<f64>,
    /// Error covariance of (attitude error \[rad\], bias error [rad/s]).
    pub P: Matrix6<f64>,
    /// Star-tracker noise variance per axis [rad^2] (R_s = sigma_s^2 I_3).
    pub rs: f64,
}

impl AttitudeEkf {
    /// `sigma_att0` \[rad\] and `sigma_b0` [rad/s] are the 1-sigma initial uncertainties.
    pub fn new(q0: Quat, b0: [f64; 3], sigma_att0: f64, sigma_b0: f64, sigma_star: f64) -> Self {
        let mut P = Matrix6::zeros();
        for i in 0..3 {
            P[(i, i)] = sigma_att0 * sigma_att0;
            P[(i + 3, i + 3)] = sigma_b0 * sigma_b0;
        }
        AttitudeEkf { q: q0, b: Vector3::from(b0), P, rs: sigma_star * sigma_star }
    }

    /// Propagates over `dt` \[s\] with gyro reading `gyro` [rad/s]: q <- q (x) exp((w~ - b) dt / 2),
    /// P <- Phi P Phi^T + Qd.
    pub fn propagate(&mut self, gyro: &[f64; 3], dt: f64, noise: GyroNoise) {
        let w = Vector3::from(*gyro) - self.b;
        let phi = transition(&w, dt);
        self.P = phi * self.P * phi.transpose() + process_noise(noise, dt);
        self.P = (self.P + self.P.transpose()) * 0.5;
        self.q = quat::propagate(&self.q, &[w.x, w.y, w.z], dt);
    }

    /// Star-tracker update (Joseph form), error reset and renormalisation. Returns the normalised
    /// innovation squared y^T S^-1 y (chi-square with 3 degrees of freedom for a consistent filter).
    pub fn update(&mut self, meas: &Quat) -> Result<f64, EkfError> {
        self.update_innovation(meas).map(|i| i.nis)
    }

    /// The innovation `y = log(q_hat^-1 (x) meas)` \[rad\] of a star reading and its predicted covariance
    /// `S = P_att + rs I` \[rad^2\], before (and without) the update.
    pub fn predicted_innovation(&self, meas: &Quat) -> (Vector3<f64>, Matrix3<f64>) {
        (Vector3::from(quat::error_rotvec(&self.q, meas)), self.P.fixed_view::<3, 3>(0, 0) + Matrix3::identity() * self.rs)
    }

    /// [`AttitudeEkf::update`], returning the innovation's statistics: the NIS and the Gaussian
    /// log-density of the 3-vector innovation, -1/2 (3 ln 2 pi + ln det S + y^T S^-1 y) (the paper's
    /// Eq. 4 with m = 3, for the attitude-level bank).
    pub fn update_innovation(&mut self, meas: &Quat) -> Result<Innovation, EkfError> {
        let (y, S) = self.predicted_innovation(meas);
        let H = Matrix3x6::<f64>::identity();
        let chol = S.cholesky().ok_or(EkfError::NotPositiveDefinite)?;
        let ln_det_s: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
        let Sinv = chol.inverse();
        let K = self.P * H.transpose() * Sinv;
        let dx: Vector6<f64> = K * y;
        let IKH = Matrix6::identity() - K * H;
        self.P = IKH * self.P * IKH.transpose() + K * (Matrix3::identity() * self.rs) * K.transpose();
        self.P = (self.P + self.P.transpose()) * 0.5;
        debug_assert!((self.P - self.P.transpose()).abs().max() == 0.0);
        self.q = quat::mul(&self.q, &quat::exp_rotvec(&[dx[0], dx[1], dx[2]]));
        self.q.renormalize();
        self.b += Vector3::new(dx[3], dx[4], dx[5]);
        let nis = y.dot(&(Sinv * y));
        Ok(Innovation { nis, log_density: -0.5 * (3.0 * crate::stats::LN_2PI + ln_det_s + nis), ln_det_s })
    }

    /// Normalised estimation error squared against the truth (chi-square with 6 degrees of freedom).
    pub fn nees(&self, q_true: &Quat, b_true: &[f64; 3]) -> f64 {
        let e = quat::error_rotvec(&self.q, q_true);
        let x = Vector6::new(e[0], e[1], e[2], b_true[0] - self.b.x, b_true[1] - self.b.y, b_true[2] - self.b.z);
        match self.P.cholesky() {
            Some(c) => x.dot(&c.solve(&x)),
            None => f64::INFINITY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Phi against a numerical matrix exponential (Taylor series with scaling and squaring).
    fn expm(a: &Matrix6<f64>) -> Matrix6<f64> {
        let s = 10;
        let b = a / (2f64.powi(s));
        let mut term = Matrix6::identity();
        let mut sum = Matrix6::identity();
        for k in 1..20 {
            term = term * b / k as f64;
            sum += term;
        }
        for _ in 0..s {
            sum = sum * sum;
        }
        sum
    }

    #[test]
    fn transition_equals_matrix_exponential() {
        for (w, dt) in [
            (Vector3::new(0.3, -0.2, 0.5), 0.01),
            (Vector3::new(2.0, 1.0, -3.0), 0.1),
            (Vector3::new(1e-6, 2e-6, 0.0), 0.01),
            (Vector3::new(0.5, 0.0, 0.0), 0.0199),
        ] {
            let mut F = Matrix6::zeros();
            F.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&w)));
            F.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-Matrix3::identity()));
            let d = (transition(&w, dt) - expm(&(F * dt))).abs().max();
            assert!(d < 1e-13, "w={w:?} dt={dt}: {d}");
        }
    }

    #[test]
    fn series_and_closed_form_agree_at_the_switch() {
        let dt = 1.0;
        let lo = transition_coefficients(0.01 - 1e-12, dt);
        let hi = transition_coefficients(0.01 + 1e-12, dt);
        assert!((lo.0 - hi.0).abs() < 1e-12 && (lo.1 - hi.1).abs() < 1e-12 && (lo.2 - hi.2).abs() < 1e-12);
    }

    #[test]
    fn update_pulls_toward_measurement_and_shrinks_covariance() {
        let mut f = AttitudeEkf::new(quat::identity(), [0.0; 3], 0.01, 0.001, 0.001);
        let meas = quat::exp_rotvec(&[0.005, 0.0, 0.0]);
        let p0 = f.P[(0, 0)];
        let nis = f.update(&meas).unwrap();
        // K = p0 / (p0 + rs) on the attitude axis
        let k = p0 / (p0 + f.rs);
        assert!((quat::log_rotvec(&f.q)[0] - k * 0.005).abs() < 1e-9);
        assert!((f.P[(0, 0)] - p0 * f.rs / (p0 + f.rs)).abs() < 1e-15);
        assert!((nis - 0.005f64.powi(2) / (p0 + f.rs)).abs() < 1e-9);
    }

    /// The innovation's log-density equals the 3-D Gaussian density computed directly from S = P_att + R_s.
    #[test]
    fn innovation_log_density_is_the_gaussian_density() {
        let mut f = AttitudeEkf::new(quat::identity(), [0.0; 3], 0.01, 0.001, 0.002);
        f.P[(0, 1)] = 2e-5;
        f.P[(1, 0)] = 2e-5;
        let S = f.P.fixed_view::<3, 3>(0, 0) + Matrix3::identity() * f.rs;
        let meas = quat::exp_rotvec(&[0.004, -0.003, 0.001]);
        let y = Vector3::from(quat::error_rotvec(&f.q, &meas));
        let direct = -0.5 * (3.0 * (2.0 * std::f64::consts::PI).ln() + S.determinant().ln() + y.dot(&(S.try_inverse().unwrap() * y)));
        let inn = f.update_innovation(&meas).unwrap();
        assert!((inn.log_density - direct).abs() < 1e-12, "{} vs {direct}", inn.log_density);
    }
}
