//! Model selection on one axis: ML fits, the ranking pass, the contenders' refinement, the choice.
use super::grid::{fit_grid, GridStart};
use super::ml::{ml_fit_from, ml_fit_starts, nested_start, MlFit};
use super::options::{default_points, Options, GRID_BUDGET, RANK_BUDGET, RANK_SLACK, STRONG_EVIDENCE};
use super::posterior::{EarlierPass, ModelFit};
use super::rotated::{fit_rotated, rotated_points};
use crate::pipeline::error::PipelineError;
use crate::progress::Scope;
use crate::Result;
use mmae_core::bank::composite::NdGrid;
use mmae_core::model::composite::Model;

/// Fits `model` on one axis' readings `z` (interval `dt` \[s\]) given its ML fit: grid choice, bank runs,
/// posterior, evidence ([module docs](super)): the principal-axes lattice where it serves, else the
/// axis-aligned grid.
///
/// `points` per parameter; `start`: the grid's ranges (natural units) to begin from instead of the ML
/// +- k CRB box (the ranking pass's final grid, when the chosen model is run again finer).
pub fn fit_model(model: &Model, z: &[f64], dt: f64, opt: &Options, ml: MlFit, points: usize, start: Option<&NdGrid>) -> Result<ModelFit> {
    let from = match start {
        Some(g) => GridStart::Ranges(g),
        None => match fit_rotated(model, z, dt, opt, &ml, points)? {
            Ok(f) => return Ok(f),
            Err(d) => GridStart::Ml(d),
        },
    };
    fit_grid(model, z, dt, opt, ml, points, from)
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
    /// Whittle's screen of the catalogue, where it was made ([`super::screen`]); the models it did not
    /// keep are not among `candidates` when it was used.
    pub screen: Option<super::screen::Screen>,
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
    mmae_core::model::composite::catalogue()
        .into_iter()
        .filter(|m| m != forced && !models.contains(m) && nested_start(forced, m, &vec![1.0; m.dim()], dt).is_some())
        .collect()
}

/// Fits every model on one axis (ML fits first, then the banks in order of maximum likelihood, skipping
/// those that cannot win) and ranks them by evidence.
pub fn select(models: &[Model], forced: Option<&Model>, z: &[f64], dt: f64, opt: &Options) -> Result<Selection> {
    // Whittle's screen (made on every catalogue run long enough, and used when `opt.screen`): the
    // models that cannot win are not fitted exactly, and the exact ML fits of the others start from
    // their Whittle optimum (and the exact optima of the models they nest) instead of the generic starts
    let always: Vec<Model> = std::iter::once(Model::paper()).chain(forced.cloned()).collect();
    let screen = if models.len() > always.len() && super::screen::applies(z) {
        let _scope = Scope::enter("Whittle screen");
        super::screen::screen(models, &always, z, dt, opt.p0, opt.progress)
    } else {
        None
    };
    let use_screen = screen.as_ref().filter(|_| opt.screen);
    let kept: Vec<Model> = models.iter().filter(|m| use_screen.and_then(|s| s.get(m)).is_none_or(|w| w.kept)).cloned().collect();
    let models = &kept[..];
    // ML fits in order of dimension, each also started from the optimum of every model it nests; a
    // forced model also from the catalogue members it nests (`stepping_stones`: ML fits only, no bank)
    let stones = forced.map_or_else(Vec::new, |f| stepping_stones(f, models, dt));
    let mut by_dim: Vec<(&Model, bool)> = models.iter().map(|m| (m, true)).chain(stones.iter().map(|m| (m, false))).collect();
    by_dim.sort_by_key(|(m, _)| m.dim());
    let mut all_mls: Vec<(Model, MlFit, bool)> = Vec::new();
    for (m, candidate) in by_dim {
        let (names, extra): (Vec<String>, Vec<Vec<f64>>) =
            all_mls.iter().filter_map(|(sub, ml, _)| nested_start(m, sub, &ml.theta, dt).map(|s| (sub.name(), s))).unzip();
        let mut ml = match use_screen.and_then(|s| s.get(m)) {
            Some(w) => ml_fit_starts(m, z, dt, opt.p0, opt.progress, std::iter::once(w.fit.theta.clone()).chain(extra).collect()),
            None => ml_fit_from(m, z, dt, opt.p0, opt.progress, &extra),
        };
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
    // chosen on: the Monte Carlo validated the grid's values); the chosen model's first. A model whose
    // maximum likelihood lies more than STRONG_EVIDENCE below the chosen model's checked evidence is not
    // sampled: its evidence, grid or sampled, is below its maximum likelihood (Z <= max L), so neither
    // could bring it into the choice's window, which the best checked evidence, at least the chosen
    // model's, sets
    let sample = |f: &mut ModelFit| {
        let _scope = Scope::enter("evidence check");
        f.sampled = Some(super::evidence::sampled_evidence(f, z, dt, opt.p0, super::evidence::DRAWS, opt.progress));
    };
    let chosen_checked = {
        let f = cands[chosen].fit.as_mut().expect("the chosen model was run");
        sample(f);
        f.checked_evidence()
    };
    for (i, c) in cands.iter_mut().enumerate() {
        if i != chosen && c.ml.ln_l >= chosen_checked - STRONG_EVIDENCE {
            if let Some(f) = c.fit.as_mut() {
                sample(f);
            }
        }
    }
    let (chosen_if_sampled, _) = choose(&cands, forced, &|f| f.checked_evidence());
    let lse = mmae_core::stats::log_sum_exp(&cands.iter().filter_map(|c| c.fit.as_ref().map(|f| f.ln_evidence)).collect::<Vec<_>>());
    for c in &mut cands {
        c.probability = (c.fit.as_ref().map_or(c.ml.ln_l, |f| f.ln_evidence) - lse).exp().min(1.0);
    }
    Ok(Selection { candidates: cands, chosen, evidence_best, chosen_if_sampled, screen })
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
