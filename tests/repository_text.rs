//! The repository speaks of the design and the numbers as they are: no "session N", "issue N" or commit
//! hash, and none of a lab notebook's phrases ([`NOTEBOOK`]: what a run, a build or a task once did), in
//! any tracked text file (code, tests, shaders, scripts, CI, README, ARCHITECTURE,
//! BENCHMARKS, docs, the engine crate, the Python package; the history is git log's). Data files
//! (`.csv`, `.txt` outputs, images, logs and bags, `Cargo.lock`) are not read. Skipped, with a printed
//! reason, outside a git checkout.
mod support;
use std::collections::HashSet;
use std::process::Command;

/// Tracked files under the code folders, or None outside a git checkout.
fn tracked() -> Option<Vec<std::path::PathBuf>> {
    let root = env!("CARGO_MANIFEST_DIR");
    let o = Command::new("git").args(["ls-files"]).current_dir(root).output().ok()?;
    if !o.status.success() {
        return None;
    }
    const DATA: &[&str] = &[".csv", ".txt", ".png", ".gz", ".lock", ".ulg", ".bag", ".db3", ".mcap"];
    Some(
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| !DATA.iter().any(|e| l.ends_with(e)))
            .map(|l| std::path::Path::new(root).join(l))
            .collect(),
    )
}

/// What dates a line: "session" or "issue" followed by a number (any case), or one of `hashes` (the
/// repository's commits, their first 7 characters) as the start of a word.
fn dated(line: &str, hashes: &HashSet<String>) -> Option<String> {
    let lower = line.to_lowercase();
    if let Some(p) = NOTEBOOK.iter().find(|p| lower.contains(&p.concat())) {
        return Some(format!("'{}'", p.concat()));
    }
    let words: Vec<&str> = lower.split(|c: char| !c.is_ascii_alphanumeric()).filter(|w| !w.is_empty()).collect();
    for w in words.windows(2) {
        if matches!(w[0], "session" | "sessions" | "issue" | "issues") && w[1].chars().all(|c| c.is_ascii_digit()) {
            return Some(format!("'{} {}'", w[0], w[1]));
        }
    }
    words.iter().find(|w| w.len() >= 7 && w.len() <= 40 && w.is_char_boundary(7) && hashes.contains(&w[..7])).map(|w| format!("commit {w}"))
}

/// A lab notebook's phrases, each split in two so that this file holds none of them whole.
const NOTEBOOK: &[[&str; 2]] =
    &[["this ses", "sion"], ["this st", "op"], ["last st", "op"], ["earlier bu", "ild"], ["the iss", "ue's"], ["lent to this ta", "sk"]];

fn commits() -> HashSet<String> {
    Command::new("git")
        .args(["rev-list", "--all"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).lines().filter(|h| h.len() >= 7).map(|h| h[..7].to_string()).collect())
        .unwrap_or_default()
}

#[test]
fn no_session_issue_or_commit_in_the_repository() {
    let Some(files) = tracked() else {
        support::skipped("no_session_issue_or_commit_in_the_repository", "not a git checkout (git ls-files failed)");
        return;
    };
    assert!(files.len() > 50, "only {} tracked files found", files.len());
    assert!(files.iter().any(|f| f.ends_with("ARCHITECTURE.md")), "the documents are not read");
    let hashes = commits();
    assert!(!hashes.is_empty(), "git rev-list --all gave no commits");
    let mut found = Vec::new();
    for f in &files {
        let Ok(text) = std::fs::read_to_string(f) else { continue };
        for (i, line) in text.lines().enumerate() {
            if let Some(what) = dated(line, &hashes) {
                found.push(format!("{}:{}: {what}", f.display(), i + 1));
            }
        }
    }
    assert!(found.is_empty(), "{} dated lines:\n{}", found.len(), found.join("\n"));
}

/// The check catches what it is for (a dated comment, this repository's HEAD as a word) and passes plain
/// text and numbers.
#[test]
fn the_dating_check_can_fail() {
    let hashes = commits();
    let Some(head) = hashes.iter().next().cloned() else {
        support::skipped("the_dating_check_can_fail", "not a git checkout");
        return;
    };
    // the dated phrases are put together here, so that this file itself holds none and is read like any other
    let (session, issue) = (["Sess", "ion"].concat(), ["iss", "ue"].concat());
    assert!(dated(&format!("// fixed in {session} {}, see below", 12), &hashes).is_some());
    assert!(dated(&format!("({issue} {}, in progress)", 9), &hashes).is_some());
    assert!(dated(&format!("measured at `{head}`"), &hashes).is_some());
    assert!(dated(&format!("measured in {} {session}", "this"), &hashes).is_some());
    assert!(dated(&format!("(an {} build: 998 s)", "earlier"), &hashes).is_some());
    assert!(dated("the issue is 9 ms of lag; session length 180", &hashes).is_none());
    assert!(dated("const LN_2PI: f32 = 1.8378770664093453;", &hashes).is_none());
}

/// Files are split by what they hold before they grow past 800 lines: no tracked Rust file is longer.
#[test]
fn no_rust_file_over_800_lines() {
    let Some(files) = tracked() else {
        support::skipped("no_rust_file_over_800_lines", "not a git checkout (git ls-files failed)");
        return;
    };
    let long: Vec<String> = files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "rs"))
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).ok()?.lines().count();
            (n > 800).then(|| format!("{} ({n} lines)", f.display()))
        })
        .collect();
    assert!(files.iter().filter(|f| f.extension().is_some_and(|e| e == "rs")).count() > 100, "the Rust files were not found");
    assert!(long.is_empty(), "over 800 lines: {}", long.join(", "));
}
