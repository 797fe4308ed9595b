//! The composite identification in summary.json, in the table and in warnings.
use super::allan_check::{AllanCheck, ALLAN_CHECK_S};
use super::axes::AxisModels;
use super::options::ModelChoice;
use super::posterior::{Identified, ModelFit, ParamPosterior};
use mmae_core::model::composite::Model;
use serde_json::{json, Value};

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
        "passes_simultaneous": c.passes_simultaneous(), "simultaneous_per_tau_confidence": c.band.per_tau_simultaneous(), "band_outside_simultaneous_taus_s": c.band.outside_simultaneous, "range_s": [ALLAN_CHECK_S.0, ALLAN_CHECK_S.1], "taus_checked_s": [c.band.taus_s.0, c.band.taus_s.1], "words": c.words(), "adev_mean_rad_s": c.mean, "adev_lo_rad_s": c.lo, "adev_hi_rad_s": c.hi})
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
        "selection": "equal model priors; among the models within ln 20 of the highest evidence ln Z, the fewest unidentified parameters first (the fully identified ones, then the others), then the highest ln Z",
        "evidence": if axes.iter().any(|a| a.selection.fast) {
            "fast: each kept model's ln Z on a lattice of Whittle's likelihood moved to the exact scale (whittle_lattice); the exact bank's ln Z for the paper's model, the chosen one and every model whose Whittle value could change the choice (evidence_source per candidate)"
        } else {
            "exact: the exact bank's ln Z for every model that could win; a model whose maximum likelihood is below the best ln Z is not run (its probability is an upper bound)"
        },
        "axes": axes.iter().map(|am| {
            let sel = &am.selection;
            json!({
                "axis": am.axis(),
                "chosen": sel.candidates[sel.chosen].model.name(),
                "caveats": am.caveats(),
                "highest_evidence": sel.candidates[sel.evidence_best].model.name(),
                "chosen_on_sampled_evidence": sel.candidates[sel.chosen_if_sampled].model.name(),
                "evidence_check": am.evidence_check_words(),
                "whittle_screen": sel.screen.as_ref().map(|s| s.json()),
                "held_out_prediction": am.predictions.as_ref().map(|p| sel.candidates.iter().zip(p).filter_map(|(c, p)| p.map(|p| json!({
                    "model": c.model.name(), "median_abs_ln_ratio": p.median_abs_ln_ratio, "taus_inside_95": p.inside, "taus": p.taus,
                }))).collect::<Vec<_>>()),
                "stationarity": am.segments.as_ref().map(|s| {
                    let mut j = s.json();
                    j["piecewise_allan_check"] = am.piecewise.as_ref().map_or(Value::Null, |c| check_json(c, "the Allan deviation of one parameter set per segment (each segment's ML fit, a band of draws from its covariance), the segments weighted by the estimator's windows"));
                    j
                }),
                "candidates": sel.candidates.iter().zip(&am.checks).map(|(c, chk)| {
                    let mut j = match &c.fit {
                        Some(f) => {
                            let mut j = fit_json(f, c.probability, chk.as_ref());
                            j["evidence_source"] = json!("bank");
                            j
                        }
                        None if sel.fast => json!({"model": c.model.name(), "skipped": true,
                            "ml": {"ln_l": c.ml.ln_l, "theta": c.ml.theta, "exact_fit": c.ml_exact},
                            "ln_evidence": c.whittle.as_ref().map(|w| w.ln_evidence), "evidence_source": "whittle lattice", "posterior_probability": c.probability,
                            "why": format!("no change of its Whittle lattice's ln Z within {} nats changes the choice, so its exact fit and bank were not run", super::choice::WHITTLE_TOL)}),
                        None => json!({"model": c.model.name(), "skipped": true, "ml": {"ln_l": c.ml.ln_l, "theta": c.ml.theta},
                            "evidence_source": "bound", "posterior_probability_at_most": c.probability,
                            "why": "its maximum likelihood is below the best model's evidence, so its evidence is too"}),
                    };
                    j["whittle_lattice"] = c.whittle.as_ref().map_or(Value::Null, |w| fit_json(w, f64::NAN, None));
                    j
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
        let caveats = am.caveats();
        let verdict = format!("{} (P = {:.3}, ln Z {:.2})", ch.model, ch.probability, f.ln_evidence);
        rows.push((
            format!("axis {} model", am.axis()),
            if caveats.is_empty() { verdict } else { format!("{verdict}; but: {}", caveats.join("; ")) },
        ));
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
                    "{} {:.2} (P {:.2e}{}{})",
                    c.model,
                    f.ln_evidence,
                    c.probability,
                    if f.all_identified() { "" } else { ", not all identified" },
                    c.whittle.as_ref().map_or(String::new(), |w| format!("; Whittle {:+.2}", w.ln_evidence - f.ln_evidence))
                ),
                None if sel.fast && c.whittle.is_some() => {
                    let w = c.whittle.as_ref().expect("checked");
                    format!(
                        "{} {:.2} Whittle (P {:.2e}{})",
                        c.model,
                        w.ln_evidence,
                        c.probability,
                        if w.all_identified() { "" } else { ", not all identified" }
                    )
                }
                None => format!("{} skipped (P < {:.1e})", c.model, c.probability),
            })
            .collect();
        let how = if sel.fast { "exact bank where run, else the Whittle lattice's" } else { "exact banks" };
        rows.push((format!("  ln Z of the candidates ({how})"), others.join("; ")));
        if let Some(p) = &am.predictions {
            let words: Vec<String> = sel
                .candidates
                .iter()
                .zip(p)
                .enumerate()
                .filter(|(i, (c, _))| *i == sel.chosen || c.model == Model::paper())
                .filter_map(|(_, (c, p))| p.map(|p| format!("{}: {}", c.model, p.words())))
                .collect();
            rows.push(("  held-out Allan deviation".into(), words.join("; ")));
        }
        if let Some(w) = screen_words(sel) {
            rows.push(("  screened out (Whittle)".into(), w));
        }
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

/// The models Whittle's screen left out, each with its gap, when it was used.
fn screen_words(sel: &super::Selection) -> Option<String> {
    let s = sel.screen.as_ref()?;
    let out: Vec<String> = s
        .models
        .iter()
        .filter(|m| !m.kept && !sel.candidates.iter().any(|c| c.model == m.model))
        .map(|m| format!("{} (ML {:.0} nats below the best ln Z)", m.model, s.gap(m).unwrap_or(f64::NAN)))
        .collect();
    (!out.is_empty())
        .then(|| format!("{}; not fitted exactly (Z <= max L: none can win; margin {} nats)", out.join(", "), super::screen::SCREEN_MARGIN))
}
