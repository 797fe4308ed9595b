//! Bad input: a clear error naming the file, line and field, exit code 2, and no panic.
mod support;
use support::mmae_env;

fn mmae(args: &[&str]) -> (i32, String) {
    let (code, err, _) = mmae_env(args, &[]);
    (code, err)
}

const HEAD: &str = "t_s,gx_rad_s,gy_rad_s,gz_rad_s";

fn good_rows(n: usize) -> String {
    (0..n)
        .map(|k| {
            format!(
                "{},{},{},{}\n",
                k as f64 * 0.01,
                1e-3 * ((k * 7 % 11) as f64 - 5.0),
                2e-3 * ((k * 3 % 7) as f64 - 3.0),
                1e-3 * ((k * 5 % 13) as f64 - 6.0)
            )
        })
        .collect()
}

/// Writes `text` to a file and checks that `identify` fails with exit 2 and an error holding every needle.
fn expect_error(name: &str, text: &str, extra: &[&str], needles: &[&str]) {
    let d = support::tmpdir(name);
    let f = d.join(format!("{name}.csv"));
    std::fs::write(&f, text).unwrap();
    let fs = f.to_str().unwrap();
    let mut args = vec!["identify", fs];
    args.extend_from_slice(extra);
    let (code, err) = mmae(&args);
    assert_eq!(code, 2, "{name}: exit {code}, stderr {err}");
    for n in needles {
        assert!(err.contains(n), "{name}: '{n}' not in: {err}");
    }
}

#[test]
fn malformed_row() {
    let t = format!("{HEAD}\n{}0.5,1,2\n", good_rows(50));
    expect_error("malformed", &t, &[], &["malformed.csv:52", "expected 4 fields"]);
}

#[test]
fn not_a_number() {
    let t = format!("{HEAD}\n{}0.5,abc,2,3\n", good_rows(50));
    expect_error("nan_text", &t, &[], &["nan_text.csv:52", "field 'gx_rad_s'", "not a number"]);
}

#[test]
fn missing_column() {
    let t = "t_s,gx_rad_s,gy_rad_s\n0,1,2\n";
    expect_error("missing", t, &[], &["missing.csv:1", "gz_rad_s"]);
}

#[test]
fn nan_and_infinite_values() {
    let t = format!("{HEAD}\n{}0.5,NaN,2,3\n", good_rows(50));
    expect_error("nan", &t, &[], &["nan.csv:52", "field 'gx_rad_s'", "not finite"]);
    let t = format!("{HEAD}\n{}0.5,1,inf,3\n", good_rows(50));
    expect_error("inf", &t, &[], &["inf.csv:52", "field 'gy_rad_s'", "not finite"]);
}

#[test]
fn timestamps_backwards_duplicate_and_gaps() {
    let mut rows = good_rows(50);
    rows += "0.3,0,0,0\n";
    expect_error("backwards", &format!("{HEAD}\n{rows}"), &[], &["backwards.csv:52", "field 't_s'", "backwards"]);
    let mut rows = good_rows(50);
    rows += "0.49,0,0,0\n";
    expect_error("duplicate", &format!("{HEAD}\n{rows}"), &[], &["duplicate.csv:52", "field 't_s'", "duplicate"]);
    let mut rows = good_rows(50);
    rows += "0.9,0,0,0\n";
    expect_error("gap", &format!("{HEAD}\n{rows}"), &[], &["gap.csv:52", "field 't_s'", "gap", "--max-gap 41.1 or more accepts it"]);
}

/// A folder where the run writes a file is refused before any work, --force or not (it replaces files,
/// never folders); a log with the CSV's column options is refused naming the option.
#[test]
fn a_folder_in_the_way_and_csv_options_on_a_log() {
    let f = good_file("folder-in-the-way", 3000);
    let out = f.parent().unwrap().join("out");
    std::fs::create_dir_all(out.join("summary.json")).unwrap();
    for force in [&[][..], &["--force"][..]] {
        let (code, err) = mmae(&[&["identify", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"][..], force].concat());
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("summary.json is a folder where the run writes a file") && !err.contains("pass --force"), "{err}");
    }
    if let Some(bag) = support::shared_data("ros/adis16405_imu1_ros1.bag") {
        for (opt, val) in [("--columns", "a,b,c"), ("--units", "deg/s"), ("--time-unit", "ms")] {
            let (code, err) = mmae(&["identify", bag.to_str().unwrap(), opt, val, "--quiet"]);
            assert_eq!(code, 2, "{opt}: {err}");
            assert!(err.contains(opt) && err.contains("applies to CSV files; this is a ROS 1 bag"), "{opt}: {err}");
        }
    }
}

#[test]
fn empty_file_and_too_few_rows() {
    expect_error("empty", "", &[], &["empty.csv", "empty"]);
    expect_error("onerow", &format!("{HEAD}\n0,0,0,0\n"), &[], &["onerow.csv: needs at least 2 data rows, found 1"]);
}

#[test]
fn bad_grids_and_noise_values() {
    let t = format!("{HEAD}\n{}", good_rows(200));
    expect_error("grid0", &t, &["--grid", "0x5"], &["--grid", "empty"]);
    expect_error("degenerate", &t, &["--grid", "5x5", "--q-range", "1e-6:1e-6", "--r-range", "1e-6:1e-4"], &["degenerate"]);
    expect_error("negq", &t, &["--grid", "5x5", "--q-range=-1e-6:1e-4", "--r-range", "1e-6:1e-4"], &["--q-range", "positive"]);
    expect_error("zeror", &t, &["--grid", "5x5", "--q-range", "1e-9:1e-6", "--r-range", "0:1e-4"], &["--r-range", "positive"]);
}

#[test]
fn non_unit_quaternion() {
    let mut t = String::from("t_s,gx_rad_s,gy_rad_s,gz_rad_s,qw,qx,qy,qz\n");
    for k in 0..50 {
        t += &format!("{},0.001,0,0,1,0,0,0\n", k as f64 * 0.01);
    }
    t += "0.5,0.001,0,0,0.9,0.1,0,0\n";
    expect_error("nonunit", &t, &[], &["nonunit.csv:52", "field 'qw,qx,qy,qz'", "norm"]);
}

#[test]
fn missing_file_and_bad_options() {
    let (code, err) = mmae(&["identify", "/nonexistent/x.csv"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/x.csv") && err.contains("cannot open"), "{err}");
    let d = support::tmpdir("opts");
    let f = d.join("ok.csv");
    std::fs::write(&f, format!("{HEAD}\n{}", good_rows(200))).unwrap();
    let (code, err) = mmae(&["identify", f.to_str().unwrap(), "--backend", "tpu"]);
    assert_eq!(code, 2);
    assert!(err.contains("--backend"), "{err}");
    let (code, err) = mmae(&["attitude", f.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("qw,qx,qy,qz"), "{err}");
}

/// A valid file of `n` rows at 100 Hz with some noise, written to a fresh folder; returns its path.
fn good_file(name: &str, n: usize) -> std::path::PathBuf {
    let d = support::tmpdir(name);
    let f = d.join(format!("{name}.csv"));
    std::fs::write(&f, format!("{HEAD}\n{}", good_rows(n))).unwrap();
    f
}

#[test]
fn oversized_grids_are_refused_before_any_work() {
    let f = good_file("huge", 200);
    let fs = f.to_str().unwrap();
    // 20000 x 20000 = 4e8 hypotheses at 104 B: 41.6 GB, over an 8 GiB limit; the answer names the need
    // and the largest grid that fits (8 GiB * 0.8 / 104 B = 66 076 419 hypotheses: 8128 x 8128)
    let t0 = std::time::Instant::now();
    let (code, err, _) = mmae_env(&["identify", fs, "--grid", "20000x20000"], &[("MMAE_MEMORY_LIMIT_BYTES", "8589934592")]);
    let secs = t0.elapsed().as_secs_f64();
    assert_eq!(code, 2, "{err}");
    for n in ["grid 20000x20000", "400000000 hypotheses", "38.7 GiB", "8.0 GiB is available", "66076419 hypotheses", "8128x8128"] {
        assert!(err.contains(n), "'{n}' not in {err}");
    }
    // generous bound (a loaded CI machine), the point is "not minutes": nothing was read or allocated
    assert!(secs < 5.0, "took {secs} s");
    // against the machine's real memory: 1e10 hypotheses fit nowhere
    let (code, err, _) = mmae_env(&["identify", fs, "--grid", "100000x100000"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("largest bank that fits"), "{err}");
    // sizes whose product overflows
    let (code, err, _) = mmae_env(&["identify", fs, "--grid", "18446744073709551615x2"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("grid 18446744073709551615x2: the number of hypotheses overflows"), "{err}");
    let (code, err, _) = mmae_env(&["bench", "--n", "10000000000", "--out", "/nonexistent/b"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bench N = 10000000000") && err.contains("largest bank that fits"), "{err}");
    let (code, err, _) = mmae_env(&["bench", "--n", "18446744073709551615"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a positive perfect square"), "{err}");
    let (code, err, _) = mmae_env(&["demo", "--grid-n", "99999", "--out", "/nonexistent/d"], &[("MMAE_MEMORY_LIMIT_BYTES", "1000000000")]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("grid 99999x99999"), "{err}");
    let (code, err, _) = mmae_env(&["simulate", "--out", "/nonexistent/s.csv", "--duration", "1e12"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("scenario field 'duration_s'"), "{err}");
}

#[test]
fn timestamps_in_milliseconds_are_detected_and_time_unit_reads_them() {
    let rows: String = good_rows(200)
        .lines()
        .map(|l| {
            let (t, rest) = l.split_once(',').unwrap();
            format!("{},{rest}\n", t.parse::<f64>().unwrap() * 1000.0)
        })
        .collect();
    let text = format!("{HEAD}\n{rows}");
    expect_error("ms", &text, &[], &["ms.csv: field 't_s'", "median sample interval 10 s is implausible", "--time-unit ms"]);
    let d = support::tmpdir("ms_ok");
    let f = d.join("ms.csv");
    std::fs::write(&f, &text).unwrap();
    let (code, err, out) = mmae_env(&["identify", f.to_str().unwrap(), "--time-unit", "ms", "--json", "--grid", "8x8", "--quiet"], &[]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!((v["data"]["dt_s"].as_f64().unwrap() - 0.01).abs() < 1e-12, "{}", v["data"]);
    // a --dt that disagrees with the file's own interval
    expect_error("dt_mismatch", &format!("{HEAD}\n{}", good_rows(200)), &["--dt", "0.02"], &["field 't_s'", "0.02 s disagrees"]);
    // times in seconds read as microseconds: a 10 ns interval, refused with the unit named
    expect_error(
        "us_on_seconds",
        &format!("{HEAD}\n{}", good_rows(200)),
        &["--time-unit", "us"],
        &["field 't_s'", "under 1e-5 s", "read as us"],
    );
}

/// A sample interval given by option is held to the bounds a `t_s` column is (1 Hz to 100 kHz): an
/// absurd `--rate-hz` or `--dt` is refused naming the option, before any work.
#[test]
fn implausible_rates_by_option_are_refused() {
    let gyro_only = "gx_rad_s,gy_rad_s,gz_rad_s\n0.001,0.002,0.003\n0.002,0.001,0.0\n";
    for (args, needle) in [
        (["--rate-hz", "1e300"], "over 100 kHz"),
        (["--rate-hz", "1e-6"], "under 1 Hz"),
        (["--dt", "1e-9"], "over 100 kHz"),
        (["--dt", "3600"], "under 1 Hz"),
    ] {
        expect_error("rate_by_option", gyro_only, &args, &[args[0], needle]);
    }
}

#[test]
fn readings_beyond_full_scale_are_errors_with_line_and_field() {
    let mut t = String::from("t_s,gx_rad_s,gy_rad_s,gz_rad_s,qw,qx,qy,qz\n");
    for k in 0..60 {
        let v = if k == 40 { "1e300".to_string() } else { format!("{}", 1e-3 * ((k * 7 % 11) as f64 - 5.0)) };
        t += &format!("{},0.001,{v},0.002,1,0,0,0\n", k as f64 * 0.01);
    }
    let d = support::tmpdir("fullscale");
    let f = d.join("fs.csv");
    std::fs::write(&f, &t).unwrap();
    let (code, err, out) = mmae_env(&["attitude", f.to_str().unwrap(), "--json"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("fs.csv:42: field 'gy_rad_s'") && err.contains("beyond the full scale 2000 deg/s"), "{err}");
    assert!(!out.contains("NaN") && !out.contains("null"), "{out}");
    // 3 rad/s (172 deg/s) is beyond a 100 deg/s full scale
    let t = format!("{HEAD}\n{}0.5,3,0,0\n", good_rows(50));
    expect_error("fs100", &t, &["--full-scale", "100"], &["fs100.csv:52", "field 'gx_rad_s'", "full scale 100 deg/s"]);
}

#[test]
fn stuck_channel_is_named_as_such() {
    let rows: String = (0..200).map(|k| format!("{},0.1,{},0.2\n", k as f64 * 0.01, 1e-3 * ((k * 3 % 7) as f64 - 3.0))).collect();
    expect_error("stuck", &format!("{HEAD}\n{rows}"), &[], &["stuck.csv", "x channel has zero variance", "stuck or saturated"]);
}

#[test]
fn comments_quotes_and_separators() {
    // comment lines above the header (and between rows) and quoted header fields are read
    let body = good_rows(200);
    let commented = format!("# logger v2.1, 100 Hz\n# units: rad/s\n{HEAD}\n# start\n{body}");
    let quoted = format!("\"t_s\",\"gx_rad_s\",\"gy_rad_s\",\"gz_rad_s\"\n{body}");
    for (name, text) in [("commented", commented), ("quoted", quoted)] {
        let d = support::tmpdir(name);
        let f = d.join(format!("{name}.csv"));
        std::fs::write(&f, text).unwrap();
        let (code, err, out) = mmae_env(&["identify", f.to_str().unwrap(), "--json", "--grid", "8x8", "--quiet"], &[]);
        assert_eq!(code, 0, "{name}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["data"]["samples"], 200, "{name}");
    }
    // a semicolon- or tab-separated file is named as such, on the header's line
    let semi = format!("# exported\n{}\n{}", HEAD.replace(',', ";"), body.replace(',', ";"));
    expect_error("semi", &semi, &[], &["semi.csv:2", "separated by ';' (semicolon), not by commas"]);
    expect_error("tab", &format!("{}\n", HEAD.replace(',', "\t")), &[], &["tab.csv:1", "separated by a tab"]);
    // an unterminated quote names its line
    let t = format!("{HEAD}\n{}0.5,\"1,2,3\n", good_rows(20));
    expect_error("quote", &t, &[], &["quote.csv:22", "unterminated quote"]);
}

#[test]
fn too_few_samples_says_how_many_the_file_has() {
    let t = format!("{HEAD}\n{}", good_rows(3));
    let d = support::tmpdir("few");
    let f = d.join("few.csv");
    std::fs::write(&f, t).unwrap();
    let (code, err, _) = mmae_env(&["identify", f.to_str().unwrap()], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("few.csv: the file has 3 samples; at least 10 are needed"), "{err}");
    assert!(!err.contains("--w-ref"), "names an option the user never gave: {err}");
}
