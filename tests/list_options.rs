//! Every list option, given with duplicates (proptest: random lists with at least one repeat, in random
//! order): a list that names a set is merged, so the run writes exactly what the run of the list without
//! its repeats writes; a list whose repeats cannot mean a set (the axes of `--model-axes`, the columns of
//! `--columns`, a component of `--model` that may appear once) is refused before any work, naming the
//! option, exit 2 and nothing written.
//!
//! Not here, and why: `simulate --q/--r/--scale/--misalign` and `--theta` are positional lists (the value for
//! axis x, y, z; a model's parameters in its order), where equal values are two different entries, not a
//! repeat; `--model wn+gm+gm` is a model with two Gauss-Markov terms, not a repeat.
mod support;

use proptest::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// A list from `vocab` with at least one repeat: `picks` (indices into `vocab`, at least one) then
/// `again`, one of them once more, spliced in at `at`.
fn with_repeat<'a>(vocab: &[&'a str], picks: &[usize], again: prop::sample::Index, at: prop::sample::Index) -> Vec<&'a str> {
    let mut v: Vec<&str> = picks.iter().map(|&i| vocab[i % vocab.len()]).collect();
    let dup = v[again.index(v.len())];
    v.insert(at.index(v.len() + 1), dup);
    v
}

/// The list without its repeats, each kept where it first appears.
fn first_occurrences<'a>(v: &[&'a str]) -> Vec<&'a str> {
    let mut out: Vec<&str> = Vec::new();
    for x in v {
        if !out.contains(x) {
            out.push(x);
        }
    }
    out
}

/// Every file of a folder, by name, with its bytes.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap())
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect()
}

/// A scratch folder of its own (the tests run in parallel threads of one process, which share its PID).
fn scratch(name: &str) -> support::TmpDir {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    support::tmpdir(&format!("{name}-{}", NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)))
}

/// A 40 s simulated record with truth (the attitude command's input too) in `d`.
fn record(d: &Path) -> String {
    let f = d.join("s.csv");
    let (code, err, _) = support::mmae_env(&["simulate", "--out", f.to_str().unwrap(), "--duration", "40", "--seed", "3"], &[]);
    assert_eq!(code, 0, "{err}");
    f.to_str().unwrap().to_string()
}

/// Runs `args` (with `--out` a fresh folder); returns the exit code, stderr and the folder.
fn run(name: &str, args: &[&str]) -> (i32, String, support::TmpDir) {
    let d = scratch(name);
    let out = d.join("out");
    let mut a: Vec<&str> = args.to_vec();
    a.extend(["--out", out.to_str().unwrap()]);
    let (code, err, _) = support::mmae_env(&a, &[]);
    (code, err, d)
}

/// The merged list's run equals the first-occurrence list's run, file by file, byte by byte (`skip`: files
/// whose bytes carry a time measurement, compared by name only).
fn assert_merged(args: impl Fn(&str) -> Vec<String>, list: &[&str], skip: &[&str]) {
    let given = list.join(",");
    let merged = first_occurrences(list).join(",");
    let a = args(&given);
    let b = args(&merged);
    let (code, err, d1) = run("list-given", &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{given}: {err}");
    let (code, err2, d2) = run("list-merged", &b.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{merged}: {err2}");
    let (f1, f2) = (files(&d1.join("out")), files(&d2.join("out")));
    assert_eq!(f1.keys().collect::<Vec<_>>(), f2.keys().collect::<Vec<_>>(), "{given} against {merged}");
    for (name, bytes) in &f1 {
        if !skip.iter().any(|s| name.ends_with(s)) {
            assert!(bytes == &f2[name], "{name} differs between '{given}' and '{merged}'");
        }
    }
}

/// The run is refused before any work: exit 2, the option named with the word `twice` or `at most once`,
/// and the output folder never made.
fn assert_refused(args: &[&str], option: &str) {
    let (code, err, d) = run("list-refused", args);
    assert_eq!(code, 2, "{args:?}: {err}");
    assert!(err.contains(option) || err.contains("at most once"), "{args:?}: {err}");
    assert!(err.contains("twice") || err.contains("at most once"), "{args:?}: {err}");
    assert!(!d.join("out").exists(), "{args:?} wrote its output folder before refusing: {err}");
}

const EXPORTS: [&str; 6] = ["kalibr", "openvins", "vins", "orbslam3", "px4", "ardupilot"];

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, failure_persistence: None, ..ProptestConfig::default() })]

    /// `identify --export` and `allan --export`: every format once, in its first place.
    #[test]
    fn export_lists_are_merged(picks in prop::collection::vec(0usize..6, 1..5), again: prop::sample::Index, at: prop::sample::Index, allan: bool) {
        let list = with_repeat(&EXPORTS, &picks, again, at);
        let cmd = if allan { "allan" } else { "identify" };
        let d = scratch("list-record");
        let f = record(&d);
        // summary.json and report.html carry the run's timings; the exports, tables and figures do not
        assert_merged(|l| vec![cmd.into(), f.clone(), "--export".into(), l.into(), "--quiet".into()], &list, &["summary.json", "report.html"]);
    }

    /// `bench --n` and `--backends`: one row per distinct bank size and engine.
    #[test]
    fn bench_lists_are_merged(n in prop::collection::vec(0usize..3, 1..3), b in prop::collection::vec(0usize..2, 1..3), again: prop::sample::Index, at: prop::sample::Index, which: bool) {
        let sizes = ["16", "49", "100"];
        let engines = ["reference", "cpu"];
        let (n_list, b_list) = if which {
            (with_repeat(&sizes, &n, again, at), b.iter().map(|&i| engines[i]).collect::<Vec<_>>())
        } else {
            (n.iter().map(|&i| sizes[i]).collect::<Vec<_>>(), with_repeat(&engines, &b, again, at))
        };
        let (nl, bl) = (n_list.join(","), b_list.join(","));
        let (code, err, d) = run("bench-list", &["bench", "--n", &nl, "--backends", &bl, "--mode", "batch", "--budget", "0.01", "--quiet"]);
        prop_assert_eq!(code, 0, "{}", err);
        let csv = std::fs::read_to_string(d.join("out/bench.csv")).unwrap();
        prop_assert!(csv.starts_with("backend,n,"), "{}", csv);
        let mut got: Vec<(String, String)> = csv.lines().skip(1).map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].to_string(), f[1].to_string())
        }).collect();
        let mut want: Vec<(String, String)> = first_occurrences(&b_list)
            .iter()
            .flat_map(|b| first_occurrences(&n_list).into_iter().map(move |n| (b.to_string(), n.to_string())))
            .collect();
        got.sort();
        want.sort();
        prop_assert_eq!(got, want, "--n {} --backends {}:\n{}", nl, bl, csv);
    }

    /// `attitude --att-star-sigmas`: each sigma a filter of the bank once.
    #[test]
    fn star_sigma_lists_are_merged(picks in prop::collection::vec(0usize..3, 1..4), again: prop::sample::Index, at: prop::sample::Index) {
        let sigmas = ["5e-4", "1e-3", "2e-3"];
        let list = with_repeat(&sigmas, &picks, again, at);
        let d = scratch("list-record");
        let f = record(&d);
        assert_merged(
            |l| vec!["attitude".into(), f.clone(), "--att-star-sigmas".into(), l.into(), "--quiet".into()],
            &list,
            &["summary.json", "report.html"],
        );
    }

    /// `--model-axes` and `--columns` name each axis or column once; `--model` each of rw, osc, ma, qn once.
    #[test]
    fn lists_that_are_not_sets_are_refused(picks in prop::collection::vec(0usize..3, 1..3), again: prop::sample::Index, at: prop::sample::Index, which in 0usize..3) {
        let d = scratch("list-record");
        let f = record(&d);
        match which {
            0 => {
                let axes = with_repeat(&["x", "y", "z"], &picks, again, at).join(",");
                assert_refused(&["identify", &f, "--model", "wn+gm", "--model-axes", &axes, "--quiet"], "--model-axes");
            }
            1 => {
                let cols = with_repeat(&["gx_rad_s", "gy_rad_s", "gz_rad_s"], &picks, again, at);
                let cols: Vec<&str> = cols.into_iter().chain(["gx_rad_s", "gy_rad_s", "gz_rad_s"]).take(3).collect();
                let mut t = vec!["t_s"];
                t.extend(cols);
                assert_refused(&["identify", &f, "--columns", &t.join(","), "--quiet"], "--columns");
            }
            _ => {
                let once = ["rw", "osc", "ma"];
                let terms = with_repeat(&once, &picks, again, at);
                let model = format!("wn+{}", terms.join("+"));
                assert_refused(&["identify", &f, "--model", &model, "--quiet"], "--model");
            }
        }
    }
}
