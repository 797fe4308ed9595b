//! The evidence ln Z by importance sampling: a check of the grid's quadrature (the composite module's
//! module docs, "Evidence") that does not rest on the grid holding the posterior's mass.
//!
//! **Why.** The grid's ln Z is the rectangle rule over the grid: exact to rounding where the grid holds
//! the posterior and is finer than it, and wrong, with nothing in the number to say so, where the
//! posterior lies (partly) off the grid. Seen twice: wn+gm+osc+ma on ADIS16405 z, 554 nats
//! below its own maximum likelihood, and on quantized white noise wn+gm+osc's ranking ln Z 7,900 nats
//! below the other members' (its axis-aligned grid missed the region where the oscillation is
//! negligible). The selection stays on the grid's values (the Monte Carlo of 30 seeds validated those);
//! this estimate is reported beside each, and a disagreement larger than could change a choice is a
//! warning.
//!
//! **Estimator.** With u = ln theta the prior is uniform on the box of the log-uniform ranges, pi(u) =
//! prod_d 1 / W_d, and Z = int L(u) pi(u) du. For draws u_i from a proposal q,
//! Z_hat = (1/n) sum_i w_i with w_i = L(u_i) pi(u_i) / q(u_i): unbiased wherever q > 0 on the prior's
//! support (Geweke 1989, Econometrica 57; Robert & Casella, "Monte Carlo Statistical Methods", Sec. 3.3).
//! q is a defensive mixture (Hesterberg 1995, Technometrics 37) with fixed shares, each share's draws
//! counted to it (deterministic allocation: still unbiased with the mixture density in w; Owen & Zhou
//! 2000, JASA 95):
//! - [`SHARES`]\[0\]: a multivariate Student t ([`DOF`] degrees of freedom) at the grid posterior's mean
//!   and covariance of ln theta, scaled by [`SCALE`] (the t's scale matrix is [`SCALE`]^2 times that
//!   covariance, so its own covariance is nu / (nu - 2) = 2 times more again: standard deviations 2.1
//!   times the posterior's; the adapted t of the later stages, [`ADAPTED_SCALE`], 1.7 times);
//! - [`SHARES`]\[1\]: the same at the ML point with its Cramer-Rao covariance (the inverse observed
//!   information; where that is not positive definite, each parameter's conditional sigma): so a grid
//!   that missed the posterior still sends draws to where the likelihood peaks;
//! - [`SHARES`]\[2\]: the prior itself, which bounds every weight by L / SHARES\[2\], however thin the t
//!   components are where L is not.
//!
//! Every sigma is capped at its prior's width (an unidentified direction is sampled over the prior, where
//! its likelihood is flat). The likelihood is [`filter::log_likelihood_fast`] in f64 (the ML fit's, equal
//! to the reference engine's to 1e-10 relative; a GPU bank's ln L is f32 and within its stated tolerance
//! of it). Standard error of ln Z_hat by the delta method, sqrt(sum_k s_k^2 var_k(w) / n_k) / Z_hat over
//! the shares k; the effective sample size (sum w)^2 / sum w^2 (Kong 1992) says how far to trust it: below
//! [`MIN_ESS`](super::posterior::MIN_ESS) only a grid ln Z far below the sampled one is called ([`SampledEvidence::agreement`]:
//! Markov's inequality bounds how far an unbiased estimate can overshoot, however few its effective
//! draws).
//!
//! The stages: half of [`DRAWS`] from the mixture above, then [`ADAPT_ROUNDS`] - 1 more of the same size
//! from a mixture led by a t at the weighted moments of all draws so far ([`ADAPTED_SHARE`], scale
//! [`ADAPTED_SCALE`]), then [`DRAWS`] from the mixture led by the last such t, which alone give Z (one
//! form of adaptive importance sampling: Cappe, Guillin, Marin & Robert 2004, "Population Monte Carlo",
//! J. Comput. Graph. Stat. 13). In 2-D (the paper's model on 2e4 readings) 2000 draws give ESS 710 of
//! 1000 and a standard error of 0.02 nats; in 6-D, ESS 30-110.
use super::ml::ln_prior;
use super::posterior::{Agreement, ModelFit, SampledEvidence};
use crate::progress::Progress;
use mmae_core::bank::composite::filter;
use mmae_core::model::composite::Model;
use mmae_core::stats::special::ln_gamma;
use nalgebra::{DMatrix, DVector};
use rand_distr::{ChiSquared, Distribution, StandardNormal};
use rayon::prelude::*;
use serde_json::{json, Value};

/// Draws per model in the second stage (the first takes half as many).
pub const DRAWS: usize = 1000;
/// The proposal's shares: grid posterior, ML point, prior ([module docs](self)).
pub const SHARES: [f64; 3] = [0.45, 0.45, 0.10];
/// Degrees of freedom of the t components: tails heavier than the posterior's, so the weights do not
/// blow up where the proposal's Gaussian core would have ended.
pub const DOF: f64 = 4.0;
/// The first stage's t components' scale matrix over the posterior's covariance, as a factor on the
/// sigmas (the t's standard deviations are sqrt(DOF / (DOF - 2)) times more).
pub const SCALE: f64 = 1.5;
/// The second stage's share for the t at the first stage's weighted moments, and its scale.
pub const ADAPTED_SHARE: f64 = 0.6;
pub const ADAPTED_SCALE: f64 = 1.2;
/// Stages of `DRAWS / 2` draws that learn the posterior's moments before the stage that estimates Z.
pub const ADAPT_ROUNDS: usize = 2;
/// The draws' seed (ChaCha8; the stream is the model's, [`stream`]), so a rerun gives the same numbers.
pub const SEED: u64 = 0x5a4d_5045_7669_6465;
impl SampledEvidence {
    pub fn json(&self, grid: f64) -> Value {
        let agrees = match self.agreement(grid) {
            Agreement::Inconclusive => Value::Null,
            a => json!(!a.contradicts()),
        };
        let half = self.draws / (ADAPT_ROUNDS + 2);
        let method = format!(
            "importance sampling in ln theta: {ADAPT_ROUNDS} stages of {half} draws that adapt a Student t ({DOF} dof, scale {ADAPTED_SCALE}) to the draws' moments, then {} draws that estimate Z from a mixture led by it (share {ADAPTED_SHARE}); the first stage from a mixture of t's at the grid posterior and at the ML point (scale {SCALE}) and the prior, shares {SHARES:?}",
            2 * half
        );
        json!({"ln_evidence": self.ln_z, "se": self.se, "ess": self.ess, "draws": self.draws, "inside_prior": self.inside,
            "seconds": self.seconds, "grid_minus_sampled": grid - self.ln_z, "agrees_with_grid": agrees, "words": self.words(grid), "method": method})
    }
}

/// The draws' stream for a model: FNV-1a of its name, so that a model's draws do not depend on which
/// other models ran.
pub fn stream(model: &Model) -> u64 {
    model.name().bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// A multivariate Student t in ln theta (location, lower Cholesky factor of the scale matrix).
#[derive(Clone)]
struct StudentT {
    mu: DVector<f64>,
    l: DMatrix<f64>,
    /// ln of the density's constant, with ln |L| in it.
    ln_c: f64,
}

impl StudentT {
    /// At `mu` with covariance `cov` scaled by `scale`^2, each sigma first capped at `cap[d]`; `None`
    /// where `cov` has no Cholesky factor even so.
    fn new(mu: Vec<f64>, cov: DMatrix<f64>, cap: &[f64], scale: f64) -> Option<StudentT> {
        let d = mu.len();
        // D C D with D = diag(min(1, cap / sigma)): positive definite when C is
        let f: Vec<f64> = (0..d).map(|i| (cap[i] / cov[(i, i)].sqrt()).min(1.0) * scale).collect();
        let c = DMatrix::from_fn(d, d, |i, j| cov[(i, j)] * f[i] * f[j]);
        let l = c.cholesky()?.l();
        let ln_det_l: f64 = (0..d).map(|i| l[(i, i)].ln()).sum();
        let (nu, df) = (DOF, d as f64);
        let ln_c = ln_gamma(0.5 * (nu + df)) - ln_gamma(0.5 * nu) - 0.5 * df * (nu * std::f64::consts::PI).ln() - ln_det_l;
        Some(StudentT { mu: DVector::from_vec(mu), l, ln_c })
    }

    fn ln_pdf(&self, u: &DVector<f64>) -> f64 {
        let y = self.l.solve_lower_triangular(&(u - &self.mu)).expect("a Cholesky factor is invertible");
        self.ln_c - 0.5 * (DOF + u.len() as f64) * (y.norm_squared() / DOF).ln_1p()
    }

    fn draw(&self, g: &mut impl rand::Rng) -> DVector<f64> {
        let z = DVector::from_fn(self.mu.len(), |_, _| StandardNormal.sample(g));
        let chi: f64 = ChiSquared::new(DOF).expect("positive dof").sample(g);
        &self.mu + &self.l * z * (DOF / chi).sqrt()
    }
}

/// A covariance from sigmas and a correlation matrix; a sigma that is not finite and positive is taken
/// as `fallback[d]`.
fn covariance(sd: &[f64], corr: Option<&[Vec<f64>]>, fallback: &[f64]) -> DMatrix<f64> {
    let d = sd.len();
    let s: Vec<f64> = (0..d).map(|i| if sd[i].is_finite() && sd[i] > 0.0 { sd[i] } else { fallback[i] }).collect();
    DMatrix::from_fn(d, d, |i, j| {
        let r = if i == j { 1.0 } else { corr.map_or(0.0, |c| if c[i][j].is_finite() { c[i][j] } else { 0.0 }) };
        r * s[i] * s[j]
    })
}

/// One draw: its component, ln theta, and ln w (None: outside the prior, weight 0).
type Draw = (usize, DVector<f64>, Option<f64>);

/// One proposal component: a Student t, or the prior's box.
enum Component {
    T(StudentT),
    Prior,
}

/// The draws of one stage from a mixture ([`Draw`]), and the mixture's shares as drawn.
struct Stage {
    draws: Vec<Draw>,
    frac: Vec<f64>,
}

/// The prior's box and the likelihood (of theta in natural units), what every stage needs.
struct Target<'a> {
    ll: &'a (dyn Fn(&[f64]) -> f64 + Sync),
    bounds: Vec<(f64, f64)>,
    ln_prior: f64,
}

impl Target<'_> {
    fn inside(&self, u: &DVector<f64>) -> bool {
        self.bounds.iter().enumerate().all(|(d, b)| u[d] >= b.0 && u[d] <= b.1)
    }

    /// `n` draws from the mixture of `comps` with `shares` (each share's count fixed: deterministic
    /// allocation), weighed against the mixture's density.
    fn stage(
        &self,
        comps: &[(f64, Component)],
        n: usize,
        g: &mut impl rand::Rng,
        pb: &Progress,
        done: &std::sync::atomic::AtomicUsize,
    ) -> Stage {
        let dim = self.bounds.len();
        let mut counts: Vec<usize> = comps.iter().map(|(s, _)| (s * n as f64).round() as usize).collect();
        let last = counts.len() - 1;
        counts[last] = n.saturating_sub(counts[..last].iter().sum());
        let frac: Vec<f64> = counts.iter().map(|&c| c as f64 / n.max(1) as f64).collect();
        let mut us: Vec<(usize, DVector<f64>)> = Vec::with_capacity(n);
        for (k, &c) in counts.iter().enumerate() {
            for _ in 0..c {
                let u = match &comps[k].1 {
                    Component::T(t) => t.draw(g),
                    Component::Prior => {
                        DVector::from_fn(dim, |d, _| self.bounds[d].0 + (self.bounds[d].1 - self.bounds[d].0) * g.gen::<f64>())
                    }
                };
                us.push((k, u));
            }
        }
        let ln_q = |u: &DVector<f64>| {
            let terms: Vec<f64> = comps
                .iter()
                .zip(&frac)
                .filter(|(_, &f)| f > 0.0)
                .map(|((_, c), f)| {
                    f.ln()
                        + match c {
                            Component::T(t) => t.ln_pdf(u),
                            Component::Prior => self.ln_prior,
                        }
                })
                .collect();
            mmae_core::stats::log_sum_exp(&terms)
        };
        let draws = us
            .into_par_iter()
            .map(|(k, u)| {
                if !self.inside(&u) {
                    return (k, u, None);
                }
                let theta: Vec<f64> = u.iter().map(|v| v.exp()).collect();
                let ll = (self.ll)(&theta);
                pb.count(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) as u64 + 1, "");
                let w = ll.is_finite().then(|| ll + self.ln_prior - ln_q(&u));
                (k, u, w)
            })
            .collect();
        Stage { draws, frac }
    }
}

/// The largest ln w among `draws`, and each draw's w / e^top.
fn scaled<'a>(draws: impl Iterator<Item = &'a Draw> + Clone) -> (f64, Vec<f64>) {
    let top = draws.clone().filter_map(|d| d.2).fold(f64::NEG_INFINITY, f64::max);
    (top, draws.map(|d| d.2.map_or(0.0, |x| (x - top).exp())).collect())
}

/// The weighted mean and covariance of ln theta over `draws` (the posterior's, as they see it).
fn moments<'a>(draws: impl Iterator<Item = &'a Draw> + Clone) -> Option<(Vec<f64>, DMatrix<f64>)> {
    let (_, w) = scaled(draws.clone());
    let sw: f64 = w.iter().sum();
    if !(sw > 0.0) {
        return None;
    }
    let dim = draws.clone().next()?.1.len();
    let mut mu = DVector::zeros(dim);
    for (d, wi) in draws.clone().zip(&w) {
        mu += &d.1 * (*wi / sw);
    }
    let mut cov = DMatrix::zeros(dim, dim);
    for (d, wi) in draws.zip(&w) {
        let e = &d.1 - &mu;
        cov += &e * e.transpose() * (*wi / sw);
    }
    Some((mu.iter().cloned().collect(), cov))
}

/// The evidence of `fit`'s model on the readings `z` (interval `dt` \[s\], turn-on bias prior `p0`
/// [(rad/s)^2]) by importance sampling, `draws` in the last stage ([module docs](self)); Z from the
/// last stage alone (its weights against its own mixture: unbiased given the stages before).
pub fn sampled_evidence(fit: &ModelFit, z: &[f64], dt: f64, p0: f64, draws: usize, progress: bool) -> SampledEvidence {
    let model = &fit.model;
    let params = model.params(dt);
    let dim = params.len();
    let width: Vec<f64> = params.iter().map(ln_prior).map(|(a, b)| b - a).collect();
    // the grid posterior's component; where its correlations make it singular, without them
    let post_sd: Vec<f64> = fit.params.iter().map(|p| p.ln_std).collect();
    let post_mu: Vec<f64> = fit.params.iter().map(|p| p.ln_mean).collect();
    let floor: Vec<f64> =
        (0..dim).map(|d| if fit.ml.ln_sd[d].is_finite() && fit.ml.ln_sd[d] > 0.0 { fit.ml.ln_sd[d] } else { 1e-3 * width[d] }).collect();
    let post = StudentT::new(post_mu.clone(), covariance(&post_sd, Some(&fit.ln_corr), &floor), &width, SCALE)
        .or_else(|| StudentT::new(post_mu.clone(), covariance(&post_sd, None, &floor), &width, SCALE));
    let ll = |theta: &[f64]| filter::log_likelihood_fast(&model.state_space(theta, dt), z, p0);
    sample(model, dt, post, ml_component(&fit.ml, &width), &ll, draws, progress)
}

/// The evidence of `model` under any log-likelihood `ll` of theta (natural units; Whittle's, for
/// [`super::screen`]) by the same importance sampling, from its ML fit alone: both t components of the
/// first stage at the ML point.
pub fn sampled_evidence_at_ml(
    model: &Model,
    ml: &super::ml::MlFit,
    dt: f64,
    ll: &(dyn Fn(&[f64]) -> f64 + Sync),
    draws: usize,
    progress: bool,
) -> SampledEvidence {
    let width: Vec<f64> = model.params(dt).iter().map(ln_prior).map(|(a, b)| b - a).collect();
    let t = ml_component(ml, &width);
    sample(model, dt, t.clone(), t, ll, draws, progress)
}

/// The t at the ML point with its Cramer-Rao covariance (each sigma capped at its prior's `width`;
/// without a positive-definite information, each parameter's conditional sigma, or half the width).
fn ml_component(ml: &super::ml::MlFit, width: &[f64]) -> Option<StudentT> {
    let dim = width.len();
    let ml_mu: Vec<f64> = ml.theta.iter().map(|v| v.ln()).collect();
    let half: Vec<f64> = width.iter().map(|w| 0.5 * w).collect();
    ml.ln_cov
        .as_ref()
        .and_then(|c| StudentT::new(ml_mu.clone(), DMatrix::from_fn(dim, dim, |i, j| c[i][j]), width, SCALE))
        .or_else(|| StudentT::new(ml_mu.clone(), covariance(&ml.ln_sd, None, &half), width, SCALE))
}

/// The stages ([module docs](self)) from a first mixture of `post`, `ml` and the prior.
fn sample(
    model: &Model,
    dt: f64,
    post: Option<StudentT>,
    ml: Option<StudentT>,
    ll: &(dyn Fn(&[f64]) -> f64 + Sync),
    draws: usize,
    progress: bool,
) -> SampledEvidence {
    let t0 = std::time::Instant::now();
    // a stopped run's passes are NaN, so the sampling runs out (as the ML fits, [`super::ml::ml_polish_theta`])
    let stop = crate::run::stop();
    let ll = &|theta: &[f64]| if stop.is_requested() { f64::NAN } else { ll(theta) };
    let bounds: Vec<(f64, f64)> = model.params(dt).iter().map(ln_prior).collect();
    let width: Vec<f64> = bounds.iter().map(|(a, b)| b - a).collect();
    let target = Target { ll, ln_prior: -width.iter().map(|w| w.ln()).sum::<f64>(), bounds };
    // shares of components that could not be built go to the prior
    let first = |scale_of: f64| -> Vec<(f64, Component)> {
        let mut c: Vec<(f64, Component)> = Vec::new();
        let mut prior = SHARES[2] * scale_of + (1.0 - scale_of);
        for (share, t) in [(SHARES[0], &post), (SHARES[1], &ml)] {
            match t {
                Some(t) => c.push((share * scale_of, Component::T(t.clone()))),
                None => prior += share * scale_of,
            }
        }
        c.push((prior, Component::Prior));
        c
    };
    let pb = Progress::counter(&format!("evidence by sampling {}", model.name()), "likelihood passes", progress);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let mut g = mmae_core::model::simulate::rng(SEED, stream(model));
    // the mixture led by a t at the moments of the draws so far, the first mixture's shares scaled to
    // what it leaves (the prior's included)
    let led_by = |learnt: &[Stage]| -> Vec<(f64, Component)> {
        match moments(learnt.iter().flat_map(|s| &s.draws)).and_then(|(mu, cov)| StudentT::new(mu, cov, &width, ADAPTED_SCALE)) {
            Some(t) => std::iter::once((ADAPTED_SHARE, Component::T(t))).chain(first(1.0 - ADAPTED_SHARE)).collect(),
            None => first(1.0),
        }
    };
    let mut learnt = vec![target.stage(&first(1.0), draws / 2, &mut g, &pb, &done)];
    for _ in 1..ADAPT_ROUNDS {
        let next = target.stage(&led_by(&learnt), draws / 2, &mut g, &pb, &done);
        learnt.push(next);
    }
    let stage = target.stage(&led_by(&learnt), draws, &mut g, &pb, &done);
    pb.finish();
    let (top, w) = scaled(stage.draws.iter());
    let (mut z_hat, mut var) = (0.0, 0.0);
    for (k, f) in stage.frac.iter().enumerate() {
        let wk: Vec<f64> = stage.draws.iter().zip(&w).filter(|(d, _)| d.0 == k).map(|(_, x)| *x).collect();
        let n = wk.len();
        if n == 0 {
            continue;
        }
        let mean = wk.iter().sum::<f64>() / n as f64;
        let v = if n > 1 { wk.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
        z_hat += f * mean;
        var += f * f * v / n as f64;
    }
    let (s1, s2) = (w.iter().sum::<f64>(), w.iter().map(|x| x * x).sum::<f64>());
    SampledEvidence {
        ln_z: top + z_hat.ln(),
        se: var.sqrt() / z_hat,
        ess: if s2 > 0.0 { s1 * s1 / s2 } else { 0.0 },
        draws: draws + ADAPT_ROUNDS * (draws / 2),
        inside: learnt.iter().flat_map(|s| &s.draws).chain(&stage.draws).filter(|d| d.2.is_some()).count(),
        seconds: t0.elapsed().as_secs_f64(),
    }
}
