//! Identification of (Q, R) from a bias channel: grid choice, the bank run with its time histories, and the
//! maximum-likelihood / Cramer-Rao check.
use crate::pipeline::error::PipelineError;
use crate::progress::Progress;
use crate::Result;
use mmae_core::attitude::GyroNoise;
use mmae_core::bank::likelihood::{axes_of, ml_fit_axes_until, MlFit};
use mmae_core::bank::{Backend, Bank, BankConfig, BankSample, Grid, Moments, Sample};

/// The grid the user asked for; `None` fields are chosen from the data (see [`auto_grid`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GridSpec {
    pub shape: Option<(usize, usize)>,
    pub q_range: Option<(f64, f64)>,
    pub r_range: Option<(f64, f64)>,
}

/// Grid density when the data choose it.
pub const AUTO_SHAPE: (usize, usize) = (64, 64);

/// Method-of-moments start: for z\[k\] = b\[k\] + v\[k\], D(L) = E[(z[k+L] - z\[k\])^2] = 2R + L Q. R from
/// D(1) and D(2) (R = (2 D(1) - D(2)) / 2, exact for the model), Q from the slope between L = 1 and a long
/// lag L = min(n/20, 10000) (clamped to 1e-6 R when the slope is not positive). `m`: the axes read,
/// `z[0..m]` (3 pooled, 1 for a per-axis bank's samples).
pub fn moment_start(samples: &[Sample], m: usize) -> (f64, f64) {
    let d = |l: usize| {
        let (mut s, mut c) = (0.0, 0usize);
        for k in 0..samples.len().saturating_sub(l) {
            let (a, b) = (&samples[k], &samples[k + l]);
            if a.valid && b.valid {
                for i in 0..m {
                    s += (b.z[i] - a.z[i]).powi(2);
                }
                c += m;
            }
        }
        s / c.max(1) as f64
    };
    let (d1, d2) = (d(1), d(2));
    let r = ((2.0 * d1 - d2) / 2.0).max(0.25 * d1);
    let lmax = (samples.len() / 20).clamp(2, 10_000);
    let q = (d(lmax) - d1) / (lmax as f64 - 1.0);
    let q = if q > 0.0 { q } else { 1e-6 * r };
    (q, r)
}

/// The data-chosen grid: start from [`moment_start`], maximise the exact likelihood ([`ml_fit`](mmae_core::bank::likelihood::ml_fit)), and span
/// +-8 Cramer-Rao standard deviations (in log) around the ML point, at least +-0.01 decade in Q and
/// +-0.001 decade in R, at most +-3 decades; density [`AUTO_SHAPE`] unless given. The spacing is then a
/// fraction of the posterior width, so the posterior moments resolve the ML value instead of snapping to a
/// grid point. Returns the grid, the fit and a sentence saying how it was chosen.
///
/// `source` names the data in errors: a start or fit that is not finite or not positive (a stuck,
/// saturated or overflowing channel) is reported against it, not as a grid error.
/// `m` is the bank's measurement dimension ([`mmae_core::bank::BankConfig::axes`]).
pub fn auto_grid(samples: &[Sample], spec: &GridSpec, p0: f64, progress: bool, source: &str, m: usize) -> Result<(Grid, MlFit, String)> {
    let data = |m: String| PipelineError::Data { file: source.to_string(), message: m };
    let (q0, r0) = moment_start(samples, m);
    if !(q0.is_finite() && q0 > 0.0 && r0.is_finite() && r0 > 0.0) {
        return Err(data(format!(
            "the readings' increments give no usable noise estimate (start Q = {q0:e}, R = {r0:e}): a stuck, saturated or overflowing sensor?"
        ))
        .into());
    }
    let pb = Progress::counter("ML fit", "likelihood passes", progress);
    let stop = crate::run::stop();
    let ml = ml_fit_axes_until(samples, axes_of(m), q0, r0, p0, &|n, best| pb.count(n as u64, &format!("best ln L {best:.6e}")), &stop);
    pb.finish();
    if stop.is_requested() {
        return Err(data("stopped on request during the maximum-likelihood fit".into()).into());
    }
    if !(ml.q.is_finite() && ml.q > 0.0 && ml.r.is_finite() && ml.r > 0.0 && ml.log_likelihood.is_finite()) {
        return Err(data(format!(
            "the maximum-likelihood fit did not converge (Q = {:e}, R = {:e}, ln L = {:e}): the data do not follow the bias + white-noise model",
            ml.q, ml.r, ml.log_likelihood
        ))
        .into());
    }
    let half = |crb: f64, v: f64, min_dec: f64| {
        // no finite CRB (flat or non-concave likelihood): +-1.5 decades, as the paper-style grids
        let w = if (crb / v).is_finite() { 8.0 * crb / v } else { 1.5 * std::f64::consts::LN_10 };
        w.max(min_dec * std::f64::consts::LN_10).min(3.0 * std::f64::consts::LN_10)
    };
    let (hq, hr) = (half(ml.q_crb_std, ml.q, 0.01), half(ml.r_crb_std, ml.r, 0.001));
    let q_range = spec.q_range.unwrap_or(((ml.q.ln() - hq).exp(), (ml.q.ln() + hq).exp()));
    let r_range = spec.r_range.unwrap_or(((ml.r.ln() - hr).exp(), (ml.r.ln() + hr).exp()));
    let (nq, nr) = spec.shape.unwrap_or(AUTO_SHAPE);
    let grid = Grid::log_spaced(nq, nr, q_range, r_range)?;
    let how = format!(
        "moment start (Q {q0:.3e}, R {r0:.3e}) -> ML (Q {:.3e}, R {:.3e}); Q range {} and R range {} ({}), {nq}x{nr} log-spaced",
        ml.q,
        ml.r,
        if spec.q_range.is_some() { "given" } else { "ML +-8 CRB sigma, >= +-0.01 decade" },
        if spec.r_range.is_some() { "given" } else { "ML +-8 CRB sigma, >= +-0.001 decade" },
        if spec.shape.is_some() { "density given" } else { "density default" },
    );
    Ok((grid, ml, how))
}

/// One axis' readings as a per-axis bank reads them: the axis in `z[0]`, zeros in `z[1]`, `z[2]`
/// (see [`mmae_core::bank::BankConfig::axes`]).
pub fn axis_samples(samples: &[Sample], a: usize) -> Vec<Sample> {
    samples.iter().map(|s| Sample { z: [s.z[a], 0.0, 0.0], valid: s.valid }).collect()
}

/// Time histories of a bank run (decimated to at most `max_points`).
#[derive(Debug, Clone, Default)]
pub struct History {
    pub t: Vec<f64>,
    pub q_mean: Vec<f64>,
    pub r_mean: Vec<f64>,
    pub q_std: Vec<f64>,
    pub r_std: Vec<f64>,
    pub b_mean: Vec<[f64; 3]>,
    /// Per recorded time: each hypothesis' x-axis bias and posterior (only when recording hypotheses).
    pub hyp_bias_x: Vec<Vec<f64>>,
    pub hyp_weight: Vec<Vec<f64>>,
}

/// Result of one identification.
pub struct Identification {
    pub grid: Grid,
    pub grid_how: String,
    pub moments: Moments,
    pub posterior: Vec<f64>,
    pub ml: Option<MlFit>,
    pub history: History,
    /// E\[Q\], E\[R\] after the block holding each sample (the online EKF's noise schedule).
    pub per_sample: Vec<GyroNoise>,
    pub engine: String,
    pub bank_seconds: f64,
    /// ln of the evidence (marginal likelihood under the grid prior), where the engine tracks it.
    pub ln_evidence: Option<f64>,
}

pub struct RunOptions {
    pub cfg: BankConfig,
    pub backend: Backend,
    /// Record each hypothesis' bias and weight (for the paper's Figs. 2, 3 and 6; small banks only).
    pub record_hypotheses: bool,
    pub max_points: usize,
    pub progress: bool,
}

/// Runs the bias bank over `samples` (times `t` \[s\]).
pub fn run_bank(
    samples: &[Sample],
    t: &[f64],
    grid: Grid,
    grid_how: String,
    ml: Option<MlFit>,
    opt: &RunOptions,
) -> Result<Identification> {
    let mut bank = Bank::new(grid, opt.cfg, opt.backend)?;
    bank.set_stop(crate::run::stop());
    if let Some(note) = bank.note() {
        crate::progress::note_once(note);
    }
    run_bank_on(bank, samples, t, grid_how, ml, opt)
}

/// Runs a bank of any hypothesis-filter kind over `samples` (times `t` \[s\]), recording its histories.
pub fn run_bank_on<S: BankSample>(
    mut bank: Bank<S>,
    samples: &[S],
    t: &[f64],
    grid_how: String,
    ml: Option<MlFit>,
    opt: &RunOptions,
) -> Result<Identification> {
    let engine = bank.engine_name();
    let n = samples.len();
    let bl = opt.cfg.block_len;
    let n_blocks = n.div_ceil(bl);
    let stride = n_blocks.div_ceil(opt.max_points.max(1)).max(1);
    let mut h = History::default();
    let mut per_sample = Vec::with_capacity(n);
    let pb = Progress::new(n as u64, "bank", opt.progress);
    let t0 = std::time::Instant::now();
    // chunks of whole blocks, so histories of each hypothesis can be read between them
    let chunk = bl * stride;
    for (ci, part) in samples.chunks(chunk).enumerate() {
        let record = |done: usize, m: &Moments, h: &mut History| {
            h.t.push(t[done - 1]);
            h.q_mean.push(m.q_mean);
            h.r_mean.push(m.r_mean);
            h.q_std.push(m.q_std());
            h.r_std.push(m.r_std());
            h.b_mean.push(m.b_mean);
        };
        let base = ci * chunk;
        let mut last_done = base;
        bank.process(part, |done, m| {
            let from = last_done;
            per_sample.extend(std::iter::repeat_n(GyroNoise { q: m.q_mean, r: m.r_mean }, done - from));
            last_done = done;
        })?;
        let m = bank.moments();
        record(bank.samples_done(), &m, &mut h);
        if opt.record_hypotheses {
            h.hyp_bias_x.push(bank.biases()?.iter().map(|b| b[0]).collect());
            h.hyp_weight.push(bank.posterior()?);
        }
        pb.set(bank.samples_done() as u64);
    }
    pb.finish();
    let bank_seconds = t0.elapsed().as_secs_f64();
    let posterior = bank.posterior()?;
    let m = bank.moments();
    crate::pipeline::error::ensure_finite(
        "bank",
        &[
            ("E[Q]", m.q_mean),
            ("E[R]", m.r_mean),
            ("std Q", m.q_std()),
            ("std R", m.r_std()),
            ("MAP p", m.map_p),
            ("E[b]", m.b_mean.iter().sum()),
        ],
    )?;
    Ok(Identification {
        grid: bank.grid().clone(),
        grid_how,
        moments: bank.moments(),
        posterior,
        ml,
        history: h,
        per_sample,
        engine,
        bank_seconds,
        ln_evidence: bank.ln_evidence(),
    })
}
