//! One attitude-EKF run over a record with star-tracker readings and a noise schedule.
use crate::attitude::{quat, AttitudeEkf, GyroNoise};
use crate::model::simulate::StarReading;
use crate::model::Recording;

/// The gyro noise the EKF uses at each sample.
pub enum NoiseSchedule<'a> {
    Constant(GyroNoise),
    /// One value per gyro sample (the MMAE's E[Q], E[R] after that sample: causal).
    PerSample(&'a [GyroNoise]),
}

impl NoiseSchedule<'_> {
    fn at(&self, k: usize) -> GyroNoise {
        match self {
            NoiseSchedule::Constant(n) => *n,
            NoiseSchedule::PerSample(v) => v[k.min(v.len() - 1)],
        }
    }
}

/// What an EKF run produced.
#[derive(Debug, Clone, Default)]
pub struct EkfRun {
    /// Attitude error angle per sample [rad] (NaN before the first reading or where not evaluated).
    pub err_angle: Vec<f64>,
    /// Bias error b_true - b_est per sample [rad/s] (simulated records only).
    pub bias_err: Vec<[f64; 3]>,
    /// NEES after each star-tracker update (simulated records only).
    pub nees: Vec<f64>,
    /// NIS of each update.
    pub nis: Vec<f64>,
    /// RMS and mean of the error angle over the evaluated samples [rad].
    pub rms: f64,
    pub mean: f64,
}

/// Runs the EKF from the first star reading: q0 = that reading (error ~ N(0, sigma_star^2), so
/// P_att0 = sigma_star^2), b0 = 0 with P_b0 = sigma_b0^2. At sample k: update if a reading falls there,
/// evaluate against the truth, then propagate with gyro[k] to t[k+1]. `evaluate(k)` selects the samples that
/// count toward the RMS (e.g. BROAD's moving mask).
pub fn run_ekf(
    rec: &Recording,
    stars: &[StarReading],
    noise: &NoiseSchedule,
    sigma_star: f64,
    sigma_b0: f64,
    evaluate: &dyn Fn(usize) -> bool,
) -> EkfRun {
    let n = rec.len();
    let mut out = EkfRun { err_angle: vec![f64::NAN; n], ..Default::default() };
    let Some(first) = stars.first() else { return out };
    let truth = rec.truth_q.as_ref();
    let mut f = AttitudeEkf::new(first.q, [0.0; 3], sigma_star, sigma_b0, sigma_star);
    let mut si = 1;
    let (mut sum2, mut sum, mut cnt) = (0.0, 0.0, 0usize);
    if rec.truth_bias.is_some() {
        out.bias_err = vec![[f64::NAN; 3]; n];
    }
    for k in first.index..n {
        let mut updated = k == first.index;
        if si < stars.len() && stars[si].index == k {
            if let Ok(nis) = f.update(&stars[si].q) {
                out.nis.push(nis);
            }
            si += 1;
            updated = true;
        }
        if let Some(Some(qt)) = truth.map(|t| t[k]) {
            let e = quat::error_angle(&f.q, &qt);
            out.err_angle[k] = e;
            if evaluate(k) {
                sum2 += e * e;
                sum += e;
                cnt += 1;
            }
            if let Some(tb) = &rec.truth_bias {
                out.bias_err[k] = std::array::from_fn(|a| tb[k][a] - f.b[a]);
                if updated {
                    out.nees.push(f.nees(&qt, &tb[k]));
                }
            }
        }
        if k + 1 < n {
            f.propagate(&rec.gyro[k], rec.t[k + 1] - rec.t[k], noise.at(k));
        }
    }
    out.rms = (sum2 / cnt.max(1) as f64).sqrt();
    out.mean = sum / cnt.max(1) as f64;
    if cnt == 0 {
        out.rms = f64::NAN;
        out.mean = f64::NAN;
    }
    out
}
