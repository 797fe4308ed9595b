//! mmae against independent tools on the same samples, in the venv the project's own code creates
//! (mmae::pipeline::peers::ensure_venv; skipped with a printed reason when it cannot be made, e.g. offline):
//! - allantools' `oadev` and `mmae allan` on the ADIS16405 record at the same averaging times: within 1e-9
//!   relative on every axis; the ratio of their times is printed.
//! - statsmodels' exact maximum-likelihood fit of the paper's model (UnobservedComponents local level) and
//!   mmae's per-axis identification on the same samples: R within 3 % on every axis.
mod support;
use serde_json::Value;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The venv, made once per test binary (the tests run in parallel; two `python3 -m venv` on one folder race).
fn venv() -> Option<PathBuf> {
    static VENV: std::sync::OnceLock<Result<PathBuf, String>> = std::sync::OnceLock::new();
    let v = VENV.get_or_init(|| {
        let v = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/peers-venv");
        mmae::pipeline::peers::ensure_venv(&v).map(|()| v)
    });
    match v {
        Ok(v) => Some(v.clone()),
        Err(e) => {
            support::skipped("peer comparisons (allantools, statsmodels)", e);
            None
        }
    }
}

fn script(venv: &Path, args: &[&str]) -> Value {
    let py = mmae::pipeline::peers::venv_python(venv);
    let s = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/peer_checks.py");
    let o = Command::new(py).arg(s).args(args).output().unwrap();
    assert!(o.status.success(), "peer_checks.py {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn mmae_json(args: &[&str]) -> Value {
    let o = Command::new(env!("CARGO_BIN_EXE_mmae")).args(args).args(["--json", "--quiet", "--backend", "cpu"]).output().unwrap();
    assert!(o.status.success(), "mmae {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn allan_deviation_matches_allantools() {
    let Some(file) = support::shared_data("adis16405/adis16405_imu1_static_100Hz.csv.gz") else { return };
    let Some(venv) = venv() else { return };
    let f = file.to_str().unwrap();
    let ours = mmae_json(&["allan", f, "--no-model"]);
    let dt = ours["data"]["dt_s"].as_f64().unwrap();
    let axes = ours["allan"]["axes"].as_array().unwrap();
    let taus = floats(&axes[0]["tau_s"]);
    let ms: Vec<String> = taus.iter().map(|t| ((t / dt).round() as usize).to_string()).collect();
    let theirs = script(&venv, &["allan", f, &dt.to_string(), &ms.join(",")]);
    let mut t_peer = 0.0;
    for a in 0..3 {
        let (mine, peer) = (floats(&axes[a]["adev"]), floats(&theirs["axes"][a]["adev"]));
        assert_eq!(mine.len(), peer.len(), "axis {a}: same averaging times");
        let worst = mine.iter().zip(&peer).map(|(x, y)| (x / y - 1.0).abs()).fold(0.0, f64::max);
        println!("axis {a}: {} averaging times, largest relative difference to allantools {worst:.2e}", mine.len());
        assert!(worst < 1e-9, "axis {a}: {worst:e}");
        t_peer += theirs["axes"][a]["seconds"].as_f64().unwrap();
    }
    let t_ours = ours["timings_s"]["allan_s"].as_f64().unwrap();
    println!(
        "time: mmae {t_ours:.3} s (3 axes, with intervals and noise identification), allantools {t_peer:.3} s: {:.1}x",
        t_peer / t_ours
    );
}

/// The first `n` samples of a (gzipped) CSV, as a plain CSV in `dir`.
fn head(file: &Path, n: usize, dir: &Path) -> PathBuf {
    let r = std::io::BufReader::new(flate2::read::GzDecoder::new(std::fs::File::open(file).unwrap()));
    let out = dir.join("head.csv");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&out).unwrap());
    let mut data = 0;
    for line in r.lines() {
        let line = line.unwrap();
        let is_data = !line.starts_with('#') && line.chars().next().is_some_and(|c| c.is_ascii_digit() || c == '-' || c == '.');
        if is_data {
            if data == n {
                break;
            }
            data += 1;
        }
        writeln!(w, "{line}").unwrap();
    }
    out
}

#[test]
fn per_axis_r_matches_statsmodels_exact_ml() {
    let Some(file) = support::shared_data("adis16405/adis16405_imu1_static_100Hz.csv.gz") else { return };
    let Some(venv) = venv() else { return };
    // 2e5 samples (2000 s): statsmodels' fit of the whole record takes ~8 minutes (BENCHMARKS.md)
    let dir = support::tmpdir("peers-ml");
    let part = head(&file, 200_000, &dir);
    let p = part.to_str().unwrap();
    let ours = mmae_json(&["identify", p]);
    let theirs = script(&venv, &["ml", p]);
    for a in 0..3 {
        let mine = &ours["identification"]["axes"][a];
        let (r, r_std) = (mine["r_hat"].as_f64().unwrap(), mine["r_std"].as_f64().unwrap());
        let peer = theirs["axes"][a]["r"].as_f64().unwrap();
        let rel = r / peer - 1.0;
        println!(
            "axis {a}: mmae R {r:.5e} +- {r_std:.1e}, statsmodels ML R {peer:.5e} ({:+.3} %, {:.1} s), Q {:.3e} vs {:.3e}",
            100.0 * rel,
            theirs["axes"][a]["seconds"].as_f64().unwrap(),
            mine["q_hat"].as_f64().unwrap(),
            theirs["axes"][a]["q"].as_f64().unwrap()
        );
        assert!(rel.abs() < 0.03, "axis {a}: R differs by {:.2} %", 100.0 * rel);
    }
}
