//! What a fit says: each parameter's posterior on the grid, whether the record identifies it, the
//! model's evidence and its importance-sampling check.
use super::ml::MlFit;
use super::options::STRONG_EVIDENCE;
use mmae_core::bank::composite::NdGrid;
use mmae_core::model::composite::{Model, Param};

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
    /// The grid cut it inside the prior (mass at a grid edge when the run budget, [`MAX_RUNS`](super::options::MAX_RUNS), was
    /// spent): the record may or may not identify it; the grid's moments describe the cut posterior.
    Cut,
}

impl Identified {
    /// From whether the posterior runs into the prior's (lower, upper) bound, with the one-sided 95 %
    /// bound from the marginal (`p_marg` over the log-spaced `axis`) that the data do give.
    pub(super) fn from_bounds(at: (bool, bool), axis: &[f64], p_marg: &[f64]) -> Identified {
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
    /// steps ([`RESOLVED`](super::options::RESOLVED)): mean, spread and interval are then the grid's (a correlated posterior
    /// between its few points in six or seven dimensions falls on one of them), not a measurement of
    /// the posterior, and [`param_words`](super::report::param_words) says so and gives the ML point and its CRB beside them.
    /// Always true on the principal-axes lattice, whose spacing is in the posterior's own sigmas.
    pub resolved: bool,
    /// The marginal posterior over the grid's axis (probabilities per grid value).
    pub axis: Vec<f64>,
    pub marginal: Vec<f64>,
}

/// A pass of [`select`](super::choice::select) that a finer one replaced.
#[derive(Debug, Clone)]
pub struct EarlierPass {
    pub layout: String,
    /// Along the CRB's principal axes ([`fit_model`](super::choice::fit_model)); else the axis-aligned grid.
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
    /// The axis-aligned grid, when the hypotheses form one (see [`fit_model`](super::choice::fit_model)).
    pub grid: Option<NdGrid>,
    /// How the hypotheses are laid out, in words (short: a figure title's; the lattice's extents are in
    /// `how`).
    pub layout: String,
    /// The passes of [`select`](super::choice::select) over this model that this fit replaced, in order (the ranking pass, a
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
    /// What the last run left unresolved when the run budget ([`MAX_RUNS`](super::options::MAX_RUNS)) was spent: a parameter
    /// still at a grid edge inside the prior (its posterior cut) or under three grid steps (its spread
    /// and evidence less accurate). Empty when the grid met both conditions.
    pub unresolved: Vec<String>,
    /// The evidence by importance sampling, the check of `ln_evidence` ([`super::evidence`]; set by
    /// [`select`](super::choice::select) once the model's last pass has run).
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
    /// ([`Agreement::GridLow`], [`Agreement::GridHigh`]), else the grid's.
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

/// The `p`-quantile of a marginal over a log-spaced axis, each value's mass spread uniformly over its
/// cell in ln theta.
pub(super) fn quantile(axis: &[f64], p_marg: &[f64], p: f64) -> f64 {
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

/// Effective sample size below which a disagreement is not called ([module docs](super::evidence)).
pub const MIN_ESS: f64 = 30.0;
/// How far apart the grid's and the sampled ln Z may be before it is called a disagreement, beyond
/// three standard errors of the sampled value ([`SampledEvidence::agreement`]): the log Bayes factor at
/// which a choice changes ([`STRONG_EVIDENCE`], ln 20).
pub const AGREE_NATS: f64 = STRONG_EVIDENCE;

/// One model's evidence by importance sampling.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledEvidence {
    pub ln_z: f64,
    /// Standard error of `ln_z` (delta method).
    pub se: f64,
    /// Effective sample size of the weights.
    pub ess: f64,
    pub draws: usize,
    /// Draws inside the prior's box (the others weigh nothing and are not evaluated).
    pub inside: usize,
    pub seconds: f64,
}

/// How the grid's ln Z compares with the sampled one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Agreement {
    Agrees,
    /// The grid's ln Z is below the sampled one by this many nats: the draws found likelihood mass the
    /// grid missed (the reliable direction: an unbiased Z_hat's logarithm errs low, not high).
    GridLow(f64),
    /// The grid's ln Z is above the sampled one by this many nats: a coarse quadrature's overshoot, or
    /// mass the draws missed.
    GridHigh(f64),
    /// Too few effective draws to call it.
    Inconclusive,
}

impl Agreement {
    /// The check contradicts the grid's ln Z ([`Agreement::GridLow`] or [`Agreement::GridHigh`]).
    pub fn contradicts(self) -> bool {
        matches!(self, Agreement::GridLow(_) | Agreement::GridHigh(_))
    }
}

impl SampledEvidence {
    /// The grid's ln Z `grid` against this: apart by more than [`AGREE_NATS`] + 3 se, with at least
    /// [`MIN_ESS`] effective draws. With fewer, only a sampled value above the grid's by more than twice
    /// [`AGREE_NATS`] is called (the grid low): Z_hat is unbiased and positive, so by Markov's
    /// inequality P(Z_hat >= k Z) <= 1 / k whatever the weights' spread, and a sampled ln Z 2 ln 20
    /// above the true one has probability at most 1 / 400; below the grid's, a few effective draws
    /// prove nothing (the estimate's logarithm errs low).
    pub fn agreement(&self, grid: f64) -> Agreement {
        let d = grid - self.ln_z;
        if !self.ln_z.is_finite() {
            Agreement::Inconclusive
        } else if self.ess < MIN_ESS {
            if -d > 2.0 * AGREE_NATS {
                Agreement::GridLow(-d)
            } else {
                Agreement::Inconclusive
            }
        } else if d.abs() <= AGREE_NATS + 3.0 * self.se {
            Agreement::Agrees
        } else if d < 0.0 {
            Agreement::GridLow(-d)
        } else {
            Agreement::GridHigh(d)
        }
    }

    pub fn words(&self, grid: f64) -> String {
        let v = format!("{:.2} +- {:.2} ({} draws, ESS {:.0})", self.ln_z, self.se, self.draws, self.ess);
        match self.agreement(grid) {
            Agreement::Agrees => format!("{v}: agrees with the grid's {grid:.2}"),
            Agreement::GridLow(d) => format!("{v}: the grid's {grid:.2} is {d:.1} nats low (its grid missed posterior mass)"),
            Agreement::GridHigh(d) => {
                format!("{v}: the grid's {grid:.2} is {d:.1} nats high (a coarse quadrature, or mass the draws missed)")
            }
            Agreement::Inconclusive => format!("{v}: too few effective draws to check the grid's {grid:.2}"),
        }
    }
}
