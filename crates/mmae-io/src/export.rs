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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Format {
    /// Kalibr's IMU YAML (`kalibr.yaml`: gyroscope_noise_density, gyroscope_random_walk).
    Kalibr,
    /// OpenVINS's `kalibr_imu_chain.yaml` keys (`openvins.yaml`).
    Openvins,
    /// VINS-Mono/Fusion's `gyr_n`, `gyr_w` (`vins.yaml`).
    Vins,
    /// ORB-SLAM3's `IMU.NoiseGyro`, `IMU.GyroWalk` (`orbslam3.yaml`).
    Orbslam3,
    /// PX4 EKF2's `EKF2_GYR_NOISE`, `EKF2_GYR_B_NOISE` (`px4.params`, [`PX4_DT_S`]).
    Px4,
    /// ArduPilot EKF3's `EK3_GYRO_P_NSE`, `EK3_GBIAS_P_NSE` (`ardupilot.param`, [`ARDUPILOT_DT_S`]).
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
    /// The record the noise was identified from, as the files' comments name it.
    pub source: String,
    /// Per axis, why its N and its K are not written although the estimate gave one: the tool flagged the
    /// value (outside any MEMS gyro's range, the posterior at its grid's end, a rejected model with no
    /// such slope in the Allan deviation). Such a value is `None` in [`ExportNoise::axes`] too.
    pub withheld: [[Option<String>; 2]; 3],
    /// The ROS topic the readings came from, for the files that name one (Kalibr's and OpenVINS's
    /// `rostopic`); `/imu0`, their examples' name, where the input was no bag.
    pub topic: Option<String>,
    /// The gyro's calibration `I + M` of `w_meas = (I + M) w + b + noise` (row-major), where the attitude
    /// bank's calibration filter estimated one; OpenVINS's export writes it as `Tw` and `R_IMUtoGYRO`
    /// ([`kalibr_intrinsics`]).
    pub gyro_matrix: Option<Mat3>,
}

/// A 3 x 3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// OpenVINS's `kalibr` gyro intrinsics of a calibration `A = I + M`: `(Tw, R_IMUtoGYRO)` with `Tw` lower
/// triangular (positive diagonal) and `R_IMUtoGYRO` a rotation, `Tw R_IMUtoGYRO = A`. OpenVINS rates
/// `w_I = R_GYROtoIMU Dw (w_m - b_g - Tg a)` with `Dw = Tw^-1` and `R_GYROtoIMU = R_IMUtoGYRO^T`
/// (ov_msckf `Propagator`, and `VioManagerOptions`, which reads `Tw` and `R_IMUtoGYRO` from
/// `kalibr_imu_chain.yaml` and keeps Dw's lower triangle under `model: kalibr`), so
/// `w_m = Tw R_IMUtoGYRO w_I + b_g`: the factors are A's rows orthonormalised in order (Gram-Schmidt),
/// `A = L Q`. `None` where A's rows are not independent (no calibration of a few % is).
pub fn kalibr_intrinsics(a: &Mat3) -> Option<(Mat3, Mat3)> {
    let dot = |x: &[f64; 3], y: &[f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    let mut l = [[0.0; 3]; 3];
    let mut q = [[0.0; 3]; 3];
    for i in 0..3 {
        let mut u = a[i];
        for j in 0..i {
            l[i][j] = dot(&a[i], &q[j]);
            for k in 0..3 {
                u[k] -= l[i][j] * q[j][k];
            }
        }
        let n = dot(&u, &u).sqrt();
        // NaN entries refuse too
        if n.is_nan() || n <= 1e-9 * dot(&a[i], &a[i]).sqrt() {
            return None;
        }
        l[i][i] = n;
        q[i] = u.map(|x| x / n);
    }
    Some((l, q))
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
        ExportNoise {
            dt,
            axes,
            estimate: BANK_ESTIMATE.into(),
            effective,
            source: source.to_string(),
            withheld: Default::default(),
            topic: None,
            gyro_matrix: None,
        }
    }

    /// The table's rows of what the exports carry: the main keys' N and K (or why not written).
    pub fn rows(&self) -> Vec<(String, String)> {
        let [n, k] = self.main_in_words();
        let whose = if self.effective.is_some() { "the attitude bank's effective noise" } else { "largest axis" };
        vec![("exported N".into(), format!("{n} ({whose})")), ("exported K".into(), format!("{k} ({whose})"))]
    }

    /// summary.json's `export`: the main keys' N \[rad/s/sqrt(Hz)\] and K \[rad/s^2/sqrt(Hz)\] (null where not
    /// written), whether they are the effective noise, and each withheld value with its reason.
    pub fn json(&self) -> serde_json::Value {
        let (n, k) = self.main();
        let withheld: Vec<serde_json::Value> = self
            .withheld
            .iter()
            .zip(mmae_core::model::AXIS_NAMES)
            .flat_map(|(w, a)| {
                w.iter()
                    .zip(["N", "K"])
                    .filter_map(move |(why, term)| why.as_ref().map(|why| serde_json::json!({"axis": a, "term": term, "why": why})))
            })
            .collect();
        serde_json::json!({"n_rad_sqrt_s": n, "k_rad_s_sqrt_s": k, "effective": self.effective.is_some(), "estimate": self.estimate, "withheld": withheld})
    }

    /// The value `term` (0 N, 1 K) of `axis` not written, for `reason`.
    pub fn withhold(&mut self, axis: usize, term: usize, reason: String) {
        if term == 0 {
            self.axes[axis].0 = None;
        } else {
            self.axes[axis].1 = None;
        }
        self.withheld[axis][term] = Some(reason);
    }

    /// The (N, K) the file's main keys carry, in words, as the table prints them: each value with its unit,
    /// or why it is not written.
    pub fn main_in_words(&self) -> [String; 2] {
        let (n, k) = self.main();
        let word = |v: Option<f64>, unit: &str, term: usize| match v {
            Some(x) => format!("{x:.4e} {unit}"),
            None => {
                let why: Vec<String> = self
                    .withheld
                    .iter()
                    .zip(mmae_core::model::AXIS_NAMES)
                    .filter_map(|(w, a)| w[term].as_ref().map(|r| format!("{a}: {r}")))
                    .collect();
                if why.is_empty() {
                    "not written (not found in this record)".into()
                } else {
                    format!("not written ({})", why.join("; "))
                }
            }
        };
        [word(n, "rad/s/sqrt(Hz)", 0), word(k, "rad/s^2/sqrt(Hz)", 1)]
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
        for (ax, (a, &(n, k))) in mmae_core::model::AXIS_NAMES.iter().zip(&self.axes).enumerate() {
            let qr = match (n, k) {
                (Some(n), Some(k)) => format!(" (Q {:.4e}, R {:.4e} per {:.6} s sample)", k * k * self.dt, n * n / self.dt, self.dt),
                _ => String::new(),
            };
            let term = |v: Option<f64>, name: &str, unit: &str, t: usize| match (v, &self.withheld[ax][t]) {
                (Some(x), _) => format!("{name} = {x:.4e} {unit}"),
                (None, Some(why)) => format!("{name} withheld ({why})"),
                (None, None) => format!("{name} {}", word(None)),
            };
            s += &format!("{c} sensor axis {a}: {}, {}{qr}\n", term(n, "N", "rad/s/sqrt(Hz)", 0), term(k, "K", "rad/s^2/sqrt(Hz)", 1));
        }
        let (sn, sk) = self.sensor();
        match (self.effective, sn, sk) {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
                let (n, k) = self.main();
                let (n, k) = (n.expect("effective"), k.expect("effective"));
                let ratio = |v: f64, of: Option<f64>, what: &str| of.map(|o| format!("{:.1}x the sensor's {what} ({o:.4e})", v / o));
                let ratios: Vec<String> = [ratio(n, sn, "white noise"), ratio(k, sk, "bias walk")].into_iter().flatten().collect();
                s += &format!(
                    "{c} values below: the EFFECTIVE noise the attitude bank identified for the filter (N {n:.4e}, K {k:.4e}),\n{c} {} (largest axis)\n",
                    ratios.join(" and ")
                );
            }
            (Some(_), None, None) => s += &format!("{c} values below: the EFFECTIVE noise the attitude bank identified for the filter\n"),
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
            None => format!("{c} {what}: not found in this record or withheld (see the sensor axes above), so not written (keep your tool's value or a datasheet's)\n"),
        }
    }

    /// The `rostopic` value: the bag's topic, else `/imu0` (a ULog's topic is no ROS topic).
    fn rostopic(&self) -> String {
        match &self.topic {
            Some(t) if t.starts_with('/') => t.clone(),
            _ => "/imu0   # the input was no ROS bag: Kalibr's example name; set your IMU's topic".into(),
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
                "{}# Kalibr imu.yaml: continuous-time noise densities (Kalibr wiki, IMU Noise Model); accelerometer keys are not identified by mmae\n{}{}update_rate: {hz:.6}   # [Hz]\nrostopic: {}\n",
                self.comments("#"),
                yaml("", "gyroscope_noise_density", n, "rad/s/sqrt(Hz)"),
                yaml("", "gyroscope_random_walk", k, "rad/s^2/sqrt(Hz)"),
                self.rostopic(),
            ),
            // OpenVINS reads Kalibr's imu chain file (kalibr_imu_chain.yaml, imu0 block) through OpenCV's
            // FileStorage, hence the %YAML:1.0 header; same continuous-time units as Kalibr.
            Format::Openvins => format!(
                "%YAML:1.0\n{}# OpenVINS kalibr_imu_chain.yaml: continuous-time densities as Kalibr's\nimu0:\n{}{}  update_rate: {hz:.6}   # [Hz]\n  rostopic: {}\n{}",
                self.comments("#"),
                yaml("  ", "gyroscope_noise_density", n, "rad/s/sqrt(Hz)"),
                yaml("  ", "gyroscope_random_walk", k, "rad/s^2/sqrt(Hz)"),
                self.rostopic(),
                self.openvins_intrinsics(),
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

impl ExportNoise {
    /// OpenVINS's gyro intrinsics lines (`model: kalibr`, `Tw`, `R_IMUtoGYRO`) of [`ExportNoise::gyro_matrix`];
    /// nothing without one.
    fn openvins_intrinsics(&self) -> String {
        let Some((tw, r)) = self.gyro_matrix.as_ref().and_then(kalibr_intrinsics) else {
            return String::new();
        };
        let m = |name: &str, x: &[[f64; 3]; 3]| {
            format!(
                "  {name}:\n{}",
                x.iter().map(|row| format!("    - [{:.9}, {:.9}, {:.9}]\n", row[0], row[1], row[2])).collect::<String>()
            )
        };
        format!(
            "  # the gyro's calibration from the attitude bank's calibration filter, w_meas = Tw R_IMUtoGYRO w + b (OpenVINS's\n  # loader takes Dw = Tw^-1, of which model kalibr keeps the lower triangle: Tw is lower triangular)\n  model: kalibr\n{}{}",
            m("Tw", &tw),
            m("R_IMUtoGYRO", &r)
        )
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

    /// OpenVINS's factors of a calibration: Tw lower triangular with a positive diagonal, R_IMUtoGYRO
    /// orthonormal with determinant +1, their product the calibration (to 1e-15), and the identity for no
    /// calibration; dependent rows give none.
    #[test]
    fn kalibr_intrinsics_factor_the_calibration() {
        let a = [[1.005, 0.003, -0.002], [0.004, 0.996, 0.001], [-0.003, 0.006, 1.006]];
        let (tw, r) = kalibr_intrinsics(&a).unwrap();
        for i in 0..3 {
            assert!(tw[i][i] > 0.0);
            for j in i + 1..3 {
                assert_eq!(tw[i][j], 0.0);
            }
            for j in 0..3 {
                let prod: f64 = (0..3).map(|k| tw[i][k] * r[k][j]).sum();
                assert!((prod - a[i][j]).abs() < 1e-15, "({i}, {j}): {prod} vs {}", a[i][j]);
                let rrt: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                assert!((rrt - if i == j { 1.0 } else { 0.0 }).abs() < 1e-15);
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        assert!((det - 1.0).abs() < 1e-14, "det {det}");
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(kalibr_intrinsics(&id), Some((id, id)));
        assert_eq!(kalibr_intrinsics(&[[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]), None);
        // written under imu0 only with a calibration
        let mut e = ExportNoise::from_banks(0.01, [(1e-12, 4e-5); 3], None, "test");
        assert!(!e.render(Format::Openvins).contains("Tw"));
        e.gyro_matrix = Some(a);
        let text = e.render(Format::Openvins);
        assert!(text.contains("  model: kalibr\n  Tw:\n    - [") && text.contains("  R_IMUtoGYRO:\n"), "{text}");
        assert!(!e.render(Format::Kalibr).contains("Tw"));
    }
}
