//! `mmae bench --peers`: runs the tools a user would pick instead (../shared/peers: filterpy's
//! MMAEFilterBank and a hand-vectorised numpy bank) on the same N in the same run, in a Python virtual
//! environment that is created ([`PACKAGES`] installed from PyPI) when missing, saying so. The same venv
//! runs scripts/peer_checks.py, the independent computations tests/peers.rs compares against.
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;

pub struct PeerOptions {
    pub dir: PathBuf,
    pub venv: PathBuf,
}

/// The venv's Python interpreter.
pub fn venv_python(venv: &Path) -> PathBuf {
    venv.join("bin").join("python3")
}

/// The peers' Python packages (PyPI name, import name): the banks' (numpy, scipy, filterpy) and the
/// independent checks' (allantools, statsmodels with pandas, pyyaml; scripts/peer_checks.py; pyulog, the
/// PX4 log reader, and rosbags, the bag writer, that tests/logs.rs compares with).
pub const PACKAGES: &[(&str, &str)] = &[
    ("numpy", "numpy"),
    ("scipy", "scipy"),
    ("filterpy", "filterpy"),
    ("allantools", "allantools"),
    ("statsmodels", "statsmodels"),
    ("pandas", "pandas"),
    ("pyyaml", "yaml"),
    ("pyulog", "pyulog"),
    ("rosbags", "rosbags"),
];

/// Makes sure `venv` has [`PACKAGES`]; creates and fills it if not (printing what it does).
pub fn ensure_venv(venv: &Path) -> Result<(), String> {
    let py = venv_python(venv);
    let imports = format!("import {}", PACKAGES.iter().map(|p| p.1).collect::<Vec<_>>().join(", "));
    let ok = py.exists() && Command::new(&py).args(["-c", &imports]).output().map(|o| o.status.success()).unwrap_or(false);
    if ok {
        return Ok(());
    }
    let names: Vec<&str> = PACKAGES.iter().map(|p| p.0).collect();
    eprintln!("peers: {} missing; creating {} and installing them from PyPI (once)", names.join("/"), venv.display());
    if !py.exists() {
        let o = Command::new("python3").args(["-m", "venv"]).arg(venv).output().map_err(|e| format!("cannot run python3 -m venv: {e}"))?;
        if !o.status.success() {
            return Err(format!("python3 -m venv {} failed: {}", venv.display(), String::from_utf8_lossy(&o.stderr).trim()));
        }
    }
    let o =
        Command::new(&py).args(["-m", "pip", "install", "--quiet"]).args(&names).output().map_err(|e| format!("cannot run pip: {e}"))?;
    if !o.status.success() {
        return Err(format!("pip install {} failed: {}", names.join(" "), String::from_utf8_lossy(&o.stderr).trim()));
    }
    Ok(())
}

/// Steps per run sized to a few seconds on a 2-core machine (../shared/peers/README.md).
fn steps(script: &str, n: usize) -> usize {
    match script {
        "numpy_bank.py" => (100_000_000 / n).clamp(20, 25_000),
        _ => (30_000 / n).clamp(2, 600),
    }
}

/// Runs a peer script (`python script args` in the peers' folder) and returns its
/// `hypothesis_steps_per_s=` and its stderr; `what` names the run in errors.
fn run_script(opt: &PeerOptions, what: &str, script: &Path, args: &[String]) -> Result<(f64, String), String> {
    let o = Command::new(venv_python(&opt.venv))
        .arg(script)
        .args(args)
        .current_dir(&opt.dir)
        .output()
        .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let rate = out
        .lines()
        .find_map(|l| l.trim().strip_prefix("hypothesis_steps_per_s="))
        .and_then(|v| v.trim().parse::<f64>().ok())
        .ok_or_else(|| format!("{what}: no hypothesis_steps_per_s in its output (exit {:?}): {}", o.status.code(), err.trim()))?;
    Ok((rate, err))
}

/// Runs one peer script; returns its hypothesis-steps/s and its validation verdict.
fn run_one(opt: &PeerOptions, script: &str, n: usize) -> Result<(f64, String, usize), String> {
    let t = steps(script, n);
    let (rate, err) = run_script(opt, &format!("{script} {n} {t}"), &opt.dir.join(script), &[n.to_string(), t.to_string()])?;
    let verdict = if err.contains("PASS") {
        "PASS"
    } else if err.contains("FAIL") {
        "FAIL"
    } else {
        "?"
    };
    Ok((rate, verdict.into(), t))
}

/// {"numpy": [{n, hyp_steps_per_s, steps, validation}], "filterpy": [...]} for the perfect-square N <= 65536.
pub fn run(opt: &PeerOptions, ns: &[usize], progress: bool) -> Result<Value, String> {
    if !opt.dir.join("numpy_bank.py").exists() {
        return Err(format!("{} has no numpy_bank.py (pass --peers-dir)", opt.dir.display()));
    }
    // the scripts run in their own folder, so every path handed to them must be absolute
    let abs = |p: &Path| std::path::absolute(p).map_err(|e| format!("{}: {e}", p.display()));
    let opt = &PeerOptions { dir: abs(&opt.dir)?, venv: abs(&opt.venv)? };
    ensure_venv(&opt.venv)?;
    let mut res = serde_json::Map::new();
    for (name, script) in [("numpy", "numpy_bank.py"), ("filterpy", "filterpy_bank.py")] {
        let mut pts = Vec::new();
        for &n in ns.iter().filter(|&&n| n <= 65_536 && ((n as f64).sqrt().round() as usize).pow(2) == n) {
            if progress {
                eprintln!("peers: {script} N={n} ...");
            }
            let (rate, verdict, t) = run_one(opt, script, n)?;
            pts.push(json!({"n": n, "hyp_steps_per_s": rate, "steps": t, "validation": verdict}));
        }
        res.insert(name.into(), Value::Array(pts));
    }
    Ok(Value::Object(res))
}

/// The attitude peer: ../shared/peers/numpy_mekf_bank.py on a BROAD-style file with its default 7 x 13
/// (Q x R) grid; {"numpy_mekf": [{n, hyp_steps_per_s, validation}]}. A hypothesis-step there is one
/// hypothesis propagated by one gyro sample, star updates included, the unit of `mmae bench --bank attitude`.
pub fn run_mekf(opt: &PeerOptions, data: &Path, progress: bool) -> Result<Value, String> {
    let abs = |p: &Path| std::path::absolute(p).map_err(|e| format!("{}: {e}", p.display()));
    let opt = &PeerOptions { dir: abs(&opt.dir)?, venv: abs(&opt.venv)? };
    let script = opt.dir.join("numpy_mekf_bank.py");
    if !script.exists() {
        return Err(format!("{} not found (pass --peers-dir)", script.display()));
    }
    if !data.exists() {
        return Err(format!("{} not found (pass --peers-data)", data.display()));
    }
    ensure_venv(&opt.venv)?;
    let (nq, nr) = (7usize, 13usize);
    if progress {
        eprintln!("peers: numpy_mekf_bank.py N={} on {} ...", nq * nr, data.display());
    }
    let args = [abs(data)?.display().to_string(), "--nq".into(), nq.to_string(), "--nr".into(), nr.to_string()];
    let (rate, err) = run_script(opt, "numpy_mekf_bank.py", &script, &args)?;
    Ok(
        json!({"numpy_mekf": [{"n": nq * nr, "hyp_steps_per_s": rate, "validation": err.lines().find(|l| l.starts_with("maximum likelihood")).unwrap_or("?").trim()}]}),
    )
}
