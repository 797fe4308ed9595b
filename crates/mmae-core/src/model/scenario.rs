//! A simulation scenario: sampling, the true noise, the true motion and the star tracker.
use serde::{Deserialize, Serialize};

/// True angular-rate profile in the body frame [rad/s].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RateProfile {
    /// w = 0 (a gyro on a bench).
    Static,
    /// w = constant.
    #[allow(missing_docs)]
    Constant { rate: [f64; 3] },
    /// Multi-axis slew like the paper's Fig. 9 trajectory: w_i(t) = A_i sin(2 pi t / T_i + phi_i): amplitudes A_i
    /// [rad/s], periods T_i \[s\], phases phi_i \[rad\].
    #[allow(missing_docs)]
    Slew { amplitude: [f64; 3], period_s: [f64; 3], phase: [f64; 3] },
}

impl RateProfile {
    /// The default multi-axis slew: amplitudes 0.05, 0.03, 0.04 rad/s, periods 60, 90, 45 s.
    pub fn default_slew() -> Self {
        RateProfile::Slew { amplitude: [0.05, 0.03, 0.04], period_s: [60.0, 90.0, 45.0], phase: [0.0, 1.0, 2.0] }
    }
    /// Hand-held-like motion: rates to 0.5 rad/s on three axes with periods of 1.7-3.1 s (BROAD-like
    /// dynamics; what a time-offset estimate needs to align on).
    pub fn hand_held() -> Self {
        RateProfile::Slew { amplitude: [0.5, 0.3, 0.4], period_s: [2.0, 3.1, 1.7], phase: [0.0, 1.0, 2.0] }
    }
    /// Rate at time `t` \[s\] -> [rad/s].
    pub fn rate(&self, t: f64) -> [f64; 3] {
        match self {
            RateProfile::Static => [0.0; 3],
            RateProfile::Constant { rate } => *rate,
            RateProfile::Slew { amplitude, period_s, phase } => {
                std::array::from_fn(|i| amplitude[i] * (2.0 * std::f64::consts::PI * t / period_s[i] + phase[i]).sin())
            }
        }
    }
}

/// A star tracker: attitude readings at a slower rate with multiplicative small-angle noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StarTracker {
    /// Reading rate \[Hz\].
    pub rate_hz: f64,
    /// 1-sigma noise per axis of the small-angle error rotation vector \[rad\] (R_s = sigma^2 I_3).
    pub sigma_rad: f64,
}

impl Default for StarTracker {
    fn default() -> Self {
        StarTracker { rate_hz: 1.0, sigma_rad: 1e-3 }
    }
}

/// Everything the simulator needs; same scenario and seed give the same bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Gyro sample interval \[s\].
    pub dt: f64,
    /// Duration \[s\].
    pub duration_s: f64,
    /// True bias random-walk variance per step, per axis [(rad/s)^2] (paper's Q).
    pub q: [f64; 3],
    /// True white rate-noise variance per sample, per axis [(rad/s)^2] (paper's R).
    pub r: [f64; 3],
    /// Initial bias [rad/s]; `None` draws it from N(0, bias0_sigma^2).
    pub bias0: Option<[f64; 3]>,
    /// 1-sigma of the initial bias draw and the filters' prior [rad/s].
    pub bias0_sigma: f64,
    /// The true body rate over time.
    pub profile: RateProfile,
    /// The simulated star tracker.
    pub star_tracker: StarTracker,
    /// Seed of every random draw (the streams of [`super::simulate::streams`]).
    pub seed: u64,
    /// The gyro's lag behind the truth attitude \[s\]: the written truth is the true attitude `gyro_offset_s`
    /// later (`pipeline::attitude::offset` convention); 0 = aligned.
    #[serde(default)]
    pub gyro_offset_s: f64,
    /// Scale-factor errors per axis (relative): the gyro reads (I + M) w + b + noise, M = diag(sf) + [m x]
    /// + the symmetric non-orthogonality below.
    #[serde(default)]
    pub scale_factor: [f64; 3],
    /// Axis misalignment, a small rotation vector m \[rad\] (the [m x] above).
    #[serde(default)]
    pub misalignment: [f64; 3],
    /// Non-orthogonality of the axes, the symmetric part of M's off-diagonal (xy, xz, yz): M12 = M21 = n0,
    /// M13 = M31 = n1, M23 = M32 = n2 (relative). With the misalignment's rotation it sets M's six
    /// off-diagonal entries.
    #[serde(default)]
    pub nonorthogonality: [f64; 3],
}

impl Scenario {
    /// The embedded default scenario behind `mmae demo`: a 100 Hz MEMS gyro with R = 1e-4 (rad/s)^2
    /// (ARW 1e-3 rad/sqrt(s) = 3.4 deg/sqrt(h)) and Q = 1e-8 (rad/s)^2 per step (RRW 1e-3 rad/s^1.5, a strongly
    /// drifting bias as in the paper's Fig. 2), slewing on three axes, 10 minutes, a 1 Hz star tracker with
    /// 1 mrad noise.
    pub fn demo(seed: u64) -> Self {
        Scenario {
            dt: 0.01,
            duration_s: 600.0,
            q: [1e-8; 3],
            r: [1e-4; 3],
            bias0: None,
            bias0_sigma: 0.01,
            profile: RateProfile::default_slew(),
            star_tracker: StarTracker::default(),
            seed,
            gyro_offset_s: 0.0,
            scale_factor: [0.0; 3],
            misalignment: [0.0; 3],
            nonorthogonality: [0.0; 3],
        }
    }
    /// The gyro's calibration matrix M (the reading is (I + M) w + b + noise): the scale factors on its
    /// diagonal, the misalignment's rotation and the non-orthogonality off it.
    pub fn gyro_matrix(&self) -> [[f64; 3]; 3] {
        let (sf, m, o) = (self.scale_factor, self.misalignment, self.nonorthogonality);
        [[sf[0], o[0] - m[2], o[1] + m[1]], [o[0] + m[2], sf[1], o[2] - m[0]], [o[1] - m[1], o[2] + m[0], sf[2]]]
    }
    /// Number of gyro samples.
    pub fn n_samples(&self) -> usize {
        (self.duration_s / self.dt).round() as usize
    }
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), ModelError> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ModelError { field: name.to_string(), message: format!("must be a positive finite number, got {v}") })
            }
        };
        pos("dt", self.dt)?;
        pos("duration_s", self.duration_s)?;
        for i in 0..3 {
            pos(&format!("q[{i}]"), self.q[i])?;
            pos(&format!("r[{i}]"), self.r[i])?;
        }
        pos("bias0_sigma", self.bias0_sigma)?;
        pos("star_tracker.rate_hz", self.star_tracker.rate_hz)?;
        pos("star_tracker.sigma_rad", self.star_tracker.sigma_rad)?;
        for (name, v) in
            [("scale_factor", self.scale_factor), ("misalignment", self.misalignment), ("nonorthogonality", self.nonorthogonality)]
        {
            if !v.iter().all(|x| x.is_finite() && x.abs() < 0.1) {
                return Err(ModelError { field: name.into(), message: format!("{v:?}: each must be a small number (|x| < 0.1)") });
            }
        }
        if self.n_samples() < 2 {
            return Err(ModelError { field: "duration_s".into(), message: "duration_s / dt must give at least 2 samples".into() });
        }
        // the simulated record is held in memory (about 150 bytes per sample with its truth columns)
        if self.duration_s / self.dt > MAX_SAMPLES {
            return Err(ModelError {
                field: "duration_s".into(),
                message: format!(
                    "duration_s / dt = {:.3e} samples; at most {MAX_SAMPLES:.0e} are simulated in one run",
                    self.duration_s / self.dt
                ),
            });
        }
        Ok(())
    }
}

/// Most samples one simulation makes (1e8: about 15 GB with the truth columns).
pub const MAX_SAMPLES: f64 = 1e8;

/// A scenario field that cannot be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scenario field '{field}': {message}")]
pub struct ModelError {
    /// The field.
    pub field: String,
    /// What is wrong with it.
    pub message: String,
}
