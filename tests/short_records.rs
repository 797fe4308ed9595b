//! Short records through every file command: each length either gives a result with no NaN or infinity
//! anywhere in what is printed or written, or a usage error (exit 2) that says why; never a panic, never
//! exit 1. Lengths: every one from 2 to 100 readings, then 16 per decade up to 1000 (the commands' own
//! thresholds, such as the segment test's 1000 readings a segment and the ML fit's minimum, fall among
//! them); `identify --model` at a few lengths, since each run fits its models.
mod support;
use std::path::Path;

/// The lengths tried: 2..=100, then 115, 133, ... 1000 (16 per decade).
fn lengths() -> Vec<usize> {
    let mut n: Vec<usize> = (2..=100).collect();
    let mut x = 100.0f64;
    while x < 999.0 {
        x *= 10f64.powf(1.0 / 16.0);
        n.push((x.round() as usize).min(1000));
    }
    n.dedup();
    n
}

/// Whether `text` holds a non-finite number as the tool would print it ("NaN", "inf", "-inf").
fn non_finite(text: &str) -> Option<String> {
    text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-' || c == '.'))
        .find(|w| {
            let w = w.trim_start_matches(['-', '+']).to_ascii_lowercase();
            w == "nan" || w == "inf" || w == "infinity"
        })
        .map(str::to_string)
}

/// `text` without the figures embedded in an HTML report (base64 PNG data, whose letters can spell "Inf").
fn without_embedded_images(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(";base64,") {
        out += &rest[..i];
        rest = &rest[i..];
        rest = &rest[rest.find('"').unwrap_or(rest.len())..];
    }
    out + rest
}

/// The first `n` readings of `text` (a header line, then one reading a line).
fn head(text: &str, n: usize) -> String {
    text.lines().take(n + 1).map(|l| format!("{l}\n")).collect()
}

/// Runs `args` and checks the outcome: exit 0 with finite table and files in `out`, or exit 2 with an
/// `error:` line.
fn check(args: &[&str], out: &Path, what: &str) {
    let (code, err, stdout) = support::mmae_env(args, &[("MMAE_MEMORY_LIMIT_BYTES", "4000000000")]);
    match code {
        0 => {
            if let Some(w) = non_finite(&stdout) {
                panic!("{what}: '{w}' printed:\n{stdout}");
            }
            for e in std::fs::read_dir(out).into_iter().flatten().flatten() {
                let p = e.path();
                if matches!(p.extension().and_then(|x| x.to_str()), Some("json" | "csv" | "html" | "yaml" | "params" | "param")) {
                    let text = without_embedded_images(&std::fs::read_to_string(&p).unwrap());
                    if let Some(w) = non_finite(&text) {
                        panic!("{what}: '{w}' in {}", p.display());
                    }
                }
            }
        }
        2 => assert!(err.contains("error:"), "{what}: exit 2 without an error line: {err}"),
        c => panic!("{what}: exit {c}: {err}"),
    }
}

#[test]
fn short_records_give_a_finite_result_or_a_clear_refusal() {
    let d = support::tmpdir("short");
    let full = d.join("full.csv");
    let (code, err, _) = support::mmae_env(&["simulate", "--out", full.to_str().unwrap(), "--duration", "10", "--dt", "0.01"], &[]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&full).unwrap();
    assert!(text.lines().count() > 1000, "the simulated record holds 1000 readings");
    let (mut ran, mut refused) = (0, 0);
    for n in lengths() {
        let f = d.join(format!("n{n}.csv"));
        std::fs::write(&f, head(&text, n)).unwrap();
        let fs = f.to_str().unwrap();
        let mut runs: Vec<(String, Vec<String>)> = vec![
            ("identify".into(), vec!["identify".into(), fs.into(), "--backend".into(), "cpu".into()]),
            ("allan".into(), vec!["allan".into(), fs.into(), "--export".into(), "kalibr".into()]),
            ("attitude".into(), vec!["attitude".into(), fs.into(), "--att-grid".into(), "3x3".into(), "--backend".into(), "cpu".into()]),
        ];
        if [2, 10, 150, 600, 1000].contains(&n) {
            runs.push((
                "identify --model".into(),
                vec!["identify".into(), fs.into(), "--model".into(), "wn+gm".into(), "--model-axes".into(), "z".into()],
            ));
        }
        for (name, mut args) in runs {
            let out = d.join(format!("out-{n}-{}", name.replace(' ', "")));
            args.extend(["--out".into(), out.to_str().unwrap().into(), "--quiet".into()]);
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            check(&args, &out, &format!("{name} on {n} readings"));
            if out.join("summary.json").exists() {
                ran += 1;
            } else {
                refused += 1;
            }
        }
    }
    println!("short records: {ran} runs gave a result, {refused} were refused");
    // the check is not vacuous: the longer records run, the shortest are refused
    assert!(ran >= 20 && refused >= 20, "ran {ran}, refused {refused}");
}

/// The scanner finds what it must.
#[test]
fn non_finite_words_are_found() {
    assert_eq!(non_finite("R 1.0e-5 +- NaN"), Some("NaN".into()));
    assert_eq!(non_finite("{\"x\": -inf}"), Some("-inf".into()));
    assert_eq!(non_finite("information, infinite grids, 1e-5"), None);
    assert_eq!(non_finite(&without_embedded_images("<img src=\"data:image/png;base64,ab+Inf/cd\"> 2.0")), None);
}
