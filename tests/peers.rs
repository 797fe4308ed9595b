//! mmae against independent tools on the same samples, in the venv the project's own code creates
//! (mmae::pipeline::bench::peers::ensure_venv; skipped with a printed reason when it cannot be made, e.g. offline):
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
    match support::peers_venv() {
        Ok(v) => Some(v),
        Err(e) => {
            support::skipped("peer comparisons (allantools, statsmodels)", &e);
            None
        }
    }
}

fn script(venv: &Path, args: &[&str]) -> Value {
    let py = mmae::pipeline::bench::peers::venv_python(venv);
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

/// wn+rw+gm against statsmodels' exact state-space MLE (UnobservedComponents: a random-walk level, an
/// AR(1) and an irregular term) on a simulated record, 5e4 readings per axis. statsmodels' optimiser
/// (lbfgs on the raw parameters, two starts) often leaves the AR coefficient near its start (tau 1 s or
/// 30 s) or stops in a poorer local optimum, so the check is made in statsmodels' own likelihood: at
/// mmae's ML point it is at least as high as at statsmodels' own optimum (to 0.05 nats), and R agrees
/// within 1 %. Parameters and times are printed.
#[test]
fn composite_ml_matches_statsmodels_in_its_own_likelihood() {
    let Some(venv) = venv() else { return };
    let dir = support::tmpdir("peers-gm");
    let f = dir.join("gm.csv");
    let fs = f.to_str().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_mmae"))
        .args(["simulate", "--noise-model", "wn+rw+gm", "--theta", "4e-5,1e-11,1e-7,20", "--duration", "500", "--seed", "5", "--out", fs])
        .output()
        .unwrap();
    assert!(o.status.success());
    let t0 = std::time::Instant::now();
    let ours = mmae_json(&["identify", fs, "--model", "wn+rw+gm", "--model-points", "8", "--pooled-only"]);
    let ours_s = t0.elapsed().as_secs_f64();
    let ml: Vec<Vec<f64>> = (0..3).map(|a| floats(&ours["models"]["axes"][a]["candidates"][0]["ml"]["theta"])).collect();
    let arg = ml.iter().map(|t| t.iter().map(|v| format!("{v:e}")).collect::<Vec<_>>().join(",")).collect::<Vec<_>>().join(";");
    let theirs = script(&venv, &["ml-gm", fs, "0.01", "50000", &arg]);
    let mut peer_s = 0.0;
    for a in 0..3 {
        let p = &theirs["axes"][a];
        let g = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
        peer_s += g("seconds");
        println!(
            "axis {a}: mmae ML R {:.4e} Q {:.3e} var {:.3e} tau {:.2} | statsmodels R {:.4e} Q {:.3e} var {:.3e} tau {:.2} | statsmodels ln L at its optimum {:.3}, at mmae's {:.3}",
            ml[a][0], ml[a][1], ml[a][2], ml[a][3], g("r"), g("q"), g("gm_var"), g("gm_tau"), g("llf_scaled"), g("llf_scaled_at_given")
        );
        assert!(g("llf_scaled_at_given") >= g("llf_scaled") - 0.05, "axis {a}: statsmodels finds a better optimum than mmae");
        assert!((ml[a][0] / g("r") - 1.0).abs() < 0.01, "axis {a}: R {} vs {}", ml[a][0], g("r"));
    }
    println!("time: mmae identify --model wn+rw+gm (3 axes, ML + banks + figures-free run) {ours_s:.1} s; statsmodels fits {peer_s:.1} s");
}
