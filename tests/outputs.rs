//! Outputs: checked before the work, folders made only when something is written, every file whole or
//! absent (a full disk, an interrupt), nothing a user wrote overwritten.
mod support;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::Command;

fn mmae() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mmae"))
}

fn simulate(path: &Path, seconds: &str) {
    let o = mmae().args(["simulate", "--out", path.to_str().unwrap(), "--duration", seconds, "--profile", "static"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Names in `dir` (empty when it does not exist).
fn names(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir).map(|d| d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect()).unwrap_or_default()
}

#[test]
fn failed_runs_leave_no_output_folder() {
    let d = support::tmpdir("nofolder");
    let out = d.join("o");
    let o = mmae().args(["identify", "/nonexistent/x.csv", "--out", out.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists(), "a run that failed on its input left {}", out.display());
    // failing on the data (too few rows), after the file was read
    let f = d.join("few.csv");
    std::fs::write(&f, "t_s,gx,gy,gz\n0,1,2,3\n0.01,1,2,4\n").unwrap();
    let o = mmae().args(["identify", f.to_str().unwrap(), "--out", out.to_str().unwrap()]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.exists());
}

#[test]
fn a_folder_holding_our_file_names_is_refused_before_computing() {
    let d = support::tmpdir("refuse");
    let f = d.join("s.csv");
    simulate(&f, "60");
    let out = d.join("o");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("fig4_q_estimate.png"), "my own figure").unwrap();
    // not --quiet: the backend's line would show that the bank was built
    let o = mmae().args(["identify", f.to_str().unwrap(), "--out", out.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("fig4_q_estimate.png exists; pass --force"), "{err}");
    // refused before the bank ran: no progress of the fit or the bank, no other file written
    assert!(!err.contains("backend auto"), "the bank was built before the refusal: {err}");
    assert_eq!(names(&out), vec!["fig4_q_estimate.png".to_string()]);
    assert_eq!(std::fs::read_to_string(out.join("fig4_q_estimate.png")).unwrap(), "my own figure");
    // with --force the run replaces it
    let o = mmae().args(["identify", f.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet", "--force"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(out.join("fig4_q_estimate.png")).unwrap().starts_with(b"\x89PNG"));
}

/// A write that fails part-way (here the file-size limit RLIMIT_FSIZE, which makes write() fail with
/// EFBIG exactly as a full disk fails it with ENOSPC) leaves neither the file nor a temporary file.
fn with_file_size_limit(c: &mut Command, bytes: u64) {
    unsafe {
        c.pre_exec(move || {
            // ignored signals stay ignored across exec: write() then returns EFBIG instead of killing us
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit { rlim_cur: bytes, rlim_max: bytes };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

#[test]
fn a_full_disk_leaves_no_partial_file() {
    let d = support::tmpdir("full");
    let f = d.join("s.csv");
    let mut c = mmae();
    c.args(["simulate", "--out", f.to_str().unwrap(), "--duration", "600"]);
    with_file_size_limit(&mut c, 1 << 20);
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write") && err.contains("s.csv"), "{err}");
    assert!(names(&d).is_empty(), "left behind: {:?}", names(&d));
    // the demo's folder: the small files fit, the figures do not; every file present is whole
    let out = d.join("demo");
    let mut c = mmae();
    c.args(["demo", "--out", out.to_str().unwrap(), "--quiet"]);
    with_file_size_limit(&mut c, 20_000);
    let o = c.output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    for n in names(&out) {
        assert!(!n.starts_with(".mmae-tmp"), "temporary file left: {n}");
        let bytes = std::fs::read(out.join(&n)).unwrap();
        assert!(!bytes.is_empty(), "{n} is empty");
        if n.ends_with(".png") {
            assert!(bytes.starts_with(b"\x89PNG") && bytes.ends_with(&[0xae, 0x42, 0x60, 0x82]), "{n} is not a whole PNG");
        }
    }
    assert!(!out.join("summary.json").exists(), "summary.json written for a failed run");
}

#[test]
fn ctrl_c_removes_the_partial_file_and_exits_130() {
    let d = support::tmpdir("int");
    let f = d.join("big.csv");
    // 2e6 samples, about 300 MB of CSV: seconds of writing, time enough to interrupt
    let mut child = mmae().args(["simulate", "--out", f.to_str().unwrap(), "--duration", "20000"]).spawn().unwrap();
    let t0 = std::time::Instant::now();
    let mut seen = false;
    while t0.elapsed().as_secs() < 120 {
        if names(&d).iter().any(|n| n.starts_with(".mmae-tmp")) {
            seen = true;
            break;
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(seen, "no temporary file appeared");
    // the temporary file exists while the write runs: the signal lands inside it
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert!(names(&d).is_empty(), "left behind: {:?}", names(&d));
}

/// Every command, every unwritable output location (a read-only file system, a path under a regular file,
/// /proc itself): refused before any work (no backend line, no progress), with the path in the message,
/// nothing written.
#[test]
fn unwritable_outputs_are_refused_before_any_work() {
    let d = support::tmpdir("unwritable");
    let f = d.join("s.csv");
    simulate(&f, "20");
    let plain = d.join("plain.txt");
    std::fs::write(&plain, "a file").unwrap();
    let under_file = plain.join("out");
    let fs = f.to_str().unwrap();
    for out in [std::path::Path::new("/proc/mmae-out"), under_file.as_path(), std::path::Path::new("/proc")] {
        let o = out.to_str().unwrap();
        for args in [
            vec!["identify", fs, "--out", o],
            vec!["allan", fs, "--out", o],
            vec!["attitude", fs, "--out", o, "--att-grid", "3x3"],
            vec!["demo", "--out", o],
        ] {
            let r = mmae().args(&args).output().unwrap();
            let err = String::from_utf8_lossy(&r.stderr);
            assert!(!r.status.success(), "{args:?}: {err}");
            assert!(err.contains("cannot create") || err.contains("not a folder"), "{args:?}: {err}");
            assert!(!err.contains("backend auto") && !err.contains("bank:"), "{args:?}: work began before the refusal: {err}");
        }
    }
    assert_eq!(std::fs::read_to_string(&plain).unwrap(), "a file");
}
