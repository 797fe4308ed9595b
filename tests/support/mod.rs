//! Shared helpers for the integration tests.
#![allow(dead_code)]
use std::path::PathBuf;

/// ../shared/data relative to the crate root, or None (and a printed reason) when absent.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        skipped(rel, &format!("{} not found (the shared data folder is not beside this checkout)", p.display()));
        None
    }
}

/// Reports a skipped check as one `SKIPPED: what: why` line on stderr (shown with `--nocapture`);
/// .ci/run collects these lines into a summary after the test run, so a green run that skipped a check
/// cannot pass for one that ran it.
pub fn skipped(what: &str, why: &str) {
    eprintln!("SKIPPED: {what}: {why}");
}

/// Upper-tail chi-square quantile by Wilson-Hilferty (relative error < 1e-3 for k >= 30).
pub fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// A test's scratch folder, `mmae-test-PID-NAME` in the system's temporary folder: removed when the
/// test ends, kept (its path printed) when the test panics, so a failure's files can be looked at. Each
/// run of the suite used to leave its folders behind (about 50, up to 9 MB each).
pub struct TmpDir(PathBuf);

impl std::ops::Deref for TmpDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for TmpDir {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept the failed test's folder {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

pub fn tmpdir(name: &str) -> TmpDir {
    let d = std::env::temp_dir().join(format!("mmae-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TmpDir(d)
}

/// A seeded bias-channel record ([`mmae_core::bank::bias::simulated`]).
#[allow(unused_imports)]
pub use mmae_core::bank::bias::simulated as bias_channel;

/// An opened GPU adapter, or None with a printed reason. With MMAE_REQUIRE_GPU=1 (set by .ci/run) a
/// missing adapter fails the test instead.
pub fn gpu_or_skip(test: &str) -> Option<mmae_core::bank::gpu::GpuContext> {
    match mmae_core::bank::gpu::adapter::open() {
        Ok(ctx) => {
            eprintln!("{test}: GPU adapter {}", ctx.describe());
            Some(ctx)
        }
        Err(e) if std::env::var("MMAE_REQUIRE_GPU").as_deref() == Ok("1") => panic!("{test}: MMAE_REQUIRE_GPU=1 but {e}"),
        Err(e) => {
            skipped(test, &format!("{e} (set MMAE_REQUIRE_GPU=1 to make this a failure)"));
            None
        }
    }
}

/// Runs the `mmae` binary with extra environment variables; (exit code, stderr, stdout). Fails the test if
/// it panicked.
pub fn mmae_env(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_mmae"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    (o.status.code().unwrap_or(-1), err, String::from_utf8_lossy(&o.stdout).to_string())
}

/// A CSV's text (header, then one reading a line) with measured-attitude columns `mq_w..mq_z` appended:
/// each reading's quaternion on its row (`index`: the row's 0-based reading number), NaN elsewhere. How a
/// star tracker's or motion capture's log looks to `mmae attitude`.
pub fn with_measured_attitude(text: &str, stars: &[mmae_core::model::simulate::StarReading]) -> String {
    let mut lines = text.lines();
    let mut out = format!("{},mq_w,mq_x,mq_y,mq_z\n", lines.next().unwrap_or(""));
    let mut si = 0;
    for (k, l) in lines.enumerate() {
        let mq = if si < stars.len() && stars[si].index == k {
            let q = stars[si].q;
            si += 1;
            format!("{:e},{:e},{:e},{:e}", q.w, q.i, q.j, q.k)
        } else {
            "NaN,NaN,NaN,NaN".into()
        };
        out += &format!("{l},{mq}\n");
    }
    out
}

/// The peers' venv (`target/peers-venv`, made by mmae::pipeline::bench::peers::ensure_venv), made once per test
/// binary: its tests run in parallel, and two `python3 -m venv` on one folder race (one of them then finds
/// no pip). `Err` with the reason where it cannot be made (offline, no python3).
pub fn peers_venv() -> Result<PathBuf, String> {
    static VENV: std::sync::OnceLock<Result<PathBuf, String>> = std::sync::OnceLock::new();
    VENV.get_or_init(|| {
        let v = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/peers-venv");
        mmae::pipeline::bench::peers::ensure_venv(&v).map(|()| v)
    })
    .clone()
}
