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
    // exactly the files the demo plans (checked against overwriting before the run), each non-trivial
    let mut written: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    written.sort();
    let mut planned: Vec<String> = mmae::pipeline::demo::run::DEMO_FILES.iter().map(|s| s.to_string()).collect();
    planned.sort();
    assert_eq!(written, planned);
    assert_eq!(written.len(), 12, "summary, 2 CSVs, 8 figures, report.html");
    for f in mmae::pipeline::demo::run::DEMO_FILES {
        let p = out.join(f);
        assert!(p.exists() && std::fs::metadata(&p).unwrap().len() > 100, "{f} missing or empty");
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for k in ["q_hat", "r_hat", "q_std", "r_std", "map_q", "map_r", "n_hypotheses", "sigma_u_rad_s1_5", "sigma_v_rad_sqrt_s"] {
        assert!(v["identification"][k].is_number(), "identification.{k}");
    }
    // against a consistent EKF's chi-square expectations (mean over the run's ~600 star updates): the
    // oracle's (true Q, R) NEES near its 6 degrees of freedom (attitude and bias) and NIS near 3, within
    // 25 %; the mis-tuned fixed filter's NEES far above; the MMAE's tuning gives the oracle's RMS within 1 %
    let at = |k: &str, f: &str| v["attitude"][k][f].as_f64().unwrap();
    assert!((4.5..7.5).contains(&at("mean_nees", "oracle")), "oracle NEES {}", at("mean_nees", "oracle"));
    assert!((2.25..3.75).contains(&at("mean_nis", "oracle")), "oracle NIS {}", at("mean_nis", "oracle"));
    assert!(at("mean_nees", "fixed") > 12.0, "fixed NEES {}", at("mean_nees", "fixed"));
    assert!((at("rms_error_rad", "mmae") / at("rms_error_rad", "oracle") - 1.0).abs() < 0.01);
    // the printed improvement is the RMS ratio's (written out here from its definition), and positive
    let imp = v["attitude"]["improvement_pct"].as_f64().unwrap();
    assert!((imp - 100.0 * (1.0 - at("rms_error_rad", "mmae") / at("rms_error_rad", "fixed"))).abs() < 1e-9 && imp > 0.0, "{imp}");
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
    // without --quiet and off a terminal (stderr is a pipe here), progress comes as plain lines: each
    // stage's closing line with its count and time, named for the pooled bank or the axis it is for
    let o = run(&["identify", f.to_str().unwrap(), "--json", "--grid", "24x24"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for stage in ["pooled", "axis x", "axis y", "axis z"] {
        assert!(
            err.lines().any(|l| l.starts_with(&format!("{stage}: ML fit: done, ")) && l.contains(" likelihood passes after ")),
            "{err}"
        );
        assert!(err.lines().any(|l| l.starts_with(&format!("{stage}: bank: done, ")) && l.contains("(100 %) after ")), "{err}");
    }
}

/// `mmae bench` on a tiny sweep writes its table, CSV, JSON and plots, every number positive.
#[test]
fn bench_writes_table_csv_json_and_plots() {
    let d = support::tmpdir("bench");
    let out = d.join("b");
    let o = run(&[
        "bench",
        "--n",
        "49,1024",
        "--backends",
        "reference,cpu",
        "--budget",
        "0.05",
        "--block",
        "200",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("hyp-steps/s") && table.contains("streaming"), "{table}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 8, "2 backends x 2 N x 2 modes");
    for r in rows {
        let val = if r["mode"] == "batch" { r["hyp_steps_per_s"].as_f64() } else { r["latency_median_s"].as_f64() };
        assert!(val.unwrap() > 0.0, "{r}");
    }
    for f in ["bench.csv", "bench_throughput.png", "bench_latency.png"] {
        assert!(out.join(f).metadata().unwrap().len() > 100, "{f}");
    }
    assert_eq!(std::fs::read_to_string(out.join("bench.csv")).unwrap().lines().count(), 9);
    // bad input: not a perfect square, unknown backend, auto (not a timed backend)
    for (args, needle) in [
        (vec!["bench", "--n", "50"], "N = 50 is not a positive perfect square"),
        (vec!["bench", "--backends", "tpu"], "invalid value 'tpu' for '--backends"),
        (vec!["bench", "--backends", "cpu,auto"], "--backends: name the backends to time"),
        (vec!["bench", "--att-model", "full"], "--att-model: applies to --bank attitude"),
        (vec!["bench", "--bank", "attitude", "--att-model", "auto"], "--att-model: name the filter to time"),
    ] {
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: '{needle}' not in {err}");
    }
}

/// `mmae bench --bank attitude --att-model full` times the 15-state calibration filters' banks, says so, and
/// names their engines in summary.json.
#[test]
fn bench_times_the_calibration_filters() {
    let d = support::tmpdir("bench-cal");
    let out = d.join("b");
    let o = run(&[
        "bench",
        "--bank",
        "attitude",
        "--att-model",
        "full",
        "--n",
        "49",
        "--backends",
        "reference,cpu",
        "--mode",
        "batch",
        "--budget",
        "0.05",
        "--block",
        "200",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("attitude filter: 15 states, scale factors and misalignments"), "{table}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert!(rows.iter().any(|r| r["engine"].as_str().unwrap().contains("calibrated attitude EKF bank (15 states")), "{rows:?}");
    assert!(rows.iter().all(|r| r["hyp_steps_per_s"].as_f64().unwrap() > 0.0), "{rows:?}");
}

/// Without any adapter (WGPU_BACKEND names a backend this build lacks): auto falls back to the CPU with one
/// line saying why (none with --quiet, which prints the result alone), and --backend gpu fails with a clear
/// error and exit status 1, no panic.
#[test]
fn no_adapter_falls_back_or_fails_clearly() {
    let d = support::tmpdir("noadapter");
    let o = Command::new(env!("CARGO_BIN_EXE_mmae"))
        .args(["demo", "--out", d.join("a").to_str().unwrap()])
        .env("WGPU_BACKEND", "metal")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.lines().filter(|l| l.starts_with("backend auto:")).count(), 1, "{err}");
    assert!(err.contains("using the CPU"), "{err}");
    let o = Command::new(env!("CARGO_BIN_EXE_mmae"))
        .args(["demo", "--out", d.join("q").to_str().unwrap(), "--quiet"])
        .env("WGPU_BACKEND", "metal")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && !err.contains("backend auto"), "--quiet: {err}");
    let o = Command::new(env!("CARGO_BIN_EXE_mmae"))
        .args(["demo", "--backend", "gpu", "--out", d.join("b").to_str().unwrap(), "--quiet"])
        .env("WGPU_BACKEND", "metal")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("no GPU adapter") && !err.contains("panicked"), "{err}");
    // an adapter name that matches nothing is named in the error, with what exists
    let o = Command::new(env!("CARGO_BIN_EXE_mmae"))
        .args(["demo", "--backend", "gpu", "--out", d.join("c").to_str().unwrap(), "--quiet"])
        .env("WGPU_ADAPTER_NAME", "no-such-gpu-xyz")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("WGPU_ADAPTER_NAME='no-such-gpu-xyz' matches no adapter; available:") && !err.contains("panicked"), "{err}");
}

/// report.html is one self-contained page: every figure the run wrote embedded as a data URI (no link to a
/// file beside it), the table's rows and the warnings.
#[test]
fn report_html_embeds_every_figure() {
    let d = support::tmpdir("report");
    let out = d.join("o");
    let o = run(&["demo", "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let pngs: Vec<&str> = mmae::pipeline::demo::run::DEMO_FILES.iter().copied().filter(|f| f.ends_with(".png")).collect();
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), pngs.len(), "one embedded image per figure");
    for f in pngs {
        assert!(html.contains(&format!("<h3>{f}</h3>")), "{f} missing");
    }
    assert!(!html.contains("src=\"fig"), "no figure linked from outside the page");
    assert!(html.contains("improvement MMAE vs fixed"), "the table's rows are there");
}

/// `mmae allan`: the streamed path (--no-model, no truth: readings summed as they are read) and the
/// whole-record path give the same Allan deviation (1e-9), the JSON has its documented schema, and a stuck
/// channel is refused on the streamed path as on the other (exit 2, naming the axis).
#[test]
fn allan_streamed_equals_whole_record_and_refuses_a_stuck_channel() {
    let d = support::tmpdir("allan");
    let f = d.join("s.csv");
    let o = run(&["simulate", "--profile", "static", "--duration", "300", "--gyro-only", "--out", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json = |extra: &[&str]| -> serde_json::Value {
        let o = run(&[&["allan", f.to_str().unwrap(), "--json", "--quiet", "--backend", "cpu", "--grid", "16x16"][..], extra].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (streamed, whole) = (json(&["--no-model"]), json(&[]));
    assert_eq!(streamed["data"]["streamed"], true);
    assert_eq!(whole["data"]["streamed"], false);
    for a in 0..3 {
        let (s, w) = (&streamed["allan"]["axes"][a], &whole["allan"]["axes"][a]);
        for key in ["tau_s", "adev", "lo", "hi"] {
            let (x, y) = (s[key].as_array().unwrap(), w[key].as_array().unwrap());
            assert_eq!(x.len(), y.len());
            for (p, q) in x.iter().zip(y) {
                let (p, q) = (p.as_f64().unwrap(), q.as_f64().unwrap());
                assert!((p / q - 1.0).abs() < 1e-9, "axis {a} {key}: {p} vs {q}");
            }
        }
        assert!(s["n"].as_f64().unwrap() > 0.0 && w["model"]["adev_mean"].is_array() && w["fit"]["ljung_box"]["p_value"].is_number());
    }
    let stuck = d.join("stuck.csv");
    let text: String = std::iter::once("t_s,gx_rad_s,gy_rad_s,gz_rad_s".to_string())
        .chain((0..200).map(|k| format!("{},0.001,{},0.002", k as f64 * 0.01, (k % 7) as f64 * 1e-3)))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&stuck, text + "\n").unwrap();
    let o = run(&["allan", stuck.to_str().unwrap(), "--no-model"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("x channel has zero variance"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Timestamps jittered by +-4 ms on a 10 ms clock: identify says the sampling is irregular and what it
/// assumes (it used to accept them without a word).
#[test]
fn irregular_sampling_is_said() {
    let d = support::tmpdir("jitter");
    let f = d.join("j.csv");
    let mut text = String::from("t_s,gx_rad_s,gy_rad_s,gz_rad_s\n");
    for k in 0..3000u64 {
        let j = ((k * k * 7919 + k * 104_729) % 1_000_003) as f64 / 1_000_003.0 - 0.5; // deterministic, spread over +-0.5
        let n = |a: u64| (((k * 31 + a * 17) % 101) as f64 - 50.0) * 1e-4;
        text += &format!("{:.6},{},{},{}\n", 0.01 * k as f64 + 0.008 * j, n(1), n(2), n(3));
    }
    std::fs::write(&f, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_mmae")).args(["identify", f.to_str().unwrap(), "--quiet"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("the sampling is irregular"), "{err}");
}

/// A posterior pushed against its grid's end (`--r-range` below the data's R) is said, naming the end and
/// the option; the data-chosen default grid holds the posterior and says nothing of the kind.
#[test]
fn a_posterior_at_the_grid_edge_is_said() {
    let d = support::tmpdir("grid_edge");
    let f = d.join("s.csv");
    let o = run(&["simulate", "--out", f.to_str().unwrap(), "--duration", "120", "--profile", "static", "--gyro-only"]);
    assert!(o.status.success());
    let o = Command::new(env!("CARGO_BIN_EXE_mmae"))
        .args(["identify", f.to_str().unwrap(), "--quiet", "--grid", "8x8", "--q-range", "1e-9:1e-7", "--r-range", "1e-12:1e-11"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("the posterior of R runs into the top of its grid") && err.contains("widen --r-range"), "{err}");
    let o = Command::new(env!("CARGO_BIN_EXE_mmae")).args(["identify", f.to_str().unwrap(), "--quiet"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && !err.contains("of its grid") && !err.contains("in one grid cell"), "{err}");
}

/// A record with neither truth nor a `moving` column that turns now and then: `identify` finds its rest
/// phases from the readings, says so, and identifies the white noise from them (R = (5e-3)^2 within 5 %,
/// about 7 of its posterior sigmas over 4.4e4 rest readings); with too little rest it refuses, saying how much.
#[test]
fn rest_phases_are_found_in_a_moving_record() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let d = support::tmpdir("rest");
    let write = |name: &str, turning: &dyn Fn(f64) -> bool| {
        let mut g = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let noise = Normal::new(0.0, 5e-3).unwrap();
        let mut s = String::from("t_s,gx_rad_s,gy_rad_s,gz_rad_s\n");
        for k in 0..60_000 {
            let t = k as f64 * 0.01;
            let turn = if turning(t) { 0.3 * (0.2 * t).sin().signum() } else { 0.0 };
            s += &format!("{t},{},{},{}\n", 1e-3 + noise.sample(&mut g), noise.sample(&mut g), turn + noise.sample(&mut g));
        }
        let p = d.join(name);
        std::fs::write(&p, s).unwrap();
        p
    };
    let f = write("turns.csv", &|t| (100.0..200.0).contains(&t) || (400.0..450.0).contains(&t));
    let o = Command::new(env!("CARGO_BIN_EXE_mmae"))
        .args(["identify", f.to_str().unwrap(), "--json", "--quiet", "--backend", "cpu"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("rest phases:"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["data"]["w_ref"], "rest");
    let rest = &v["data"]["rest_phases_found"];
    assert_eq!(rest["intervals_s"].as_array().unwrap().len(), 3, "{rest}");
    let r = v["identification"]["r_hat"].as_f64().unwrap();
    assert!((r / 2.5e-5 - 1.0).abs() < 0.05, "R {r}");
    let f = write("busy.csv", &|t| t >= 15.0);
    let (code, err, _) = support::mmae_env(&["identify", f.to_str().unwrap(), "--quiet"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("s of rest") && err.contains("needs 2000 readings"), "{err}");
}

/// A list option's duplicates are merged before the work: `bench --n 49,49 --backends cpu,cpu` times one
/// bank once.
#[test]
fn bench_lists_with_duplicates_are_merged() {
    let d = support::tmpdir("bench-dup");
    let out = d.join("b");
    let (code, err, _) = support::mmae_env(
        &[
            "bench",
            "--n",
            "49,49",
            "--backends",
            "cpu,cpu",
            "--mode",
            "batch",
            "--budget",
            "0.02",
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let csv = std::fs::read_to_string(out.join("bench.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "one header and one row:\n{csv}");
}
