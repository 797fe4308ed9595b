//! The command line end to end: demo outputs, no overwriting, simulate -> identify round trip.
mod support;
use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mmae")).args(args).output().unwrap()
}

#[test]
fn demo_writes_every_output_and_refuses_to_overwrite() {
    let d = support::tmpdir("demo");
    let out = d.join("o");
    let o = run(&["demo", "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("improvement MMAE vs fixed"), "{stdout}");
    for f in [
        "summary.json",
        "identification.csv",
        "attitude.csv",
        "fig2_bank_bias.png",
        "fig3_weights.png",
        "fig4_q_estimate.png",
        "fig5_r_estimate.png",
        "fig6_mmae_bias.png",
        "fig7_attitude_error.png",
        "fig8_bias_error.png",
        "posterior_heatmap.png",
    ] {
        let p = out.join(f);
        assert!(p.exists() && std::fs::metadata(&p).unwrap().len() > 100, "{f} missing or empty");
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in ["q_hat", "r_hat", "q_std", "r_std", "map_q", "map_r", "n_hypotheses", "sigma_u_rad_s1_5", "sigma_v_rad_sqrt_s"] {
        assert!(v["identification"][k].is_number(), "identification.{k}");
    }
    for k in ["mmae", "fixed", "oracle"] {
        assert!(v["attitude"]["rms_error_rad"][k].as_f64().unwrap() > 0.0);
    }
    assert!(v["attitude"]["improvement_pct"].as_f64().unwrap() > 0.0);
    assert!(v["truth"]["q"].is_number() && v["truth"]["r"].is_number());
    // same seed, same numbers
    let out2 = d.join("o2");
    assert!(run(&["demo", "--out", out2.to_str().unwrap(), "--quiet"]).status.success());
    let v2: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out2.join("summary.json")).unwrap()).unwrap();
    assert_eq!(v["attitude"]["rms_error_rad"], v2["attitude"]["rms_error_rad"]);
    // a second run into the same folder is refused without --force
    let before = std::fs::read(out.join("summary.json")).unwrap();
    let o = run(&["demo", "--out", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(before, std::fs::read(out.join("summary.json")).unwrap());
}

#[test]
fn simulate_then_identify_recovers_the_truth() {
    let d = support::tmpdir("sim");
    let f = d.join("s.csv");
    let o = run(&["simulate", "--out", f.to_str().unwrap(), "--duration", "300", "--q", "1e-8", "--r", "1e-4", "--profile", "static"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(run(&["simulate", "--out", f.to_str().unwrap()]).status.code(), Some(2), "overwrite must be refused");
    let o = run(&["identify", f.to_str().unwrap(), "--json", "--grid", "24x24", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let id = &v["identification"];
    let (q, r) = (id["q_hat"].as_f64().unwrap(), id["r_hat"].as_f64().unwrap());
    let (qs, rs) = (id["ml"]["q_crb_std"].as_f64().unwrap(), id["ml"]["r_crb_std"].as_f64().unwrap());
    // the simulator's truth is recovered within 4 posterior/CRB sigmas
    assert!((q - 1e-8).abs() < 4.0 * qs, "Q {q} +- {qs}");
    assert!((r - 1e-4).abs() < 4.0 * rs, "R {r} +- {rs}");
    // the bank's posterior spread matches the Cramer-Rao bound (grid fine enough to resolve it)
    let (pq, pr) = (id["q_std"].as_f64().unwrap(), id["r_std"].as_f64().unwrap());
    assert!((pq / qs - 1.0).abs() < 0.25 && (pr / rs - 1.0).abs() < 0.25, "posterior std ({pq}, {pr}) vs CRB ({qs}, {rs})");
}
