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

/// PX4 EKF2's prediction step \[s\]: EKF2_PREDICT_US default 10000 (PX4-Autopilot
/// src/modules/ekf2/module.yaml). EKF2 adds (dt EKF2_GYR_NOISE)^2 to the delta-angle variance and
/// (dt EKF2_GYR_B_NOISE)^2 to the bias variance per prediction (EKF/covariance.cpp), so the parameters are
/// N / sqrt(dt) [rad/s] and K / sqrt(dt) [rad/s^2].
pub const PX4_DT_S: f64 = 0.010;
/// ArduPilot EKF3's prediction step \[s\]: EKF_TARGET_DT = 0.012 (libraries/AP_NavEKF3/AP_NavEKF3_core.h);
/// EKF3 adds sq(dt EK3_GYRO_P_NSE) to each delta-angle variance and sq(dt^2 EK3_GBIAS_P_NSE) to each
/// delta-angle-bias variance (the bias state is b dt), so again N / sqrt(dt) [rad/s] and K / sqrt(dt)
/// [rad/s/s] (the parameter docs' units: "Rate gyro noise (rad/s)", "Rate gyro bias stability (rad/s/s)").
pub const ARDUPILOT_DT_S: f64 = 0.012;

/// The noise to export: per axis the sensor's (N, K), each with the estimate it came from, and optionally
/// the *effective* noise an attitude filter needed (the attitude bank's (Q, R)), written as the main values
/// beside the sensor's.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportNoise {
    /// The record's sample interval \[s\].
    pub dt: f64,
    /// Per axis (x, y, z) the sensor's (N [rad/s/sqrt(Hz)], K [rad/s^2/sqrt(Hz)]); `None` where the
    /// estimate did not find the term in the record (then no value is written for it).
    pub axes: [(Option<f64>, Option<f64>); 3],
    /// Which estimate the sensor's values are, in words (the files' comments say it).
    pub estimate: String,
    /// The attitude bank's effective (Q [(rad/s)^2 per step], R [(rad/s)^2]) at `dt`.
    pub effective: Option<(f64, f64)>,
    pub source: String,
}

/// Continuous densities (N, K) of a per-sample (Q, R) at dt.
pub fn densities(q: f64, r: f64, dt: f64) -> (f64, f64) {
    ((r * dt).sqrt(), (q / dt).sqrt())
}

/// What an export says of the per-axis MMAE banks' values.
pub const BANK_ESTIMATE: &str =
    "the per-axis MMAE banks' posterior means of the paper's model (white noise + bias random walk), N = sqrt(R dt), K = sqrt(Q / dt)";

impl ExportNoise {
    /// The export of per-axis (Q, R) [(rad/s)^2 per step, (rad/s)^2] at `dt`, from the MMAE banks.
    pub fn from_banks(dt: f64, qr: [(f64, f64); 3], effective: Option<(f64, f64)>, source: &str) -> ExportNoise {
        let axes = qr.map(|(q, r)| {
            let (n, k) = densities(q, r, dt);
            (Some(n), Some(k))
        });
        ExportNoise { dt, axes, estimate: BANK_ESTIMATE.into(), effective, source: source.to_string() }
    }

    /// The sensor's (N, K): the largest axis' of each, over the axes where it was found (`None` where no
    /// axis has it).
    pub fn sensor(&self) -> (Option<f64>, Option<f64>) {
        let max = |v: Vec<Option<f64>>| v.into_iter().flatten().reduce(f64::max);
        (max(self.axes.iter().map(|a| a.0).collect()), max(self.axes.iter().map(|a| a.1).collect()))
    }

    /// The (N, K) the file's main keys carry: the effective noise when there is one, else the sensor's.
    pub fn main(&self) -> (Option<f64>, Option<f64>) {
        match self.effective {
            Some((q, r)) => {
                let (n, k) = densities(q, r, self.dt);
                (Some(n), Some(k))
            }
            None => self.sensor(),
        }
    }

    fn comments(&self, c: &str) -> String {
        let mut s =
            format!("{c} written by mmae {} from {}\n{c} sensor values: {}\n", env!("CARGO_PKG_VERSION"), self.source, self.estimate);
        let word = |v: Option<f64>| v.map_or("not found in this record".to_string(), |x| format!("{x:.4e}"));
        for (a, &(n, k)) in mmae_core::model::AXIS_NAMES.iter().zip(&self.axes) {
            let qr = match (n, k) {
                (Some(n), Some(k)) => format!(" (Q {:.4e}, R {:.4e} per {:.6} s sample)", k * k * self.dt, n * n / self.dt, self.dt),
                _ => String::new(),
            };
            s += &format!("{c} sensor axis {a}: N = {} rad/s/sqrt(Hz), K = {} rad/s^2/sqrt(Hz){qr}\n", word(n), word(k));
        }
        let (sn, sk) = self.sensor();
        match (self.effective, sn, sk) {
            (Some(_), Some(sn), Some(sk)) => {
                let (n, k) = self.main();
                let (n, k) = (n.expect("effective"), k.expect("effective"));
                s += &format!(
                    "{c} values below: the EFFECTIVE noise the attitude bank identified for the filter (N {n:.4e}, K {k:.4e}),\n{c} {:.1}x the sensor's white noise and {:.1}x its bias walk (largest axis: N {sn:.4e}, K {sk:.4e})\n",
                    n / sn,
                    k / sk
                );
            }
            (Some(_), _, _) => s += &format!("{c} values below: the EFFECTIVE noise the attitude bank identified for the filter\n"),
            (None, _, _) => {
                s += &format!("{c} values below: the sensor's noise, the largest axis of each (N {}, K {})\n", word(sn), word(sk))
            }
        }
        s
    }

    /// A value line, or where the value was not found a comment saying so in its place: no number the
    /// record did not give is written.
    fn line(c: &str, key_line: impl Fn(f64) -> String, v: Option<f64>, what: &str) -> String {
        match v {
            Some(x) => key_line(x),
            None => format!("{c} {what}: not found in this record, so not written (keep your tool's value or a datasheet's)\n"),
        }
    }

    /// The text of `format`.
    pub fn render(&self, format: Format) -> String {
        let (n, k) = self.main();
        let hz = 1.0 / self.dt;
        let yaml = |indent: &str, key: &'static str, v: Option<f64>, unit: &'static str| {
            let indent = indent.to_string();
            Self::line("#", move |x| format!("{indent}{key}: {x:.6e}   # [{unit}]\n"), v, key)
        };
        match format {
            // Kalibr imu.yaml (wiki "IMU Noise Model", "imu.yaml"): continuous-time densities.
            Format::Kalibr => format!(
                "{}# Kalibr imu.yaml: continuous-time noise densities (Kalibr wiki, IMU Noise Model); accelerometer keys are not identified by mmae\n{}{}update_rate: {hz:.6}   # [Hz]\nrostopic: /imu0\n",
                self.comments("#"),
                yaml("", "gyroscope_noise_density", n, "rad/s/sqrt(Hz)"),
                yaml("", "gyroscope_random_walk", k, "rad/s^2/sqrt(Hz)"),
            ),
            // OpenVINS reads Kalibr's imu chain file (kalibr_imu_chain.yaml, imu0 block) through OpenCV's
            // FileStorage, hence the %YAML:1.0 header; same continuous-time units as Kalibr.
            Format::Openvins => format!(
                "%YAML:1.0\n{}# OpenVINS kalibr_imu_chain.yaml: continuous-time densities as Kalibr's\nimu0:\n{}{}  update_rate: {hz:.6}   # [Hz]\n  rostopic: /imu0\n",
                self.comments("#"),
                yaml("  ", "gyroscope_noise_density", n, "rad/s/sqrt(Hz)"),
                yaml("  ", "gyroscope_random_walk", k, "rad/s^2/sqrt(Hz)"),
            ),
            // VINS-Fusion config (OpenCV FileStorage YAML). Its preintegration (integration_base.h,
            // midpoint) adds (dt/2)^2 (gyr_n^2 + gyr_n^2) to the angle and dt^2 gyr_w^2 to the bias variance
            // per IMU sample: per-sample values at the IMU rate, gyr_n = N sqrt(2 / dt), gyr_w = K / sqrt(dt).
            Format::Vins => format!(
                "%YAML:1.0\n{}# VINS-Fusion: per-IMU-sample standard deviations at {hz:.6} Hz that reproduce N and K under its midpoint preintegration\n{}{}",
                self.comments("#"),
                yaml("", "gyr_n", n.map(|n| n * (2.0 / self.dt).sqrt()), "rad/s"),
                yaml("", "gyr_w", k.map(|k| k / self.dt.sqrt()), "rad/s^2"),
            ),
            // ORB-SLAM3 settings (Examples/*/EuRoC.yaml): continuous-time densities, converted with
            // IMU.Frequency inside (ImuTypes: Ng sqrt(freq), Ngw / sqrt(freq)).
            Format::Orbslam3 => format!(
                "%YAML:1.0\n{}# ORB-SLAM3 settings: continuous-time densities, IMU.Frequency in Hz\n{}{}IMU.Frequency: {hz:.6}\n",
                self.comments("#"),
                yaml("", "IMU.NoiseGyro", n, "rad/s/sqrt(Hz)"),
                yaml("", "IMU.GyroWalk", k, "rad/s^2/sqrt(Hz)"),
            ),
            Format::Px4 => {
                let param = |name: &'static str, v: Option<f64>, range: (f64, f64)| {
                    Self::line("#", move |x| format!("{}param set {name} {x:.6e}\n", range_note("#", name, x, range)), v, name)
                };
                format!(
                    "{}# PX4 EKF2 at its {PX4_DT_S} s prediction step (EKF2_PREDICT_US 10000): per-step values N / sqrt(dt), K / sqrt(dt)\n{}{}",
                    self.comments("#"),
                    param("EKF2_GYR_NOISE", n.map(|n| n / PX4_DT_S.sqrt()), (1e-4, 0.1)),
                    param("EKF2_GYR_B_NOISE", k.map(|k| k / PX4_DT_S.sqrt()), (0.0, 0.01)),
                )
            }
            Format::Ardupilot => {
                let param = |name: &'static str, v: Option<f64>, range: (f64, f64)| {
                    Self::line("#", move |x| format!("{}{name},{x:.6e}\n", range_note("#", name, x, range)), v, name)
                };
                format!(
                    "{}# ArduPilot EKF3 at its {ARDUPILOT_DT_S} s step (EKF_TARGET_DT): per-step values N / sqrt(dt), K / sqrt(dt)\n{}{}",
                    self.comments("#"),
                    param("EK3_GYRO_P_NSE", n.map(|n| n / ARDUPILOT_DT_S.sqrt()), (1e-4, 0.1)),
                    param("EK3_GBIAS_P_NSE", k.map(|k| k / ARDUPILOT_DT_S.sqrt()), (1e-5, 1e-3)),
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

    /// The documented conversions against values worked by hand (Kalibr wiki: sigma_g = N / sqrt(dt) is the
    /// per-sample std, so N = sqrt(R dt); sigma_bg = K sqrt(dt) the bias increment's, so K = sqrt(Q / dt)):
    /// R 4.5e-5, dt 0.01 give N = sqrt(4.5e-7) = 6.708204e-4; Q 7.7e-12 gives K = sqrt(7.7e-10) = 2.774887e-5.
    #[test]
    fn densities_are_the_kalibr_wiki_conversions() {
        let (n, k) = densities(7.7e-12, 4.5e-5, 0.01);
        assert!((n / 6.708204e-4 - 1.0).abs() < 1e-6, "{n}");
        assert!((k / 2.774887e-5 - 1.0).abs() < 1e-6, "{k}");
    }
}
