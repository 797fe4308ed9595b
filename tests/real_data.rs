//! Real recordings from ../shared/data (skipped with a printed reason when absent).
mod support;
use std::process::Command;

fn json(args: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_mmae")).args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The long static ADIS16405 record (1e6 samples): with data-chosen ranges the bank's E[R] lands within 10%
/// (in fact far closer) of the maximum-likelihood value for the same model, and the ARW is in the range an
/// Allan fit of this file gave (2.3-2.6 deg/sqrt(h), shared/data/README.md).
#[test]
fn adis16405_identify_matches_ml() {
    let Some(f) = support::shared_data("adis16405/adis16405_imu1_static_100Hz.csv.gz") else { return };
    let v = json(&["identify", f.to_str().unwrap(), "--json", "--grid", "16x16", "--quiet"]);
    let id = &v["identification"];
    let (r, rml) = (id["r_hat"].as_f64().unwrap(), id["ml"]["r"].as_f64().unwrap());
    let (q, qml) = (id["q_hat"].as_f64().unwrap(), id["ml"]["q"].as_f64().unwrap());
    println!("ADIS16405: E[R] {r:e} ML {rml:e}; E[Q] {q:e} ML {qml:e}; ARW {} deg/sqrt(h)", id["arw_deg_sqrt_h"]);
    assert!((r / rml - 1.0).abs() < 0.10);
    assert!((q / qml - 1.0).abs() < 0.5);
    let arw = id["arw_deg_sqrt_h"].as_f64().unwrap();
    assert!((2.0..3.0).contains(&arw), "ARW {arw}");
}

/// The BROAD trial: the two-stage pipeline runs end to end on the real gyro with simulated star readings,
/// errors are finite and of the order of the star-tracker noise.
#[test]
fn broad_attitude_runs() {
    let Some(f) = support::shared_data("broad/broad_02_slow_rotation_B.csv") else { return };
    let v = json(&["attitude", f.to_str().unwrap(), "--gyro-offset", "0.005", "--json", "--grid", "16x16", "--att-grid", "5x9", "--quiet"]);
    let a = &v["attitude"]["rms_error_rad"];
    let (m, fx) = (a["mmae"].as_f64().unwrap(), a["fixed"].as_f64().unwrap());
    println!("BROAD: RMS mmae {m:e} fixed {fx:e}");
    assert!(m > 1e-4 && m < 2e-2 && fx > 1e-4 && fx < 2e-2);
    let r = v["identification"]["r_hat"].as_f64().unwrap();
    // rest-phase white noise: sigma about 1.5-1.9e-3 rad/s per sample (shared/data/README.md)
    assert!((1.5e-6..5e-6).contains(&r), "R {r}");
}

/// Issue 9's target on both BROAD trials: `mmae attitude FILE` with default options (gyro offset
/// estimated, attitude EKF bank with the Student-t innovation likelihood, its MAP point) within 5 % of the
/// hindsight-best fixed tuning over the bank's grid (`--best-fixed`, computed in the same run), and below the
/// ADIS16400 datasheet preset; the offset near 5.9 ms.
#[test]
fn broad_attitude_bank_near_hindsight_best() {
    for trial in ["broad/broad_02_slow_rotation_B.csv", "broad/broad_09_fast_rotation_with_breaks_B.csv"] {
        let Some(f) = support::shared_data(trial) else { continue };
        let v = json(&["attitude", f.to_str().unwrap(), "--best-fixed", "--json", "--quiet"]);
        let r = &v["attitude"]["rms_error_rad"];
        let (m, best, sheet, bias) = (
            r["mmae"].as_f64().unwrap(),
            r["best_fixed"].as_f64().unwrap(),
            r["fixed"].as_f64().unwrap(),
            r["bias_channel"].as_f64().unwrap(),
        );
        let off = v["data"]["gyro_offset_s"].as_f64().unwrap();
        println!(
            "{trial}: offset {:.2} ms; RMS attitude bank {m:.4e} ({:+.1} % vs hindsight best {best:.4e}, {:+.1} % vs datasheet {sheet:.4e}); bias channel {bias:.4e}",
            off * 1e3,
            100.0 * (m / best - 1.0),
            100.0 * (m / sheet - 1.0)
        );
        assert!((off - 0.0059).abs() < 5e-4, "offset {off}");
        assert!(m <= 1.05 * best, "{trial}: {m} vs best {best}");
        assert!(m < sheet, "{trial}: {m} vs datasheet {sheet}");
    }
}
