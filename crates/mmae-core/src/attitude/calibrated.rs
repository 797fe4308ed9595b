//! The attitude EKF with the gyro's calibration as states: scale factors, or scale factors and
//! misalignments, beside the attitude error and the bias (9 or 15 states).
//!
//! Gyro model (Markley & Crassidis 2014, *Fundamentals of Spacecraft Attitude Determination and Control*,
//! Sec. 4.7.1; Pittelkau 2001, "Kalman filtering for spacecraft system alignment calibration", JGCD 24(6)):
//! `w~ = (I + M) w + b + eta_v`, `M` the calibration matrix: its diagonal the three scale-factor errors,
//! its off-diagonal entries the six misalignments (non-orthogonality and a small rotation together;
//! [`CalibrationModel::Scale`] keeps the diagonal only). The rate estimate is
//! `w_hat = (I + M_hat)^-1 (w~ - b_hat)`.
//!
//! Error state `x = [dtheta; db; ds]`, `ds` the calibration parameters' error (the order of
//! [`CalibrationModel::matrix`]). To first order in the errors, with `D = (I + M_hat)^-1` and `U(w_hat)` the
//! 3 x m matrix with `dM w_hat = U ds`:
//! `dtheta' = -[w_hat x] dtheta - D db - D U ds - D eta_v`, `db' = eta_u`, `ds' = eta_s` (a random walk of
//! intensity `walk^2` per second; 0: constant). Over a step with `w_hat`, `D` and `U` held, the transition
//! is exact: the attitude rows are `[Phi11, Phi12 D, Phi12 D U]` with the 6-state filter's `Phi11`,
//! `Phi12` ([`super::ekf::transition`]). The process noise of the attitude and bias is the 6-state
//! filter's ([`super::ekf::process_noise`]), which takes `D D^T` as I: a relative error of order |M|
//! (1e-2) in a noise variance, far inside the bank's (Q, R) grid step.
//!
//! With a calibration prior of zero the filter is the 6-state filter (tests).
#![allow(non_snake_case)]
use super::ekf::{process_noise, transition, EkfError, GyroNoise, Innovation};
use super::quat::{self, Quat};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Which calibration the filter estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CalibrationModel {
    /// The three scale-factor errors (9 states).
    Scale,
    /// Scale factors and the six misalignments: the whole of M (15 states).
    Full,
}

impl CalibrationModel {
    /// Calibration parameters: 3 or 9.
    pub fn params(self) -> usize {
        match self {
            CalibrationModel::Scale => 3,
            CalibrationModel::Full => 9,
        }
    }

    /// The parameters' (row, column) in M: the diagonal first (x, y, z scale factors), then
    /// M12, M13, M21, M23, M31, M32.
    pub const ENTRIES: [(usize, usize); 9] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)];

    /// The matrix M of parameters `s` (the first [`CalibrationModel::params`] of them used).
    pub fn matrix(self, s: &[f64]) -> Matrix3<f64> {
        let mut m = Matrix3::zeros();
        for (k, &(i, j)) in Self::ENTRIES[..self.params()].iter().enumerate() {
            m[(i, j)] = s[k];
        }
        m
    }

    /// Its name in the tool's words.
    pub fn name(self) -> &'static str {
        match self {
            CalibrationModel::Scale => "scale factors",
            CalibrationModel::Full => "scale factors and misalignments",
        }
    }
}

/// The calibration's prior and process noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The parameters estimated.
    pub model: CalibrationModel,
    /// 1 sigma of each parameter's prior (relative: 0.01 is 1 %), mean 0.
    pub sigma0: f64,
    /// Random-walk intensity of each parameter [1/sqrt(s)]; 0: constant.
    pub walk: f64,
}

/// The calibrated filter with `N` = 6 + parameters states ([`ScaleEkf`]: 9, [`FullEkf`]: 15).
#[derive(Debug, Clone)]
pub struct CalibratedEkf<const N: usize> {
    /// Attitude estimate q_ref<-body.
    pub q: Quat,
    /// Gyro bias estimate [rad/s].
    pub b: Vector3<f64>,
    /// Calibration parameters' estimate (the first N - 6 used; [`CalibrationModel::ENTRIES`]).
    pub s: [f64; 9],
    /// Error covariance of (attitude \[rad\], bias [rad/s], calibration).
    pub P: SMatrix<f64, N, N>,
    /// Star-tracker noise variance per axis [rad^2].
    pub rs: f64,
    model: CalibrationModel,
    walk2: f64,
}

/// Scale factors as states: 9.
pub type ScaleEkf = CalibratedEkf<9>;
/// Scale factors and misalignments: 15.
pub type FullEkf = CalibratedEkf<15>;

impl<const N: usize> CalibratedEkf<N> {
    /// As [`super::AttitudeEkf::new`], the calibration's prior from `cal`.
    ///
    /// # Panics
    /// When `N` is not 6 + `cal.model`'s parameters (a programming error).
    pub fn new(q0: Quat, b0: [f64; 3], sigma_att0: f64, sigma_b0: f64, sigma_star: f64, cal: Calibration) -> Self {
        assert_eq!(N, 6 + cal.model.params(), "states for {:?}", cal.model);
        let mut P = SMatrix::<f64, N, N>::zeros();
        for i in 0..3 {
            P[(i, i)] = sigma_att0 * sigma_att0;
            P[(i + 3, i + 3)] = sigma_b0 * sigma_b0;
        }
        for i in 6..N {
            P[(i, i)] = cal.sigma0 * cal.sigma0;
        }
        CalibratedEkf {
            q: q0,
            b: Vector3::from(b0),
            s: [0.0; 9],
            P,
            rs: sigma_star * sigma_star,
            model: cal.model,
            walk2: cal.walk * cal.walk,
        }
    }

    /// The model estimated.
    pub fn model(&self) -> CalibrationModel {
        self.model
    }

    /// The calibration matrix estimate M.
    pub fn m(&self) -> Matrix3<f64> {
        self.model.matrix(&self.s)
    }

    /// D = (I + M_hat)^-1 (I where M_hat is singular, which a calibration of a few % never is).
    fn d(&self) -> Matrix3<f64> {
        (Matrix3::identity() + self.m()).try_inverse().unwrap_or_else(Matrix3::identity)
    }

    /// The rate estimate `(I + M_hat)^-1 (w~ - b_hat)` [rad/s] of a reading [rad/s].
    pub fn rate(&self, gyro: &[f64; 3]) -> Vector3<f64> {
        self.d() * (Vector3::from(*gyro) - self.b)
    }

    /// Propagates over `dt` \[s\] with reading `gyro` [rad/s] (module docs).
    pub fn propagate(&mut self, gyro: &[f64; 3], dt: f64, noise: GyroNoise) {
        let d = self.d();
        let w = d * (Vector3::from(*gyro) - self.b);
        let phi6 = transition(&w, dt);
        let gd = phi6.fixed_view::<3, 3>(0, 3) * d;
        // the attitude rows of Phi: [Phi11, Phi12 D, Phi12 D U(w)]
        let mut A = SMatrix::<f64, 3, N>::zeros();
        A.fixed_view_mut::<3, 3>(0, 0).copy_from(&phi6.fixed_view::<3, 3>(0, 0));
        A.fixed_view_mut::<3, 3>(0, 3).copy_from(&gd);
        for (k, &(i, j)) in CalibrationModel::ENTRIES[..N - 6].iter().enumerate() {
            // dM w = sum_k ds_k e_i w_j: column k of D U is D's column i times w_j
            for r in 0..3 {
                A[(r, 6 + k)] = gd[(r, i)] * w[j];
            }
        }
        let AP = A * self.P;
        // only the attitude rows and columns change, written symmetrically: P stays exactly symmetric
        let Ptt = AP * A.transpose();
        let Ptt = (Ptt + Ptt.transpose()) * 0.5;
        for r in 0..3 {
            for c in 0..N {
                self.P[(r, c)] = AP[(r, c)];
                self.P[(c, r)] = AP[(r, c)];
            }
        }
        self.P.fixed_view_mut::<3, 3>(0, 0).copy_from(&Ptt);
        let qd = process_noise(noise, dt);
        for r in 0..6 {
            for c in 0..6 {
                self.P[(r, c)] += qd[(r, c)];
            }
        }
        for i in 6..N {
            self.P[(i, i)] += self.walk2 * dt;
        }
        self.q = quat::propagate(&self.q, &[w.x, w.y, w.z], dt);
    }

    /// The innovation \[rad\] of a star reading and its predicted covariance \[rad^2\], before the update
    /// (as [`super::AttitudeEkf::predicted_innovation`]).
    pub fn predicted_innovation(&self, meas: &Quat) -> (Vector3<f64>, Matrix3<f64>) {
        (Vector3::from(quat::error_rotvec(&self.q, meas)), self.P.fixed_view::<3, 3>(0, 0) + Matrix3::identity() * self.rs)
    }

    /// Star-tracker update (Joseph form, written for H = [I 0]), error reset, renormalisation; the
    /// innovation's statistics as [`super::AttitudeEkf::update_innovation`].
    pub fn update_innovation(&mut self, meas: &Quat) -> Result<Innovation, EkfError> {
        let (y, S) = self.predicted_innovation(meas);
        let chol = S.cholesky().ok_or(EkfError::NotPositiveDefinite)?;
        let ln_det_s: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
        let Sinv = chol.inverse();
        let Pxt: SMatrix<f64, N, 3> = self.P.fixed_view::<N, 3>(0, 0).into();
        let K = Pxt * Sinv;
        let dx: SVector<f64, N> = K * y;
        // (I - K H) P (I - K H)^T + K Rs K^T = P - K P_t. - P_.t K^T + K S K^T
        let KPt = K * Pxt.transpose();
        self.P = self.P - KPt - KPt.transpose() + K * S * K.transpose();
        self.P = (self.P + self.P.transpose()) * 0.5;
        self.q = quat::mul(&self.q, &quat::exp_rotvec(&[dx[0], dx[1], dx[2]]));
        self.q.renormalize();
        self.b += Vector3::new(dx[3], dx[4], dx[5]);
        for k in 0..N - 6 {
            self.s[k] += dx[6 + k];
        }
        let nis = y.dot(&(Sinv * y));
        Ok(Innovation { nis, log_density: -0.5 * (3.0 * crate::stats::LN_2PI + ln_det_s + nis), ln_det_s })
    }

    /// The calibration parameters' standard deviations (the first N - 6).
    pub fn s_sd(&self) -> [f64; 9] {
        std::array::from_fn(|k| if k < N - 6 { self.P[(6 + k, 6 + k)].max(0.0).sqrt() } else { 0.0 })
    }
}

/// A calibrated filter of either model, for code that chooses the model at run time.
// a bank holds filters of one model side by side, so the variants' sizes never mix in one vector
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum AnyCalibratedEkf {
    /// [`ScaleEkf`].
    Scale(ScaleEkf),
    /// [`FullEkf`].
    Full(FullEkf),
}

impl AnyCalibratedEkf {
    /// The filter of `cal.model` (arguments as [`CalibratedEkf::new`]).
    pub fn new(q0: Quat, b0: [f64; 3], sigma_att0: f64, sigma_b0: f64, sigma_star: f64, cal: Calibration) -> Self {
        match cal.model {
            CalibrationModel::Scale => AnyCalibratedEkf::Scale(CalibratedEkf::new(q0, b0, sigma_att0, sigma_b0, sigma_star, cal)),
            CalibrationModel::Full => AnyCalibratedEkf::Full(CalibratedEkf::new(q0, b0, sigma_att0, sigma_b0, sigma_star, cal)),
        }
    }

    /// [`CalibratedEkf::propagate`].
    pub fn propagate(&mut self, gyro: &[f64; 3], dt: f64, noise: GyroNoise) {
        match self {
            AnyCalibratedEkf::Scale(f) => f.propagate(gyro, dt, noise),
            AnyCalibratedEkf::Full(f) => f.propagate(gyro, dt, noise),
        }
    }

    /// [`CalibratedEkf::update_innovation`].
    pub fn update_innovation(&mut self, meas: &Quat) -> Result<Innovation, EkfError> {
        match self {
            AnyCalibratedEkf::Scale(f) => f.update_innovation(meas),
            AnyCalibratedEkf::Full(f) => f.update_innovation(meas),
        }
    }

    /// [`CalibratedEkf::predicted_innovation`].
    pub fn predicted_innovation(&self, meas: &Quat) -> (Vector3<f64>, Matrix3<f64>) {
        match self {
            AnyCalibratedEkf::Scale(f) => f.predicted_innovation(meas),
            AnyCalibratedEkf::Full(f) => f.predicted_innovation(meas),
        }
    }

    /// Attitude estimate q_ref<-body.
    pub fn q(&self) -> Quat {
        match self {
            AnyCalibratedEkf::Scale(f) => f.q,
            AnyCalibratedEkf::Full(f) => f.q,
        }
    }

    /// Bias estimate [rad/s].
    pub fn b(&self) -> Vector3<f64> {
        match self {
            AnyCalibratedEkf::Scale(f) => f.b,
            AnyCalibratedEkf::Full(f) => f.b,
        }
    }

    /// The calibration parameters' estimates and standard deviations ([`CalibrationModel::ENTRIES`]; the
    /// model's first ones used).
    pub fn calibration(&self) -> (CalibrationModel, [f64; 9], [f64; 9]) {
        match self {
            AnyCalibratedEkf::Scale(f) => (f.model, f.s, f.s_sd()),
            AnyCalibratedEkf::Full(f) => (f.model, f.s, f.s_sd()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::ekf::skew;
    use crate::attitude::AttitudeEkf;

    /// With a zero calibration prior the calibrated filters are the 6-state filter: the same attitude,
    /// bias, covariance and innovations over a tumbling record.
    #[test]
    fn without_a_prior_it_is_the_six_state_filter() {
        let noise = GyroNoise { q: 1e-10, r: 1e-5 };
        let q0 = quat::exp_rotvec(&[0.1, -0.2, 0.3]);
        let mut six = AttitudeEkf::new(q0, [0.0; 3], 1e-3, 1e-2, 1e-3);
        let cal = |model| Calibration { model, sigma0: 0.0, walk: 0.0 };
        let mut nine = ScaleEkf::new(q0, [0.0; 3], 1e-3, 1e-2, 1e-3, cal(CalibrationModel::Scale));
        let mut fifteen = FullEkf::new(q0, [0.0; 3], 1e-3, 1e-2, 1e-3, cal(CalibrationModel::Full));
        let mut truth = q0;
        for k in 0..2000 {
            let w = [0.5 * (k as f64 * 0.01).sin(), 0.3, -0.4 * (k as f64 * 0.013).cos()];
            let g = [w[0] + 0.01, w[1] - 0.02, w[2] + 0.005];
            truth = quat::propagate(&truth, &w, 0.01);
            if k % 20 == 0 {
                let a = six.update_innovation(&truth).unwrap();
                let b = nine.update_innovation(&truth).unwrap();
                let c = fifteen.update_innovation(&truth).unwrap();
                for x in [b, c] {
                    assert!((a.nis - x.nis).abs() < 1e-9 * a.nis.max(1.0) && (a.ln_det_s - x.ln_det_s).abs() < 1e-9, "{a:?} {x:?}");
                }
            }
            six.propagate(&g, 0.01, noise);
            nine.propagate(&g, 0.01, noise);
            fifteen.propagate(&g, 0.01, noise);
        }
        let d9 = (six.P - nine.P.fixed_view::<6, 6>(0, 0)).abs().max();
        let d15 = (six.P - fifteen.P.fixed_view::<6, 6>(0, 0)).abs().max();
        assert!(d9 < 1e-15 && d15 < 1e-15, "P differs by {d9}, {d15}");
        assert!(quat::error_angle(&six.q, &nine.q) < 1e-12 && quat::error_angle(&six.q, &fifteen.q) < 1e-12);
    }

    /// A rotating record with a known M (scale factors about 0.5 %, misalignments about 0.3 %), 20 seeds:
    /// the full model's 95 % intervals cover the true entries in about 95 % of the 180 cases (binomial:
    /// 171 expected, sd 2.9; at least 160 and at most 179 asserted), and the attitude RMS after the first
    /// minute, pooled over the seeds, is within 5 % of an oracle 6-state filter fed the gyro with the true
    /// M taken out (each seed within 15 %), while the 6-state filter without the calibration is far worse.
    #[test]
    fn the_calibration_is_recovered_with_honest_intervals() {
        use crate::model::simulate::{simulate, star_readings};
        use crate::model::{RateProfile, Scenario, StarTracker};
        let (mut covered, mut cases, mut worst) = (0, 0, 0.0f64);
        let (mut pooled, mut pooled_oracle, mut pooled_plain) = (0.0, 0.0, 0.0);
        for seed in 0..20u64 {
            let s = Scenario {
                dt: 0.01,
                duration_s: 300.0,
                q: [1e-12; 3],
                r: [1e-6; 3],
                profile: RateProfile::hand_held(),
                star_tracker: StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 },
                scale_factor: [5e-3, -4e-3, 6e-3],
                misalignment: [3e-3, -2e-3, 2.5e-3],
                nonorthogonality: [-3e-3, 2e-3, 3e-3],
                ..Scenario::demo(seed)
            };
            let truth_m = s.gyro_matrix();
            let rec = simulate(&s);
            let stars = star_readings(&rec, &s.star_tracker, seed);
            let noise = GyroNoise { q: s.q[0], r: s.r[0] };
            let cal = Calibration { model: CalibrationModel::Full, sigma0: 0.01, walk: 0.0 };
            let q0 = stars[0].q;
            let mut f = FullEkf::new(q0, [0.0; 3], 1e-3, s.bias0_sigma, 1e-3, cal);
            let mut oracle = AttitudeEkf::new(q0, [0.0; 3], 1e-3, s.bias0_sigma, 1e-3);
            let mut plain = AttitudeEkf::new(q0, [0.0; 3], 1e-3, s.bias0_sigma, 1e-3);
            let d = (Matrix3::identity() + Matrix3::from_fn(|i, j| truth_m[i][j])).try_inverse().unwrap();
            let truth = rec.truth_q.as_ref().unwrap();
            let (mut e2, mut o2, mut p2) = (0.0, 0.0, 0.0);
            for st in crate::attitude::steps::steps(&rec.t, &stars) {
                if let Some(m) = &st.star {
                    f.update_innovation(m).unwrap();
                    oracle.update_innovation(m).unwrap();
                    plain.update_innovation(m).unwrap();
                }
                if rec.t[st.k] > 60.0 && st.star.is_none() {
                    let t = truth[st.k].unwrap();
                    e2 += quat::error_angle(&f.q, &t).powi(2);
                    o2 += quat::error_angle(&oracle.q, &t).powi(2);
                    p2 += quat::error_angle(&plain.q, &t).powi(2);
                }
                if st.dt > 0.0 {
                    let g = rec.gyro[st.k];
                    let gc = d * Vector3::from(g);
                    f.propagate(&g, st.dt, noise);
                    oracle.propagate(&[gc.x, gc.y, gc.z], st.dt, noise);
                    plain.propagate(&g, st.dt, noise);
                }
            }
            let sd = f.s_sd();
            for (p, &(i, j)) in CalibrationModel::ENTRIES.iter().enumerate() {
                cases += 1;
                covered += usize::from((f.s[p] - truth_m[i][j]).abs() <= 1.96 * sd[p]);
            }
            let ratio = (e2 / o2).sqrt();
            worst = worst.max(ratio);
            (pooled, pooled_oracle, pooled_plain) = (pooled + e2, pooled_oracle + o2, pooled_plain + p2);
            println!("seed {seed}: RMS {ratio:.4} of the oracle's (6-state without calibration: {:.3})", (p2 / o2).sqrt());
        }
        let (ratio, plain) = ((pooled / pooled_oracle).sqrt(), (pooled_plain / pooled_oracle).sqrt());
        println!(
            "95 % intervals cover {covered} of {cases}; RMS {ratio:.4} of the oracle's pooled, worst seed {worst:.4}; 6-state {plain:.3}"
        );
        assert!((160..=179).contains(&covered), "covered {covered} of {cases}");
        assert!(ratio < 1.05 && worst < 1.15, "RMS {ratio} of the oracle's pooled, {worst} at worst");
        assert!(plain > 1.5, "the 6-state filter only {plain} of the oracle's: the test's M does not matter");
    }

    /// The attitude rows of the transition against the numerical matrix exponential of the continuous
    /// error dynamics F (module docs), with a calibration estimate that is not zero.
    #[test]
    fn transition_is_the_exponential_of_the_error_dynamics() {
        let cal = Calibration { model: CalibrationModel::Full, sigma0: 0.01, walk: 0.0 };
        let mut f = FullEkf::new(Quat::identity(), [0.01, -0.02, 0.03], 1e-3, 1e-2, 1e-3, cal);
        f.s = [0.01, -0.005, 0.002, 0.003, -0.004, 0.001, 0.002, -0.003, 0.004];
        // P = I: the propagated attitude rows then are Phi's rows times Phi's (Phi P Phi^T with P = I)
        f.P = SMatrix::<f64, 15, 15>::identity();
        let (g, dt) = ([0.8, -1.1, 0.6], 0.05);
        let d = (Matrix3::identity() + f.m()).try_inverse().unwrap();
        let w = d * (Vector3::from(g) - f.b);
        let mut F = SMatrix::<f64, 15, 15>::zeros();
        F.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&w)));
        F.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-d));
        for (k, &(i, j)) in CalibrationModel::ENTRIES.iter().enumerate() {
            for r in 0..3 {
                F[(r, 6 + k)] = -d[(r, i)] * w[j];
            }
        }
        let b = F * (dt / 1024.0);
        let (mut term, mut phi) = (SMatrix::<f64, 15, 15>::identity(), SMatrix::<f64, 15, 15>::identity());
        for k in 1..20 {
            term = term * b / k as f64;
            phi += term;
        }
        for _ in 0..10 {
            phi = phi * phi;
        }
        let expect = phi * phi.transpose();
        f.propagate(&g, dt, GyroNoise { q: 0.0, r: 0.0 });
        let err = (f.P - expect).abs().max();
        assert!(err < 1e-12, "Phi P Phi^T differs by {err}");
    }
}
