//! Bad input: a clear error naming the file, line and field, exit code 2, and no panic.
mod support;
use std::process::Command;

fn mmae(args: &[&str]) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_mmae")).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    (o.status.code().unwrap_or(-1), err)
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
    expect_error("gap", &format!("{HEAD}\n{rows}"), &[], &["gap.csv:52", "field 't_s'", "gap"]);
}

#[test]
fn empty_file_and_too_few_rows() {
    expect_error("empty", "", &[], &["empty.csv", "empty"]);
    expect_error("onerow", &format!("{HEAD}\n0,0,0,0\n"), &[], &["onerow.csv", "at least 2"]);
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
