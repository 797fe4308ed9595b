//! `mmae attitude` end to end on simulated records: the gyro offset is estimated, and a file's measured
//! attitude (a real star tracker or motion-capture log) replaces the simulated star camera.
mod support;
use support::mmae_env;

fn json(args: &[&str]) -> serde_json::Value {
    let (code, err, out) = mmae_env(args, &[]);
    assert_eq!(code, 0, "{args:?}: {err}");
    serde_json::from_str(&out).unwrap()
}

#[test]
fn gyro_offset_is_estimated_from_the_truth() {
    let d = support::tmpdir("att_offset");
    for lag in ["0", "0.0035", "0.012"] {
        let f = d.join(format!("lag{lag}.csv"));
        let fs = f.to_str().unwrap();
        let (code, err, _) =
            mmae_env(&["simulate", "--out", fs, "--duration", "60", "--profile", "hand-held", "--gyro-offset", lag, "--q", "1e-12"], &[]);
        assert_eq!(code, 0, "{err}");
        let v = json(&["attitude", fs, "--json", "--quiet", "--grid", "8x8", "--att-grid", "3x7"]);
        let est = v["data"]["gyro_offset_s"].as_f64().unwrap();
        let want: f64 = lag.parse().unwrap();
        assert!((est - want).abs() < 5e-4, "lag {lag}: estimated {est}");
        assert_eq!(v["data"]["gyro_offset_how"], "estimated");
    }
}

#[test]
fn measured_attitude_columns_replace_the_simulated_star_camera() {
    let d = support::tmpdir("att_meas");
    let sim = d.join("sim.csv");
    let (code, err, _) = mmae_env(&["simulate", "--out", sim.to_str().unwrap(), "--duration", "120", "--profile", "slew"], &[]);
    assert_eq!(code, 0, "{err}");
    // the truth every 100th sample (1 Hz), as measured columns, and no truth columns
    let text = std::fs::read_to_string(&sim).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|c| *c == n).unwrap();
    let mut out = String::from("# measured attitude at 1 Hz\nt_s,gx_rad_s,gy_rad_s,gz_rad_s,mq_w,mq_x,mq_y,mq_z,mq_ok\n");
    for (k, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let g = [f[col("t_s")], f[col("gx_rad_s")], f[col("gy_rad_s")], f[col("gz_rad_s")]].join(",");
        if k % 100 == 0 {
            out += &format!("{g},{},{},{},{},1\n", f[col("qw")], f[col("qx")], f[col("qy")], f[col("qz")]);
        } else {
            out += &format!("{g},0,0,0,0,0\n");
        }
    }
    let m = d.join("measured.csv");
    std::fs::write(&m, out).unwrap();
    let v = json(&["attitude", m.to_str().unwrap(), "--json", "--quiet", "--att-grid", "5x9", "--att-likelihood", "gaussian"]);
    assert!(v["star_tracker"]["source"].as_str().unwrap().starts_with("measured"), "{}", v["star_tracker"]);
    assert_eq!(v["star_tracker"]["readings"], 120);
    // no truth: no RMS error, no bias channel, the bank's EKF still reports its NIS
    assert!(v["attitude"]["rms_error_rad"]["mmae"].is_null(), "{}", v["attitude"]);
    assert!(v["identification"].is_null());
    assert!(v["attitude"]["mean_nis"]["mmae"].as_f64().unwrap() > 0.0);
    // best-fixed needs a truth
    let (code, err, _) = mmae_env(&["attitude", m.to_str().unwrap(), "--best-fixed"], &[]);
    assert_eq!(code, 2);
    assert!(err.contains("--best-fixed: needs a truth attitude"), "{err}");
}
