//! Real recordings from ../shared/data (skipped with a printed reason when absent).
mod support;
use std::process::Command;

fn json(args: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_mmae")).args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The long static ADIS16405 record (1e6 samples): with data-chosen ranges the bank's E\[R\] lands within 10%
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
    // of the order of the simulated star tracker's noise (3 axes of sigma each), and the bank's tuning no
    // worse than the datasheet preset's by more than 5 %
    let sigma = v["star_tracker"]["sigma_rad"].as_f64().unwrap() * 3f64.sqrt();
    assert!(m > 0.5 * sigma && m < 5.0 * sigma, "RMS {m} against star noise {sigma}");
    assert!(m < 1.05 * fx, "bank {m} against the preset {fx}");
    let r = v["identification"]["r_hat"].as_f64().unwrap();
    // rest-phase white noise: sigma about 1.5-1.9e-3 rad/s per sample (shared/data/README.md)
    assert!((1.5e-6..5e-6).contains(&r), "R {r}");
}

/// Every parameter the 6-state attitude bank searched is resolved by its final grid (its +-2 sigma span
/// covers at least 3 steps) or reported as bounded in summary.json. (A calibrated model's search, at the
/// offset the 6-state one found, is printed: on BROAD its R and star sigma do not always settle within
/// the rounds, which summary.json's `converged` and a warning report.)
fn assert_posterior_resolved(trial: &str, v: &serde_json::Value) {
    let model = &v["attitude_bank"]["model"];
    for (name, c) in model["map"].as_object().unwrap() {
        println!(
            "{trial}: {name} search converged {}, ln evidence vs the paper's {}, calibration prior sd {}",
            c["converged"], model["ln_evidence_vs_paper"][name], c["prior_sigma"]
        );
    }
    for (k, m) in model["map"]["paper"]["posterior"].as_object().unwrap() {
        let fixed = m["fixed"].as_bool().unwrap();
        let steps = m["steps_spanned"].as_f64().unwrap_or(f64::INFINITY);
        assert!(fixed || !m["bounded"].is_null() || steps >= 3.0 - 1e-9, "{trial}: {k} spans {steps} steps: {m}");
        assert_eq!(m["resolved"], true, "{trial}: {k}: {m}");
    }
}

/// On both BROAD trials with the star tracker simulated by the tool: `mmae attitude FILE` with default
/// options (offset from the star readings, the search over offset, star sigma, Q and R, Student-t, MAP)
/// within 5 % of the hindsight-best fixed tuning (`--best-fixed`: offset, Q and R searched against the
/// truth, in the same run), below the ADIS16400 datasheet preset; the offset near 5.9 ms.
#[test]
fn broad_attitude_bank_near_hindsight_best() {
    for trial in ["broad/broad_02_slow_rotation_B.csv", "broad/broad_09_fast_rotation_with_breaks_B.csv"] {
        let Some(f) = support::shared_data(trial) else { continue };
        let v = json(&["attitude", f.to_str().unwrap(), "--best-fixed", "--json", "--quiet"]);
        let (m, best, sheet) = scores(trial, &v);
        assert!(m <= 1.05 * best, "{trial}: {m} vs best {best}");
        assert!(m < sheet, "{trial}: {m} vs datasheet {sheet}");
        assert_posterior_resolved(trial, &v);
    }
}

/// The attitude bank's, the hindsight best's and the datasheet preset's RMS errors \[rad\], printed with the
/// offset, after checking the offset is near BROAD's 5.9 ms.
fn scores(what: &str, v: &serde_json::Value) -> (f64, f64, f64) {
    let r = &v["attitude"]["rms_error_rad"];
    let (m, best, sheet) = (r["mmae"].as_f64().unwrap(), r["best_fixed"].as_f64().unwrap(), r["fixed"].as_f64().unwrap());
    let off = v["data"]["gyro_offset_s"].as_f64().unwrap();
    let ab = &v["attitude_bank"];
    println!(
        "{what}: offset {:.3} ms (hindsight {:.3} ms); model {} (ln evidence vs the 6-state filter {}); RMS attitude bank {m:.4e} ({:+.1} % vs hindsight best {best:.4e}, {:+.1} % vs datasheet {sheet:.4e}); search {} hypotheses in {} rounds, {:.1} s",
        off * 1e3,
        v["best_fixed"]["offset_s"].as_f64().unwrap() * 1e3,
        ab["model"]["chosen"],
        ab["model"]["ln_evidence_vs_paper"],
        100.0 * (m / best - 1.0),
        100.0 * (m / sheet - 1.0),
        ab["hypotheses_run"],
        ab["rounds"].as_array().map_or(0, Vec::len),
        ab["bank_s"].as_f64().unwrap_or(f64::NAN)
    );
    assert!((off - 0.0059).abs() < 5e-4, "{what}: offset {off}");
    (m, best, sheet)
}

/// BROAD with *measured* attitude, as a star tracker's or motion capture's log holds it: `mq_*` columns made
/// here from the truth at each row's own time (the gyro lags them by about 5.9 ms), with 1 mrad of
/// small-angle noise, at 5 Hz on trial 02 and at 2 Hz on trial 09, each with its own noise seed (the construction of
/// `../shared/tools/add_star_readings.py`). Default `mmae attitude` (which reads the gyro and `mq_*` only;
/// the truth scores) within 5 % of the hindsight-best fixed tuning on every trial and configuration, and
/// below the datasheet preset on average.
#[test]
fn broad_measured_attitude_near_hindsight_best() {
    use mmae::io::{read_recording, ReadOptions};
    use mmae_core::model::{simulate::star_readings, StarTracker};
    let d = support::tmpdir("broad_measured");
    let mut sheet_ratios = Vec::new();
    // two star trackers, one a trial; MMAE_BROAD_ALL=1 runs both rates with three noise seeds each on both
    // trials, and the 6-state filter alone on each (BENCHMARKS.md's sweep, 12 runs)
    let (t02, t09) = ("broad/broad_02_slow_rotation_B.csv", "broad/broad_09_fast_rotation_with_breaks_B.csv");
    let all = std::env::var("MMAE_BROAD_ALL").as_deref() == Ok("1");
    let runs: Vec<(&str, f64, u64)> = if all {
        let mut v = Vec::new();
        for trial in [t02, t09] {
            for rate in [5.0, 2.0] {
                v.extend([7, 8, 9].map(|seed| (trial, rate, seed)));
            }
        }
        v
    } else {
        vec![(t02, 5.0, 7), (t09, 2.0, 8)]
    };
    let mut best_ratios = Vec::new();
    for (trial, rate, seed) in runs {
        let Some(f) = support::shared_data(trial) else { continue };
        let text = std::fs::read_to_string(&f).unwrap();
        let rec = read_recording(f.to_str().unwrap(), &ReadOptions::default()).unwrap();
        {
            let stars = star_readings(&rec, &StarTracker { rate_hz: rate, sigma_rad: 1e-3 }, seed);
            let out = support::with_measured_attitude(&text, &stars);
            let p = d.join(format!("measured_{rate}hz_{seed}.csv"));
            std::fs::write(&p, out).unwrap();
            let v = json(&["attitude", p.to_str().unwrap(), "--best-fixed", "--json", "--quiet"]);
            assert!(v["star_tracker"]["source"].as_str().unwrap().starts_with("measured"));
            let what = format!("{trial} measured at {rate} Hz, seed {seed}");
            let (m, best, sheet) = scores(&what, &v);
            assert!(m <= 1.05 * best, "{what}: {m} vs best {best}");
            assert_posterior_resolved(&what, &v);
            sheet_ratios.push(m / sheet);
            best_ratios.push(m / best);
            if all {
                // the 6-state filter alone on the same readings (BENCHMARKS.md's last column)
                let p = json(&["attitude", p.to_str().unwrap(), "--att-model", "paper", "--json", "--quiet"]);
                let mp = p["attitude"]["rms_error_rad"]["mmae"].as_f64().unwrap();
                println!(
                    "{what}: the 6-state filter alone: RMS {mp:.4e} ({:+.1} % vs hindsight best, {:+.1} % vs datasheet)",
                    100.0 * (mp / best - 1.0),
                    100.0 * (mp / sheet - 1.0)
                );
            }
        }
    }
    if !sheet_ratios.is_empty() {
        let mean = sheet_ratios.iter().sum::<f64>() / sheet_ratios.len() as f64;
        let mean_best = best_ratios.iter().sum::<f64>() / best_ratios.len() as f64;
        println!("measured attitude: attitude bank / hindsight best {best_ratios:.4?}, mean {mean_best:.4}");
        println!("measured attitude: attitude bank / datasheet preset {sheet_ratios:.4?}, mean {mean:.4}");
        assert!(mean < 1.0, "mean ratio to the datasheet preset {mean}");
    }
}
