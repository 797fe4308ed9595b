//! `mmae bench`: bank size against throughput and latency (`run` does the measuring, `peers` holds the peers' venv).
pub mod peers;
pub mod run;

use crate::io::out::OutDir;
use crate::options::{BenchMode, BenchOptions};
use crate::pipeline::error::{usage, PipelineError};
use crate::pipeline::input::positive;
use crate::Result;
use mmae_core::bank::{memory, Backend};

/// `v` with each value once, in the order first given (a list option's duplicates are merged).
fn merged<T: PartialEq + Clone>(v: &[T]) -> Vec<T> {
    let mut out: Vec<T> = Vec::with_capacity(v.len());
    for x in v {
        if !out.contains(x) {
            out.push(x.clone());
        }
    }
    out
}

pub fn bench(mut a: BenchOptions) -> Result<()> {
    use self::{peers, run as bench};
    (a.n, a.backends) = (merged(&a.n), merged(&a.backends));
    if a.backends.contains(&Backend::Auto) {
        return Err(usage("--backends", "name the backends to time (reference, cpu, gpu), not auto").into());
    }
    // an option that does nothing for the bank asked is refused, not ignored
    if a.bank == crate::options::BankKind::Composite {
        let given = [("--mode", a.mode.is_some()), ("--block", a.block.is_some()), ("--budget", a.budget.is_some()), ("--peers", a.peers)];
        if let Some((name, _)) = given.iter().find(|(_, g)| *g) {
            return Err(
                usage(name, "applies to the bias and attitude banks, not --bank composite (one timed batch run per backend)").into()
            );
        }
        return bench::composite(&a);
    }
    for (given, name) in [(a.model.is_some(), "--model"), (a.theta.is_some(), "--theta"), (a.samples.is_some(), "--samples")] {
        if given {
            return Err(usage(name, "applies to --bank composite; give that bank too").into());
        }
    }
    let (block, budget) = (a.block.unwrap_or(1000), a.budget.unwrap_or(1.0));
    let mut ns = Vec::with_capacity(a.n.len());
    for &n in &a.n {
        ns.push(bench::peer_side(n).map(|k| k * k)?);
    }
    let attitude = a.bank == crate::options::BankKind::Attitude;
    use crate::options::AttModel;
    use mmae_core::attitude::{Calibration, CalibrationModel};
    let calibration = match a.att_model {
        AttModel::Paper => None,
        _ if !attitude => return Err(usage("--att-model", "applies to --bank attitude; give that bank too").into()),
        AttModel::Auto => return Err(usage("--att-model", "name the filter to time (paper, scale, full), not auto").into()),
        AttModel::Scale => Some(Calibration { model: CalibrationModel::Scale, sigma0: 0.01, walk: 0.0 }),
        AttModel::Full => Some(Calibration { model: CalibrationModel::Full, sigma0: 0.01, walk: 0.0 }),
    };
    for &b in &a.backends {
        for &n in &ns {
            if attitude {
                memory::check_bytes(&format!("bench N = {n}"), n as u64, b.attitude_bytes_per_hypothesis(), b.name(), 0)?;
            } else {
                memory::check_named(&format!("bench N = {n}"), n as u64, b, 0)?;
            }
        }
    }
    let (batch, streaming) = match a.mode.unwrap_or(BenchMode::Both) {
        BenchMode::Both => (true, true),
        BenchMode::Batch => (true, false),
        BenchMode::Streaming => (false, true),
    };
    if block == 0 {
        return Err(usage("--block", "must be at least 1").into());
    }
    positive("--budget", budget)?;
    let out = OutDir::plan(&a.out, a.force, bench::BENCH_FILES)?;
    let show = !a.quiet;
    let opt = bench::Settings {
        attitude,
        calibration,
        ns: ns.clone(),
        backends: a.backends.clone(),
        batch,
        streaming,
        block,
        budget: std::time::Duration::from_secs_f64(budget),
        seed: a.seed,
        progress: show,
    };
    let machine = bench::machine();
    // the peers first: a failure there (no python3, no network for pip) costs nothing of the sweep
    let popt = peers::PeerOptions { dir: a.peers_dir.clone(), venv: a.venv.clone() };
    let peers = if a.peers && attitude {
        peers::run_mekf(&popt, &a.peers_data, !a.quiet).map_err(PipelineError::Peers)?
    } else if a.peers {
        peers::run(&popt, &ns, !a.quiet).map_err(PipelineError::Peers)?
    } else {
        serde_json::Value::Null
    };
    let (rows, notes) = bench::run(&opt)?;
    println!("machine: {machine}");
    for n in &notes {
        println!("note: {n}");
    }
    if attitude {
        println!(
            "attitude filter: {}",
            calibration.map_or("the paper's 6 states".to_string(), |c| format!("{} states, {}", 6 + c.model.params(), c.model.name()))
        );
    }
    print!("{}", bench::table(&rows));
    if let Some(p) = peers.as_object() {
        println!("\npeers (same run, same N):");
        for (name, pts) in p {
            for pt in pts.as_array().into_iter().flatten() {
                let n = pt["n"].as_u64().unwrap_or(0) as usize;
                let rate = pt["hyp_steps_per_s"].as_f64().unwrap_or(f64::NAN);
                let ours = rows.iter().find(|r| r.backend == "cpu" && r.n == n && r.mode == "batch").and_then(|r| r.hyp_steps_per_s);
                let ratio = ours.map(|o| format!("cpu/{name} = {:.3e}", o / rate)).unwrap_or_default();
                let steps = pt["steps"].as_u64().map(|s| format!("{s} steps, ")).unwrap_or_default();
                println!("  {name:<9} N={n:<7} {rate:.3e} hyp-steps/s ({steps}{})  {ratio}", pt["validation"].as_str().unwrap_or("?"));
            }
        }
    }
    bench::write_outputs(&rows, &notes, &peers, &out, &machine)?;
    println!("outputs: {}", out.path.display());
    Ok(())
}
