//! The identified gyro noise written as the file or parameter lines each common estimator reads.
//!
//! mmae's (Q, R) are per-sample variances of the paper's discrete model at the record's interval dt:
//! R [(rad/s)^2] the white rate noise, Q [(rad/s)^2 per step] the bias random walk's increment. The
//! continuous-time densities most tools take are
//!
//!   N = sqrt(R dt)   [rad/s/sqrt(Hz)]   (angle random walk, "gyroscope noise density")
//!   K = sqrt(Q / dt) [rad/s^2/sqrt(Hz)] (rate random walk, "gyroscope random walk")
//!
//! (Kalibr wiki, "IMU Noise Model": sigma_g = sigma_gd sqrt(dt), sigma_bg = sigma_bgd / sqrt(dt)). Tools
//! that take per-step values get them at *their own* step, documented per format below. Every tool takes
//! one value for the three axes: the export writes the largest axis' value (a filter that trusts the
//! noisiest axis too much is overconfident there) and lists each axis in comments.
use serde::Serialize;

/// The formats `--export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
pub enum Format {
    Kalibr,
    Openvins,
    Vins,
    Orbslam3,
    Px4,
    Ardupilot,
}

impl Format {
    /// The file written into `--out`.
    pub fn file_name(self) -> &'static str {
        match self {
            Format::Kalibr => "kalibr.yaml",
            Format::Openvins => "openvins.yaml",
            Format::Vins => "vins.yaml",
            Format::Orbslam3 => "orbslam3.yaml",
            Format::Px4 => "px4.params",
            Format::Ardupilot => "ardupilot.param",
        }
    }
}

/// PX4 EKF2's prediction step [s]: EKF2_PREDICT_US default 10000 (PX4-Autopilot
/// src/modules/ekf2/module.yaml). EKF2 adds (dt EKF2_GYR_NOISE)^2 to the delta-angle variance and
/// (dt EKF2_GYR_B_NOISE)^2 to the bias variance per prediction (EKF/covariance.cpp), so the parameters are
/// N / sqrt(dt) [rad/s] and K / sqrt(dt) [rad/s^2].
pub const PX4_DT_S: f64 = 0.010;
/// ArduPilot EKF3's prediction step [s]: EKF_TARGET_DT = 0.012 (libraries/AP_NavEKF3/AP_NavEKF3_core.h);
/// EKF3 adds sq(dt EK3_GYRO_P_NSE) to each delta-angle variance and sq(dt^2 EK3_GBIAS_P_NSE) to each
/// delta-angle-bias variance (the bias state is b dt), so again N / sqrt(dt) [rad/s] and K / sqrt(dt)
/// [rad/s/s] (the parameter docs' units: "Rate gyro noise (rad/s)", "Rate gyro bias stability (rad/s/s)").
pub const ARDUPILOT_DT_S: f64 = 0.012;

/// The noise to export: per axis (Q, R) at interval dt, and optionally the *effective* noise an attitude
/// filter needed (the attitude bank's (Q, R), same units), written as the main values beside the sensor's.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportNoise {
    pub dt: f64,
    /// (Q, R) per axis (x, y, z) [(rad/s)^2 per step, (rad/s)^2].
    pub axes: [(f64, f64); 3],
    pub effective: Option<(f64, f64)>,
    pub source: String,
}

/// Continuous densities (N, K) of a per-sample (Q, R) at dt.
pub fn densities(q: f64, r: f64, dt: f64) -> (f64, f64) {
    ((r * dt).sqrt(), (q / dt).sqrt())
}

impl ExportNoise {
    /// The sensor's (N, K): the largest axis' of each.
    pub fn sensor(&self) -> (f64, f64) {
        let d: Vec<(f64, f64)> = self.axes.iter().map(|&(q, r)| densities(q, r, self.dt)).collect();
        (d.iter().map(|x| x.0).fold(0.0, f64::max), d.iter().map(|x| x.1).fold(0.0, f64::max))
    }

    /// The (N, K) the file's main keys carry: the effective noise when there is one, else the sensor's.
    pub fn main(&self) -> (f64, f64) {
        match self.effective {
            Some((q, r)) => densities(q, r, self.dt),
            None => self.sensor(),
        }
    }

    fn comments(&self, c: &str) -> String {
        let mut s = format!("{c} written by mmae {} from {}\n", env!("CARGO_PKG_VERSION"), self.source);
        for (a, &(q, r)) in crate::model::AXIS_NAMES.iter().zip(&self.axes) {
            let (n, k) = densities(q, r, self.dt);
            s += &format!(
                "{c} sensor axis {a}: N = {n:.4e} rad/s/sqrt(Hz), K = {k:.4e} rad/s^2/sqrt(Hz) (Q {q:.4e}, R {r:.4e} per {:.6} s sample)\n",
                self.dt
            );
        }
        let (sn, sk) = self.sensor();
        match self.effective {
            Some(_) => {
                let (n, k) = self.main();
                s += &format!(
                    "{c} values below: the EFFECTIVE noise the attitude bank identified for the filter (N {n:.4e}, K {k:.4e}),\n{c} {:.1}x the sensor's white noise and {:.1}x its bias walk (largest axis: N {sn:.4e}, K {sk:.4e})\n",
                    n / sn,
                    k / sk
                );
            }
            None => s += &format!("{c} values below: the sensor's noise, the largest axis of each (N {sn:.4e}, K {sk:.4e})\n"),
        }
        s
    }

    /// The text of `format`.
    pub fn render(&self, format: Format) -> String {
        let (n, k) = self.main();
        let hz = 1.0 / self.dt;
        match format {
            // Kalibr imu.yaml (wiki "IMU Noise Model", "imu.yaml"): continuous-time densities.
            Format::Kalibr => format!(
                "{}# Kalibr imu.yaml: continuous-time noise densities (Kalibr wiki, IMU Noise Model); accelerometer keys are not identified by mmae\ngyroscope_noise_density: {n:.6e}   # [rad/s/sqrt(Hz)]\ngyroscope_random_walk: {k:.6e}     # [rad/s^2/sqrt(Hz)]\nupdate_rate: {hz:.6}   # [Hz]\nrostopic: /imu0\n",
                self.comments("#")
            ),
            // OpenVINS reads Kalibr's imu chain file (kalibr_imu_chain.yaml, imu0 block) through OpenCV's
            // FileStorage, hence the %YAML:1.0 header; same continuous-time units as Kalibr.
            Format::Openvins => format!(
                "%YAML:1.0\n{}# OpenVINS kalibr_imu_chain.yaml: continuous-time densities as Kalibr's\nimu0:\n  gyroscope_noise_density: {n:.6e}   # [rad/s/sqrt(Hz)]\n  gyroscope_random_walk: {k:.6e}     # [rad/s^2/sqrt(Hz)]\n  update_rate: {hz:.6}   # [Hz]\n  rostopic: /imu0\n",
                self.comments("#")
            ),
            // VINS-Fusion config (OpenCV FileStorage YAML). Its preintegration (integration_base.h,
            // midpoint) adds (dt/2)^2 (gyr_n^2 + gyr_n^2) to the angle and dt^2 gyr_w^2 to the bias variance
            // per IMU sample: per-sample values at the IMU rate, gyr_n = N sqrt(2 / dt), gyr_w = K / sqrt(dt).
            Format::Vins => format!(
                "%YAML:1.0\n{}# VINS-Fusion: per-IMU-sample standard deviations at {hz:.6} Hz that reproduce N and K under its midpoint preintegration\ngyr_n: {:.6e}   # [rad/s]\ngyr_w: {:.6e}   # [rad/s^2]\n",
                self.comments("#"),
                n * (2.0 / self.dt).sqrt(),
                k / self.dt.sqrt()
            ),
            // ORB-SLAM3 settings (Examples/*/EuRoC.yaml): continuous-time densities, converted with
            // IMU.Frequency inside (ImuTypes: Ng sqrt(freq), Ngw / sqrt(freq)).
            Format::Orbslam3 => format!(
                "%YAML:1.0\n{}# ORB-SLAM3 settings: continuous-time densities, IMU.Frequency in Hz\nIMU.NoiseGyro: {n:.6e}   # [rad/s/sqrt(Hz)]\nIMU.GyroWalk: {k:.6e}    # [rad/s^2/sqrt(Hz)]\nIMU.Frequency: {hz:.6}\n",
                self.comments("#")
            ),
            Format::Px4 => {
                let (g, b) = (n / PX4_DT_S.sqrt(), k / PX4_DT_S.sqrt());
                format!(
                    "{}# PX4 EKF2 at its {PX4_DT_S} s prediction step (EKF2_PREDICT_US 10000): per-step values N / sqrt(dt), K / sqrt(dt)\n{}param set EKF2_GYR_NOISE {g:.6e}\n{}param set EKF2_GYR_B_NOISE {b:.6e}\n",
                    self.comments("#"),
                    range_note("#", "EKF2_GYR_NOISE", g, (1e-4, 0.1)),
                    range_note("#", "EKF2_GYR_B_NOISE", b, (0.0, 0.01)),
                )
            }
            Format::Ardupilot => {
                let (g, b) = (n / ARDUPILOT_DT_S.sqrt(), k / ARDUPILOT_DT_S.sqrt());
                format!(
                    "{}# ArduPilot EKF3 at its {ARDUPILOT_DT_S} s step (EKF_TARGET_DT): per-step values N / sqrt(dt), K / sqrt(dt)\n{}EK3_GYRO_P_NSE,{g:.6e}\n{}EK3_GBIAS_P_NSE,{b:.6e}\n",
                    self.comments("#"),
                    range_note("#", "EK3_GYRO_P_NSE", g, (1e-4, 0.1)),
                    range_note("#", "EK3_GBIAS_P_NSE", b, (1e-5, 1e-3)),
                )
            }
        }
    }
}

/// A comment line when a value is outside the parameter's documented range (the tool may clamp it).
fn range_note(c: &str, name: &str, v: f64, (lo, hi): (f64, f64)) -> String {
    if v < lo || v > hi {
        format!("{c} note: {name} = {v:.3e} is outside its documented range [{lo:e}, {hi:e}]; the autopilot may refuse or clamp it\n")
    } else {
        String::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The documented conversions: Kalibr's sigma_gd = sigma_g / sqrt(dt) is the per-sample std of R, and
    /// sigma_bgd = sigma_bg sqrt(dt) the per-sample std of the bias increment.
    #[test]
    fn densities_invert_to_per_sample_variances() {
        let (q, r, dt) = (7.7e-12, 4.5e-5, 0.01);
        let (n, k) = densities(q, r, dt);
        assert!(((n / dt.sqrt()).powi(2) / r - 1.0).abs() < 1e-12);
        assert!(((k * dt.sqrt()).powi(2) / q - 1.0).abs() < 1e-12);
    }
}
