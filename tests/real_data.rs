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
    let v = json(&["attitude", f.to_str().unwrap(), "--gyro-offset", "0.005", "--json", "--grid", "16x16", "--quiet"]);
    let a = &v["attitude"]["rms_error_rad"];
    let (m, fx) = (a["mmae"].as_f64().unwrap(), a["fixed"].as_f64().unwrap());
    println!("BROAD: RMS mmae {m:e} fixed {fx:e}");
    assert!(m > 1e-4 && m < 2e-2 && fx > 1e-4 && fx < 2e-2);
    let r = v["identification"]["r_hat"].as_f64().unwrap();
    // rest-phase white noise: sigma about 1.5-1.9e-3 rad/s per sample (shared/data/README.md)
    assert!((1.5e-6..5e-6).contains(&r), "R {r}");
}
