//! What a composite identification is asked for: its options and budgets, `--model`, `--model-axes`,
//! `--theta`, and the checks made on them before any work.
use crate::pipeline::error::{usage, PipelineError};
use crate::Result;
use mmae_core::bank::composite::{self as cb};
use mmae_core::bank::{memory, Backend};
use mmae_core::model::composite::Model;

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
    /// Screen the catalogue by Whittle's likelihood before the exact fits ([`super::screen`]).
    pub screen: bool,
    /// Rank the kept models by their Whittle lattices' evidence, running exact banks only where they could
    /// change the choice (the fast path of [`select`](super::choice::select); `--model-evidence whittle`).
    pub whittle: bool,
}

/// ln 20: a log Bayes factor below it is not strong evidence (Kass and Raftery 1995), so `auto` settles
/// such near-ties by identifiability ([`select`](super::choice::select)).
pub const STRONG_EVIDENCE: f64 = 2.995_732_273_553_991;

/// Hypotheses per bank of the ranking pass ([`select`](super::choice::select)): every candidate is run at this size for its
/// evidence, the chosen one again at [`GRID_BUDGET`] for its posterior.
pub const RANK_BUDGET: usize = 4096;

/// How far below the best ranking evidence (beyond [`STRONG_EVIDENCE`]) a candidate whose ranking grid
/// left something unresolved is still run again at the final budget before the choice ([`select`](super::choice::select)): the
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

/// What `--model` asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelChoice {
    /// Rank the catalogue ([`mmae_core::model::composite::CATALOGUE`]) by evidence.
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
        Model::parse(s).map(ModelChoice::One).map_err(|m| usage("--model", m))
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
            ModelChoice::Auto => (mmae_core::model::composite::catalogue(), None),
            ModelChoice::One(m) if *m == Model::paper() => (vec![m.clone()], Some(m.clone())),
            ModelChoice::One(m) => (vec![m.clone(), Model::paper()], Some(m.clone())),
        }
    }
}

/// `--model-axes`: axis names (x, y, z) joined by commas, each at most once, in x-y-z order.
pub fn parse_axes(s: &str) -> std::result::Result<Vec<usize>, PipelineError> {
    let names = mmae_core::model::AXIS_NAMES;
    let mut out = Vec::new();
    for t in s.split(',') {
        let t = t.trim();
        let Some(a) = names.iter().position(|n| *n == t) else {
            return Err(usage("--model-axes", format!("'{t}' is not an axis (x, y or z, joined by commas)")));
        };
        if out.contains(&a) {
            return Err(usage("--model-axes", format!("axis {t} is given twice")));
        }
        out.push(a);
    }
    out.sort_unstable();
    Ok(out)
}

/// Host bytes per hypothesis of an axis-aligned grid's bank: the fast engine's tile state and the
/// 16-byte result ([`fit_model`]'s memory check and [`check_points`]' early one).
pub(super) const GRID_BYTES_PER_HYPOTHESIS: u64 = cb::fast::BYTES_PER_HYPOTHESIS as u64 + 16;

/// `--model-points`: the final axis-aligned grid of each of `models` at `points` per parameter fits in
/// memory beside `n_valid` readings (the check the bank itself makes, before the ML fits and the ranking
/// pass rather than after them).
pub fn check_points(
    models: &[Model],
    points: usize,
    n_valid: usize,
    backend: Backend,
) -> std::result::Result<(), mmae_core::bank::BankError> {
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

/// `--theta` for composite `model` at interval `dt` \[s\] (`given_with`: the option that named the model,
/// for the error): comma-separated values in [`Model::params`](mmae_core::model::composite::Model::params)
/// order, natural units, each positive and finite.
pub fn composite_theta(model: &mmae_core::model::composite::Model, text: Option<&str>, dt: f64, given_with: &str) -> Result<Vec<f64>> {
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
