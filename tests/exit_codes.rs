//! The exit-code rule of docs/reference.md's table, one case per failure class: 0 success, 2 bad input or usage,
//! 1 any other failure (GPU, file system, a non-finite result), 130 interrupted (tests/outputs.rs).
mod support;

fn code(args: &[&str], env: &[(&str, &str)]) -> (i32, String) {
    let (c, err, _) = support::mmae_env(args, env);
    (c, err)
}

/// (what, arguments, environment, expected exit code, expected words in the error).
type Case<'a> = (&'a str, Vec<&'a str>, &'a [(&'a str, &'a str)], i32, &'a str);

#[test]
fn each_failure_class_has_its_exit_code() {
    let d = support::tmpdir("codes");
    let f = d.join("s.csv");
    let fs = f.to_str().unwrap();
    assert_eq!(code(&["simulate", "--out", fs, "--duration", "30", "--profile", "static"], &[]).0, 0);
    let no_gpu = [("WGPU_BACKEND", "metal")];
    let o1 = d.join("o1");
    let cases: Vec<Case> = vec![
        ("usage: unknown option value", vec!["identify", fs, "--w-ref", "sideways"], &[], 2, "invalid value 'sideways'"),
        ("usage: bad number", vec!["identify", fs, "--dt=-1"], &[], 2, "--dt: -1 must be a positive finite number"),
        ("input: missing file", vec!["identify", "/nonexistent/x.csv"], &[], 2, "/nonexistent/x.csv: cannot open"),
        ("usage: a model of white noise alone", vec!["identify", fs, "--model", "wn"], &[], 2, "no component beside the white noise"),
        ("usage: --segments without --model", vec!["identify", fs, "--segments", "4"], &[], 2, "--segments: applies to --model only"),
        (
            "input: a composite grid too large",
            vec!["identify", fs, "--model", "wn+gm", "--model-points", "100000", "--segments", "0"],
            &[],
            2,
            "wn+gm grid 100000^3 (--model-points)",
        ),
        ("usage: one segment", vec!["identify", fs, "--model", "wn+rw", "--segments", "1"], &[], 2, "1 segment is the whole record"),
        (
            "usage: segments too short",
            vec!["identify", fs, "--model", "wn+rw", "--model-axes", "y", "--segments", "4"],
            &[],
            2,
            "--segments: axis y: segment 1 of 4 holds 750 valid readings",
        ),
        ("input: output exists", vec!["simulate", "--out", fs], &[], 2, "exists; pass --force"),
        ("input: grid too large", vec!["identify", fs, "--grid", "100000x100000"], &[], 2, "largest bank that fits"),
        ("failure: no GPU (identify)", vec!["identify", fs, "--backend", "gpu", "--quiet"], &no_gpu, 1, "no GPU adapter"),
        (
            "failure: no GPU (demo)",
            vec!["demo", "--backend", "gpu", "--out", o1.to_str().unwrap(), "--quiet"],
            &no_gpu,
            1,
            "no GPU adapter",
        ),
        ("failure: cannot create the output", vec!["simulate", "--out", "/proc/mmae-cannot-write.csv"], &[], 1, "cannot create"),
    ];
    for (what, args, env, want, needle) in cases {
        let (c, err) = code(&args, env);
        assert_eq!(c, want, "{what}: {err}");
        assert!(err.contains(needle), "{what}: '{needle}' not in {err}");
    }
}

/// A non-finite result is an error of the stage that made it, exit 1 (no input reaches one any more, so
/// the rule is checked on the library's error directly).
#[test]
fn non_finite_results_are_failures_naming_the_stage() {
    let e: mmae::Error =
        mmae::pipeline::error::ensure_finite("attitude EKF", &[("RMS error", 1.0), ("mean error", f64::NAN)]).unwrap_err().into();
    assert_eq!(e.exit_code(), 1);
    assert_eq!(e.to_string(), "attitude EKF: mean error is not finite (NaN); nothing was written");
    assert!(mmae::pipeline::error::ensure_finite("bank", &[("E[Q]", 1e-8)]).is_ok());
}
