//! `mmae bench`: bank size against cost for every available backend, in the two ways a bank is used:
//! - **batch**: blocks of samples (throughput in hypothesis-steps/s; a hypothesis-step is one hypothesis
//!   advanced by one three-axis sample with its weight updated, the unit of ../shared/peers);
//! - **streaming**: one sample per block with the moments after each (latency per sample: median, p99).
//!
//! Scenario (the peers' one, so numbers compare): Q = 1e-6, R = 1e-4 per step, a sqrt(N) x sqrt(N) grid
//! spanning +-1.5 decades around the truth, seeded data repeated cyclically. Each measurement first runs
//! [`WARMUP`] samples in blocks of 1000 through the covariance transient (timed and reported as the
//! cold-start throughput), then runs for the time budget.
use crate::io::out::{write_text_csv, OutDir};
use crate::pipeline::error::usage;
use crate::pipeline::report::figure;
use crate::plot::{self, XySeries};
use crate::progress::Progress;
use crate::Result;
use mmae_core::bank::bias::fast;
use mmae_core::bank::gpu;
use mmae_core::bank::{Backend, BankConfig, Engine, Grid, Sample};
use plotters::style::RGBColor;
use serde_json::json;
use std::time::{Duration, Instant};

pub const DEFAULT_NS: [usize; 7] = [49, 1024, 4096, 16384, 65536, 262144, 1048576];
const TRUE_Q: f64 = 1e-6;
const TRUE_R: f64 = 1e-4;

#[derive(Debug, Clone)]
pub struct Settings {
    /// Which hypothesis-filter kind: the paper's bias filter or the attitude EKF.
    pub attitude: bool,
    /// The attitude bank's calibration filter (`--att-model`); `None`: the paper's 6-state filter.
    pub calibration: Option<mmae_core::attitude::Calibration>,
    pub ns: Vec<usize>,
    /// Reference, Cpu, Gpu (Gpu is skipped with a note when no adapter opens).
    pub backends: Vec<Backend>,
    pub batch: bool,
    pub streaming: bool,
    /// Samples per block in batch mode.
    pub block: usize,
    /// Time budget per measurement.
    pub budget: Duration,
    pub seed: u64,
    pub progress: bool,
}

/// One measurement.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Row {
    pub backend: String,
    pub engine: String,
    pub n: usize,
    pub mode: &'static str,
    /// Batch: hypothesis-steps per second.
    pub hyp_steps_per_s: Option<f64>,
    /// Samples of warm-up before timing, and the throughput over them (cold start: covariance transient).
    pub warmup_samples: usize,
    pub warmup_hyp_steps_per_s: f64,
    /// Streaming: latency per sample \[s\].
    pub latency_median_s: Option<f64>,
    pub latency_p99_s: Option<f64>,
    /// GPU: per-block host overhead split (median over the blocks) \[s\].
    pub gpu_upload_s: Option<f64>,
    pub gpu_wait_s: Option<f64>,
    pub gpu_readback_s: Option<f64>,
    pub samples: usize,
    pub seconds: f64,
    pub bytes_per_hypothesis: f64,
}

/// The side of the peers' sqrt(N) x sqrt(N) grid: N must be a perfect square (checked without overflow).
pub fn peer_side(n: u64) -> Result<usize> {
    let k = (n as f64).sqrt().round() as u64;
    if n == 0 || k.checked_mul(k) != Some(n) {
        return Err(usage("--n", format!("N = {n} is not a positive perfect square (the bench grid is sqrt(N) x sqrt(N))")).into());
    }
    usize::try_from(k).map_err(|_| usage("--n", format!("N = {n} is too large")).into())
}

/// The grid of the peers' scenario: n must be a perfect square.
pub fn peer_grid(n: usize) -> Result<Grid> {
    let k = peer_side(n as u64)?;
    let h = 10f64.powf(1.5);
    Ok(Grid::log_spaced(k, k, (TRUE_Q / h, TRUE_Q * h), (TRUE_R / h, TRUE_R * h))?)
}

/// Memory per hypothesis as the table reports it: the engine's state plus the host's grid copy (Q, R in f64);
/// for the GPU its device memory.
fn bytes_per_hypothesis(backend: Backend) -> f64 {
    match backend {
        Backend::Reference => mmae_core::bank::bias::reference::BYTES_PER_HYPOTHESIS as f64,
        Backend::Cpu | Backend::Auto => fast::BYTES_PER_HYPOTHESIS as f64 + 16.0,
        Backend::Gpu => gpu::layout::BYTES_PER_HYPOTHESIS,
    }
}

/// The files [`write_outputs`] may write.
pub const BENCH_FILES: &[&str] = &["bench.csv", "summary.json", "bench_throughput.png", "bench_latency.png"];

fn p99(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * 0.99).ceil() as usize).clamp(1, v.len()) - 1]
}

/// Samples per block: `--block` in batch mode, one in streaming mode.
fn block_len(mode: &str, opt: &Settings) -> usize {
    if mode == "batch" {
        opt.block
    } else {
        1
    }
}

/// Samples of warm-up before timing: the covariance transient of the slowest hypothesis in this grid
/// (Q/R = 1e-5: gain ~3e-3, so ~1e4 samples to reach the f64 fixed point), run in blocks of 1000.
pub const WARMUP: usize = 20_000;

fn measure(backend: Backend, n: usize, mode: &'static str, opt: &Settings, data: &[Sample]) -> Result<Row> {
    let grid = peer_grid(n)?;
    let block = block_len(mode, opt);
    let cfg = BankConfig { p0: 1e-2, floor: 0.0, block_len: block, ..Default::default() };
    let (e, _) = backend.engine(&grid, &cfg)?;
    measure_engine(e, backend, n, mode, opt, data, WARMUP, bytes_per_hypothesis(backend), true)
}

/// The attitude bank's scenario: a hand-held-like record at 100 Hz (10 minutes, stars at 5 Hz, 1 mrad),
/// true Q 1e-10 and R 1e-5, on a sqrt(N) x sqrt(N) grid over Q 1e-14..1e-6 and R 1e-7..1e-2.
pub fn attitude_data(seed: u64) -> (Vec<mmae_core::bank::attitude::AttitudeSample>, mmae_core::bank::attitude::AttitudeStart) {
    use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
    let s = Scenario { duration_s: 600.0, q: [1e-10; 3], r: [1e-5; 3], profile: RateProfile::hand_held(), ..Scenario::demo(seed) };
    let rec = mmae_core::model::simulate(&s);
    let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, seed);
    let (smp, _, start) =
        mmae_core::bank::attitude::samples(&rec, &stars, 1e-3, 0.01, mmae_core::bank::attitude::InnovationLikelihood::DEFAULT);
    (smp, start)
}

fn measure_attitude(
    backend: Backend,
    n: usize,
    mode: &'static str,
    opt: &Settings,
    data: &[mmae_core::bank::attitude::AttitudeSample],
    start: &mmae_core::bank::attitude::AttitudeStart,
) -> Result<Row> {
    let k = peer_side(n as u64)?;
    let grid = Grid::log_spaced(k, k, (1e-14, 1e-6), (1e-7, 1e-2))?;
    let block = block_len(mode, opt);
    let cfg = BankConfig { p0: 1e-4, floor: 0.0, block_len: block, ..Default::default() };
    let start = mmae_core::bank::attitude::AttitudeStart { calibration: opt.calibration, ..*start };
    let (e, _) = backend.attitude_engine(&grid, &cfg, &start)?;
    let bytes = match (opt.calibration, backend) {
        (_, Backend::Gpu) => gpu::layout::attitude_bytes_per_hypothesis(&start),
        (Some(_), Backend::Reference) => (std::mem::size_of::<mmae_core::attitude::AnyCalibratedEkf>() + 24) as f64,
        (Some(c), _) => (mmae_core::bank::attitude::fast_calibrated::bytes_per_hypothesis(6 + c.model.params()) + 24) as f64,
        (None, _) => backend.attitude_bytes_per_hypothesis() as f64,
    };
    measure_engine(e, backend, n, mode, opt, data, 2_000, bytes, false)
}

/// Times one engine (module docs). `cyclic`: the data may be repeated (the bias channel; an attitude
/// record may not, its star readings are absolute), else a run stops at the data's end.
#[allow(clippy::too_many_arguments)]
fn measure_engine<S: mmae_core::bank::BankSample>(
    mut e: Box<dyn Engine<S>>,
    backend: Backend,
    n: usize,
    mode: &'static str,
    opt: &Settings,
    data: &[S],
    warmup: usize,
    bytes_per_hypothesis: f64,
    cyclic: bool,
) -> Result<Row> {
    let block = block_len(mode, opt);
    let name = e.name();
    let err = crate::Error::from;
    let at = |k: usize| k % data.len();
    let left = |pos: usize, want: usize| cyclic || pos + want <= data.len();
    // warm-up (timed: the cold-start throughput), stopped early if it would take over 5x the budget
    let t_warm = Instant::now();
    let mut pos = 0;
    while pos < warmup && (pos == 0 || t_warm.elapsed() < opt.budget * 5) && left(pos, 1000) {
        let b: Vec<S> = (pos..pos + 1000).map(|k| data[at(k)]).collect();
        e.step_block(&b).map_err(err)?;
        pos += 1000;
    }
    let warm_rate = n as f64 * pos as f64 / t_warm.elapsed().as_secs_f64();
    let (mut up, mut wait, mut rb) = (vec![], vec![], vec![]);
    let mut row = Row {
        backend: backend.name().into(),
        engine: name,
        n,
        mode,
        hyp_steps_per_s: None,
        warmup_samples: pos,
        warmup_hyp_steps_per_s: warm_rate,
        latency_median_s: None,
        latency_p99_s: None,
        gpu_upload_s: None,
        gpu_wait_s: None,
        gpu_readback_s: None,
        samples: 0,
        seconds: 0.0,
        bytes_per_hypothesis,
    };
    let mut record_gpu = |e: &dyn Engine<S>| {
        if let Some(t) = e.timing() {
            up.push(t.upload_s);
            wait.push(t.gpu_s);
            rb.push(t.readback_s);
        }
    };
    let t0 = Instant::now();
    if mode == "batch" {
        let mut done = 0;
        while done == 0 || (t0.elapsed() < opt.budget && left(pos, block)) {
            let b: Vec<S> = (pos..pos + block).map(|k| data[at(k)]).collect();
            e.step_block(&b).map_err(err)?;
            record_gpu(e.as_ref());
            pos += block;
            done += block;
        }
        let secs = t0.elapsed().as_secs_f64();
        row.hyp_steps_per_s = Some(n as f64 * done as f64 / secs);
        row.samples = done;
        row.seconds = secs;
    } else {
        let mut lat = Vec::new();
        while lat.len() < 20 || (t0.elapsed() < opt.budget && lat.len() < 200_000 && left(pos, 1)) {
            let s = [data[at(pos)]];
            let t = Instant::now();
            e.step_block(&s).map_err(err)?;
            lat.push(t.elapsed().as_secs_f64());
            record_gpu(e.as_ref());
            pos += 1;
        }
        row.samples = lat.len();
        row.seconds = t0.elapsed().as_secs_f64();
        row.latency_median_s = Some(mmae_core::stats::median(&mut lat));
        row.latency_p99_s = Some(p99(&mut lat));
    }
    if !up.is_empty() {
        row.gpu_upload_s = Some(mmae_core::stats::median(&mut up));
        row.gpu_wait_s = Some(mmae_core::stats::median(&mut wait));
        row.gpu_readback_s = Some(mmae_core::stats::median(&mut rb));
    }
    Ok(row)
}

/// Runs the sweep; backends that cannot start (no GPU adapter) are skipped with a note.
pub fn run(opt: &Settings) -> Result<(Vec<Row>, Vec<String>)> {
    let data = if opt.attitude { Vec::new() } else { mmae_core::bank::bias::simulated(opt.seed, 65_536, TRUE_Q, TRUE_R, 0) };
    let att = if opt.attitude { Some(attitude_data(opt.seed)) } else { None };
    let mut notes = Vec::new();
    let mut backends = Vec::new();
    for &b in &opt.backends {
        if b == Backend::Gpu {
            match gpu::adapter::open() {
                Ok(ctx) => notes.push(format!("gpu: {}", ctx.describe())),
                Err(e) => {
                    notes.push(format!("gpu skipped: {e}"));
                    continue;
                }
            }
        }
        backends.push(b);
    }
    let modes: Vec<&'static str> = [("batch", opt.batch), ("streaming", opt.streaming)].iter().filter(|m| m.1).map(|m| m.0).collect();
    let total = (backends.len() * opt.ns.len() * modes.len()) as u64;
    let pb = Progress::new(total, "bench", opt.progress);
    let mut rows = Vec::new();
    for &b in &backends {
        for &n in &opt.ns {
            for &mode in &modes {
                let r = match &att {
                    Some((d, start)) => measure_attitude(b, n, mode, opt, d, start),
                    None => measure(b, n, mode, opt, &data),
                };
                match r {
                    Ok(r) => rows.push(r),
                    Err(e) => notes.push(format!("{} N={n} {mode}: {e}", b.name())),
                }
                pb.inc(1);
            }
        }
    }
    pb.finish();
    Ok((rows, notes))
}

fn fmt(v: Option<f64>, unit: f64) -> String {
    v.map(|x| format!("{:.3e}", x / unit)).unwrap_or_else(|| "-".into())
}

pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<10} {:>8} {:>10} {:>14} {:>12} {:>12} {:>12} {:>14} {:>7}\n",
        "backend", "N", "mode", "hyp-steps/s", "median [us]", "p99 [us]", "gpu wait[us]", "cold steps/s", "B/hyp"
    );
    for r in rows {
        s += &format!(
            "{:<10} {:>8} {:>10} {:>14} {:>12} {:>12} {:>12} {:>14} {:>7.1}\n",
            r.backend,
            r.n,
            r.mode,
            fmt(r.hyp_steps_per_s, 1.0),
            fmt(r.latency_median_s, 1e-6),
            fmt(r.latency_p99_s, 1e-6),
            fmt(r.gpu_wait_s, 1e-6),
            fmt(Some(r.warmup_hyp_steps_per_s), 1.0),
            r.bytes_per_hypothesis
        );
    }
    s
}

const COLORS: [RGBColor; 4] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

/// bench.csv, summary.json, bench_throughput.png, bench_latency.png.
pub fn write_outputs(rows: &[Row], notes: &[String], peers: &serde_json::Value, out: &OutDir, machine: &str) -> Result<()> {
    let csv_rows: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let o = |v: Option<f64>| v.map(|x| format!("{x:e}")).unwrap_or_default();
            vec![
                r.backend.clone(),
                r.n.to_string(),
                r.mode.into(),
                o(r.hyp_steps_per_s),
                o(r.latency_median_s),
                o(r.latency_p99_s),
                o(r.gpu_upload_s),
                o(r.gpu_wait_s),
                o(r.gpu_readback_s),
                r.warmup_samples.to_string(),
                format!("{:e}", r.warmup_hyp_steps_per_s),
                r.samples.to_string(),
                format!("{:e}", r.seconds),
                format!("{}", r.bytes_per_hypothesis),
            ]
        })
        .collect();
    let hdr = [
        "backend",
        "n",
        "mode",
        "hyp_steps_per_s",
        "latency_median_s",
        "latency_p99_s",
        "gpu_upload_s",
        "gpu_wait_s",
        "gpu_readback_s",
        "warmup_samples",
        "warmup_hyp_steps_per_s",
        "samples",
        "seconds",
        "bytes_per_hypothesis",
    ];
    write_text_csv(&out.file("bench.csv")?, &hdr, csv_rows)?;
    let summary = json!({ "machine": machine, "scenario": {"q": TRUE_Q, "r": TRUE_R, "grid": "sqrt(N) x sqrt(N), +-1.5 decades"}, "rows": rows, "notes": notes, "peers": peers });
    out.text("summary.json", &(serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n"))?;
    let mut backends: Vec<&str> = rows.iter().map(|r| r.backend.as_str()).collect();
    backends.dedup();
    let series = |mode: &str, f: &dyn Fn(&Row) -> Option<f64>| -> Vec<XySeries> {
        backends
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let rs: Vec<&Row> = rows.iter().filter(|r| r.backend == *b && r.mode == mode && f(r).is_some()).collect();
                XySeries {
                    name: b.to_string(),
                    x: rs.iter().map(|r| r.n as f64).collect(),
                    y: rs.iter().map(|r| f(r).unwrap()).collect(),
                    color: COLORS[i % 4],
                }
            })
            .filter(|s| !s.x.is_empty())
            .collect()
    };
    let mut thr = series("batch", &|r| r.hyp_steps_per_s);
    if let Some(p) = peers.as_object() {
        for (i, (name, v)) in p.iter().enumerate() {
            if let Some(pts) = v.as_array() {
                let x: Vec<f64> = pts.iter().filter_map(|p| p["n"].as_f64()).collect();
                let y: Vec<f64> = pts.iter().filter_map(|p| p["hyp_steps_per_s"].as_f64()).collect();
                if !x.is_empty() && x.len() == y.len() {
                    thr.push(XySeries {
                        name: format!("peer: {name}"),
                        x,
                        y,
                        color: [RGBColor(127, 127, 127), RGBColor(255, 127, 14)][i % 2],
                    });
                }
            }
        }
    }
    if !thr.is_empty() {
        let title = format!("Batch throughput ({machine})");
        figure(out, "bench_throughput.png", |p| plot::loglog(p, &title, "hypotheses N", "hypothesis-steps / s", &thr))?;
    }
    let mut lat = series("streaming", &|r| r.latency_median_s.map(|x| x * 1e6));
    for s in &mut lat {
        s.name = format!("{} median", s.name);
    }
    if !lat.is_empty() {
        let title = format!("Streaming latency per sample ({machine})");
        figure(out, "bench_latency.png", |p| plot::loglog(p, &title, "hypotheses N", "latency per sample [us]", &lat))?;
    }
    Ok(())
}

/// "N cores, CPU model" of this machine, for the tables.
pub fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| std::env::consts::ARCH.into());
    format!("{} threads, {model}", rayon::current_num_threads())
}

/// The files of `mmae bench --bank composite`.
pub const COMPOSITE_BENCH_FILES: &[&str] = &["composite.csv", "summary.json"];

/// `mmae bench --bank composite`: one batch run of a bank of `--model` (default wn+rw+gm: R, Q,
/// Gauss-Markov variance and time constant, two filter states) per backend and size N = k^d (d the
/// model's parameters, k = round(n^(1/d)) of each --n), over --samples simulated readings at 100 Hz
/// (--theta; wn+rw+gm's default R 4e-5, Q 1e-11, GM 1e-7 / 20 s), the grid spanning a decade around
/// the truth in each parameter; hypothesis-steps per second = N x samples / seconds.
pub fn composite(a: &crate::options::BenchOptions) -> crate::Result<()> {
    use mmae_core::bank::composite::{run, NdGrid};
    use mmae_core::model::composite::{simulate_axis, Model};
    let default = Model::parse("wn+rw+gm").expect("catalogue model");
    let samples = a.samples.unwrap_or(100_000);
    let m = match &a.model {
        Some(name) => Model::parse(name).map_err(|e| crate::pipeline::error::usage("--model", e))?,
        None => default.clone(),
    };
    let theta = match (&a.theta, m == default) {
        (None, true) => vec![4e-5, 1e-11, 1e-7, 20.0],
        (text, _) => crate::pipeline::composite::composite_theta(&m, text.as_deref(), 0.01, "--model")?,
    };
    let dim = theta.len();
    if samples < 2 {
        return Err(crate::pipeline::error::usage("--samples", "needs at least 2 readings").into());
    }
    let out = crate::io::out::OutDir::plan(&a.out, a.force, COMPOSITE_BENCH_FILES)?;
    let z = simulate_axis(&m, &theta, 0.01, samples, a.seed, 0);
    let ranges: Vec<(f64, f64)> = theta.iter().map(|v| (v / 3.16, v * 3.16)).collect();
    let mut rows = Vec::new();
    let mut table = Vec::new();
    for &b in &a.backends {
        for &n in &a.n {
            let k = ((n as f64).powf(1.0 / dim as f64).round() as usize).max(2);
            let g = NdGrid::log_spaced(&ranges, &vec![k; dim])?;
            mmae_core::bank::memory::check_bytes(
                &format!("bench N = {}", g.len()),
                g.len() as u64,
                mmae_core::bank::composite::fast::BYTES_PER_HYPOTHESIS as u64,
                b.name(),
                0,
            )?;
            let pb = crate::progress::Progress::new(g.len() as u64, &format!("composite {} N = {}", b.name(), g.len()), !a.quiet);
            let r = match run(b, &m, &g, &z, 0.01, 1e-2, &|d| pb.set(d as u64)) {
                Ok(r) => r,
                Err(mmae_core::bank::BankError::Gpu(e)) => {
                    pb.finish();
                    eprintln!("note: backend gpu skipped: {e}");
                    break;
                }
                Err(e) => return Err(e.into()),
            };
            pb.finish();
            let rate = g.len() as f64 * samples as f64 / r.seconds;
            table.push((
                format!("{} N = {} ({k}^{dim})", b.name(), g.len()),
                format!("{:.2} s, {rate:.3e} hypothesis-steps/s ({})", r.seconds, r.engine),
            ));
            rows.push(serde_json::json!({"backend": b.name(), "engine": r.engine, "n": g.len(), "samples": samples, "seconds": r.seconds, "hyp_steps_per_s": rate}));
        }
    }
    let csv_rows: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            vec![
                if r["backend"] == "gpu" {
                    2.0
                } else if r["backend"] == "cpu" {
                    1.0
                } else {
                    0.0
                },
                r["n"].as_f64().unwrap_or(0.0),
                r["samples"].as_f64().unwrap_or(0.0),
                r["seconds"].as_f64().unwrap_or(0.0),
                r["hyp_steps_per_s"].as_f64().unwrap_or(0.0),
            ]
        })
        .collect();
    let mut files =
        vec![out.csv("composite.csv", &["backend_0ref_1cpu_2gpu", "n", "samples", "seconds", "hyp_steps_per_s"], csv_rows.into_iter())?];
    files.push("summary.json".into());
    let summary = serde_json::json!({"command": "bench --bank composite", "model": m.name(), "theta": theta, "samples": samples, "runs": rows, "files": files});
    crate::pipeline::report::Report::written(Some(&out), "mmae bench --bank composite", summary, table, false)?.print();
    Ok(())
}
