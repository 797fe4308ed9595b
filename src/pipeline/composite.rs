//! Identification of composite noise models per axis: the exact maximum-likelihood fit, the
//! grid around it, the bank run ([`crate::bank::composite`]), the posterior per parameter, the evidence
//! ln Z, model selection by evidence, and the check of the model's Allan deviation against the data's.
//!
//! **Grid choice.** ML fit first (Nelder-Mead in ln theta from a few starts, the observed information by
//! central differences); then per parameter ln theta_ML +- k CRB sigmas (k = [`K_SIGMA`], at least
//! +-0.01 decade, clipped to the prior; +-3 decades where the CRB is not finite), [`default_points`] per
//! parameter. After each bank run, up to [`MAX_RUNS`] runs in all: a side whose marginal posterior still
//! carries mass at the grid's edge (more than [`EDGE`] of the peak) is widened by the range's width, up
//! to the prior's bound; a parameter whose posterior is narrower than three grid steps while the range
//! spans more than +-6 of its posterior sigmas is re-centred at +-(k + 1/2) posterior sigmas. A
//! parameter whose posterior still runs into a prior bound is "not identified from this record", with
//! the one-sided 95 % bound the data do give. What the last run leaves unresolved is reported
//! ([`ModelFit::unresolved`]): a posterior still cut at a grid edge inside the prior when the run budget
//! is spent, or under three grid steps (its central 95 %, 3.92 sigma, below 3 steps: [`RESOLVED`]),
//! which with 13 or fewer points per parameter (every 5-parameter model) the narrowing rule cannot
//! mend. Known limit: on correlated, long-tailed posteriors (a random walk against a slow Gauss-Markov
//! term on a short record) the ranking pass's coarse grids often end so; ARCHITECTURE.md says what a
//! refinement until resolved did instead (it oscillated between widening and narrowing).
//!
//! **Evidence.** Every parameter has a log-uniform prior on a fixed range ([`crate::model::composite`]), so
//! each grid cell (spacing h_d in ln theta_d) carries prior mass prod_d h_d / W_d (W_d the prior's width
//! in ln) and ln Z = ln sum_i L_i + sum_d ln(h_d / W_d): the rectangle rule of the marginal likelihood
//! (the log-sum-exp the posterior needs anyway). Accurate when the grid spacing is below the posterior's
//! width (by Poisson summation the rule's error on a Gaussian of sigma = h is e^(-2 pi^2) ~ 3e-9) and the
//! grid holds the posterior mass; both are what the grid choice ensures.
//!
//! **Selection.** Models are ranked by ln Z (posterior model probabilities with equal prior). Since
//! Z <= max L (the prior integrates to 1), a model whose maximum likelihood lies below the best ln Z
//! found so far cannot win; its bank is skipped and its probability reported as a bound. The paper's
//! model (`wn+rw`) is always run, for the comparison of its Allan deviation. A ranking grid that ends
//! with something unresolved gives only a coarse quadrature of ln Z (measured up to 6 nats high on
//! wn+gm+gm), so before the choice every such candidate within 2 ln 20 of the best is run again at the
//! final budget ([`RANK_SLACK`]) and the choice is made on those values. That contender pass is capped
//! at [`GRID_BUDGET`] hypotheses whatever the user's points per parameter (which are for the chosen
//! model's posterior: 10 points on a six-parameter contender would be 1e6 hypotheses).
use crate::bank::composite::{self as cb, filter, NdGrid};
use crate::bank::{memory, Backend, Sample};
use crate::model::composite::{Component, Model, Param, PRIOR_OSC_FREQ_LO};
use crate::pipeline::error::{usage, PipelineError};
use crate::pipeline::evidence::{self, SampledEvidence};
use crate::pipeline::progress::{Progress, Scope};
use crate::stats::allan::{self, composite_avar, AllanAxis};
use crate::stats::optimize::{hessian, nelder_mead};
use crate::Result;
use serde_json::{json, Value};

/// Half-width of the first grid in CRB sigmas.
pub const K_SIGMA: f64 = 4.0;
/// Default hypotheses per bank: the points per parameter are the largest that keep the grid below this.
pub const GRID_BUDGET: usize = 65_536;
/// Mass at a grid edge (relative to the marginal's peak) above which the posterior runs into it; a
/// Gaussian cut at +-4 sigma has e^-8 = 3.4e-4 there.
pub const EDGE: f64 = 1e-3;
/// Bank runs per pass of the axis-aligned grid (the first and its adjustments, [module docs](self)).
pub const MAX_RUNS: usize = 3;
/// A marginal is resolved when its posterior sigma in ln theta is at least this many grid steps: its
/// central 95 % (3.92 sigma) then spans at least three steps.
pub const RESOLVED: f64 = 3.0 / 3.92;
/// The averaging times [s] over which a model's Allan deviation is checked against the data's intervals.
pub const ALLAN_CHECK_S: (f64, f64) = (0.01, 1000.0);

/// Options of a composite identification.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    pub backend: Backend,
    /// Turn-on bias prior variance [(rad/s)^2].
    pub p0: f64,
    /// Points per parameter of the chosen model's final pass (None: [`default_points`] within
    /// [`GRID_BUDGET`]); contenders refined before the choice use no more than that default.
    pub points: Option<usize>,
    pub progress: bool,
}

/// ln 20: a log Bayes factor below it is not strong evidence (Kass and Raftery 1995), so `auto` settles
/// such near-ties by identifiability ([`select`]).
pub const STRONG_EVIDENCE: f64 = 2.995_732_273_553_991;

/// Hypotheses per bank of the ranking pass ([`select`]): every candidate is run at this size for its
/// evidence, the chosen one again at [`GRID_BUDGET`] for its posterior.
pub const RANK_BUDGET: usize = 4096;

/// How far below the best ranking evidence (beyond [`STRONG_EVIDENCE`]) a candidate whose ranking grid
/// left something unresolved is still run again at the final budget before the choice ([`select`]): the
/// ranking quadrature's error on such grids, measured at 2.9-6.1 nats over (Monte Carlo seeds 1, 3, 22,
/// 28; BENCHMARKS.md).
pub const RANK_SLACK: f64 = STRONG_EVIDENCE;

/// Points per parameter for a `dim`-parameter model within `budget` hypotheses: floor(budget^(1/dim)),
/// 4..=64 (for GRID_BUDGET 64 x 64 for the paper's model, 40^3, 16^4, 9^5, 6^6; for RANK_BUDGET 64,
/// 16, 8, 5, 4).
pub fn default_points(dim: usize, budget: usize) -> usize {
    let mut n = (budget as f64).powf(1.0 / dim as f64).floor() as usize;
    while n > 1 && n.pow(dim as u32) > budget {
        n -= 1;
    }
    n.clamp(4, 64)
}

/// The maximum-likelihood fit of one model on one axis.
#[derive(Debug, Clone)]
pub struct MlFit {
    /// Parameters in natural units ([`Model::params`] order).
    pub theta: Vec<f64>,
    pub ln_l: f64,
    /// Cramer-Rao standard deviations of ln theta (NaN where the information is not positive definite).
    pub ln_sd: Vec<f64>,
    /// The Cramer-Rao covariance of ln theta (the inverse observed information), when positive definite.
    pub ln_cov: Option<Vec<Vec<f64>>>,
    pub passes: usize,
    pub seconds: f64,
    /// The models whose ML points were also starts ([`nested_start`]; set by [`select`]).
    pub nested_from: Vec<String>,
}

/// One axis' readings as the composite filter reads them: NaN for a missing sample.
pub fn axis_readings(samples: &[Sample], a: usize) -> Vec<f64> {
    samples.iter().map(|s| if s.valid { s.z[a] } else { f64::NAN }).collect()
}

/// A parameter's prior range in ln theta.
pub(crate) fn ln_prior(p: &Param) -> (f64, f64) {
    (p.prior.0.ln(), p.prior.1.ln())
}

/// Start points of the ML fit: the method-of-moments (Q, R) of the paper's model, and for each
/// Gauss-Markov term every pair of variance {0.1, 1e-3} R and correlation time {0.03, 3, 300} s,
/// quantization at 0.01 R, the moving average at 0.1 and 0.5 R, an oscillation of variance 0.1 R at
/// the readings' spectral peak ([`spectral_peak`]) and at 0.2 and 0.6 of the Nyquist frequency, each
/// with tau of 3 and 30 periods; each clipped to the prior.
pub fn starts(model: &Model, z: &[f64], dt: f64) -> Vec<Vec<f64>> {
    let samples: Vec<Sample> = z.iter().map(|&v| if v.is_finite() { Sample::new([v, 0.0, 0.0]) } else { Sample::missing() }).collect();
    let (q0, r0) = super::identify::moment_start(&samples, 1);
    let mut out: Vec<Vec<f64>> = vec![Vec::new()];
    for c in &model.components {
        let options: Vec<Vec<f64>> = match c {
            Component::Wn => vec![vec![r0]],
            Component::Rw => vec![vec![q0]],
            Component::Gm => [0.1, 1e-3].iter().flat_map(|v| [0.03, 3.0, 300.0].map(|t| vec![v * r0, t])).collect(),
            Component::Qn => vec![vec![0.01 * r0]],
            // a short output filter moves a fraction of the white noise into the average
            Component::Ma => vec![vec![0.1 * r0], vec![0.5 * r0]],
            // the likelihood is multimodal in the frequency: start at the peak and across the band
            Component::Osc => {
                let nyquist = 0.5 / dt;
                [spectral_peak(z, dt), 0.2 * nyquist, 0.6 * nyquist]
                    .iter()
                    .flat_map(|&f| [3.0, 30.0].map(|periods| vec![0.1 * r0, f, periods / f]))
                    .collect()
            }
        };
        out = out.iter().flat_map(|base| options.iter().map(move |o| base.iter().chain(o).copied().collect())).collect();
    }
    let params = model.params(dt);
    for s in &mut out {
        for (v, p) in s.iter_mut().zip(&params) {
            *v = if v.is_finite() && *v > 0.0 { v.clamp(p.prior.0, p.prior.1) } else { (p.prior.0 * p.prior.1).sqrt() };
        }
    }
    out
}

/// The frequency [Hz] of the largest bin of the readings' averaged periodogram (Welch: Hann-windowed
/// segments of 256 readings with no missing one, at most 2048 of them spread over the record), above
/// the lowest four bins (where the walk and slow terms rule). A start for an oscillation's frequency.
pub fn spectral_peak(z: &[f64], dt: f64) -> f64 {
    const L: usize = 256;
    let window: Vec<f64> = (0..L).map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / L as f64).cos()).collect();
    let segs: Vec<&[f64]> = z.chunks_exact(L).filter(|c| c.iter().all(|v| v.is_finite())).collect();
    let every = segs.len().div_ceil(2048).max(1);
    let mut power = vec![0.0; L / 2 + 1];
    let twiddle: Vec<(f64, f64)> = (0..L).map(|k| (2.0 * std::f64::consts::PI * k as f64 / L as f64).sin_cos()).collect();
    for seg in segs.iter().step_by(every) {
        let mean = seg.iter().sum::<f64>() / L as f64;
        let x: Vec<f64> = seg.iter().zip(&window).map(|(v, w)| (v - mean) * w).collect();
        for (b, pw) in power.iter_mut().enumerate().skip(4) {
            let (mut re, mut im) = (0.0, 0.0);
            for (k, v) in x.iter().enumerate() {
                let (sn, cs) = twiddle[(b * k) % L];
                re += v * cs;
                im -= v * sn;
            }
            *pw += re * re + im * im;
        }
    }
    let best = (4..power.len()).max_by(|&a, &b| power[a].total_cmp(&power[b])).unwrap_or(L / 8);
    best as f64 / (L as f64 * dt)
}

/// The ML point `theta` of `sub` as a start for `model`, when `model` nests `sub`: `sub`'s parameters
/// where `model` has the same components (in canonical order), every extra component negligible (a
/// variance 1e-6 R, a Gauss-Markov or oscillation tau of 1 s), so the start's likelihood is `sub`'s maximum; and where
/// `model` has a Gauss-Markov term in place of `sub`'s random walk, that term at tau = 1e4 s with the
/// walk's per-step variance (sigma^2 = Q tau / (2 dt); over records shorter than tau it is the walk);
/// and where `model` has an oscillation in place of a Gauss-Markov term, that term's variance and tau at
/// the lowest frequency the prior allows.
/// `None` when `model` does not nest `sub` this way. Why: the ML of a model must not end below that of a
/// model it contains, and from the generic starts it did (ADIS16405 y: wn+gm+gm+ma 18 nats below
/// wn+rw+gm+ma).
pub fn nested_start(model: &Model, sub: &Model, theta: &[f64], dt: f64) -> Option<Vec<f64>> {
    let r = theta[0];
    let has_rw = model.components.contains(&Component::Rw);
    let mut out = Vec::new();
    let (mut j, mut i) = (0, 0); // sub's component and parameter cursors
    for c in &model.components {
        let next = sub.components.get(j).copied();
        if next == Some(*c) {
            let k = c.n_params();
            out.extend_from_slice(&theta[i..i + k]);
            (j, i) = (j + 1, i + k);
        } else if next == Some(Component::Rw) && *c == Component::Gm && !has_rw {
            let tau = 1e4;
            out.extend([theta[i] * tau / (2.0 * dt), tau]);
            (j, i) = (j + 1, i + 1);
        } else if next == Some(Component::Gm) && *c == Component::Osc {
            // an oscillation at the prior's lowest frequency is, over lags much shorter than its
            // period (1000 s), the Gauss-Markov term it replaces (`model`'s own Gauss-Markov terms
            // come before its oscillation in canonical order, so this one of `sub`'s is left over)
            out.extend([theta[i], PRIOR_OSC_FREQ_LO, theta[i + 1]]);
            (j, i) = (j + 1, i + 2);
        } else {
            match c {
                Component::Wn => return None,
                Component::Rw => out.push(1e-12 * r),
                Component::Gm => out.extend([1e-6 * r, 1.0]),
                Component::Osc => out.extend([1e-6 * r, 0.25 / dt, 1.0]),
                Component::Ma | Component::Qn => out.push(1e-6 * r),
            }
        }
    }
    (j == sub.components.len()).then_some(out)
}

/// Maximises the exact log-likelihood ([`filter::log_likelihood_fast`]) over ln theta within the prior:
/// every start evaluated, Nelder-Mead (restarted once at a fifth of the step) from the best three, then
/// the observed information at the best point.
pub fn ml_fit(model: &Model, z: &[f64], dt: f64, p0: f64, progress: bool) -> MlFit {
    ml_fit_from(model, z, dt, p0, progress, &[])
}

/// [`ml_fit`] with `extra` starts (natural units, clipped to the prior) beside [`starts`]'.
pub fn ml_fit_from(model: &Model, z: &[f64], dt: f64, p0: f64, progress: bool, extra: &[Vec<f64>]) -> MlFit {
    let mut all = starts(model, z, dt);
    all.extend(extra.iter().cloned());
    ml_polish(model, dt, &|ss| filter::log_likelihood_fast(ss, z, p0), all, 3, &format!("ML fit {}", model.name()), progress)
}

/// Maximises `ll` (a log-likelihood of the model's state space) over ln theta within the prior: every
/// start (natural units, clipped to the prior) evaluated, Nelder-Mead (restarted at a fifth and a
/// twentieth of the step) from the best `keep`, then the observed information at the best point. The
/// one optimiser of [`ml_fit`] and of the segment fits ([`super::stationarity`]).
pub fn ml_polish(
    model: &Model,
    dt: f64,
    ll: &(dyn Fn(&crate::model::composite::StateSpace) -> f64 + Sync),
    starts: Vec<Vec<f64>>,
    keep: usize,
    label: &str,
    progress: bool,
) -> MlFit {
    let t0 = std::time::Instant::now();
    let params = model.params(dt);
    let passes = std::sync::atomic::AtomicUsize::new(0);
    let best = std::sync::Mutex::new(f64::NEG_INFINITY);
    let pb = Progress::counter(label, "likelihood passes", progress);
    let raw = |x: &[f64]| {
        let theta: Vec<f64> = x.iter().map(|v| v.exp()).collect();
        let v = ll(&model.state_space(&theta, dt));
        let n = passes.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        let mut b = best.lock().unwrap_or_else(|e| e.into_inner());
        if v > *b {
            *b = v;
        }
        pb.count(n as u64, &format!("best ln L {:.6e}", *b));
        v
    };
    let bounded = |x: &[f64]| {
        let inside = x.iter().zip(&params).all(|(v, p)| {
            let (lo, hi) = ln_prior(p);
            *v >= lo && *v <= hi
        });
        if inside {
            raw(x)
        } else {
            f64::NEG_INFINITY
        }
    };
    use rayon::prelude::*;
    let all: Vec<Vec<f64>> = starts.iter().map(|s| s.iter().zip(&params).map(|(v, p)| v.clamp(p.prior.0, p.prior.1)).collect()).collect();
    let mut cands: Vec<(Vec<f64>, f64)> = all
        .into_par_iter()
        .map(|s| {
            let x: Vec<f64> = s.iter().map(|v| v.ln()).collect();
            let v = bounded(&x);
            (x, v)
        })
        .collect();
    cands.sort_by(|a, b| b.1.total_cmp(&a.1));
    let dim = params.len();
    let fits: Vec<(Vec<f64>, f64)> = cands
        .into_par_iter()
        .take(keep.max(1))
        .map(|(x, _)| {
            let mut x = x;
            // restarted at smaller steps: the Hessian below needs the optimum itself (off it, on the
            // shoulder of a ridge, the information was not positive definite)
            for scale in [1.0, 0.2, 0.05] {
                x = nelder_mead(&bounded, &x, scale, 1e-6, 300 * dim);
            }
            let v = bounded(&x);
            (x, v)
        })
        .collect();
    let (x, ln_l) = fits.into_iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((vec![0.0; dim], f64::NEG_INFINITY));
    let hm = hessian(&raw, &x, ln_l, 1e-3);
    pb.finish();
    let info = nalgebra::DMatrix::from_fn(dim, dim, |i, j| -hm[i][j]);
    let ln_cov: Option<Vec<Vec<f64>>> = info.clone().cholesky().map(|ch| {
        let cov = ch.inverse();
        (0..dim).map(|i| (0..dim).map(|j| cov[(i, j)]).collect()).collect()
    });
    // without a positive-definite information, each parameter's conditional sigma 1/sqrt(I_dd), tripled
    // (the marginal is wider where parameters correlate), for the grid to start from; NaN where I_dd <= 0
    let ln_sd: Vec<f64> = match &ln_cov {
        Some(c) => (0..dim).map(|d| c[d][d].sqrt()).collect(),
        None => (0..dim).map(|d| if info[(d, d)] > 0.0 { 3.0 / info[(d, d)].sqrt() } else { f64::NAN }).collect(),
    };
    MlFit {
        theta: x.iter().map(|v| v.exp()).collect(),
        ln_l,
        ln_sd,
        ln_cov,
        passes: passes.load(std::sync::atomic::Ordering::Relaxed),
        seconds: t0.elapsed().as_secs_f64(),
        nested_from: Vec::new(),
    }
}

/// What the record says about one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Identified {
    Yes,
    /// The posterior runs into the prior's lower bound: not identified; the data bound it from above
    /// (95 % one-sided).
    UpperBound(f64),
    /// It runs into the upper bound: bounded from below only.
    LowerBound(f64),
    /// It runs into both: the data say nothing.
    Neither,
    /// The grid cut it inside the prior (mass at a grid edge when the run budget, [`MAX_RUNS`], was
    /// spent): the record may or may not identify it; the grid's moments describe the cut posterior.
    Cut,
}

impl Identified {
    /// From whether the posterior runs into the prior's (lower, upper) bound, with the one-sided 95 %
    /// bound from the marginal (`p_marg` over the log-spaced `axis`) that the data do give.
    fn from_bounds(at: (bool, bool), axis: &[f64], p_marg: &[f64]) -> Identified {
        match at {
            (false, false) => Identified::Yes,
            (true, false) => Identified::UpperBound(quantile(axis, p_marg, 0.95)),
            (false, true) => Identified::LowerBound(quantile(axis, p_marg, 0.05)),
            (true, true) => Identified::Neither,
        }
    }
}

/// One parameter's posterior on the grid.
#[derive(Debug, Clone)]
pub struct ParamPosterior {
    pub param: Param,
    /// Posterior mean and standard deviation of theta (natural units).
    pub mean: f64,
    pub std: f64,
    /// Posterior mean and standard deviation of ln theta: the scale on which the prior is uniform and
    /// the posterior of a scale parameter (a variance, a time constant) is near-Gaussian; exp(ln_mean)
    /// is the posterior's geometric mean, exp(ln_std) its multiplicative spread.
    pub ln_mean: f64,
    pub ln_std: f64,
    pub map: f64,
    /// Central 95 % credible interval.
    pub lo: f64,
    pub hi: f64,
    pub ml: f64,
    /// The CRB on theta (theta_ML x the CRB of ln theta).
    pub ml_sd: f64,
    pub identified: Identified,
    /// False where the axis-aligned grid's last run left the posterior's central 95 % under three grid
    /// steps ([`RESOLVED`]): mean, spread and interval are then the grid's (a correlated posterior
    /// between its few points in six or seven dimensions falls on one of them), not a measurement of
    /// the posterior, and [`param_words`] says so and gives the ML point and its CRB beside them.
    /// Always true on the principal-axes lattice, whose spacing is in the posterior's own sigmas.
    pub resolved: bool,
    /// The marginal posterior over the grid's axis (probabilities per grid value).
    pub axis: Vec<f64>,
    pub marginal: Vec<f64>,
}

/// A pass of [`select`] that a finer one replaced.
#[derive(Debug, Clone)]
pub struct EarlierPass {
    pub layout: String,
    /// Along the CRB's principal axes ([`fit_model`]); else the axis-aligned grid.
    pub rotated: bool,
    pub hypotheses: usize,
    pub ln_evidence: f64,
}

/// One model fitted on one axis.
pub struct ModelFit {
    pub model: Model,
    pub ml: MlFit,
    /// The hypotheses' parameters (natural units), in the order of `weights`.
    pub points: Vec<Vec<f64>>,
    /// The axis-aligned grid, when the hypotheses form one (see [`fit_model`]).
    pub grid: Option<NdGrid>,
    /// How the hypotheses are laid out, in words (short: a figure title's; the lattice's extents are in
    /// `how`).
    pub layout: String,
    /// The passes of [`select`] over this model that this fit replaced, in order (the ranking pass, a
    /// contender's refinement), each with its layout and evidence.
    pub earlier: Vec<EarlierPass>,
    pub ln_evidence: f64,
    pub params: Vec<ParamPosterior>,
    /// Posterior correlation of ln theta between parameters.
    pub ln_corr: Vec<Vec<f64>>,
    /// The most correlated pair and its 2-D marginal (row-major, first index the first parameter's).
    pub pair: Option<(usize, usize, Vec<f64>)>,
    /// The normalised posterior over the grid.
    pub weights: Vec<f64>,
    pub engine: String,
    pub bank_seconds: f64,
    /// Bank runs (1 + grid adjustments) and the hypotheses they ran in all.
    pub runs: usize,
    pub hypotheses_run: usize,
    pub how: String,
    /// What the last run left unresolved when the run budget ([`MAX_RUNS`]) was spent: a parameter
    /// still at a grid edge inside the prior (its posterior cut) or under three grid steps (its spread
    /// and evidence less accurate). Empty when the grid met both conditions.
    pub unresolved: Vec<String>,
    /// The evidence by importance sampling, the check of `ln_evidence` ([`super::evidence`]; set by
    /// [`select`] once the model's last pass has run).
    pub sampled: Option<SampledEvidence>,
}

impl ModelFit {
    /// Every parameter identified: no posterior runs into a prior bound or is cut by the grid
    /// ([`Identified::Cut`]: a cut posterior may run into a bound beyond the grid). A model with a component the
    /// record cannot tell from absent (its variance at the prior's floor) or from another component (a
    /// Gauss-Markov time constant at the prior's ceiling is a random walk) contains a sub-model with
    /// the same likelihood; its evidence then depends on how much of the prior that component spends
    /// where it is harmless, which the data do not decide (Lindley's paradox), so within a near-tie
    /// (ln Z within [`STRONG_EVIDENCE`]) `auto` prefers the models the record fully identifies. Beyond
    /// it the evidence decides: on the ADIS16405 record every composite model has a parameter at a
    /// prior bound and is still ahead of the paper's by 1.4e4 nats.
    pub fn all_identified(&self) -> bool {
        self.unidentified() == 0
    }
    /// The evidence the check stands by: the sampled one where it contradicts the grid's
    /// ([`evidence::Agreement::GridLow`], [`evidence::Agreement::GridHigh`]), else the grid's.
    pub fn checked_evidence(&self) -> f64 {
        match &self.sampled {
            Some(e) if e.agreement(self.ln_evidence).contradicts() => e.ln_z,
            _ => self.ln_evidence,
        }
    }
    /// How many parameters the record does not identify (each not [`Identified::Yes`]).
    pub fn unidentified(&self) -> usize {
        self.params.iter().filter(|p| p.identified != Identified::Yes).count()
    }
}

struct Analysis {
    weights: Vec<f64>,
    ln_sum: f64,
    marginals: Vec<Vec<f64>>,
    ln_mean: Vec<f64>,
    ln_sd: Vec<f64>,
    ln_corr: Vec<Vec<f64>>,
    map: usize,
}

fn analyse(grid: &NdGrid, ll: &[f64]) -> Analysis {
    let dim = grid.dim();
    let (map, max) = ll.iter().enumerate().fold((0, f64::NEG_INFINITY), |(bi, bv), (i, &v)| if v > bv { (i, v) } else { (bi, bv) });
    let mut weights: Vec<f64> = ll.iter().map(|v| (v - max).exp()).collect();
    let total: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= total);
    let ln_axes: Vec<Vec<f64>> = grid.axes.iter().map(|a| a.iter().map(|v| v.ln()).collect()).collect();
    let mut marginals: Vec<Vec<f64>> = grid.axes.iter().map(|a| vec![0.0; a.len()]).collect();
    let mut s1 = vec![0.0; dim];
    let mut s2 = vec![vec![0.0; dim]; dim];
    let mut c = vec![0usize; dim];
    for &w in &weights {
        for d in 0..dim {
            marginals[d][c[d]] += w;
            let x = ln_axes[d][c[d]];
            s1[d] += w * x;
            for e in 0..=d {
                s2[d][e] += w * x * ln_axes[e][c[e]];
            }
        }
        // odometer: the last parameter varies fastest
        for d in (0..dim).rev() {
            c[d] += 1;
            if c[d] < grid.axes[d].len() {
                break;
            }
            c[d] = 0;
        }
    }
    let ln_sd: Vec<f64> = (0..dim).map(|d| (s2[d][d] - s1[d] * s1[d]).max(0.0).sqrt()).collect();
    let ln_corr = (0..dim)
        .map(|d| {
            (0..dim)
                .map(|e| {
                    let (a, b) = (d.max(e), d.min(e));
                    let cov = s2[a][b] - s1[a] * s1[b];
                    if ln_sd[d] > 0.0 && ln_sd[e] > 0.0 {
                        cov / (ln_sd[d] * ln_sd[e])
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    Analysis { weights, ln_sum: max + total.ln(), marginals, ln_mean: s1, ln_sd, ln_corr, map }
}

/// The `p`-quantile of a marginal over a log-spaced axis, each value's mass spread uniformly over its
/// cell in ln theta.
fn quantile(axis: &[f64], p_marg: &[f64], p: f64) -> f64 {
    let h = if axis.len() > 1 { (axis[axis.len() - 1] / axis[0]).ln() / (axis.len() - 1) as f64 } else { 0.0 };
    let mut acc = 0.0;
    for (k, &m) in p_marg.iter().enumerate() {
        if acc + m >= p && m > 0.0 {
            let frac = (p - acc) / m;
            return (axis[k].ln() + (frac - 0.5) * h).exp();
        }
        acc += m;
    }
    axis[axis.len() - 1]
}

/// One bank run of either grid layout: progress, the software-adapter note, and the refusal of a
/// non-finite log-likelihood (naming the hypothesis' parameters, `point(i)`).
fn run_bank(
    model: &Model,
    hyps: &[crate::model::composite::StateSpace],
    z: &[f64],
    opt: &Options,
    point: &dyn Fn(usize) -> Vec<f64>,
) -> Result<cb::Run> {
    let pb = Progress::new(hyps.len() as u64, &format!("bank {} ({} hypotheses)", model.name(), hyps.len()), opt.progress);
    let run = cb::run_hyps(opt.backend, hyps, z, opt.p0, &|m| pb.set(m as u64))?;
    pb.finish();
    if let Some(note) = &run.note {
        super::progress::note_once(note);
    }
    if let Some(bad) = run.log_likelihood.iter().position(|v| !v.is_finite()) {
        return Err(PipelineError::NonFinite {
            stage: "composite bank".into(),
            what: format!("ln L of hypothesis {bad} ({:?}) of {}", point(bad), model.name()),
            value: run.log_likelihood[bad],
        }
        .into());
    }
    Ok(run)
}

/// The pair (i, j), i < j, with the largest |correlation|.
fn most_correlated(corr: &[Vec<f64>]) -> (usize, usize) {
    let mut best = (0, 1, -1.0);
    for i in 0..corr.len() {
        for j in 0..i {
            if corr[i][j].abs() > best.2 {
                best = (j, i, corr[i][j].abs());
            }
        }
    }
    (best.0, best.1)
}

/// Bins of the marginal histograms of a rotated grid.
const ROTATED_BINS: usize = 24;
/// How far a rotated lattice may grow, in runs and in multiples of its first hypothesis count, before
/// the posterior is deemed too far from the CRB's Gaussian for this layout (each growth runs only the
/// new hypotheses).
const ROTATED_RUNS: usize = 4;
const ROTATED_GROWTH: usize = 6;
/// After [`ROTATED_RUNS`], the largest outer-slice mass (relative to its axis' peak slice) kept: a tail
/// cut there moves the moments by well under a tenth of a posterior sigma (the tail beyond the lattice,
/// decaying at least as fast as the slices inside, holds about that fraction of the mass a few sigmas
/// out), where the axis-aligned fallback on such a ridge can collapse a parameter onto one cell.
const ROTATED_TAIL: f64 = 1e-2;

/// How far inside the prior [CRB sigmas of ln theta] the ML point must lie on every parameter for
/// [`fit_rotated`]: a posterior truncated one sigma from its mode keeps a spread of 0.8 of the CRB's
/// (well above the half at which the lattice is too coarse for it); closer, the bounded optimum may be
/// the bound itself.
pub const ML_INSIDE: f64 = 1.0;

/// Points per principal axis of [`fit_rotated`]'s first lattice for `points` per parameter: odd (the ML
/// point is a hypothesis) and at least 5 (why: in [`fit_rotated`]). Two point counts with the same value
/// give the same lattice, so [`select`] does not run it twice.
pub fn rotated_points(points: usize) -> usize {
    if points.is_multiple_of(2) { points - 1 } else { points }.max(5)
}

/// Per parameter of a principal-axes lattice (hypotheses `lnx` in ln theta, posterior weights `w`,
/// lattice ln theta = mu + L u, step `h` in u): does the posterior run into the prior's (lower, upper)
/// bound. The lattice's coordinates along ln theta_d are not a grid, so they are binned at the largest
/// change one lattice step makes in ln theta_d (h max_j |L_dj|): the posterior runs into a bound when
/// the bin against it, within one such step of the bound, holds more than [`EDGE`] of the peak bin's
/// mass (the axis-aligned grid's test, per grid value).
fn bound_mass(params: &[Param], lnx: &[Vec<f64>], w: &[f64], l: &nalgebra::DMatrix<f64>, h: f64) -> Vec<(bool, bool)> {
    (0..params.len())
        .map(|d| {
            let (plo, phi) = ln_prior(&params[d]);
            let step = h * (0..params.len()).map(|j| l[(d, j)].abs()).fold(0.0, f64::max);
            let (a, b) = lnx.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x[d]), b.max(x[d])));
            let bins = (((b - a) / step).ceil() as usize).clamp(1, 4096);
            let width = ((b - a) / bins as f64).max(1e-12);
            let mut m = vec![0.0; bins];
            for (x, wi) in lnx.iter().zip(w) {
                m[(((x[d] - a) / width) as usize).min(bins - 1)] += wi;
            }
            let peak = m.iter().cloned().fold(0.0, f64::max);
            (a < plo + step && m[0] > EDGE * peak, b > phi - step && m[bins - 1] > EDGE * peak)
        })
        .collect()
}

/// Why [`fit_rotated`] gave the fit to the axis-aligned grid, and what its runs cost until then (counted
/// in the fallback's totals).
struct Declined {
    why: String,
    runs: usize,
    hypotheses_run: usize,
    bank_seconds: f64,
}

impl Declined {
    fn before_a_run(why: &str) -> Declined {
        Declined { why: why.into(), runs: 0, hypotheses_run: 0, bank_seconds: 0.0 }
    }
}

/// The bank on a grid along the posterior's principal axes: hypotheses ln theta = ln theta_ML + L u,
/// L L' the Cramer-Rao covariance of ln theta, u on a regular lattice of `points` per axis over +-k
/// (k = K_SIGMA + 1/2; each side of an axis whose outer slice still holds mass doubles its reach at the
/// same step, [`ROTATED_RUNS`], [`ROTATED_GROWTH`], [`ROTATED_TAIL`]). Where the
/// posterior is near-Gaussian in ln theta but its parameters are correlated (a random walk against a slow
/// Gauss-Markov term, a Gauss-Markov variance against its time constant), an axis-aligned grid spaced by
/// the marginal sigmas samples the ridge at several conditional sigmas per step, which biases the
/// moments and the evidence; here the spacing is 2k / (points - 1) sigmas along every principal axis, so
/// moments and ln Z are exact to e^(-2 pi^2 / h^2) (Poisson summation; 3e-9 at h = 1). Every cell has
/// the same volume h^d |L| in ln theta, so ln Z = ln sum L_i + d ln h + ln|L| - sum_d ln W_d over the
/// hypotheses inside the prior's box. Used when the information is positive definite and the ML point
/// lies [`ML_INSIDE`] CRB sigmas inside the prior on every parameter; otherwise `Err(why)` (the
/// axis-aligned grid with its widening, which also reports what is not identified, takes over and
/// records why). The lattice, the first or one grown along a tail, may reach past the prior: its cells
/// outside are dropped (the evidence is then the integral over the prior, as it must be), and a
/// parameter whose posterior runs into the bound ([`bound_mass`]) is reported bounded, exempt from the
/// check that its spread is at most twice the CRB's. Why: in six and seven dimensions the axis-aligned
/// grid that takes over puts a correlated posterior on one of its few points (ADIS16405 z,
/// wn+gm+osc+ma: ln Z 554 nats below its own ML, from a grown lattice declined; x and y,
/// the same model, whose ML oscillation frequency is at its floor, within a CRB sigma of it, or whose
/// information there is singular, still go to it and are flagged [`ParamPosterior::resolved`]).
fn fit_rotated(
    model: &Model,
    z: &[f64],
    dt: f64,
    opt: &Options,
    ml: &MlFit,
    points: usize,
) -> Result<std::result::Result<ModelFit, Declined>> {
    let params = model.params(dt);
    let dim = params.len();
    let Some(cov) = &ml.ln_cov else { return Ok(Err(Declined::before_a_run("the ML point's information is not positive definite"))) };
    let cm = nalgebra::DMatrix::from_fn(dim, dim, |i, j| cov[i][j]);
    let Some(ch) = cm.cholesky() else { return Ok(Err(Declined::before_a_run("the CRB covariance has no Cholesky factor"))) };
    let l = ch.l();
    let ln_det_l: f64 = (0..dim).map(|d| l[(d, d)].ln()).sum();
    let mu: Vec<f64> = ml.theta.iter().map(|v| v.ln()).collect();
    let sd: Vec<f64> = (0..dim).map(|d| cov[d][d].sqrt()).collect();
    // the ML point must lie at least ML_INSIDE CRB sigmas inside the prior on every parameter: the
    // lattice is laid out from the curvature at an interior maximum, and a bounded optimum near the
    // bound may be the bound itself, where the gradient is not zero and the Hessian is not the
    // posterior's (a component the record cannot tell from absent, its variance at the floor)
    if let Some(d) = (0..dim).find(|&d| {
        let (plo, phi) = ln_prior(&params[d]);
        !(mu[d] - ML_INSIDE * sd[d] > plo && mu[d] + ML_INSIDE * sd[d] < phi)
    }) {
        let why = format!("the ML point's {} is within {ML_INSIDE} CRB sigma of the prior's bound", params[d].name);
        return Ok(Err(Declined::before_a_run(&why)));
    }
    // odd, so the ML point is a hypothesis; the lattice u = h i, i in lo..=hi per principal axis, starts
    // at +-k0 sigmas, and each side that still carries mass doubles its reach (the step fixed; a
    // posterior with a long tail along a ridge, a random walk traded for a slower Gauss-Markov term,
    // is followed without coarsening the core), up to ROTATED_GROWTH x the first lattice's hypotheses
    // at least 5 per axis (step 2.25 sigmas): 3 would put the only neighbours of the ML point at 4.5
    // sigmas (weight e^-10), a posterior no wider than one cell, so a 6- or 7-parameter model's rotated
    // lattice at 4 points per parameter was always declined (as the axis-aligned grid's 4-point floor,
    // this lets such a model's bank exceed the budget: 5^6 = 15,625, 5^7 = 78,125)
    let n = rotated_points(points);
    let k0 = K_SIGMA + 0.5;
    let half = ((n - 1) / 2) as i64;
    let h = k0 / half as f64;
    let cap = ROTATED_GROWTH.saturating_mul(n.saturating_pow(dim as u32));
    let (mut lo, mut hi) = (vec![-half; dim], vec![half; dim]);
    // ln L of every lattice point run so far: a grown lattice runs only its new points
    let mut cache: std::collections::HashMap<Vec<i64>, f64> = std::collections::HashMap::new();
    let (mut runs, mut hyps_run, mut bank_seconds) = (0, 0, 0.0);
    let mut engine = String::new();
    let mut how = vec![format!(
        "ML ln L {:.6e} at {}; grid along the CRB's principal axes, {n}^{dim} over +-{k0} sigmas (step {h:.3})",
        ml.ln_l,
        params.iter().zip(&ml.theta).map(|(p, v)| format!("{} {v:.3e}", p.name)).collect::<Vec<_>>().join(", ")
    )];
    let n_valid = z.iter().filter(|v| v.is_finite()).count() as u64;
    loop {
        let counts: Vec<usize> = (0..dim).map(|d| (hi[d] - lo[d] + 1) as usize).collect();
        let shape = counts.iter().map(|c| c.to_string()).collect::<Vec<_>>().join("x");
        let total = counts.iter().try_fold(1usize, |a, &c| a.checked_mul(c)).unwrap_or(usize::MAX);
        if total > cap {
            let why = format!("the posterior's tails need a lattice of {shape} (over {ROTATED_GROWTH}x the first)");
            return Ok(Err(Declined { why, runs, hypotheses_run: hyps_run, bank_seconds }));
        }
        let mut cells: Vec<Vec<i64>> = Vec::with_capacity(total);
        let mut pts: Vec<Vec<f64>> = Vec::with_capacity(total);
        let mut c = lo.clone();
        for _ in 0..total {
            let u: Vec<f64> = c.iter().map(|&ci| h * ci as f64).collect();
            let x: Vec<f64> = (0..dim).map(|i| mu[i] + (0..=i).map(|j| l[(i, j)] * u[j]).sum::<f64>()).collect();
            // the lattice may reach past the prior, the first one (an ML point a few sigmas from a
            // bound) as a grown one (along a tail, a Gauss-Markov time constant's towards the walk it
            // becomes): its cells outside are dropped, and a parameter whose posterior runs into the
            // bound is reported bounded, not identified
            let inside = x.iter().zip(&params).all(|(v, p)| {
                let (plo, phi) = ln_prior(p);
                *v >= plo && *v <= phi
            });
            if inside {
                pts.push(x.iter().map(|v| v.exp()).collect());
                cells.push(c.clone());
            }
            for d in (0..dim).rev() {
                c[d] += 1;
                if c[d] <= hi[d] {
                    break;
                }
                c[d] = lo[d];
            }
        }
        let new: Vec<usize> = (0..cells.len()).filter(|&i| !cache.contains_key(&cells[i])).collect();
        memory::check_bytes_in(
            &format!("{} grid {shape}", model.name()),
            new.len() as u64,
            cb::fast::BYTES_PER_HYPOTHESIS as u64 + 8 * dim as u64 + 16,
            opt.backend.name(),
            n_valid * 8,
            dim as u32,
        )?;
        if !new.is_empty() {
            let _scope = Scope::enter(&format!("principal-axes lattice {shape}"));
            let hyps: Vec<crate::model::composite::StateSpace> = new.iter().map(|&i| model.state_space(&pts[i], dt)).collect();
            let run = run_bank(model, &hyps, z, opt, &|i| pts[new[i]].clone())?;
            for (&i, &v) in new.iter().zip(&run.log_likelihood) {
                cache.insert(cells[i].clone(), v);
            }
            hyps_run += hyps.len();
            bank_seconds += run.seconds;
            engine = run.engine;
        }
        runs += 1;
        let ll: Vec<f64> = cells.iter().map(|c| cache[c]).collect();
        let (map, max) = ll.iter().enumerate().fold((0, f64::NEG_INFINITY), |(bi, bv), (i, &v)| if v > bv { (i, v) } else { (bi, bv) });
        let mut w: Vec<f64> = ll.iter().map(|v| (v - max).exp()).collect();
        let tot: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= tot);
        // mass per u-slice, for the shell test
        let mut slices: Vec<Vec<f64>> = counts.iter().map(|&c| vec![0.0; c]).collect();
        for (cell, &wi) in cells.iter().zip(&w) {
            for d in 0..dim {
                slices[d][(cell[d] - lo[d]) as usize] += wi;
            }
        }
        // each outer slice's mass relative to its axis' peak slice
        let shell: Vec<(f64, f64)> = (0..dim)
            .map(|d| {
                let peak = slices[d].iter().cloned().fold(0.0, f64::max);
                (slices[d][0] / peak, slices[d][counts[d] - 1] / peak)
            })
            .collect();
        let grown: Vec<String> = shell
            .iter()
            .enumerate()
            .flat_map(|(d, &(a, b))| [(a > EDGE).then(|| format!("-u{}", d + 1)), (b > EDGE).then(|| format!("+u{}", d + 1))])
            .flatten()
            .collect();
        if !grown.is_empty() && runs < ROTATED_RUNS {
            for (d, &(a, b)) in shell.iter().enumerate() {
                if a > EDGE {
                    lo[d] *= 2;
                }
                if b > EDGE {
                    hi[d] *= 2;
                }
            }
            how.push(format!("run {runs}: mass on the outer shell, reach doubled along {}", grown.join(" ")));
            continue;
        }
        // the run budget spent: a tail cut at under ROTATED_TAIL of the peak slice is kept (and named);
        // more, and the posterior is not the near-Gaussian one this layout assumes
        let worst = shell.iter().enumerate().map(|(d, &(a, b))| (d, a.max(b))).fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m });
        if worst.1 > ROTATED_TAIL {
            let why = format!("mass on the outer shell after {runs} runs ({:.1e} of the peak along u{})", worst.1, worst.0 + 1);
            return Ok(Err(Declined { why, runs, hypotheses_run: hyps_run, bank_seconds }));
        }
        let tail_cut =
            (worst.1 > EDGE).then(|| format!("posterior tail cut at {:.1e} of the peak along principal axis u{}", worst.1, worst.0 + 1));
        let ln_prior_w: f64 = params.iter().map(|p| ln_prior(p).1 - ln_prior(p).0).map(f64::ln).sum();
        let ln_evidence = max + tot.ln() + dim as f64 * h.ln() + ln_det_l - ln_prior_w;
        // moments, correlations, binned marginals
        let lnx: Vec<Vec<f64>> = pts.iter().map(|p| p.iter().map(|v| v.ln()).collect()).collect();
        let m1: Vec<f64> = (0..dim).map(|d| lnx.iter().zip(&w).map(|(x, wi)| wi * x[d]).sum()).collect();
        let ln_sd_post: Vec<f64> =
            (0..dim).map(|d| lnx.iter().zip(&w).map(|(x, wi)| wi * (x[d] - m1[d]).powi(2)).sum::<f64>().sqrt()).collect();
        let bound = bound_mass(&params, &lnx, &w, &l, h);
        let bounded: Vec<String> = (0..dim)
            .filter(|&d| bound[d] != (false, false))
            .map(|d| {
                let side = match bound[d] {
                    (true, true) => "floor and ceiling",
                    (true, false) => "floor",
                    _ => "ceiling",
                };
                format!("{} at its {side}", params[d].name)
            })
            .collect();
        if !bounded.is_empty() {
            how.push(format!("the posterior runs into the prior: {}", bounded.join(", ")));
        }
        // the layout assumes the posterior's core is the CRB's Gaussian: its spread above half the CRB
        // on every parameter (narrower, and the lattice, spaced in CRB sigmas, is too coarse for it),
        // and below twice the CRB on every parameter not bounded by the prior unless the lattice grew
        // (a posterior that wide without growing means the CRB does not describe it; one the lattice
        // followed along a tail is held, the outer slices tested above: ADIS16405 z's wn+gm+osc+ma,
        // gm1_var at 3.1 CRBs); else the axis-aligned grid (which adapts to any shape) takes
        // over
        let grew = (0..dim).any(|d| lo[d] != -half || hi[d] != half);
        let off = |d: usize| {
            let narrow = ln_sd_post[d] <= 0.5 * sd[d];
            let wide = !grew && bound[d] == (false, false) && ln_sd_post[d] >= 2.0 * sd[d];
            narrow || wide || !ln_sd_post[d].is_finite()
        };
        if let Some(d) = (0..dim).find(|&d| off(d)) {
            let why = format!(
                "{}'s posterior spread in ln theta {:.3} is not within a factor 2 of its CRB {:.3}{}",
                params[d].name,
                ln_sd_post[d],
                sd[d],
                if grew { " (below half of it, on a grown lattice)" } else { "" }
            );
            return Ok(Err(Declined { why, runs, hypotheses_run: hyps_run, bank_seconds }));
        }
        let ln_corr: Vec<Vec<f64>> = (0..dim)
            .map(|i| {
                (0..dim)
                    .map(|j| {
                        let cv: f64 = lnx.iter().zip(&w).map(|(x, wi)| wi * (x[i] - m1[i]) * (x[j] - m1[j])).sum();
                        cv / (ln_sd_post[i] * ln_sd_post[j]).max(1e-300)
                    })
                    .collect()
            })
            .collect();
        // the marginal histograms span the hypotheses' range in each ln theta
        let bins: Vec<(f64, f64)> = (0..dim)
            .map(|d| {
                let (a, b) = lnx.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x[d]), b.max(x[d])));
                (a, ((b - a) / ROTATED_BINS as f64).max(1e-12))
            })
            .collect();
        let bin_of = |d: usize, x: f64| (((x - bins[d].0) / bins[d].1).floor().max(0.0) as usize).min(ROTATED_BINS - 1);
        let post: Vec<ParamPosterior> = params
            .iter()
            .enumerate()
            .map(|(d, p)| {
                let axis: Vec<f64> = (0..ROTATED_BINS).map(|b| (bins[d].0 + (b as f64 + 0.5) * bins[d].1).exp()).collect();
                let mut marg = vec![0.0; ROTATED_BINS];
                for (x, wi) in lnx.iter().zip(&w) {
                    marg[bin_of(d, x[d])] += wi;
                }
                let mean: f64 = pts.iter().zip(&w).map(|(x, wi)| wi * x[d]).sum();
                let var: f64 = pts.iter().zip(&w).map(|(x, wi)| wi * (x[d] - mean).powi(2)).sum();
                ParamPosterior {
                    param: p.clone(),
                    mean,
                    std: var.sqrt(),
                    ln_mean: m1[d],
                    ln_std: ln_sd_post[d],
                    map: pts[map][d],
                    lo: quantile(&axis, &marg, 0.025),
                    hi: quantile(&axis, &marg, 0.975),
                    ml: ml.theta[d],
                    ml_sd: ml.theta[d] * ml.ln_sd[d],
                    identified: Identified::from_bounds(bound[d], &axis, &marg),
                    resolved: true,
                    axis,
                    marginal: marg,
                }
            })
            .collect();
        let pair = (dim >= 2).then(|| {
            let (bi, bj) = most_correlated(&ln_corr);
            let mut m2 = vec![0.0; ROTATED_BINS * ROTATED_BINS];
            for (x, wi) in lnx.iter().zip(&w) {
                m2[bin_of(bi, x[bi]) * ROTATED_BINS + bin_of(bj, x[bj])] += wi;
            }
            (bi, bj, m2)
        });
        return Ok(Ok(ModelFit {
            model: model.clone(),
            ml: ml.clone(),
            layout: format!(
                "{} along the CRB's principal axes, step {h:.3} sigmas ({} inside the prior)",
                if counts.iter().all(|&c| c == n) { format!("{n}^{dim}") } else { shape },
                pts.len()
            ),
            earlier: Vec::new(),
            points: pts,
            grid: None,
            ln_evidence,
            params: post,
            ln_corr,
            pair,
            weights: w,
            engine,
            bank_seconds,
            runs,
            hypotheses_run: hyps_run,
            how: {
                let extents: Vec<String> = (0..dim).map(|d| format!("[{:.2}, {:.2}]", h * lo[d] as f64, h * hi[d] as f64)).collect();
                how.push(format!("u in {}", extents.join(" x ")));
                how.join("; ")
            },
            unresolved: tail_cut.into_iter().collect(),
            sampled: None,
        }));
    }
}

/// Fits `model` on one axis' readings `z` (interval `dt` [s]) given its ML fit: grid choice, bank runs,
/// posterior, evidence ([module docs](self)).
///
/// `points` per parameter; `start`: the grid's ranges (natural units) to begin from instead of the ML
/// +- k CRB box (the ranking pass's final grid, when the chosen model is run again finer).
pub fn fit_model(model: &Model, z: &[f64], dt: f64, opt: &Options, ml: MlFit, points: usize, start: Option<&NdGrid>) -> Result<ModelFit> {
    let declined = match start {
        None => match fit_rotated(model, z, dt, opt, &ml, points)? {
            Ok(f) => return Ok(f),
            Err(d) => Some(d),
        },
        Some(_) => None,
    };
    let params = model.params(dt);
    let dim = params.len();
    let ln10 = std::f64::consts::LN_10;
    let from_ml: Vec<(f64, f64)> = params
        .iter()
        .enumerate()
        .map(|(d, p)| {
            let (plo, phi) = ln_prior(p);
            let c = ml.theta[d].ln();
            let sd = ml.ln_sd[d];
            let half = if sd.is_finite() && K_SIGMA * sd < 3.0 * ln10 { (K_SIGMA * sd).max(0.01 * ln10) } else { 3.0 * ln10 };
            // an ML point on a prior bound gets the whole width on the inside
            if c - half < plo {
                (plo, (plo + 2.0 * half).min(phi))
            } else if c + half > phi {
                ((phi - 2.0 * half).max(plo), phi)
            } else {
                (c - half, c + half)
            }
        })
        .collect();
    let mut ranges = match start {
        Some(g) => g.axes.iter().map(|a| (a[0].ln(), a[a.len() - 1].ln())).collect(),
        None => from_ml,
    };
    let mut how = vec![format!(
        "ML ln L {:.6e} at {}; grid {}, {points} per parameter",
        ml.ln_l,
        params.iter().zip(&ml.theta).map(|(p, v)| format!("{} {v:.3e}", p.name)).collect::<Vec<_>>().join(", "),
        if start.is_some() { "from the given ranges".to_string() } else { format!("ML +-{K_SIGMA} CRB sigmas") }
    )];
    // the declined principal-axes runs count in the totals, not in this grid's MAX_RUNS
    if let Some(d) = &declined {
        how.push(format!("principal-axes grid declined: {}", d.why));
    }
    let spent = declined.unwrap_or_else(|| Declined::before_a_run("not tried")); // nothing spent when not tried
    let (mut runs, mut hyps_run, mut bank_seconds) = (0, 0, 0.0);
    let mut engine;
    let n_valid = z.iter().filter(|v| v.is_finite()).count() as u64;
    loop {
        let grid = NdGrid::log_spaced(&ranges.iter().map(|(a, b)| (a.exp(), b.exp())).collect::<Vec<_>>(), &vec![points; dim])?;
        memory::check_bytes_in(
            &format!("{} grid {points}^{dim}", model.name()),
            grid.len() as u64,
            GRID_BYTES_PER_HYPOTHESIS,
            opt.backend.name(),
            n_valid * 8,
            dim as u32,
        )?;
        let run = {
            let _scope = Scope::enter(&format!("axis-aligned grid, run {}", runs + 1));
            run_bank(model, &grid.state_spaces(model, dt), z, opt, &|i| grid.point(i))?
        };
        runs += 1;
        hyps_run += grid.len();
        bank_seconds += run.seconds;
        engine = run.engine.clone();
        let a = analyse(&grid, &run.log_likelihood);
        // the next ranges: (parameter, true: widened (at a grid edge inside the prior) / false: refined
        // (under three grid steps)); and the parameters under three steps that too few points per
        // parameter leave as they are
        let mut next = ranges.clone();
        let mut changed: Vec<(usize, bool)> = Vec::new();
        let mut coarse: Vec<usize> = Vec::new();
        // per parameter: does the marginal carry mass at its low / high grid edge
        let mass: Vec<(bool, bool)> = a
            .marginals
            .iter()
            .map(|m| {
                let peak = m.iter().cloned().fold(0.0, f64::max);
                (m[0] > EDGE * peak, m[m.len() - 1] > EDGE * peak)
            })
            .collect();
        for d in 0..dim {
            let (plo, phi) = ln_prior(&params[d]);
            let (lo, hi) = ranges[d];
            let w = hi - lo;
            let h = grid.ln_step(d);
            let (at_lo, at_hi) = (mass[d].0 && lo > plo + 1e-9, mass[d].1 && hi < phi - 1e-9);
            if at_lo || at_hi {
                if at_lo {
                    next[d].0 = (lo - w).max(plo);
                }
                if at_hi {
                    next[d].1 = (hi + w).min(phi);
                }
                changed.push((d, true));
            } else if a.ln_sd[d] < 3.0 * h && 0.5 * w > 6.0 * a.ln_sd[d].max(h) {
                // a posterior on one or two grid values says only that its sigma is below a step: at
                // least +-2 steps around its mean
                let half = ((K_SIGMA + 0.5) * a.ln_sd[d]).max(2.0 * h);
                next[d] = ((a.ln_mean[d] - half).max(plo), (a.ln_mean[d] + half).min(phi));
                changed.push((d, false));
            } else if a.ln_sd[d] < RESOLVED * h {
                // the rule above needs more than 13 points per parameter to narrow
                coarse.push(d);
            }
        }
        if !changed.is_empty() && runs < MAX_RUNS {
            ranges = next;
            let words: Vec<String> =
                changed.iter().map(|&(d, wide)| format!("{} {}", params[d].name, if wide { "widened" } else { "narrowed" })).collect();
            how.push(format!("run {runs}: {}", words.join(", ")));
            continue;
        }
        let unresolved: Vec<String> = changed
            .iter()
            .map(|&(d, wide)| format!("{} {}", params[d].name, if wide { "cut at the grid's edge" } else { "under three grid steps" }))
            .chain(coarse.iter().map(|&d| format!("{} under three grid steps", params[d].name)))
            .collect();
        if !unresolved.is_empty() {
            how.push(format!("left after run {runs}: {}", unresolved.join(", ")));
        }
        let ln_evidence = a.ln_sum
            + params
                .iter()
                .enumerate()
                .map(|(d, p)| {
                    let (plo, phi) = ln_prior(p);
                    (grid.ln_step(d) / (phi - plo)).ln()
                })
                .sum::<f64>();
        let map_point = grid.point(a.map);
        let post: Vec<ParamPosterior> = params
            .iter()
            .enumerate()
            .map(|(d, p)| {
                let axis = grid.axes[d].clone();
                let marg = a.marginals[d].clone();
                let mean: f64 = axis.iter().zip(&marg).map(|(x, w)| x * w).sum();
                let var: f64 = axis.iter().zip(&marg).map(|(x, w)| w * (x - mean).powi(2)).sum();
                let (plo, phi) = ln_prior(p);
                let (mass_lo, mass_hi) = mass[d];
                let edge_lo = mass_lo && ranges[d].0 <= plo + 1e-9;
                let edge_hi = mass_hi && ranges[d].1 >= phi - 1e-9;
                let cut = (mass_lo && !edge_lo) || (mass_hi && !edge_hi);
                let identified = if cut { Identified::Cut } else { Identified::from_bounds((edge_lo, edge_hi), &axis, &marg) };
                ParamPosterior {
                    param: p.clone(),
                    mean,
                    std: var.sqrt(),
                    ln_mean: a.ln_mean[d],
                    ln_std: a.ln_sd[d],
                    map: map_point[d],
                    lo: quantile(&axis, &marg, 0.025),
                    hi: quantile(&axis, &marg, 0.975),
                    ml: ml.theta[d],
                    ml_sd: ml.theta[d] * ml.ln_sd[d],
                    identified,
                    resolved: a.ln_sd[d] >= RESOLVED * grid.ln_step(d),
                    axis,
                    marginal: marg,
                }
            })
            .collect();
        let pair = (dim >= 2).then(|| {
            let (bi, bj) = most_correlated(&a.ln_corr);
            let (ni, nj) = (grid.axes[bi].len(), grid.axes[bj].len());
            let mut m2 = vec![0.0; ni * nj];
            for (k, &w) in a.weights.iter().enumerate() {
                let c = grid.coords(k);
                m2[c[bi] * nj + c[bj]] += w;
            }
            (bi, bj, m2)
        });
        return Ok(ModelFit {
            model: model.clone(),
            ml,
            points: (0..grid.len()).map(|i| grid.point(i)).collect(),
            layout: format!("axis-aligned log grid {points}^{dim}"),
            earlier: Vec::new(),
            grid: Some(grid),
            ln_evidence,
            params: post,
            ln_corr: a.ln_corr,
            pair,
            weights: a.weights,
            engine,
            bank_seconds: bank_seconds + spent.bank_seconds,
            runs: runs + spent.runs,
            hypotheses_run: hyps_run + spent.hypotheses_run,
            how: how.join("; "),
            unresolved,
            sampled: None,
        });
    }
}

/// One candidate of a model selection.
pub struct Candidate {
    pub model: Model,
    pub ml: MlFit,
    /// The fit, unless skipped ([module docs](self)).
    pub fit: Option<ModelFit>,
    /// Posterior model probability (equal model priors); for a skipped model an upper bound.
    pub probability: f64,
}

/// The models of one axis ranked by evidence.
pub struct Selection {
    pub candidates: Vec<Candidate>,
    /// Index of the chosen candidate: the given model, or with `auto`, among the models whose evidence
    /// is within [`STRONG_EVIDENCE`] of the best, the fewest unidentified parameters first
    /// ([`ModelFit::unidentified`]; the fully identified ones, then the others), then the highest evidence.
    pub chosen: usize,
    /// Index of the highest-evidence candidate.
    pub evidence_best: usize,
    /// The choice the same rule makes on each model's [`ModelFit::checked_evidence`]: where it differs
    /// from `chosen`, a grid's ln Z that importance sampling contradicts decided it.
    pub chosen_if_sampled: usize,
}

impl Selection {
    pub fn chosen(&self) -> &ModelFit {
        self.candidates[self.chosen].fit.as_ref().expect("the chosen model was run")
    }
    /// The paper's model's fit, when it was among the candidates.
    pub fn paper(&self) -> Option<&ModelFit> {
        self.candidates.iter().find(|c| c.model == Model::paper()).and_then(|c| c.fit.as_ref())
    }
}

/// The catalogue members that `forced` nests ([`nested_start`]) and that are not among `models`: their ML
/// fits start the forced model's, so that its ML is the one `auto` would find were it a catalogue
/// member. Why: a forced model's fit had only the paper's model's point beside the generic starts, and
/// an eight-parameter model's likelihood has ridges (an oscillation at its frequency floor is a
/// Gauss-Markov term) that the chain of nested optima climbs and a generic start may not.
pub fn stepping_stones(forced: &Model, models: &[Model], dt: f64) -> Vec<Model> {
    crate::model::composite::catalogue()
        .into_iter()
        .filter(|m| m != forced && !models.contains(m) && nested_start(forced, m, &vec![1.0; m.dim()], dt).is_some())
        .collect()
}

/// Fits every model on one axis (ML fits first, then the banks in order of maximum likelihood, skipping
/// those that cannot win) and ranks them by evidence.
pub fn select(models: &[Model], forced: Option<&Model>, z: &[f64], dt: f64, opt: &Options) -> Result<Selection> {
    // ML fits in order of dimension, each also started from the optimum of every model it nests; a
    // forced model also from the catalogue members it nests (`stepping_stones`: ML fits only, no bank)
    let stones = forced.map_or_else(Vec::new, |f| stepping_stones(f, models, dt));
    let mut by_dim: Vec<(&Model, bool)> = models.iter().map(|m| (m, true)).chain(stones.iter().map(|m| (m, false))).collect();
    by_dim.sort_by_key(|(m, _)| m.dim());
    let mut all_mls: Vec<(Model, MlFit, bool)> = Vec::new();
    for (m, candidate) in by_dim {
        let (names, extra): (Vec<String>, Vec<Vec<f64>>) =
            all_mls.iter().filter_map(|(sub, ml, _)| nested_start(m, sub, &ml.theta, dt).map(|s| (sub.name(), s))).unzip();
        let mut ml = ml_fit_from(m, z, dt, opt.p0, opt.progress, &extra);
        ml.nested_from = names;
        all_mls.push((m.clone(), ml, candidate));
    }
    let mut mls: Vec<(Model, MlFit)> = all_mls.into_iter().filter(|(_, _, c)| *c).map(|(m, ml, _)| (m, ml)).collect();
    mls.sort_by(|a, b| b.1.ln_l.total_cmp(&a.1.ln_l));
    // the ranking pass: a bank of at most RANK_BUDGET hypotheses from the ML point
    let rank = |model: &Model, ml: &MlFit| {
        let _scope = Scope::enter("ranking pass");
        fit_model(model, z, dt, opt, ml.clone(), default_points(model.dim(), RANK_BUDGET), None)
    };
    let mut cands: Vec<Candidate> = Vec::new();
    let mut best = f64::NEG_INFINITY;
    for (model, ml) in mls {
        if !ml.ln_l.is_finite() {
            return Err(
                PipelineError::NonFinite { stage: "composite ML fit".into(), what: format!("ln L of {model}"), value: ml.ln_l }.into()
            );
        }
        let run = ml.ln_l >= best || model == Model::paper() || Some(&model) == forced;
        let fit = if run { Some(rank(&model, &ml)?) } else { None };
        if let Some(f) = &fit {
            best = best.max(f.ln_evidence);
        }
        cands.push(Candidate { model, ml, fit, probability: 0.0 });
    }
    // contenders whose ranking grid left something unresolved (cut, or under three grid steps) are run
    // again at the final budget before the choice: such a grid's evidence is a coarse quadrature (Monte
    // Carlo seeds 3, 22, 28 chose wn+gm+gm on a ranking ln Z 2.9-6.1 nats above its own final pass);
    // repeated until every unresolved candidate within STRONG_EVIDENCE + RANK_SLACK of the best has
    // been refined
    // the user's points per parameter are for the chosen model's posterior; a contender is refined for
    // its evidence at no more than GRID_BUDGET hypotheses (10 points on a 6-parameter model would be 1e6)
    let final_points = |m: &Model| opt.points.unwrap_or_else(|| default_points(m.dim(), GRID_BUDGET));
    let contender_points = |m: &Model| final_points(m).min(default_points(m.dim(), GRID_BUDGET));
    // each candidate's points per parameter once refined (None: its ranking pass)
    let mut refined: Vec<Option<usize>> = vec![None; cands.len()];
    let rank_points = |m: &Model| default_points(m.dim(), RANK_BUDGET);
    // `prev`: the candidate's refined points so far (`refined[i]`; None: its fit is the ranking pass's,
    // at rank_points; Some: a contender chosen after its capped refinement, refined again at the
    // user's points). A rotated fit whose lattice would be the same at the new points
    // (rotated_points: the 5-point floor makes a 6- or 7-parameter model's ranking, contender and
    // final lattices all 5^d) is kept: the run is deterministic, so it would only repeat itself
    let refine = |c: &mut Candidate, prev: Option<usize>, points: usize| -> Result<()> {
        let (already, current) = (prev.is_some(), prev.unwrap_or_else(|| rank_points(&c.model)));
        let coarse = c.fit.take().expect("a refined candidate was run");
        let pass = if already { "chosen model's pass" } else { "final pass" };
        if coarse.grid.is_none() && rotated_points(current) == rotated_points(points) {
            let mut same = coarse;
            same.how += &format!("; {pass} at {points} per parameter: the same lattice, not run again");
            c.fit = Some(same);
            return Ok(());
        }
        let mut fine = {
            let _scope = Scope::enter(pass);
            fit_model(&c.model, z, dt, opt, c.ml.clone(), points, coarse.grid.as_ref())?
        };
        let before = if already { "" } else { "ranking pass: " };
        fine.how =
            format!("{before}{} ({} hypotheses, ln Z {:.3}); {pass}: {}", coarse.how, coarse.points.len(), coarse.ln_evidence, fine.how);
        fine.runs += coarse.runs;
        fine.hypotheses_run += coarse.hypotheses_run;
        fine.bank_seconds += coarse.bank_seconds;
        fine.earlier = coarse.earlier;
        fine.earlier.push(EarlierPass {
            layout: coarse.layout,
            rotated: coarse.grid.is_none(),
            hypotheses: coarse.points.len(),
            ln_evidence: coarse.ln_evidence,
        });
        c.fit = Some(fine);
        Ok(())
    };
    loop {
        let best = cands.iter().filter_map(|c| c.fit.as_ref().map(|f| f.ln_evidence)).fold(f64::NEG_INFINITY, f64::max);
        // a model skipped against a ranking evidence that refinement has since lowered is run after all
        let skipped: Vec<usize> = (0..cands.len()).filter(|&i| cands[i].fit.is_none() && cands[i].ml.ln_l >= best).collect();
        for &i in &skipped {
            let c = &mut cands[i];
            c.fit = Some(rank(&c.model, &c.ml)?);
        }
        if !skipped.is_empty() {
            continue;
        }
        let todo: Vec<usize> = (0..cands.len())
            .filter(|&i| {
                refined[i].is_none()
                    && cands[i]
                        .fit
                        .as_ref()
                        .is_some_and(|f| !f.unresolved.is_empty() && f.ln_evidence >= best - STRONG_EVIDENCE - RANK_SLACK)
            })
            .collect();
        if todo.is_empty() {
            break;
        }
        for i in todo {
            let points = contender_points(&cands[i].model);
            refine(&mut cands[i], refined[i], points)?;
            refined[i] = Some(points);
        }
    }
    let (chosen, evidence_best) = choose(&cands, forced, &|f| f.ln_evidence);
    // the chosen model again on the fine grid, from its last pass's final ranges (unless refined there)
    let points = final_points(&cands[chosen].model);
    if refined[chosen] != Some(points) {
        refine(&mut cands[chosen], refined[chosen], points)?;
    }
    // each run model's evidence by importance sampling, the check of its grid's ln Z (reported, not
    // chosen on: the Monte Carlo validated the grid's values)
    for c in &mut cands {
        if let Some(f) = c.fit.as_mut() {
            let _scope = Scope::enter("evidence check");
            f.sampled = Some(evidence::sampled_evidence(f, z, dt, opt.p0, evidence::DRAWS, opt.progress));
        }
    }
    let (chosen_if_sampled, _) = choose(&cands, forced, &|f| f.checked_evidence());
    let lse = crate::stats::log_sum_exp(&cands.iter().filter_map(|c| c.fit.as_ref().map(|f| f.ln_evidence)).collect::<Vec<_>>());
    for c in &mut cands {
        c.probability = (c.fit.as_ref().map_or(c.ml.ln_l, |f| f.ln_evidence) - lse).exp().min(1.0);
    }
    Ok(Selection { candidates: cands, chosen, evidence_best, chosen_if_sampled })
}

/// The choice among `cands` (the forced model, or with `auto` the rule below) and the highest-evidence
/// candidate, with each fit's evidence read by `ln_z`: among the models within a Bayes factor of 20 of
/// the best (Kass and Raftery's "strong"), the fewest unidentified parameters first (the fully
/// identified ones, then, where no model in the window is, the one that leaves the fewest parameters to
/// the prior: on white noise the paper's model with its walk bounded, not a five-parameter model of
/// unseen components), then the highest evidence (no extra preference for fewer parameters among
/// identified models: the evidence carries the Occam factor).
fn choose(cands: &[Candidate], forced: Option<&Model>, ln_z: &dyn Fn(&ModelFit) -> f64) -> (usize, usize) {
    let run: Vec<(usize, &ModelFit)> = cands.iter().enumerate().filter_map(|(i, c)| c.fit.as_ref().map(|f| (i, f))).collect();
    let &(evidence_best, best) = run.iter().max_by(|a, b| ln_z(a.1).total_cmp(&ln_z(b.1))).expect("at least one model was run");
    let chosen = match forced {
        Some(m) => cands.iter().position(|c| &c.model == m).expect("the forced model is a candidate"),
        None => run
            .iter()
            .filter(|(_, f)| ln_z(f) >= ln_z(best) - STRONG_EVIDENCE)
            .min_by(|(_, a), (_, b)| a.unidentified().cmp(&b.unidentified()).then(ln_z(b).total_cmp(&ln_z(a))))
            .map_or(evidence_best, |&(i, _)| i),
    };
    (chosen, evidence_best)
}

/// A model's Allan deviation against the data's intervals.
#[derive(Debug, Clone)]
pub struct AllanCheck {
    /// Posterior mean and 95 % credible band of the model's Allan deviation [rad/s] at the data's taus.
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// The band against the data's intervals at the taus within [`ALLAN_CHECK_S`], each tau on its own
    /// (the issue's check) and all together ([`allan::BandCheck`] says why both).
    pub band: allan::BandCheck,
}

impl AllanCheck {
    /// The check of a model's Allan deviation given, at each of the data's averaging factors m, as
    /// (value [rad/s], weight) pairs with weights summing to 1 (`at(m)`): their mean and 95 % band
    /// ([`allan::weighted_band`]) against the data's intervals within [`ALLAN_CHECK_S`].
    pub fn from_weighted(data: &AllanAxis, at: impl Fn(usize) -> Vec<(f64, f64)>) -> AllanCheck {
        let (mut mean, mut lo, mut hi) = (Vec::new(), Vec::new(), Vec::new());
        for &m in &data.m {
            let (mu, l, h) = allan::weighted_band(at(m), 0.025, 0.975);
            mean.push(mu);
            lo.push(l);
            hi.push(h);
        }
        let band = allan::band_check(data, &mean, &lo, &hi, ALLAN_CHECK_S);
        AllanCheck { mean, lo, hi, band }
    }
    /// The band meets the data's interval at every checked tau, each on its own.
    pub fn passes(&self) -> bool {
        self.band.outside.is_empty()
    }
    /// The band meets the data's simultaneous intervals (all checked taus together).
    pub fn passes_simultaneous(&self) -> bool {
        self.band.outside_simultaneous.is_empty()
    }
    pub fn words(&self) -> String {
        let b = &self.band;
        let pct = 100.0 * b.confidence;
        let taus = |v: &[f64]| v.iter().map(|t| format!("{t:.3}")).collect::<Vec<_>>().join(", ");
        let each = if self.passes() {
            format!(
                "band meets the data's {pct:.0} % interval at all {} taus in {}-{} s (mean outside at {})",
                b.checked,
                ALLAN_CHECK_S.0,
                ALLAN_CHECK_S.1,
                b.mean_outside.len()
            )
        } else {
            format!(
                "band misses the data's {pct:.0} % interval at {} of {} taus in {}-{} s ({} s; mean outside at {})",
                b.outside.len(),
                b.checked,
                ALLAN_CHECK_S.0,
                ALLAN_CHECK_S.1,
                taus(&b.outside),
                b.mean_outside.len()
            )
        };
        let together = if self.passes_simultaneous() {
            "meets them all".to_string()
        } else {
            format!("misses them at {} ({} s)", b.outside_simultaneous.len(), taus(&b.outside_simultaneous))
        };
        format!(
            "{each}; the simultaneous {pct:.0} % intervals (all {} taus together, {:.2} % each): {together}",
            b.checked,
            100.0 * b.per_tau_simultaneous()
        )
    }
}

/// The Allan deviation `fit`'s posterior implies, at the data's averaging factors, and its check.
pub fn allan_check(fit: &ModelFit, data: &AllanAxis, dt: f64) -> AllanCheck {
    // hypotheses holding all but 1e-9 of the posterior
    let mut idx: Vec<usize> = (0..fit.weights.len()).collect();
    idx.sort_by(|&a, &b| fit.weights[b].total_cmp(&fit.weights[a]));
    let mut acc = 0.0;
    let keep: Vec<usize> = idx
        .into_iter()
        .take_while(|&i| {
            let before = acc;
            acc += fit.weights[i];
            before < 1.0 - 1e-9
        })
        .collect();
    let total: f64 = keep.iter().map(|&i| fit.weights[i]).sum();
    AllanCheck::from_weighted(data, |m| {
        keep.iter().map(|&i| (composite_avar(&fit.model, &fit.points[i], dt, m).sqrt(), fit.weights[i] / total)).collect()
    })
}

fn identified_json(i: Identified) -> Value {
    match i {
        Identified::Yes => json!({"identified": true}),
        Identified::UpperBound(v) => {
            json!({"identified": false, "upper_bound_95": v, "why": "not identified from this record: the posterior runs into the prior's lower bound"})
        }
        Identified::LowerBound(v) => {
            json!({"identified": false, "lower_bound_95": v, "why": "not identified from this record: the posterior runs into the prior's upper bound"})
        }
        Identified::Neither => json!({"identified": false, "why": "not identified from this record: the posterior spans the prior"}),
        Identified::Cut => {
            json!({"identified": null, "why": "the grid cut the posterior inside the prior (run budget spent): mean, spread and interval are the cut posterior's"})
        }
    }
}

/// A fit as summary.json writes it.
pub fn fit_json(f: &ModelFit, probability: f64, check: Option<&AllanCheck>) -> Value {
    json!({
        "model": f.model.name(),
        "ln_evidence": f.ln_evidence,
        "posterior_probability": probability,
        "ml": {"ln_l": f.ml.ln_l, "theta": f.ml.theta, "passes": f.ml.passes, "seconds": f.ml.seconds, "nested_starts_from": f.ml.nested_from},
        "params": f.params.iter().map(|p| {
            let mut v = json!({
                "name": p.param.name, "unit": p.param.unit, "mean": p.mean, "std": p.std, "map": p.map,
                "ln_mean": p.ln_mean, "ln_std": p.ln_std,
                "ci95": [p.lo, p.hi], "ml": p.ml, "crb_std": p.ml_sd, "prior_log_uniform": [p.param.prior.0, p.param.prior.1],
                "grid": [p.axis[0], p.axis[p.axis.len() - 1], p.axis.len()],
            });
            v["identification"] = identified_json(p.identified);
            v["resolved_by_grid"] = json!(p.resolved);
            v
        }).collect::<Vec<_>>(),
        "ln_correlation": f.ln_corr,
        "grid": {"hypotheses": f.points.len(), "layout": f.layout, "runs": f.runs, "hypotheses_run": f.hypotheses_run, "how": f.how, "unresolved": f.unresolved,
            "earlier_passes": f.earlier.iter().map(|e| json!({"layout": e.layout, "rotated": e.rotated, "hypotheses": e.hypotheses, "ln_evidence": e.ln_evidence})).collect::<Vec<_>>()},
        "evidence_sampled": f.sampled.as_ref().map(|e| e.json(f.ln_evidence)),
        "engine": f.engine,
        "bank_seconds": f.bank_seconds,
        "allan_check": check.map(|c| check_json(c, "the posterior's Allan deviation: mean and 95 % credible band over the grid")),
    })
}

/// An Allan check in summary.json; `what` says whose Allan deviation it is.
fn check_json(c: &AllanCheck, what: &str) -> Value {
    json!({"of": what, "passes": c.passes(), "checked_taus": c.band.checked, "confidence": c.band.confidence, "band_outside_taus_s": c.band.outside, "mean_outside_taus_s": c.band.mean_outside,
        "passes_simultaneous": c.passes_simultaneous(), "simultaneous_per_tau_confidence": c.band.per_tau_simultaneous(), "band_outside_simultaneous_taus_s": c.band.outside_simultaneous, "range_s": [ALLAN_CHECK_S.0, ALLAN_CHECK_S.1], "words": c.words(), "adev_mean_rad_s": c.mean, "adev_lo_rad_s": c.lo, "adev_hi_rad_s": c.hi})
}

/// A parameter's value in words: mean +- std (95 % interval), or its bound when not identified; where
/// the grid did not resolve the posterior ([`ParamPosterior::resolved`]), with the ML point and its CRB.
pub fn param_words(p: &ParamPosterior) -> String {
    let s = |v: f64| format!("{v:.3e}");
    match p.identified {
        Identified::Yes if !p.resolved => format!(
            "{} +- {} [{}, {}] {} (under three grid steps: the grid's spread, not the posterior's; ML {} +- {} (CRB))",
            s(p.mean),
            s(p.std),
            s(p.lo),
            s(p.hi),
            p.param.unit,
            s(p.ml),
            s(p.ml_sd)
        ),
        Identified::Yes => format!("{} +- {} [{}, {}] {}", s(p.mean), s(p.std), s(p.lo), s(p.hi), p.param.unit),
        Identified::UpperBound(b) => format!("not identified from this record; < {} {} (95 %)", s(b), p.param.unit),
        Identified::LowerBound(b) => format!("not identified from this record; > {} {} (95 %)", s(b), p.param.unit),
        Identified::Neither => "not identified from this record (the posterior spans the prior)".into(),
        Identified::Cut => format!(
            "{} +- {} [{}, {}] {} (posterior cut at the grid's edge: not shown identified)",
            s(p.mean),
            s(p.std),
            s(p.lo),
            s(p.hi),
            p.param.unit
        ),
    }
}

/// What `--model` asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelChoice {
    /// Rank the catalogue ([`crate::model::composite::CATALOGUE`]) by evidence.
    Auto,
    /// This model (with the paper's beside it for comparison).
    One(Model),
}

impl ModelChoice {
    /// Parses `auto` or a model name; an error names the option.
    pub fn parse(s: &str) -> std::result::Result<ModelChoice, PipelineError> {
        if s.trim() == "auto" {
            return Ok(ModelChoice::Auto);
        }
        Model::parse(s).map(ModelChoice::One).map_err(|m| super::error::usage("--model", m))
    }
    pub fn name(&self) -> String {
        match self {
            ModelChoice::Auto => "auto".into(),
            ModelChoice::One(m) => m.name(),
        }
    }
    /// The candidates and the forced one.
    pub fn candidates(&self) -> (Vec<Model>, Option<Model>) {
        match self {
            ModelChoice::Auto => (crate::model::composite::catalogue(), None),
            ModelChoice::One(m) if *m == Model::paper() => (vec![m.clone()], Some(m.clone())),
            ModelChoice::One(m) => (vec![m.clone(), Model::paper()], Some(m.clone())),
        }
    }
}

/// One axis' composite identification and the Allan checks of its candidates.
pub struct AxisModels {
    /// The axis' index (0 = x; its name: [`AxisModels::axis`]).
    pub index: usize,
    pub selection: Selection,
    /// Per candidate (same order), the Allan check where the model was run.
    pub checks: Vec<Option<AllanCheck>>,
    /// The chosen model's segment test ([`super::stationarity`]), unless `--segments 0`.
    pub segments: Option<super::stationarity::Stationarity>,
    /// Where the segment test ran, the Allan check of the piecewise model, one parameter set per segment
    /// ([`super::stationarity::Stationarity::allan_check`]).
    pub piecewise: Option<AllanCheck>,
}

impl AxisModels {
    /// The piecewise Allan check in words, where it ran (the table's row and the segment warning's tail).
    pub fn piecewise_words(&self) -> Option<String> {
        self.piecewise.as_ref().map(|c| format!("one parameter set per segment: {}", c.words()))
    }
    /// The axis' name (x, y, z).
    pub fn axis(&self) -> &'static str {
        crate::model::AXIS_NAMES[self.index]
    }
    /// Some run model's grid ln Z is contradicted by its importance-sampling check.
    pub fn evidence_disputed(&self) -> bool {
        self.sampled_agreements().iter().any(|(_, _, a)| a.contradicts())
    }
    /// (model, its fit, the check's verdict) for each run model that was checked.
    fn sampled_agreements(&self) -> Vec<(&Model, &ModelFit, evidence::Agreement)> {
        self.selection
            .candidates
            .iter()
            .filter_map(|c| c.fit.as_ref().and_then(|f| f.sampled.as_ref().map(|e| (&c.model, f, e.agreement(f.ln_evidence)))))
            .collect()
    }
    /// The importance-sampling check of the run models' ln Z in words (the table's `ln Z, sampled` row
    /// and the warning): how many agree with their grids and the largest gap among those, each one that
    /// does not or cannot be checked, and what the choice would be on the checked values.
    pub fn evidence_check_words(&self) -> Option<String> {
        let all = self.sampled_agreements();
        if all.is_empty() {
            return None;
        }
        let agree: Vec<_> = all.iter().filter(|(_, _, a)| *a == evidence::Agreement::Agrees).collect();
        let mut parts = vec![format!("{} of {} run models agree with their grids", agree.len(), all.len())];
        if let Some((m, f, _)) = agree.iter().max_by(|a, b| {
            let gap = |f: &ModelFit| (f.ln_evidence - f.sampled.as_ref().map_or(f.ln_evidence, |e| e.ln_z)).abs();
            gap(a.1).total_cmp(&gap(b.1))
        }) {
            let e = f.sampled.as_ref().expect("checked");
            parts[0] += &format!(" (the largest gap {:.2} nats, {m}: sampled {:.2} +- {:.2})", f.ln_evidence - e.ln_z, e.ln_z, e.se);
        }
        for (m, f, _) in all.iter().filter(|(_, _, a)| *a != evidence::Agreement::Agrees) {
            parts.push(format!("{m}: {}", f.sampled.as_ref().expect("checked").words(f.ln_evidence)));
        }
        let sel = &self.selection;
        if all.iter().any(|(_, _, a)| a.contradicts()) {
            let alt = &sel.candidates[sel.chosen_if_sampled].model;
            parts.push(if sel.chosen_if_sampled == sel.chosen {
                format!("on the sampled values the choice is the same ({alt})")
            } else {
                format!("on the sampled values the choice would be {alt}, not {}", sel.candidates[sel.chosen].model)
            });
        }
        Some(parts.join("; "))
    }
}

/// `--model-axes`: axis names (x, y, z) joined by commas, each at most once, in x-y-z order.
pub fn parse_axes(s: &str) -> std::result::Result<Vec<usize>, PipelineError> {
    let names = crate::model::AXIS_NAMES;
    let mut out = Vec::new();
    for t in s.split(',') {
        let t = t.trim();
        let Some(a) = names.iter().position(|n| *n == t) else {
            return Err(super::error::usage("--model-axes", format!("'{t}' is not an axis (x, y or z, joined by commas)")));
        };
        if out.contains(&a) {
            return Err(super::error::usage("--model-axes", format!("axis {t} is given twice")));
        }
        out.push(a);
    }
    out.sort_unstable();
    Ok(out)
}

/// Runs `choice` on the axes `axes` (0 = x) of `samples` (interval `dt` [s]); `allan[a]` is axis a's
/// Allan deviation (the noise report's), against which each model is checked; the chosen model is then
/// tested on `segments` consecutive segments ([`super::stationarity`]; 0: not tested).
pub fn run_axes(
    samples: &[Sample],
    dt: f64,
    choice: &ModelChoice,
    axes: &[usize],
    allan: [&AllanAxis; 3],
    opt: &Options,
    segments: usize,
) -> Result<Vec<AxisModels>> {
    let (models, forced) = choice.candidates();
    // refused before the first bank, not after an hour of them
    check_segments(samples, axes, segments)?;
    axes.iter()
        .map(|&a| {
            let _scope = Scope::enter(&format!("axis {}", crate::model::AXIS_NAMES[a]));
            let z = axis_readings(samples, a);
            let selection = select(&models, forced.as_ref(), &z, dt, opt)?;
            let checks = selection.candidates.iter().map(|c| c.fit.as_ref().map(|f| allan_check(f, allan[a], dt))).collect();
            let chosen = &selection.candidates[selection.chosen];
            let segments =
                (segments > 0).then(|| super::stationarity::test(&chosen.model, &chosen.ml.theta, &z, dt, opt.p0, segments, opt.progress));
            let piecewise = segments.as_ref().map(|s| s.allan_check(allan[a], z.len(), dt));
            Ok(AxisModels { index: a, selection, checks, segments, piecewise })
        })
        .collect()
}

/// Host bytes per hypothesis of an axis-aligned grid's bank: the fast engine's tile state and the
/// 16-byte result ([`fit_model`]'s memory check and [`check_points`]' early one).
const GRID_BYTES_PER_HYPOTHESIS: u64 = cb::fast::BYTES_PER_HYPOTHESIS as u64 + 16;

/// `--model-points`: the final axis-aligned grid of each of `models` at `points` per parameter fits in
/// memory beside `n_valid` readings (the check the bank itself makes, before the ML fits and the ranking
/// pass rather than after them).
pub fn check_points(models: &[Model], points: usize, n_valid: usize, backend: Backend) -> std::result::Result<(), crate::bank::BankError> {
    for m in models {
        let dim = m.dim() as u32;
        let n = (points as u64).checked_pow(dim).unwrap_or(u64::MAX);
        memory::check_bytes_in(
            &format!("{} grid {points}^{dim} (--model-points)", m.name()),
            n,
            GRID_BYTES_PER_HYPOTHESIS,
            backend.name(),
            n_valid as u64 * 8,
            dim,
        )?;
    }
    Ok(())
}

/// `--segments`: `segments` (0: no test) segments of each of `axes` hold enough readings
/// ([`super::stationarity::check_segments`]).
pub fn check_segments(samples: &[Sample], axes: &[usize], segments: usize) -> std::result::Result<(), PipelineError> {
    if segments == 0 {
        return Ok(());
    }
    for &a in axes {
        super::stationarity::check_segments(&axis_readings(samples, a), segments)
            .map_err(|m| super::error::usage("--segments", format!("axis {}: {m}", crate::model::AXIS_NAMES[a])))?;
    }
    Ok(())
}

/// A warning per axis whose chosen model the segment test rejects: its parameters are then the record's
/// average, and its Allan check compares a stationary model with a record that is not; and one per axis
/// where importance sampling contradicts a grid's ln Z ([`AxisModels::evidence_check_words`]).
pub fn warnings(axes: &[AxisModels]) -> Vec<String> {
    let evidence = axes.iter().filter(|am| am.evidence_disputed()).filter_map(|am| {
        am.evidence_check_words().map(|w| format!("axis {}: a grid's ln Z is contradicted by importance sampling: {w}", am.axis()))
    });
    let segments = axes
        .iter()
        .filter_map(|am| {
            let s = am.segments.as_ref()?;
            (!s.stationary()).then(|| {
                let names: Vec<&str> = s.moving().iter().map(|p| p.name.as_str()).collect();
                format!(
                    "axis {}: {}'s parameters change over the record (segment test, {} segments, {}{}): the values reported are the record's average, and no stationary model's Allan deviation need fit the data's everywhere",
                    am.axis(),
                    s.model,
                    s.ranges_s.len(),
                    super::stationarity::Stationarity::p_words(s.p_value),
                    if names.is_empty() { String::new() } else { format!("; moving: {}", names.join(", ")) }
                ) + &am.piecewise_words().map_or(String::new(), |w| format!("; {w}"))
            })
        });
    segments.chain(evidence).collect()
}

/// summary.json's `models` block.
pub fn json_axes(choice: &ModelChoice, axes: &[AxisModels]) -> Value {
    json!({
        "option": choice.name(),
        "selection": "equal model priors; among the models within ln 20 of the highest evidence ln Z, the fewest unidentified parameters first (the fully identified ones, then the others), then the highest ln Z; a model whose maximum likelihood is below the best ln Z is not run (its probability is an upper bound)",
        "axes": axes.iter().map(|am| {
            let sel = &am.selection;
            json!({
                "axis": am.axis(),
                "chosen": sel.candidates[sel.chosen].model.name(),
                "highest_evidence": sel.candidates[sel.evidence_best].model.name(),
                "chosen_on_sampled_evidence": sel.candidates[sel.chosen_if_sampled].model.name(),
                "evidence_check": am.evidence_check_words(),
                "stationarity": am.segments.as_ref().map(|s| {
                    let mut j = s.json();
                    j["piecewise_allan_check"] = am.piecewise.as_ref().map_or(Value::Null, |c| check_json(c, "the Allan deviation of one parameter set per segment (each segment's ML fit, a band of draws from its covariance), the segments weighted by the estimator's windows"));
                    j
                }),
                "candidates": sel.candidates.iter().zip(&am.checks).map(|(c, chk)| match &c.fit {
                    Some(f) => fit_json(f, c.probability, chk.as_ref()),
                    None => json!({"model": c.model.name(), "skipped": true, "ml": {"ln_l": c.ml.ln_l, "theta": c.ml.theta},
                        "posterior_probability_at_most": c.probability,
                        "why": "its maximum likelihood is below the best model's evidence, so its evidence is too"}),
                }).collect::<Vec<_>>(),
            })
        }).collect::<Vec<_>>(),
    })
}

/// Table rows: per axis the chosen model, its parameters, the candidates' evidence, the Allan checks.
pub fn rows(axes: &[AxisModels]) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    for am in axes {
        let sel = &am.selection;
        let ch = &sel.candidates[sel.chosen];
        let f = sel.chosen();
        rows.push((format!("axis {} model", am.axis()), format!("{} (P = {:.3}, ln Z {:.2})", ch.model, ch.probability, f.ln_evidence)));
        for p in &f.params {
            rows.push((format!("  {}", p.param.name), param_words(p)));
        }
        if !f.unresolved.is_empty() {
            rows.push(("  grid (warning)".into(), format!("run budget spent: {}", f.unresolved.join(", "))));
        }
        if let Some(c) = &am.checks[sel.chosen] {
            rows.push(("  Allan deviation".into(), c.words()));
        }
        if let Some(s) = &am.segments {
            rows.push(("  segment test".into(), s.words()));
        }
        if let Some(w) = am.piecewise_words() {
            rows.push(("  Allan, per segment".into(), w));
        }
        let others: Vec<String> = sel
            .candidates
            .iter()
            .map(|c| match &c.fit {
                Some(f) => format!(
                    "{} {:.2} (P {:.2e}{})",
                    c.model,
                    f.ln_evidence,
                    c.probability,
                    if f.all_identified() { "" } else { ", not all identified" }
                ),
                None => format!("{} skipped (P < {:.1e})", c.model, c.probability),
            })
            .collect();
        rows.push(("  ln Z of the candidates".into(), others.join("; ")));
        if let Some(w) = am.evidence_check_words() {
            rows.push(("  ln Z, sampled".into(), w));
        }
        if let Some((i, c)) = sel.candidates.iter().enumerate().find(|(_, c)| c.model == Model::paper()) {
            if i != sel.chosen {
                if let Some(chk) = &am.checks[i] {
                    rows.push(("  paper's model (wn+rw) Allan".into(), format!("{} (P = {:.2e})", chk.words(), c.probability)));
                }
            }
        }
    }
    rows
}

/// Candidate colours of the model figures (Tableau 10 and navy, olive; in the order the plotted candidates come; as many
/// as the catalogue has members, so no two bands of one figure share a colour).
const COLOURS: [plotters::style::RGBColor; 12] = [
    plotters::style::RGBColor(214, 39, 40),
    plotters::style::RGBColor(44, 160, 44),
    plotters::style::RGBColor(148, 103, 189),
    plotters::style::RGBColor(255, 127, 14),
    plotters::style::RGBColor(23, 190, 207),
    plotters::style::RGBColor(140, 86, 75),
    plotters::style::RGBColor(227, 119, 194),
    plotters::style::RGBColor(127, 127, 127),
    plotters::style::RGBColor(188, 189, 34),
    plotters::style::RGBColor(31, 119, 180),
    plotters::style::RGBColor(0, 0, 128),
    plotters::style::RGBColor(128, 128, 0),
];
/// The piecewise model's band in the model figures (magenta: neither a candidate's colour nor the data's black).
const PIECEWISE_COLOUR: plotters::style::RGBColor = plotters::style::RGBColor(190, 0, 190);
const _: () = assert!(COLOURS.len() >= crate::model::composite::CATALOGUE.len(), "a colour per catalogue member");

/// The files of the model figures for each axis.
pub fn figure_files() -> Vec<String> {
    crate::model::AXIS_NAMES
        .iter()
        .flat_map(|a| [format!("models_{a}.png"), format!("posterior_{a}.png"), format!("segments_{a}.png")])
        .collect()
}

/// models_A.png (the data's Allan deviation with every candidate's, the chosen one wide) and
/// posterior_A.png (the chosen model's marginals and pair plot) per axis, and segments_A.png (the
/// segment test's ML values) where it ran.
pub fn figures(out: &crate::io::out::OutDir, axes: &[AxisModels], allan: [&AllanAxis; 3], source: &str) -> Result<Vec<String>> {
    let deg_h = 180.0 / std::f64::consts::PI * 3600.0;
    let name = std::path::Path::new(source).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut files = Vec::new();
    // a check's band in deg/h
    let band = |name: String, k: &AllanCheck, color: plotters::style::RGBColor, wide: bool| crate::plot::ModelBand {
        name,
        mean: k.mean.iter().map(|v| v * deg_h).collect(),
        lo: k.lo.iter().map(|v| v * deg_h).collect(),
        hi: k.hi.iter().map(|v| v * deg_h).collect(),
        color: Some(color),
        wide,
    };
    for am in axes {
        let sel = &am.selection;
        let d = allan[am.index];
        let models = sel
            .candidates
            .iter()
            .zip(&am.checks)
            .enumerate()
            .filter_map(|(i, (c, chk))| chk.as_ref().map(|k| (i, c, k)))
            .enumerate()
            .map(|(slot, (i, c, k))| {
                let name = format!("{}{} P={:.2}", c.model, if i == sel.chosen { " (chosen)" } else { "" }, c.probability);
                band(name, k, COLOURS[slot % COLOURS.len()], i == sel.chosen)
            })
            .chain(
                am.piecewise
                    .as_ref()
                    .zip(am.segments.as_ref())
                    .map(|(k, s)| band(format!("one fit per segment ({})", s.ranges_s.len()), k, PIECEWISE_COLOUR, false)),
            )
            .collect();
        let curve = crate::plot::AllanCurve {
            name: format!("{} (data, 95% CI)", am.axis()),
            tau: d.tau_s.clone(),
            adev: d.adev.iter().map(|v| v * deg_h).collect(),
            lo: d.lo.iter().map(|v| v * deg_h).collect(),
            hi: d.hi.iter().map(|v| v * deg_h).collect(),
            models,
            color: crate::plot::TRUTH,
        };
        let title = format!("Allan deviation and candidate models, axis {}: {name}", am.axis());
        files.push(super::report::figure(out, &format!("models_{}.png", am.axis()), |p| crate::plot::allan(p, &title, &[curve]))?);
        let f = sel.chosen();
        let panels: Vec<crate::plot::MarginalPanel> = f
            .params
            .iter()
            .map(|p| crate::plot::MarginalPanel {
                label: format!("{} [{}]{}", p.param.name, p.param.unit, if p.resolved { "" } else { " (under 3 grid steps)" }),
                x: p.axis.clone(),
                p: p.marginal.clone(),
                marks: vec![("ML".into(), p.ml, crate::plot::FIXED), ("mean".into(), p.mean, crate::plot::TRUTH)],
            })
            .collect();
        let pair = f.pair.as_ref().map(|(i, j, m2)| crate::plot::PairPanel {
            xlabel: format!("{} [{}]", f.params[*i].param.name, f.params[*i].param.unit),
            ylabel: format!("{} [{}]", f.params[*j].param.name, f.params[*j].param.unit),
            x: f.params[*i].axis.clone(),
            y: f.params[*j].axis.clone(),
            p: m2.clone(),
        });
        let title = format!("posterior of {} on axis {} ({} hypotheses, {}): {name}", f.model, am.axis(), f.points.len(), f.layout);
        files.push(super::report::figure(out, &format!("posterior_{}.png", am.axis()), |p| {
            crate::plot::marginals(p, &title, &panels, pair.as_ref())
        })?);
        if let Some(s) = &am.segments {
            let mid: Vec<f64> = s.ranges_s.iter().map(|r| 0.5 * (r.0 + r.1)).collect();
            let panels: Vec<crate::plot::SegmentPanel> = s
                .params
                .iter()
                .map(|p| crate::plot::SegmentPanel {
                    label: format!("{} [{}]", p.name, p.unit),
                    t: mid.clone(),
                    value: p.ml.clone(),
                    lo: p.ml.iter().zip(&p.ln_sd).map(|(v, sd)| v * (-1.96 * sd).exp()).collect(),
                    hi: p.ml.iter().zip(&p.ln_sd).map(|(v, sd)| v * (1.96 * sd).exp()).collect(),
                    pooled: p.pooled,
                    note: match p.wald {
                        Some(w) => {
                            format!("Wald {}{}", super::stationarity::Stationarity::p_words(w.2), if p.moves { " (moves)" } else { "" })
                        }
                        None => "not tested (a segment does not identify it)".into(),
                    },
                })
                .collect();
            let title = format!(
                "{} on {} segments, axis {}: LR {:.1} on {} dof, {}{}: {name}",
                s.model,
                s.ranges_s.len(),
                am.axis(),
                s.lr,
                s.dof,
                if s.bootstrap.is_some() { "Monte Carlo " } else { "" },
                super::stationarity::Stationarity::p_words(s.p_value)
            );
            files.push(super::report::figure(out, &format!("segments_{}.png", am.axis()), |p| crate::plot::segments(p, &title, &panels))?);
        }
    }
    Ok(files)
}

/// `--theta` for composite `model` at interval `dt` [s] (`given_with`: the option that named the model,
/// for the error): comma-separated values in [`Model::params`](crate::model::composite::Model::params)
/// order, natural units, each positive and finite.
pub fn composite_theta(model: &crate::model::composite::Model, text: Option<&str>, dt: f64, given_with: &str) -> Result<Vec<f64>> {
    let params = model.params(dt);
    let text = text.ok_or_else(|| usage("--theta", format!("{given_with} {model} needs --theta with {} values", params.len())))?;
    let theta: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|_| usage("--theta", format!("'{}' is not a number", v.trim()))))
        .collect::<std::result::Result<_, _>>()?;
    if theta.len() != params.len() {
        return Err(usage(
            "--theta",
            format!(
                "{model} has {} parameters ({}), got {}",
                params.len(),
                params.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", "),
                theta.len()
            ),
        )
        .into());
    }
    for (p, v) in params.iter().zip(&theta) {
        if !(v.is_finite() && *v > 0.0) {
            return Err(usage("--theta", format!("{} = {v} must be positive and finite [{}]", p.name, p.unit)).into());
        }
    }
    Ok(theta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::composite::simulate_axis;

    /// A brute-force integral for the evidence tests: the bank on a fine axis-aligned log grid over
    /// `ranges` (`n` per parameter), its posterior analysis, and its ln Z (the rectangle rule, each
    /// cell's prior mass prod_d h_d / W_d), with the grid.
    fn fine_integral(m: &Model, z: &[f64], dt: f64, ranges: &[(f64, f64)], n: usize) -> (NdGrid, Analysis, f64) {
        let g = NdGrid::log_spaced(ranges, &vec![n; ranges.len()]).unwrap();
        let ll = cb::run(Backend::Cpu, m, &g, z, dt, 1e-2, &|_| {}).unwrap().log_likelihood;
        let a = analyse(&g, &ll);
        let params = m.params(dt);
        let ln_z =
            a.ln_sum + (0..ranges.len()).map(|d| (g.ln_step(d) / (ln_prior(&params[d]).1 - ln_prior(&params[d]).0)).ln()).sum::<f64>();
        (g, a, ln_z)
    }

    /// The record three tests share: the paper's model at R 1e-4 (rad/s)^2, Q 1e-9 (rad/s)^2 per step,
    /// 2e4 readings at 100 Hz (seed 5), with CPU options and its ML fit.
    fn paper_record() -> (Model, [f64; 2], Vec<f64>, Options, MlFit) {
        let m = Model::paper();
        let theta = [1e-4, 1e-9];
        let z = simulate_axis(&m, &theta, 0.01, 20_000, 5, 0);
        let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false };
        let ml = ml_fit(&m, &z, 0.01, 1e-2, false);
        (m, theta, z, opt, ml)
    }

    /// ML +- `k` CRB sigmas in each ln theta, as ranges in natural units.
    fn ml_box(ml: &MlFit, k: f64) -> Vec<(f64, f64)> {
        ml.theta.iter().zip(&ml.ln_sd).map(|(v, sd)| ((v.ln() - k * sd).exp(), (v.ln() + k * sd).exp())).collect()
    }

    /// The ranges (natural units) a fit's hypotheses cover in each ln theta, two CRB sigmas beyond,
    /// inside the prior.
    fn lattice_extent(fit: &ModelFit, dt: f64) -> Vec<(f64, f64)> {
        let params = fit.model.params(dt);
        (0..params.len())
            .map(|d| {
                let (a, b) = fit.points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[d].ln()), b.max(p[d].ln())));
                let (plo, phi) = ln_prior(&params[d]);
                ((a - 2.0 * fit.ml.ln_sd[d]).max(plo).exp(), (b + 2.0 * fit.ml.ln_sd[d]).min(phi).exp())
            })
            .collect()
    }

    /// A nested start has the sub-model's likelihood: within 0.05 nats where the extra components are
    /// negligible, within 0.5 nats where a Gauss-Markov term of tau 1e4 s stands in for a random walk on
    /// a 300 s record; models that do not nest get none.
    #[test]
    fn nested_starts_keep_the_sub_models_likelihood() {
        let dt = 0.01;
        let sub = Model::parse("wn+rw+gm").unwrap();
        let theta = [1e-4, 1e-10, 1e-6, 2.0];
        let z = simulate_axis(&sub, &theta, dt, 30_000, 8, 0);
        let ll = |m: &Model, t: &[f64]| filter::log_likelihood_fast(&m.state_space(t, dt), &z, 1e-2);
        let base = ll(&sub, &theta);
        for (name, tol) in [
            ("wn+rw+gm+ma", 0.05),
            ("wn+rw+gm+gm", 0.05),
            ("wn+rw+gm+osc", 0.05),
            ("wn+gm+gm", 0.5),
            ("wn+gm+gm+ma", 0.5),
            ("wn+rw+osc", 0.05),
        ] {
            let m = Model::parse(name).unwrap();
            let start = nested_start(&m, &sub, &theta, dt).unwrap_or_else(|| panic!("{name} nests wn+rw+gm"));
            assert_eq!(start.len(), m.dim());
            let v = ll(&m, &start);
            eprintln!("{name}: ln L {v:.4} at the nested start, {base:.4} at the sub-model's point");
            assert!((v - base).abs() < tol, "{name}: {v} vs {base}");
        }
        for name in ["wn+gm", "wn+rw+qn", "wn+rw"] {
            assert!(nested_start(&Model::parse(name).unwrap(), &sub, &theta, dt).is_none(), "{name} does not nest wn+rw+gm");
        }
    }

    /// A forced model's ML fit starts from the catalogue members it nests (`stepping_stones`), in order
    /// of dimension, as `auto`'s would: its ML is at least each stone's own (0.05 nats: the negligible
    /// extra components), and only the forced model and the paper's are candidates.
    #[test]
    fn a_forced_model_starts_from_the_catalogue_members_it_nests() {
        let dt = 0.01;
        let truth = Model::parse("wn+gm+gm").unwrap();
        let z = simulate_axis(&truth, &[1e-4, 1e-6, 0.5, 3e-7, 20.0], dt, 8_000, 4, 0);
        let forced = Model::parse("wn+rw+gm+gm").unwrap();
        let models = vec![forced.clone(), Model::paper()];
        let names = |v: &[Model]| v.iter().map(|m| m.name()).collect::<Vec<_>>();
        assert_eq!(names(&stepping_stones(&forced, &models, dt)), ["wn+gm", "wn+rw+gm", "wn+gm+gm"]);
        assert!(stepping_stones(&Model::paper(), &[Model::paper()], dt).is_empty());
        let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false };
        let sel = select(&models, Some(&forced), &z, dt, &opt).unwrap();
        assert_eq!(sel.candidates.len(), 2);
        let c = &sel.candidates[sel.chosen];
        assert_eq!(c.model, forced);
        assert_eq!(c.ml.nested_from, ["wn+rw", "wn+gm", "wn+rw+gm", "wn+gm+gm"]);
        let own = ml_fit(&truth, &z, dt, 1e-2, false);
        eprintln!("forced ML {:.4}, wn+gm+gm's own {:.4}", c.ml.ln_l, own.ln_l);
        assert!(c.ml.ln_l >= own.ln_l - 0.05, "forced ML {} below the nested model's {}", c.ml.ln_l, own.ln_l);
    }

    /// White noise alone, which no catalogue member nests without a component the record cannot see:
    /// every candidate leaves a parameter unidentified, their evidences tie within ln 20 (each extra
    /// component's Occam factor is its prior's share where it is harmless, which the data do not decide),
    /// and the choice falls to the fewest unidentified parameters: the paper's model, its walk bounded
    /// above. Two records of 2e4 readings (R 2.5e-5 (rad/s)^2) against wn+rw, wn+gm, wn+rw+gm, wn+gm+gm; before
    /// this rule (the fully identified first, then the highest evidence) the first chose wn+gm+gm.
    #[test]
    fn on_white_noise_the_fewest_unidentified_parameters_are_chosen() {
        let dt = 0.01;
        let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false };
        let models: Vec<Model> = ["wn+rw", "wn+gm", "wn+rw+gm", "wn+gm+gm"].iter().map(|m| Model::parse(m).unwrap()).collect();
        for seed in 0..2 {
            let z = simulate_axis(&Model::parse("wn+gm").unwrap(), &[2.5e-5, 1e-14, 1.0], dt, 20_000, 8100 + seed, 0);
            let sel = select(&models, None, &z, dt, &opt).unwrap();
            let words: Vec<String> = sel
                .candidates
                .iter()
                .map(|c| {
                    c.fit.as_ref().map_or(format!("{} skipped", c.model), |f| {
                        let ids: Vec<String> = f.params.iter().map(|p| format!("{} {:?}", p.param.name, p.identified)).collect();
                        format!("{} ln Z {:.2}, {} unidentified ({})", c.model, f.ln_evidence, f.unidentified(), ids.join(", "))
                    })
                })
                .collect();
            eprintln!(
                "seed {seed}: chosen {}, highest evidence {}: {}",
                sel.chosen().model,
                sel.candidates[sel.evidence_best].model,
                words.join("; ")
            );
            let f = sel.chosen();
            assert_eq!(f.model, Model::paper(), "seed {seed}");
            assert!(matches!(f.params[1].identified, Identified::UpperBound(_)), "seed {seed}: Q {:?}", f.params[1].identified);
            assert_eq!(f.params[0].identified, Identified::Yes);
        }
    }

    #[test]
    fn default_points_stay_in_budget() {
        assert_eq!(default_points(2, GRID_BUDGET), 64);
        assert_eq!(default_points(4, GRID_BUDGET), 16);
        assert_eq!(default_points(6, GRID_BUDGET), 6);
        assert_eq!(default_points(4, RANK_BUDGET), 8);
        for d in 1..=7 {
            assert!(default_points(d, GRID_BUDGET).pow(d as u32) <= GRID_BUDGET.max(4usize.pow(d as u32)));
        }
    }

    /// The evidence by importance sampling ([`evidence`]) equals the brute-force integral of
    /// [`evidence_equals_a_fine_integral`] within four of its standard errors (the estimator is
    /// unbiased in Z; its logarithm's bias, se^2 / 2, is far below that), and agrees with the grid.
    #[test]
    fn sampled_evidence_equals_a_fine_integral() {
        let (m, _, z, opt, ml) = paper_record();
        let fit = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
        let (_, _, fine) = fine_integral(&m, &z, 0.01, &ml_box(&ml, 12.0), 400);
        let e = evidence::sampled_evidence(&fit, &z, 0.01, opt.p0, evidence::DRAWS, false);
        eprintln!("sampled ln Z {:.4} +- {:.4} (ESS {:.0}), fine {fine:.4}, grid {:.4}", e.ln_z, e.se, e.ess, fit.ln_evidence);
        assert!((e.ln_z - fine).abs() < 4.0 * e.se, "sampled {} +- {} vs fine {fine}", e.ln_z, e.se);
        assert!(e.se < 0.05 && e.ess > 200.0, "se {} ESS {}", e.se, e.ess);
        assert_eq!(e.agreement(fit.ln_evidence), evidence::Agreement::Agrees);
        // the same draws on a rerun (seeded)
        assert_eq!(evidence::sampled_evidence(&fit, &z, 0.01, opt.p0, evidence::DRAWS, false).ln_z, e.ln_z);
    }

    /// A grid whose posterior lies off the likelihood's peak (its moments moved 30 CRB sigmas, its ln Z
    /// lowered by 50 nats, as a grid that missed the mass would report) is flagged: the sampler's ML
    /// component still finds the evidence, so it does not lean on the grid it checks; and a grid ln Z
    /// 50 nats high is flagged the other way.
    #[test]
    fn a_grid_that_missed_the_posterior_is_flagged() {
        let (m, _, z, opt, ml) = paper_record();
        let good = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
        let truth = evidence::sampled_evidence(&good, &z, 0.01, opt.p0, evidence::DRAWS, false);
        let mut bad = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
        for (p, sd) in bad.params.iter_mut().zip(&ml.ln_sd) {
            p.ln_mean += 30.0 * sd;
        }
        bad.ln_evidence -= 50.0;
        let e = evidence::sampled_evidence(&bad, &z, 0.01, opt.p0, evidence::DRAWS, false);
        eprintln!("off-peak grid: sampled {:.3} +- {:.3} (ESS {:.0}) against {:.3} +- {:.3}", e.ln_z, e.se, e.ess, truth.ln_z, truth.se);
        assert!((e.ln_z - truth.ln_z).abs() < 4.0 * (e.se.powi(2) + truth.se.powi(2)).sqrt(), "{} vs {}", e.ln_z, truth.ln_z);
        match e.agreement(bad.ln_evidence) {
            evidence::Agreement::GridLow(d) => assert!((d - 50.0).abs() < 1.0, "{d}"),
            other => panic!("{other:?}"),
        }
        assert!(matches!(truth.agreement(good.ln_evidence + 50.0), evidence::Agreement::GridHigh(_)));
        assert!(e.words(bad.ln_evidence).contains("nats low"), "{}", e.words(bad.ln_evidence));
    }

    /// A ranking grid that missed part of the posterior is caught: on 3e4 readings of quantized white
    /// noise, wn+gm+osc's axis-aligned 4^6 ranking grid misses the ridge where the oscillation is
    /// negligible and its ln Z comes out low; the sampled ln Z is more than 2 ln 20 above it, which an
    /// unbiased estimate reaches by chance with probability below 1 / 400 (Markov) whatever its
    /// effective draws.
    #[test]
    fn a_ranking_grid_that_missed_a_ridge_is_flagged() {
        let (dt, q) = (0.01, 0.05f64.to_radians());
        let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false };
        let z: Vec<f64> = simulate_axis(&Model::parse("wn+gm").unwrap(), &[2.5e-5, 1e-14, 1.0], dt, 30_000, 8205, 0)
            .iter()
            .map(|v| (v / q).round() * q)
            .collect();
        let m = Model::parse("wn+gm+osc").unwrap();
        let ml = ml_fit(&m, &z, dt, opt.p0, false);
        let f = fit_model(&m, &z, dt, &opt, ml, default_points(m.dim(), RANK_BUDGET), None).unwrap();
        let e = evidence::sampled_evidence(&f, &z, dt, opt.p0, evidence::DRAWS, false);
        eprintln!("{}: grid ({}) ln Z {:.2}; sampled {}", m, f.layout, f.ln_evidence, e.words(f.ln_evidence));
        match e.agreement(f.ln_evidence) {
            evidence::Agreement::GridLow(d) => assert!(d > 2.0 * evidence::AGREE_NATS, "{d}"),
            other => panic!("{other:?}: {}", e.words(f.ln_evidence)),
        }
    }

    /// The grid's ln Z equals a brute-force integral of the likelihood over the prior: a fine 400 x 400
    /// rectangle rule in ln theta over ML +- 12 CRB sigmas for the paper's model (beyond which the
    /// likelihood is negligible), for both layouts (rotated along the principal axes, axis-aligned).
    #[test]
    fn evidence_equals_a_fine_integral() {
        let (m, theta, z, opt, ml) = paper_record();
        let fit = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
        // fine integral over ML +- 12 CRB sigmas
        let ranges = ml_box(&ml, 12.0);
        let (_, _, fine) = fine_integral(&m, &z, 0.01, &ranges, 400);
        assert!(fit.layout.contains("principal axes"), "{}", fit.layout);
        assert!((fit.ln_evidence - fine).abs() < 0.02, "rotated grid ln Z {} vs fine {}", fit.ln_evidence, fine);
        // the axis-aligned layout (started from a given grid) agrees too
        let start = NdGrid::log_spaced(&ranges, &[24, 24]).unwrap();
        let axis = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, Some(&start)).unwrap();
        assert!(axis.layout.contains("axis-aligned"));
        assert!((axis.ln_evidence - fine).abs() < 0.05, "axis grid ln Z {} vs fine {}", axis.ln_evidence, fine);
        // and the posterior mean of R sits within its spread of the truth
        let r = &fit.params[0];
        assert!((r.mean - theta[0]).abs() < 4.0 * r.std, "R {} +- {}", r.mean, r.std);
    }

    /// A lattice that reaches into the prior (wn+gm on 2e4 s, where a slower term with the same
    /// Q = 2 sigma^2 dt / tau is nearly as likely, up to the tau ceiling): grown along that tail (tau
    /// 1e3 s), or from the first lattice on (tau 1e4 s: the ML point 2.1 CRB sigmas from the ceiling,
    /// declined before). The rotated layout is kept, the cells outside the prior dropped, tau
    /// reported bounded from below only, and the evidence and the bound equal those of a fine 80^3
    /// integral over the lattice's extent inside the prior (tolerances: the grown lattice's measured
    /// error 0.003 nats; the first lattice's 0.11, its cells cut by the bound counted whole at a step of
    /// 1.125 sigmas). A Gaussian posterior far from the bounds is not reported bounded.
    #[test]
    fn a_lattice_reaching_into_the_prior_reports_the_bound_and_keeps_the_evidence() {
        let m = Model::parse("wn+gm").unwrap();
        let dt = 1.0;
        let params = m.params(dt);
        let (plo, phi) = ln_prior(&params[2]);
        let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false };
        for (tau, seed, grown, tol_z) in [(1e3, 2, true, 0.1), (1e4, 1, false, 0.2)] {
            let z = simulate_axis(&m, &[1e-4, 1e-6, tau], dt, 20_000, seed, 0);
            let ml = ml_fit(&m, &z, dt, 1e-2, false);
            let fit = fit_model(&m, &z, dt, &opt, ml.clone(), 9, None).unwrap();
            eprintln!("tau {tau}: {}: {}", fit.layout, fit.how);
            assert!(fit.grid.is_none() && fit.how.contains("runs into the prior"), "{}: {}", fit.layout, fit.how);
            assert_eq!(fit.how.contains("reach doubled"), grown, "{}", fit.how);
            // the first lattice itself reached past the prior: fewer than its 9^3 cells are inside
            assert!(grown || fit.points.len() < 729, "{}", fit.layout);
            assert!(fit.points.iter().all(|p| p[2].ln() <= phi), "a hypothesis outside the prior");
            let Identified::LowerBound(tau_lo) = fit.params[2].identified else { panic!("tau {:?}", fit.params[2].identified) };
            assert_eq!(fit.params[0].identified, Identified::Yes);
            let ranges = lattice_extent(&fit, dt);
            assert!(ranges[2].1.ln() > phi - 1e-9 && ranges[2].0.ln() > plo);
            let (g, a, fine) = fine_integral(&m, &z, dt, &ranges, 80);
            let fine_lo = quantile(&g.axes[2], &a.marginals[2], 0.05);
            eprintln!("ln Z {} vs fine {fine}; tau > {tau_lo} vs fine {fine_lo}", fit.ln_evidence);
            assert!((fit.ln_evidence - fine).abs() < tol_z, "ln Z {} vs fine {fine}", fit.ln_evidence);
            assert!((tau_lo / fine_lo).ln().abs() < 0.25, "tau's 95 % lower bound {tau_lo} vs fine {fine_lo}");
        }
        // the helper itself on a Gaussian in the middle of the prior: bounded nowhere
        let l = nalgebra::DMatrix::from_diagonal_element(1, 1, 0.1);
        let lnx: Vec<Vec<f64>> = (-20..=20).map(|i| vec![(1e2f64).ln() + 0.1 * 0.25 * i as f64]).collect();
        let w: Vec<f64> = (-20..=20).map(|i| (-0.5 * (0.25 * i as f64).powi(2)).exp()).collect();
        assert_eq!(bound_mass(&params[2..], &lnx, &w, &l, 0.25), vec![(false, false)]);
        // and flat up to the ceiling: bounded there
        let lnx: Vec<Vec<f64>> = (0..=40).map(|i| vec![phi - 0.025 * i as f64]).collect();
        assert_eq!(bound_mass(&params[2..], &lnx, &vec![1.0; 41], &l, 0.25), vec![(false, true)]);
    }

    /// A posterior with a long tail along one principal axis (wn+rw on 50 s, where a smaller Q trades
    /// against R): the rotated lattice doubles its reach on that side only, and its evidence and
    /// ln-theta moments equal a fine 400^2 integral over everything the lattice covered and more.
    #[test]
    fn a_grown_lattice_follows_a_tail_and_keeps_the_evidence() {
        let m = Model::paper();
        let z = simulate_axis(&m, &[1e-4, 1e-9], 0.01, 5_000, 3, 0);
        let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false };
        let ml = ml_fit(&m, &z, 0.01, 1e-2, false);
        let fit = fit_model(&m, &z, 0.01, &opt, ml.clone(), 9, None).unwrap();
        assert!(fit.layout.contains("principal axes") && !fit.layout.starts_with("9^2"), "not grown: {}", fit.layout);
        assert!(fit.how.contains("reach doubled"), "{}", fit.how);
        // the fine grid: the lattice's extent in each ln theta and two CRB sigmas beyond, inside the prior
        let (_, a, fine) = fine_integral(&m, &z, 0.01, &lattice_extent(&fit, 0.01), 400);
        assert!((fit.ln_evidence - fine).abs() < 0.02, "grown lattice ln Z {} vs fine {}", fit.ln_evidence, fine);
        for (d, p) in fit.params.iter().enumerate() {
            assert!(
                (p.ln_mean - a.ln_mean[d]).abs() < 0.05 * a.ln_sd[d],
                "{}: ln mean {} vs fine {}",
                p.param.name,
                p.ln_mean,
                a.ln_mean[d]
            );
            assert!((p.ln_std / a.ln_sd[d] - 1.0).abs() < 0.05, "{}: ln sd {} vs fine {}", p.param.name, p.ln_std, a.ln_sd[d]);
        }
    }

    /// An axis-aligned grid too coarse for the posterior (the paper's model from +-12 CRB sigmas at 5
    /// points per parameter: a step of 6 sigmas, which the narrowing rule, needing more than 13 points
    /// for that, leaves) flags its parameters unresolved, in the fit, the words and
    /// summary.json, with the ML point beside; the rotated lattice on the same record resolves them.
    #[test]
    fn a_posterior_under_three_grid_steps_is_flagged_unresolved() {
        let (m, _, z, opt, ml) = paper_record();
        let start = NdGrid::log_spaced(&ml_box(&ml, 12.0), &[5, 5]).unwrap();
        let coarse = fit_model(&m, &z, 0.01, &opt, ml.clone(), 5, Some(&start)).unwrap();
        eprintln!("{}: {:?}", coarse.how, coarse.unresolved);
        for (d, p) in coarse.params.iter().enumerate() {
            assert_eq!(p.identified, Identified::Yes);
            assert!(!p.resolved, "{} resolved on a {}-step grid: {}", p.param.name, 5, coarse.how);
            assert!(coarse.unresolved.iter().any(|u| u == &format!("{} under three grid steps", p.param.name)), "{:?}", coarse.unresolved);
            let words = param_words(p);
            assert!(words.contains("under three grid steps") && words.contains(&format!("ML {:.3e}", ml.theta[d])), "{words}");
            assert_eq!(fit_json(&coarse, 1.0, None)["params"][d]["resolved_by_grid"], json!(false));
        }
        let rotated = fit_model(&m, &z, 0.01, &opt, ml, 5, None).unwrap();
        assert!(rotated.grid.is_none() && rotated.params.iter().all(|p| p.resolved && !param_words(p).contains("grid steps")));
    }

    /// A grid started far too narrow is widened (x3 per run) but still cuts the posterior when the run
    /// budget is spent: the parameter is reported as cut, the model as not all identified, and the
    /// unresolved list names it; from a grid that holds the posterior the same model is identified.
    #[test]
    fn a_posterior_cut_by_the_grid_is_not_called_identified() {
        let (m, _, z, opt, ml) = paper_record();
        // +-0.1 CRB sigma of ln Q around the ML point: widened twice to +-0.9, still cut
        let (r, q) = (ml.theta[0], ml.theta[1]);
        let sq = 0.1 * ml.ln_sd[1];
        let narrow = NdGrid::log_spaced(&[(r * 0.95, r * 1.05), (q * (-sq).exp(), q * sq.exp())], &[12, 12]).unwrap();
        let cut = fit_model(&m, &z, 0.01, &opt, ml.clone(), 12, Some(&narrow)).unwrap();
        assert_eq!(cut.runs, MAX_RUNS);
        assert_eq!(cut.params[1].identified, Identified::Cut, "{}", cut.how);
        assert!(!cut.all_identified());
        assert!(cut.unresolved.iter().any(|u| u.starts_with("Q cut")), "{:?}", cut.unresolved);
        assert!(param_words(&cut.params[1]).contains("cut at the grid's edge"));
        let whole = fit_model(&m, &z, 0.01, &opt, ml, 12, None).unwrap();
        assert!(whole.all_identified() && whole.unresolved.is_empty(), "{} {:?}", whole.how, whole.unresolved);
    }
}
