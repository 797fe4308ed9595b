//! Every `--export` format parses as its tool reads it (YAML for Kalibr, OpenVINS, VINS-Fusion and
//! ORB-SLAM3, after the OpenCV `%YAML:1.0` directive those read through cv::FileStorage; parameter lines
//! for PX4 and ArduPilot), and its values convert back, with each tool's documented units and step, to the
//! (Q, R) that were exported (largest axis) or to the effective noise when there is one.
mod support;
use mmae::io::export::{densities, ExportNoise, Format, ARDUPILOT_DT_S, PX4_DT_S};
use std::collections::BTreeMap;

fn yaml(text: &str) -> serde_yaml::Value {
    let body = text.strip_prefix("%YAML:1.0\n").unwrap_or(text);
    assert!(!body.contains("%YAML"), "one directive, on the first line");
    serde_yaml::from_str(body).unwrap_or_else(|e| panic!("not YAML: {e}\n{text}"))
}

fn num(v: &serde_yaml::Value, key: &str) -> f64 {
    v.get(key).and_then(|x| x.as_f64()).unwrap_or_else(|| panic!("no number '{key}' in {v:?}"))
}

/// PX4 `param set NAME VALUE` and ArduPilot `NAME,VALUE` lines; `#` comments; anything else fails.
fn params(text: &str, px4: bool) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty() && !l.starts_with('#')) {
        let (name, value) = if px4 {
            let f: Vec<&str> = line.split_whitespace().collect();
            assert!(f.len() == 4 && f[0] == "param" && f[1] == "set", "not a PX4 param line: {line}");
            (f[2], f[3])
        } else {
            line.split_once(',').unwrap_or_else(|| panic!("not an ArduPilot NAME,VALUE line: {line}"))
        };
        assert!(name.chars().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_'), "parameter name {name}");
        m.insert(name.to_string(), value.parse::<f64>().unwrap_or_else(|e| panic!("{line}: {e}")));
    }
    m
}

/// (N, K) a format's text carries, converted back to continuous-time densities.
fn read_back(f: Format, text: &str, dt: f64) -> (f64, f64, Option<f64>) {
    match f {
        Format::Kalibr => {
            let v = yaml(text);
            (num(&v, "gyroscope_noise_density"), num(&v, "gyroscope_random_walk"), Some(num(&v, "update_rate")))
        }
        Format::Openvins => {
            let v = yaml(text);
            let imu = v.get("imu0").expect("imu0 block");
            (num(imu, "gyroscope_noise_density"), num(imu, "gyroscope_random_walk"), Some(num(imu, "update_rate")))
        }
        Format::Vins => {
            let v = yaml(text);
            (num(&v, "gyr_n") / (2.0 / dt).sqrt(), num(&v, "gyr_w") * dt.sqrt(), None)
        }
        Format::Orbslam3 => {
            let v = yaml(text);
            (num(&v, "IMU.NoiseGyro"), num(&v, "IMU.GyroWalk"), Some(num(&v, "IMU.Frequency")))
        }
        Format::Px4 => {
            let p = params(text, true);
            (p["EKF2_GYR_NOISE"] * PX4_DT_S.sqrt(), p["EKF2_GYR_B_NOISE"] * PX4_DT_S.sqrt(), None)
        }
        Format::Ardupilot => {
            let p = params(text, false);
            (p["EK3_GYRO_P_NSE"] * ARDUPILOT_DT_S.sqrt(), p["EK3_GBIAS_P_NSE"] * ARDUPILOT_DT_S.sqrt(), None)
        }
    }
}

#[test]
fn every_export_round_trips() {
    let dt = 0.01;
    // the largest axis differs between N (z) and K (y), as on the ADIS16405 record
    let axes = [(9.2e-12, 3.7e-5), (2.0e-11, 4.2e-5), (4.8e-12, 5.7e-5)];
    for effective in [None, Some((3e-10, 1.4e-3))] {
        let noise = ExportNoise::from_banks(dt, axes, effective, "test");
        let (n_want, k_want) = match effective {
            Some((q, r)) => densities(q, r, dt),
            None => (densities(0.0, 5.7e-5, dt).0, densities(2.0e-11, 0.0, dt).1),
        };
        for f in [Format::Kalibr, Format::Openvins, Format::Vins, Format::Orbslam3, Format::Px4, Format::Ardupilot] {
            let text = noise.render(f);
            let (n, k, rate) = read_back(f, &text, dt);
            assert!((n / n_want - 1.0).abs() < 1e-6, "{f:?}: N {n} vs {n_want}\n{text}");
            assert!((k / k_want - 1.0).abs() < 1e-6, "{f:?}: K {k} vs {k_want}\n{text}");
            if let Some(hz) = rate {
                assert!((hz * dt - 1.0).abs() < 1e-9, "{f:?}: rate {hz}");
            }
            if effective.is_some() {
                assert!(text.contains("EFFECTIVE") && text.contains("x the sensor's white noise"), "{f:?}: the ratio is stated");
            }
        }
    }
}

/// From the command line: one format goes to stdout alone (redirectable into the tool's file), several
/// need --out, and each lands in its file there.
#[test]
fn export_from_the_command_line() {
    let dir = support::tmpdir("export");
    let rec = dir.join("sim.csv");
    let bin = env!("CARGO_BIN_EXE_mmae");
    let run = |args: &[&str]| std::process::Command::new(bin).args(args).env("MMAE_MEMORY_LIMIT_BYTES", "4000000000").output().unwrap();
    // Q 3e-11 per 0.01 s: RRW 680 deg/h/sqrt(h), inside the MEMS range (the simulator's default 1e-8 is beyond it,
    // and its K would be withheld)
    let o = run(&["simulate", "--profile", "static", "--duration", "200", "--dt", "0.01", "--q", "3e-11", "--out", rec.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let args = ["identify", rec.to_str().unwrap(), "--backend", "cpu", "--quiet", "--pooled-only", "--grid", "16x16"];
    let o = run(&[&args[..], &["--export", "px4"]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = params(&String::from_utf8_lossy(&o.stdout), true);
    assert!(p.contains_key("EKF2_GYR_NOISE") && p.contains_key("EKF2_GYR_B_NOISE"), "{p:?}");
    let o = run(&[&args[..], &["--export", "px4,kalibr"]].concat());
    assert_eq!(o.status.code(), Some(2), "several formats without --out is a usage error");
    let out = dir.join("out");
    let o = run(&[&args[..], &["--export", "kalibr,ardupilot", "--out", out.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = yaml(&std::fs::read_to_string(out.join("kalibr.yaml")).unwrap());
    assert!(num(&v, "gyroscope_noise_density") > 0.0);
    assert!(params(&std::fs::read_to_string(out.join("ardupilot.param")).unwrap(), false).contains_key("EK3_GYRO_P_NSE"));
}

/// `mmae attitude --export`: the attitude bank's effective noise as the main values, the sensor's (the bias
/// channel's) beside it with the ratio, on a simulated slew.
#[test]
fn attitude_exports_the_effective_noise() {
    let dir = support::tmpdir("export-att");
    let rec = dir.join("slew.csv");
    let bin = env!("CARGO_BIN_EXE_mmae");
    let run = |args: &[&str]| std::process::Command::new(bin).args(args).output().unwrap();
    let o = run(&["simulate", "--profile", "slew", "--duration", "60", "--out", rec.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&[
        "attitude",
        rec.to_str().unwrap(),
        "--export",
        "kalibr",
        "--att-grid",
        "5x5",
        "--grid",
        "8x8",
        "--att-star-sigmas",
        "off",
        "--backend",
        "cpu",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("EFFECTIVE") && text.contains("x the sensor's white noise"), "{text}");
    assert!(num(&yaml(&text), "gyroscope_noise_density") > 0.0, "{text}");
}

/// A format named twice (`--export kalibr,kalibr`) is written once, and the run finishes with its summary
/// and report (it used to stop, refusing the file it had just written); one format twice without --out
/// goes to stdout as one.
#[test]
fn a_format_named_twice_is_written_once() {
    let d = support::tmpdir("export_twice");
    let f = d.join("s.csv");
    let (code, err, _) =
        support::mmae_env(&["simulate", "--out", f.to_str().unwrap(), "--duration", "60", "--profile", "static", "--gyro-only"], &[]);
    assert_eq!(code, 0, "{err}");
    let out = d.join("out");
    let (code, err, _) = support::mmae_env(
        &["identify", f.to_str().unwrap(), "--export", "kalibr,px4,kalibr", "--out", out.to_str().unwrap(), "--quiet"],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    for name in ["kalibr.yaml", "px4.params", "summary.json", "report.html"] {
        assert!(out.join(name).is_file(), "{name} missing: {err}");
    }
    let (code, err, stdout) = support::mmae_env(&["identify", f.to_str().unwrap(), "--export", "px4,px4", "--quiet"], &[]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(stdout.matches("EKF2_GYR_NOISE").count(), 1, "{stdout}");
}

/// A term the estimate did not find is not written: every format then carries no value for it, only a
/// comment in its place, and the other term as before.
#[test]
fn a_term_not_found_is_not_written() {
    let dt = 0.01;
    let noise = ExportNoise {
        dt,
        axes: [(Some(6.0e-4), None), (Some(7.0e-4), None), (Some(6.5e-4), None)],
        estimate: "test".into(),
        effective: None,
        source: "test".into(),
        withheld: Default::default(),
        topic: None,
        gyro_matrix: None,
    };
    let keys = [
        (Format::Kalibr, "gyroscope_random_walk"),
        (Format::Openvins, "gyroscope_random_walk"),
        (Format::Vins, "gyr_w"),
        (Format::Orbslam3, "IMU.GyroWalk"),
        (Format::Px4, "EKF2_GYR_B_NOISE"),
        (Format::Ardupilot, "EK3_GBIAS_P_NSE"),
    ];
    for (f, key) in keys {
        let text = noise.render(f);
        let values: Vec<&str> = text.lines().filter(|l| !l.trim_start().starts_with('#') && l.contains(key)).collect();
        assert!(values.is_empty(), "{f:?}: {key} written: {values:?}\n{text}");
        assert!(text.contains(&format!("# {key}: not found in this record")), "{f:?}: no comment for {key}\n{text}");
        match f {
            Format::Px4 => assert!((params(&text, true)["EKF2_GYR_NOISE"] * PX4_DT_S.sqrt() / 7.0e-4 - 1.0).abs() < 1e-6),
            Format::Ardupilot => assert!((params(&text, false)["EK3_GYRO_P_NSE"] * ARDUPILOT_DT_S.sqrt() / 7.0e-4 - 1.0).abs() < 1e-6),
            Format::Kalibr => assert!((num(&yaml(&text), "gyroscope_noise_density") / 7.0e-4 - 1.0).abs() < 1e-6),
            _ => {
                yaml(&text);
            }
        }
    }
}

/// `mmae allan --export` writes the Allan deviation's own N (the summary's coefficient, not the banks'), says
/// so, and on white noise, where the curve has no +1/2 slope, writes no K.
#[test]
fn allan_exports_the_allan_coefficients() {
    let d = support::tmpdir("export_allan");
    let f = d.join("w.csv");
    let (code, err, _) = support::mmae_env(
        &["simulate", "--out", f.to_str().unwrap(), "--duration", "300", "--profile", "static", "--gyro-only", "--q", "1e-20"],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let out = d.join("out");
    let (code, err, _) =
        support::mmae_env(&["allan", f.to_str().unwrap(), "--export", "kalibr", "--out", out.to_str().unwrap(), "--quiet"], &[]);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let axes = summary["allan"]["axes"].as_array().expect("allan axes");
    let allan_n = axes.iter().filter_map(|a| a["coefficients"]["n_rad_sqrt_s"]["value"].as_f64()).fold(0.0, f64::max);
    assert!(allan_n > 0.0, "an N on every white-noise axis: {axes:?}");
    assert!(axes.iter().all(|a| a["coefficients"]["k_rad_s_sqrt_s"].is_null()), "white noise has no K: {axes:?}");
    let text = std::fs::read_to_string(out.join("kalibr.yaml")).unwrap();
    let v = yaml(&text);
    assert!((num(&v, "gyroscope_noise_density") / allan_n - 1.0).abs() < 1e-6, "the Allan N {allan_n}\n{text}");
    assert!(v.get("gyroscope_random_walk").is_none(), "no K written\n{text}");
    assert!(text.contains("IEEE 952"), "the comments name the estimate\n{text}");
}

/// No export holds a value the tool flags: a simulated static gyro whose bias walks far faster than any
/// MEMS gyro's (Q 1e-5 (rad/s)^2 per 0.01 s step: RRW about 4e5 deg/h/sqrt(h), beyond the 1e3 the
/// warnings allow) gets its K withheld on every axis, in every file, with the reason in the comments, and
/// the table and summary.json say what was written (N) and what was not (K).
#[test]
fn a_flagged_value_is_not_exported() {
    let dir = support::tmpdir("export-flagged");
    let rec = dir.join("walk.csv");
    let bin = env!("CARGO_BIN_EXE_mmae");
    let run = |args: &[&str]| std::process::Command::new(bin).args(args).output().unwrap();
    let o = run(&["simulate", "--profile", "static", "--duration", "100", "--q", "1e-5", "--gyro-only", "--out", rec.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("out");
    let o = run(&[
        "identify",
        rec.to_str().unwrap(),
        "--backend",
        "cpu",
        "--quiet",
        "--w-ref",
        "zero",
        "--export",
        "kalibr,px4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (err, table) = (String::from_utf8_lossy(&o.stderr), String::from_utf8_lossy(&o.stdout));
    assert!(o.status.success(), "{err}");
    assert!(err.contains("it is not the sensor's bias random walk"), "the warning: {err}");
    let kalibr = std::fs::read_to_string(out.join("kalibr.yaml")).unwrap();
    let v = yaml(&kalibr);
    assert!(v.get("gyroscope_random_walk").is_none(), "K written:\n{kalibr}");
    assert!(num(&v, "gyroscope_noise_density") > 0.0, "{kalibr}");
    assert_eq!(kalibr.matches("K withheld (RRW").count(), 3, "{kalibr}");
    let px4 = params(&std::fs::read_to_string(out.join("px4.params")).unwrap(), true);
    assert!(!px4.contains_key("EKF2_GYR_B_NOISE") && px4.contains_key("EKF2_GYR_NOISE"), "{px4:?}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(s["export"]["k_rad_s_sqrt_s"].is_null(), "{}", s["export"]);
    let withheld = s["export"]["withheld"].as_array().unwrap();
    assert_eq!(withheld.iter().filter(|w| w["term"] == "K").count(), 3, "{withheld:?}");
    // the N the files carry is the one the table prints
    let n = s["export"]["n_rad_sqrt_s"].as_f64().unwrap();
    assert!(kalibr.contains(&format!("gyroscope_noise_density: {n:.6e}")), "{kalibr}");
    assert!(table.contains(&format!("{n:.4e} rad/s/sqrt(Hz) (largest axis)")), "{table}");
    assert!(table.contains("exported K") && table.contains("not written (x: RRW"), "{table}");
}

/// `mmae attitude --export openvins` with a calibration filter chosen: the OpenVINS file carries the
/// estimated calibration as `model: kalibr`, `Tw` (lower triangular) and `R_IMUtoGYRO` (a rotation) whose
/// product is summary.json's I + M; with the paper's filter it carries none.
#[test]
fn attitude_exports_the_gyro_calibration_to_openvins() {
    let dir = support::tmpdir("export-cal");
    let rec = dir.join("hand.csv");
    let bin = env!("CARGO_BIN_EXE_mmae");
    let run = |args: &[&str]| std::process::Command::new(bin).args(args).output().unwrap();
    let o = run(&[
        "simulate",
        "--profile",
        "hand-held",
        "--duration",
        "60",
        "--scale-factor=5e-3,-4e-3,6e-3",
        "--nonorthogonality=2e-3,-3e-3,1e-3",
        "--out",
        rec.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let attitude = |model: &str, out: &std::path::Path| {
        let o = run(&[
            "attitude",
            rec.to_str().unwrap(),
            "--att-model",
            model,
            "--export",
            "openvins",
            "--att-grid",
            "3x3",
            "--grid",
            "8x8",
            "--att-star-sigmas",
            "off",
            "--backend",
            "cpu",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(out.join("openvins.yaml")).unwrap()
    };
    let text = attitude("full", &dir.join("full"));
    let imu = yaml(&text).get("imu0").cloned().unwrap_or_else(|| panic!("no imu0 in {text}"));
    assert_eq!(imu.get("model").and_then(|m| m.as_str()), Some("kalibr"), "{text}");
    let matrix = |key: &str| -> [[f64; 3]; 3] {
        let rows = imu.get(key).and_then(|v| v.as_sequence()).unwrap_or_else(|| panic!("no {key} in {text}"));
        std::array::from_fn(|i| std::array::from_fn(|j| rows[i][j].as_f64().unwrap()))
    };
    let (tw, r) = (matrix("Tw"), matrix("R_IMUtoGYRO"));
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("full/summary.json")).unwrap()).unwrap();
    let m = &summary["attitude_bank"]["calibration"]["m"];
    for i in 0..3 {
        for j in 0..3 {
            let prod: f64 = (0..3).map(|k| tw[i][k] * r[k][j]).sum();
            let want = m[i][j].as_f64().unwrap() + if i == j { 1.0 } else { 0.0 };
            assert!((prod - want).abs() < 5e-9, "Tw R_IMUtoGYRO ({i}, {j}) = {prod}, I + M = {want}");
            if j > i {
                assert_eq!(tw[i][j], 0.0, "Tw is lower triangular");
            }
        }
    }
    assert!(m[0][0].as_f64().unwrap() != 0.0, "an estimate, not the prior: {m}");
    let text = attitude("paper", &dir.join("paper"));
    assert!(!text.contains("Tw") && !text.contains("model:"), "{text}");
}
