//! `mmae fleet` end to end: a folder of simulated units with one planted outlier and a corrupt file, the
//! per-recording numbers against single `identify` runs, resuming after a kill, a second run at once
//! refused, the shared recordings.
mod support;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn mmae() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mmae"))
}

fn run(args: &[&str]) -> std::process::Output {
    mmae().args(args).output().unwrap()
}

fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "exit {:?}\n{}", o.status.code(), String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The fields of one CSV line (RFC 4180 quoting).
fn fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) = (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// fleet.csv as one map of column to field per row.
fn table(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head = fields(lines.next().unwrap());
    lines.map(|l| head.iter().cloned().zip(fields(l)).collect()).collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

/// The fleet's rows of `file` against `identify`'s summary.json of the same file with the same options:
/// every number equal to 1e-12 relative (N and K recomputed here from the summary's Q, R and dt).
fn rows_match_identify(rows: &[std::collections::HashMap<String, String>], file: &str, summary: &Value) {
    let mine: Vec<_> = rows.iter().filter(|r| r["file"] == file).collect();
    assert_eq!(mine.len(), 3, "{file}: one row per axis");
    let dt = summary["data"]["dt_s"].as_f64().unwrap();
    for (ax, r) in mine.iter().enumerate() {
        let bank = &summary["identification"]["axes"][ax];
        let coef = &summary["allan"]["axes"][ax]["coefficients"];
        let (q, rr) = (bank["q_hat"].as_f64().unwrap(), bank["r_hat"].as_f64().unwrap());
        let want = [
            ("q_rad2_s2", Some(q)),
            ("q_std", bank["q_std"].as_f64()),
            ("r_rad2_s2", Some(rr)),
            ("r_std", bank["r_std"].as_f64()),
            ("n_rad_s_sqrt_hz", Some((rr * dt).sqrt())),
            ("k_rad_s2_sqrt_hz", Some((q / dt).sqrt())),
            ("allan_n_rad_s_sqrt_hz", coef["n_rad_sqrt_s"]["value"].as_f64()),
            ("allan_n_lo", coef["n_rad_sqrt_s"]["lo"].as_f64()),
            ("allan_b_rad_s", coef["b_rad_s"]["value"].as_f64()),
            ("allan_k_rad_s2_sqrt_hz", coef["k_rad_s_sqrt_s"]["value"].as_f64()),
            ("ljung_box_p", summary["allan"]["axes"][ax]["fit"]["ljung_box"]["p_value"].as_f64()),
            ("dt_s", Some(dt)),
        ];
        for (col, v) in want {
            match v {
                Some(v) => {
                    let got: f64 = r[col].parse().unwrap_or_else(|_| panic!("{file} {col}: '{}'", r[col]));
                    assert!(close(got, v), "{file} axis {ax} {col}: fleet {got:e}, identify {v:e}");
                }
                None => assert_eq!(r[col], "", "{file} axis {ax} {col}: identify has none"),
            }
        }
        assert_eq!(r["readings"], summary["data"]["samples"].to_string());
    }
}

/// A batch of seven simulated units of 3e4 readings (Q 1e-9, R 1e-4 per axis; seeds 1-7), unit 4 with
/// three times the white noise (R 9e-4), and a file that is not a gyro record.
fn batch(d: &Path) -> PathBuf {
    let units = d.join("batch");
    std::fs::create_dir_all(&units).unwrap();
    for i in 1..=7 {
        let f = units.join(format!("unit{i}.csv"));
        let r = if i == 4 { "9e-4" } else { "1e-4" };
        let seed = i.to_string();
        ok(&run(&[
            "simulate",
            "--out",
            f.to_str().unwrap(),
            "--duration",
            "300",
            "--profile",
            "static",
            "--q",
            "1e-9",
            "--r",
            r,
            "--seed",
            &seed,
            "--quiet",
        ]));
    }
    std::fs::write(units.join("broken.csv"), "t_s,gx,gy,gz\n0,0.1,0.2\n").unwrap();
    units
}

#[test]
fn a_batch_marks_its_planted_unit_keeps_a_corrupt_file_as_a_row_and_equals_identify() {
    let d = support::tmpdir("fleet-batch");
    let units = batch(&d);
    let out = d.join("out");
    let stderr = ok(&run(&["fleet", units.to_str().unwrap(), "--out", out.to_str().unwrap()]));
    assert!(stderr.contains("fleet: done, 8 / 8"), "one progress line over the fleet: {stderr}");
    for f in ["fleet.csv", "fleet.json", "summary.json", "report.html", "fleet_n_k.png", "fleet_allan.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let rows = table(&out.join("fleet.csv"));
    assert_eq!(rows.len(), 7 * 3 + 1, "three rows per unit, one for the corrupt file");
    let broken = rows.iter().find(|r| r["file"].ends_with("broken.csv")).unwrap();
    assert!(broken["error"].contains("broken.csv:2") && broken["error"].contains("fields"), "{}", broken["error"]);
    // the planted unit and only it
    let marked: std::collections::BTreeSet<&str> = rows.iter().filter(|r| r["outlier"] == "true").map(|r| r["file"].as_str()).collect();
    assert_eq!(marked.len(), 1, "{marked:?}");
    assert!(marked.iter().next().unwrap().ends_with("unit4.csv"));
    let planted = rows.iter().filter(|r| r["file"].ends_with("unit4.csv"));
    for r in planted {
        let z: f64 = r["n_z"].parse().unwrap();
        assert!(z > 20.0, "N three times the batch's is far outside it (z {z})");
    }
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["batch"]["outliers"].as_array().unwrap().len(), 1);
    assert_eq!(summary["failed"].as_array().unwrap().len(), 1);
    // each unit's own summary.json beside, and single identify runs of two units giving the same numbers
    for i in [1, 4] {
        let f = units.join(format!("unit{i}.csv"));
        let single = d.join(format!("single{i}"));
        ok(&run(&["identify", f.to_str().unwrap(), "--out", single.to_str().unwrap(), "--quiet"]));
        let s: Value = serde_json::from_str(&std::fs::read_to_string(single.join("summary.json")).unwrap()).unwrap();
        rows_match_identify(&rows, f.to_str().unwrap(), &s);
    }
    let stored = std::fs::read_dir(out.join("units")).unwrap().count();
    assert_eq!(stored, 8);
    let o = run(&["identify", units.join("broken.csv").to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains(&broken["error"]), "the row holds identify's own message");
}

/// The done marks of a fleet's folder: unit id -> modification time of its unit.json.
fn marks(out: &Path) -> std::collections::BTreeMap<String, std::time::SystemTime> {
    std::fs::read_dir(out.join("units"))
        .map(|d| {
            d.flatten()
                .filter_map(|e| {
                    let m = std::fs::metadata(e.path().join("unit.json")).ok()?;
                    Some((e.file_name().to_string_lossy().into_owned(), m.modified().ok()?))
                })
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_killed_fleet_resumes_without_redoing_and_ends_as_an_uninterrupted_one() {
    let d = support::tmpdir("fleet-resume");
    let units = batch(&d);
    let (out, clean) = (d.join("out"), d.join("clean"));
    let args = |o: &Path| {
        vec!["fleet".to_string(), units.display().to_string(), "--out".into(), o.display().to_string(), "--jobs".into(), "1".into()]
    };
    // killed (SIGKILL: no handler runs, as in a crash) once two recordings are done
    let mut child = mmae().args(args(&out)).stderr(std::process::Stdio::null()).spawn().unwrap();
    let t0 = std::time::Instant::now();
    while marks(&out).len() < 2 {
        assert!(t0.elapsed().as_secs() < 120, "no recording done in 2 minutes");
        assert!(child.try_wait().unwrap().is_none(), "the fleet ended before it could be killed");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = marks(&out);
    assert!(before.len() >= 2 && before.len() < 8, "{} done when killed", before.len());
    assert!(!out.join("fleet.csv").exists() || table(&out.join("fleet.csv")).iter().all(|r| r.len() == 29), "no half-written row");
    let stderr = ok(&mmae().args(args(&out)).output().unwrap());
    assert!(stderr.contains(&format!("fleet: {} of 8 recordings done already", before.len())), "{stderr}");
    let after = marks(&out);
    for (id, t) in &before {
        assert_eq!(after[id], *t, "{id} was done again");
    }
    assert_eq!(after.len(), 8);
    let leftovers: Vec<_> = walk(&out).into_iter().filter(|p| p.file_name().unwrap().to_string_lossy().starts_with(".mmae-tmp-")).collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // the resumed run's fleet.csv is the uninterrupted run's, byte for byte
    ok(&mmae().args(args(&clean)).output().unwrap());
    let text = |o: &Path| std::fs::read_to_string(o.join("fleet.csv")).unwrap();
    assert_eq!(text(&out), text(&clean));
    // a third run does nothing; other options are refused; --force does every recording again
    let stderr = ok(&mmae().args(args(&out)).output().unwrap());
    assert!(stderr.contains("8 of 8 recordings done already"), "{stderr}");
    assert_eq!(marks(&out), after);
    // the killed run's lock went with it (the reruns above took it); one held is refused, nothing touched
    let held = mmae::pipeline::fleet::lock::take(&out).unwrap();
    let csv = std::fs::read(out.join("fleet.csv")).unwrap();
    let o = mmae().args(args(&out)).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("in use by another fleet run") && err.contains(&format!("process {}", std::process::id())), "{err}");
    assert_eq!(std::fs::read(out.join("fleet.csv")).unwrap(), csv);
    assert_eq!(marks(&out), after);
    drop(held);
    let mut other = args(&out);
    other.extend(["--grid".into(), "16x16".into()]);
    let o = mmae().args(&other).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("other options"), "{}", String::from_utf8_lossy(&o.stderr));
    // a changed file is done again, the others not
    filetime_bump(&units.join("unit2.csv"));
    let stderr = ok(&mmae().args(args(&out)).output().unwrap());
    assert!(stderr.contains("7 of 8 recordings done already"), "{stderr}");
}

/// Moves a file's modification time a second on (the file rewritten as it was: a new time, the same data).
fn filetime_bump(f: &Path) {
    let t = std::fs::metadata(f).unwrap().modified().unwrap() + std::time::Duration::from_secs(1);
    std::fs::File::options().write(true).open(f).unwrap().set_modified(t).unwrap();
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(d).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else {
            v.push(p);
        }
    }
    v
}

/// The shared recordings (the ADIS16405 record, its ROS 1 and ROS 2 bags, the PX4 log) as one fleet: each
/// recording's numbers equal to its single `identify` run's; the PX4 log's dropout accepted by --max-gap,
/// given to every recording (20 median intervals).
#[test]
fn the_shared_recordings_as_a_fleet_equal_single_identify_runs() {
    let (Some(adis), Some(ros), Some(px4)) =
        (support::shared_data("adis16405"), support::shared_data("ros"), support::shared_data("px4/px4_sample_flight.ulg"))
    else {
        return;
    };
    let d = support::tmpdir("fleet-shared");
    let out = d.join("out");
    let px4s = px4.display().to_string();
    ok(&run(&[
        "fleet",
        adis.to_str().unwrap(),
        ros.to_str().unwrap(),
        &px4s,
        "--max-gap",
        "20",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]));
    let rows = table(&out.join("fleet.csv"));
    let files: std::collections::BTreeSet<&str> = rows.iter().map(|r| r["file"].as_str()).collect();
    assert_eq!(files.len(), 5, "the CSV, the ROS 1 bag, two ROS 2 bags, the ULog: {files:?}");
    assert!(rows.iter().all(|r| r["error"].is_empty()), "{:?}", rows.iter().map(|r| &r["error"]).collect::<Vec<_>>());
    for (i, file) in files.into_iter().enumerate() {
        let single = d.join(format!("single-{i}"));
        ok(&run(&["identify", file, "--max-gap", "20", "--out", single.to_str().unwrap(), "--quiet"]));
        let s: Value = serde_json::from_str(&std::fs::read_to_string(single.join("summary.json")).unwrap()).unwrap();
        rows_match_identify(&rows, file, &s);
        let topic = s["data"]["topic"].as_str().unwrap_or("");
        assert!(rows.iter().filter(|r| r["file"] == file).all(|r| r["topic"] == topic));
    }
}
