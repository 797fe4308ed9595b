//! One attitude-EKF run over a record with star-tracker readings and a noise schedule.
use mmae_core::attitude::steps::steps;
use mmae_core::attitude::{quat, AnyCalibratedEkf, AttitudeEkf, Calibration, CalibrationModel, GyroNoise};
use mmae_core::model::simulate::StarReading;
use mmae_core::model::Recording;

use super::nis::RateAxes;

/// The gyro noise the EKF uses at each sample.
pub enum NoiseSchedule<'a> {
    Constant(GyroNoise),
    /// One value per gyro sample (the MMAE's E\[Q\], E\[R\] after that sample: causal).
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
    /// Attitude error angle per sample \[rad\] (NaN before the first reading or where not evaluated).
    pub err_angle: Vec<f64>,
    /// Bias error b_true - b_est per sample [rad/s] (simulated records only).
    pub bias_err: Vec<[f64; 3]>,
    /// NEES after each star-tracker update (simulated records only).
    pub nees: Vec<f64>,
    /// NIS of each update.
    pub nis: Vec<f64>,
    /// Each update's excess innovation variance \[rad^2\] along the gyro's rotation axis and across it (per
    /// axis): [`RateAxes`].
    pub axes: Vec<RateAxes>,
    /// RMS and mean of the error angle over the evaluated samples \[rad\].
    pub rms: f64,
    pub mean: f64,
    /// A calibrated filter's final calibration: its model, the parameters' estimates and standard
    /// deviations ([`CalibrationModel::ENTRIES`]).
    pub calibration: Option<(CalibrationModel, [f64; 9], [f64; 9])>,
}

/// Runs the EKF from the first star reading: q0 = that reading (error ~ N(0, sigma_star^2), so
/// P_att0 = sigma_star^2), b0 = 0 with P_b0 = sigma_b0^2, over the [`steps`]: update where a reading falls,
/// evaluate against the truth at each sample's time, propagate. `evaluate(k)` selects the samples that
/// count toward the RMS (e.g. BROAD's moving mask). `rec`'s truth must be on the gyro's clock
/// ([`Recording::shift_truth`]) and `stars` placed on it ([`mmae_core::model::simulate::readings_on_gyro_clock`]).
pub fn run_ekf(
    rec: &Recording,
    stars: &[StarReading],
    noise: &NoiseSchedule,
    sigma_star: f64,
    sigma_b0: f64,
    evaluate: &dyn Fn(usize) -> bool,
) -> EkfRun {
    run_filter(rec, stars, noise, sigma_star, sigma_b0, None, evaluate)
}

/// The paper's EKF, or the filter with the gyro's calibration as states (one per run: the sizes never
/// mix in a collection).
#[allow(clippy::large_enum_variant)]
enum Filter {
    Paper(AttitudeEkf),
    Calibrated(AnyCalibratedEkf),
}

/// [`run_ekf`] with the filter estimating `cal`'s calibration (`None`: the paper's 6-state filter); a
/// calibrated run reports no NEES (its states are not the simulation's) and ends with its calibration.
pub fn run_filter(
    rec: &Recording,
    stars: &[StarReading],
    noise: &NoiseSchedule,
    sigma_star: f64,
    sigma_b0: f64,
    cal: Option<Calibration>,
    evaluate: &dyn Fn(usize) -> bool,
) -> EkfRun {
    let n = rec.len();
    let mut out = EkfRun { err_angle: vec![f64::NAN; n], ..Default::default() };
    let Some(first) = stars.first() else { return out };
    let truth = rec.truth_q.as_ref();
    let mut f = match cal {
        None => Filter::Paper(AttitudeEkf::new(first.q, [0.0; 3], sigma_star, sigma_b0, sigma_star)),
        Some(c) => Filter::Calibrated(AnyCalibratedEkf::new(first.q, [0.0; 3], sigma_star, sigma_b0, sigma_star, c)),
    };
    let (mut sum2, mut sum, mut cnt) = (0.0, 0.0, 0usize);
    if rec.truth_bias.is_some() {
        out.bias_err = vec![[f64::NAN; 3]; n];
    }
    let mut updated = true;
    for st in steps(&rec.t, stars) {
        let k = st.k;
        if let Some(q) = &st.star {
            let (y, s) = match &f {
                Filter::Paper(f) => f.predicted_innovation(q),
                Filter::Calibrated(f) => f.predicted_innovation(q),
            };
            let inn = match &mut f {
                Filter::Paper(f) => f.update_innovation(q),
                Filter::Calibrated(f) => f.update_innovation(q),
            };
            if let Ok(i) = inn {
                out.nis.push(i.nis);
                out.axes.push(RateAxes::of(&y, &s, &rec.gyro[k]));
            }
            updated = true;
        }
        if let (true, Some(Some(qt))) = (st.starts_sample, truth.map(|t| t[k])) {
            let (q, b) = match &f {
                Filter::Paper(f) => (f.q, f.b),
                Filter::Calibrated(f) => (f.q(), f.b()),
            };
            let e = quat::error_angle(&q, &qt);
            out.err_angle[k] = e;
            if evaluate(k) {
                sum2 += e * e;
                sum += e;
                cnt += 1;
            }
            if let Some(tb) = &rec.truth_bias {
                out.bias_err[k] = std::array::from_fn(|a| tb[k][a] - b[a]);
                if let (true, Filter::Paper(f)) = (updated, &f) {
                    out.nees.push(f.nees(&qt, &tb[k]));
                }
            }
            updated = false;
        }
        if st.dt > 0.0 {
            match &mut f {
                Filter::Paper(f) => f.propagate(&rec.gyro[k], st.dt, noise.at(k)),
                Filter::Calibrated(f) => f.propagate(&rec.gyro[k], st.dt, noise.at(k)),
            }
        }
    }
    if let Filter::Calibrated(f) = &f {
        out.calibration = Some(f.calibration());
    }
    out.rms = (sum2 / cnt.max(1) as f64).sqrt();
    out.mean = sum / cnt.max(1) as f64;
    if cnt == 0 {
        out.rms = f64::NAN;
        out.mean = f64::NAN;
    }
    out
}
