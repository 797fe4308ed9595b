//! The catalogue screened by Whittle's likelihood before any exact fit: which models can still win.
//!
//! Every model is fitted by Whittle's likelihood of the binned periodogram ([`mmae_core::stats::periodogram`]:
//! of the differenced readings for a model with a random walk, of the readings for one without; the
//! same starts and nested starts as the exact fit, the same optimiser), which costs one spectrum evaluation per frequency bin (about 2,100 on 1e6 readings)
//! instead of a Kalman step per reading. Its evidence ln Z_W is the exact path's importance sampling
//! ([`super::evidence`]) of Whittle's likelihood from the Whittle ML point ([`SCREEN_DRAWS`] draws in
//! its last stage; about 0.5 s a model), which, unlike Laplace's approximation, holds where a
//! parameter's posterior runs into its prior's bound.
//!
//! **One scale.** Whittle's likelihood differs from the exact one by terms that depend on the model
//! (the record's ends leak into the lowest ordinates, which a walk's spectrum, small there, cannot
//! absorb: measured 5-37 nats between a model with a walk and one without before the periodogram was
//! tapered), and its optimum of a model with a walk can lie on another ridge than the exact one (on the
//! ADIS16405 x axis, wn+rw+osc+ma's 312 nats below its exact maximum). So each model is valued by the
//! exact log-likelihood at the best of its Whittle optimum and the Whittle optima of the models it nests
//! (a few exact filter passes a model), and its Whittle evidence is moved to the exact scale by the
//! difference of the two likelihoods at its own optimum.
//!
//! **The rule.** Since Z <= max L (the prior integrates to one), a model whose value lies more than
//! [`SCREEN_MARGIN`] below the best Whittle evidence cannot win; it is not fitted exactly, and the gap is
//! reported (summary.json `whittle_screen`, the table's `screened out (Whittle)` row). The margin absorbs
//! the error of Whittle's evidence and of a value below the exact maximum (measured on the ADIS16405 x
//! axis and a simulated record: BENCHMARKS.md, "Whittle's screen against the exact fits"). The
//! paper's model and a forced model are always kept. Records under [`SCREEN_MIN_READINGS`] readings
//! (where the exact fits take seconds and Whittle's edge terms weigh more) or with more than 1 % of
//! their readings missing are not screened.
use super::evidence::sampled_evidence_at_ml;
use super::ml::{ml_polish_theta, nested_start, starts, MlFit};
use mmae_core::bank::composite::filter;
use mmae_core::model::composite::{Component, Model};
use mmae_core::stats::periodogram::Periodogram;
use serde_json::{json, Value};

/// How far (nats) below the best Whittle evidence a model's value (the exact log-likelihood at its
/// screen point, [module docs](self)) may lie and the model still be fitted exactly.
pub const SCREEN_MARGIN: f64 = 25.0;

/// Draws of the Whittle evidence's importance sampling (its last stage).
pub const SCREEN_DRAWS: usize = 2000;

/// Records shorter than this are not screened.
pub const SCREEN_MIN_READINGS: usize = 50_000;

/// One model's Whittle fit.
#[derive(Debug, Clone)]
pub struct Screened {
    pub model: Model,
    /// Whittle's fit, its `theta` and `ln_l` the point and exact log-likelihood of the best of its
    /// Whittle optimum and the nested models' ([module docs](self)): a lower bound on the exact maximum.
    pub fit: MlFit,
    /// Whittle's own fit (its optimum, Whittle's own log-likelihood there, the information of
    /// Whittle's likelihood): where the fast evidence path's lattice is laid ([`super::choice::select`]).
    pub whittle: MlFit,
    /// The exact log-likelihood minus Whittle's at the Whittle optimum \[nats\]: what moves Whittle's
    /// values to the exact scale.
    pub shift: f64,
    /// Whittle's ln Z_W by importance sampling, moved to the exact scale as `fit.ln_l` is (by the
    /// difference of the two likelihoods at the Whittle optimum; [module docs](self)); None where not
    /// finite.
    pub ln_z: Option<f64>,
    /// Kept for the exact fits.
    pub kept: bool,
}

/// The screen of one axis.
#[derive(Debug, Clone)]
pub struct Screen {
    pub models: Vec<Screened>,
    /// The best Whittle evidence (None: no model's was finite, and every model was kept).
    pub best_ln_z: Option<f64>,
    pub seconds: f64,
    /// Whittle's likelihood of the axis' readings, for the fast evidence path's lattices.
    pub likelihood: std::sync::Arc<Whittle>,
}

/// Whittle's likelihood of one axis' readings under any catalogue model ([module docs](self)): the binned,
/// tapered periodogram of the differenced readings for a model with a random walk, of the readings for
/// one without, with the exact filter's turn-on bias prior N(0, p0) [(rad/s)^2] so that the two compare.
#[derive(Debug, Clone)]
pub struct Whittle {
    differences: Periodogram,
    readings: Periodogram,
    first: f64,
    p0: f64,
    dt: f64,
}

impl Whittle {
    /// Of readings `z` (NaN = missing) at interval `dt` \[s\]; None where a periodogram cannot be made.
    pub fn new(z: &[f64], dt: f64, p0: f64) -> Option<Whittle> {
        let (differences, readings) = (Periodogram::of_differences(z)?, Periodogram::of(z)?);
        let first = z.iter().copied().find(|v| v.is_finite())?;
        Some(Whittle { differences, readings, first, p0, dt })
    }
    /// Whittle's log-likelihood of `model` at `theta` (natural units) \[nats\]. The exact filter's bias
    /// N(0, p0): for a model without a walk a random mean of the readings (adding m p0 to the zero
    /// frequency's variance rate); with one, the first reading's prior.
    pub fn ln_l(&self, model: &Model, theta: &[f64]) -> f64 {
        let (dt, p0) = (self.dt, self.p0);
        if model.components.contains(&Component::Rw) {
            let s = |w: f64| model.differenced_spectrum(theta, dt, w);
            self.differences.whittle(&s, s(0.0)) - 0.5 * ((2.0 * std::f64::consts::PI * p0).ln() + self.first * self.first / p0)
        } else {
            let s = |w: f64| model.stationary_spectrum(theta, dt, w);
            self.readings.whittle(&s, s(0.0) + self.readings.len as f64 * p0)
        }
    }
}

impl Screen {
    /// The Whittle fit of `model`, when it was screened.
    pub fn get(&self, model: &Model) -> Option<&Screened> {
        self.models.iter().find(|s| &s.model == model)
    }
    /// The models kept.
    pub fn kept(&self) -> Vec<Model> {
        self.models.iter().filter(|s| s.kept).map(|s| s.model.clone()).collect()
    }
    /// The gap (nats) between the best Whittle evidence and `s`'s Whittle maximum likelihood.
    pub fn gap(&self, s: &Screened) -> Option<f64> {
        self.best_ln_z.map(|b| b - s.fit.ln_l)
    }
    pub fn json(&self) -> Value {
        json!({
            "rule": format!("Whittle's likelihood of the binned periodogram (of the differenced readings for a model with a random walk, of the readings for one without); a model whose Whittle maximum likelihood is more than {SCREEN_MARGIN} nats below the best Whittle evidence (importance sampling) is not fitted exactly"),
            "margin_nats": SCREEN_MARGIN,
            "seconds": self.seconds,
            "models": self.models.iter().map(|s| json!({
                "model": s.model.name(),
                "kept": s.kept,
                "theta": s.fit.theta,
                "whittle_ml_below_best_ln_z": self.gap(s),
                "whittle_ln_z_below_best": s.ln_z.zip(self.best_ln_z).map(|(z, b)| b - z),
                "passes": s.fit.passes,
                "exact_ln_l": s.fit.ln_l,
                "exact_ln_l_at": "the best of its own and its nested members' Whittle optima",
                "whittle_ln_l": s.whittle.ln_l,
            })).collect::<Vec<_>>(),
        })
    }
}

/// Whether a record of `z` is screened ([module docs](self)).
pub fn applies(z: &[f64]) -> bool {
    let missing = z.iter().filter(|v| !v.is_finite()).count();
    z.len() >= SCREEN_MIN_READINGS && (missing as f64) <= 0.01 * z.len() as f64
}

/// Fits `models` by Whittle's likelihood (in order of dimension, each also started from the optimum of
/// every model it nests) and marks those kept; `always` are kept whatever their values. `p0`
/// [(rad/s)^2]: the variance of the exact filter's turn-on bias prior, whose terms Whittle's likelihood
/// is given so that models with and without a walk compare.
pub fn screen(models: &[Model], always: &[Model], z: &[f64], dt: f64, p0: f64, progress: bool) -> Option<Screen> {
    let t0 = std::time::Instant::now();
    let lik = std::sync::Arc::new(Whittle::new(z, dt, p0)?);
    let mut order: Vec<&Model> = models.iter().collect();
    order.sort_by_key(|m| m.dim());
    let mut fits: Vec<(Model, MlFit, f64)> = Vec::new();
    for m in order {
        let mut all = starts(m, z, dt);
        all.extend(fits.iter().filter_map(|(sub, w, _)| nested_start(m, sub, &w.theta, dt)));
        let ll = |theta: &[f64]| lik.ln_l(m, theta);
        let whittle = ml_polish_theta(m, dt, &ll, all, 3, &format!("Whittle fit {}", m.name()), progress);
        let ln_z_w = sampled_evidence_at_ml(m, &whittle, dt, &ll, SCREEN_DRAWS, false).ln_z;
        fits.push((m.clone(), whittle, ln_z_w));
    }
    // each model on the exact scale: the exact log-likelihood at its Whittle optimum and at the Whittle
    // optima of the models it nests (`nested_start`), the best of them its value and its exact fit's
    // start (Whittle's optimum of a model with a walk can lie on another ridge than the exact one, and a
    // model must not rank below one it contains); its ln Z_W moved by the difference of the two
    // likelihoods at its own Whittle optimum
    use rayon::prelude::*;
    let exact = |m: &Model, theta: &[f64]| filter::log_likelihood_fast(&m.state_space(theta, dt), z, p0);
    let mut fits: Vec<Screened> = fits
        .par_iter()
        .map(|(m, whittle, ln_z_w)| {
            let own = exact(m, &whittle.theta);
            let (theta, ln_l) = fits
                .iter()
                .filter_map(|(sub, w, _)| (sub != m).then(|| nested_start(m, sub, &w.theta, dt)).flatten())
                .map(|t| {
                    let v = exact(m, &t);
                    (t, v)
                })
                .fold((whittle.theta.clone(), own), |a, b| if b.1 > a.1 { b } else { a });
            let ln_z = Some(ln_z_w + own - whittle.ln_l).filter(|v| v.is_finite());
            let fit = MlFit { theta, ln_l, ..whittle.clone() };
            Screened { model: m.clone(), whittle: whittle.clone(), shift: own - whittle.ln_l, fit, ln_z, kept: true }
        })
        .collect();
    let best_ln_z = fits.iter().filter_map(|s| s.ln_z).reduce(f64::max);
    if let Some(b) = best_ln_z {
        for s in &mut fits {
            s.kept = always.contains(&s.model) || s.fit.ln_l >= b - SCREEN_MARGIN;
        }
    }
    Some(Screen { models: fits, best_ln_z, seconds: t0.elapsed().as_secs_f64(), likelihood: lik })
}
