//! Model selection on one axis: ML fits, the ranking pass, the contenders' refinement, the choice.
use super::grid::{fit_grid, GridStart};
use super::lattice::Likelihood;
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
    fit_model_with(model, z, dt, opt, &Likelihood::Exact, ml, points, start)
}

/// [`fit_model`] with the hypotheses valued by `lik` (Whittle's for the fast evidence path's lattices).
#[allow(clippy::too_many_arguments)]
pub fn fit_model_with(
    model: &Model,
    z: &[f64],
    dt: f64,
    opt: &Options,
    lik: &Likelihood,
    ml: MlFit,
    points: usize,
    start: Option<&NdGrid>,
) -> Result<ModelFit> {
    let from = match start {
        Some(g) => GridStart::Ranges(g),
        None => match fit_rotated(model, z, dt, opt, lik, &ml, points)? {
            Ok(f) => return Ok(f),
            Err(d) => GridStart::Ml(d),
        },
    };
    fit_grid(model, z, dt, opt, lik, ml, points, from)
}

/// One candidate of a model selection.
pub struct Candidate {
    pub model: Model,
    pub ml: MlFit,
    /// `ml` is the exact ML fit; false (the fast path, its bank not run): the Whittle screen's point,
    /// valued by the exact likelihood (a lower bound on the exact maximum).
    pub ml_exact: bool,
    /// The model's fit on a lattice of Whittle's likelihood ([`Likelihood::Whittle`]; on the fast path):
    /// what its choice reads where the exact bank was not run, and beside the exact values where it was.
    pub whittle: Option<ModelFit>,
    /// The fit, unless skipped ([module docs](self)).
    pub fit: Option<ModelFit>,
    /// Posterior model probability (equal model priors): over the banks' evidence, the Whittle
    /// lattice's where a model was not run (the fast path); on the exact path, for a skipped model an
    /// upper bound.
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
    /// The fast evidence path ran: the choice read the Whittle lattices' values for the models whose
    /// exact bank was not run; false: every model that could win was run (`--model-evidence exact`, or
    /// a record Whittle's screen does not apply to).
    pub fast: bool,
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

/// Fits every model on one axis and ranks them by evidence ([module docs](super)). Exact evidence
/// (the default, and every record Whittle's screen does not apply to): every model's exact ML fit, then
/// the banks in order of maximum likelihood, skipping those that cannot win. The fast path (`opt.whittle`):
/// each model Whittle's screen keeps is valued on a lattice of Whittle's likelihood ([`Likelihood::Whittle`],
/// O(frequency bins) a hypothesis), and only the paper's model, a forced one, the chosen one and those
/// whose Whittle value could change the choice get the exact ML fit and bank.
pub fn select(models: &[Model], forced: Option<&Model>, z: &[f64], dt: f64, opt: &Options) -> Result<Selection> {
    select_ticking(models, forced, z, dt, opt, &|| {})
}

/// [`select`], calling `tick` [`selection_steps`]`(models.len())` times as its work gets done (once per
/// model valued, once when the exact banks are done, once after the evidence checks): the steps of
/// [`super::run_axes`]' one progress line.
pub fn select_ticking(models: &[Model], forced: Option<&Model>, z: &[f64], dt: f64, opt: &Options, tick: &dyn Fn()) -> Result<Selection> {
    let catalogue = models.len();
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
    let fast = opt.whittle && use_screen.is_some();
    // exact ML fits in order of dimension, each also started from the optimum of every model it nests; a
    // forced model also from the catalogue members it nests (`stepping_stones`: ML fits only, no bank).
    // The fast path fits only the paper's model, a forced one and its stepping stones here; the others
    // when their bank is needed (`exact_ml`)
    let stones = forced.map_or_else(Vec::new, |f| stepping_stones(f, models, dt));
    let mut by_dim: Vec<(&Model, bool)> =
        models.iter().filter(|m| !fast || always.contains(m)).map(|m| (m, true)).chain(stones.iter().map(|m| (m, false))).collect();
    by_dim.sort_by_key(|(m, _)| m.dim());
    let exact_ml = |m: &Model, fitted: &[(Model, MlFit)]| -> MlFit {
        let (names, extra): (Vec<String>, Vec<Vec<f64>>) =
            fitted.iter().filter_map(|(sub, ml)| nested_start(m, sub, &ml.theta, dt).map(|s| (sub.name(), s))).unzip();
        let mut ml = match use_screen.and_then(|s| s.get(m)) {
            Some(w) => ml_fit_starts(m, z, dt, opt.p0, opt.progress, std::iter::once(w.fit.theta.clone()).chain(extra).collect()),
            None => ml_fit_from(m, z, dt, opt.p0, opt.progress, &extra),
        };
        ml.nested_from = names;
        ml
    };
    let mut fitted: Vec<(Model, MlFit)> = Vec::new();
    let mut candidate_mls: Vec<(Model, MlFit)> = Vec::new();
    for (m, candidate) in by_dim {
        let ml = exact_ml(m, &fitted);
        fitted.push((m.clone(), ml.clone()));
        if candidate {
            candidate_mls.push((m.clone(), ml));
            if !fast {
                tick();
            }
        }
    }
    // every kept model's Whittle lattice (the fast path's values; the exact path does not make them)
    let whittle_fit = |m: &Model| -> Result<Option<ModelFit>> {
        let (Some(s), Some(w)) = (screen.as_ref(), screen.as_ref().and_then(|s| s.get(m))) else { return Ok(None) };
        let _scope = Scope::enter("Whittle lattice");
        let lik = Likelihood::Whittle { lik: s.likelihood.clone(), shift: w.shift };
        let start = MlFit { ln_l: w.whittle.ln_l + w.shift, ..w.whittle.clone() };
        fit_model_with(m, z, dt, opt, &lik, start, default_points(m.dim(), RANK_BUDGET), None).map(Some)
    };
    let mut cands: Vec<Candidate> = Vec::with_capacity(models.len());
    for m in models {
        let exact = candidate_mls.iter().find(|(c, _)| c == m).map(|(_, ml)| ml.clone());
        let ml_exact = exact.is_some();
        // a model not yet fitted exactly: its screen point, valued by the exact likelihood
        let ml = match exact {
            Some(ml) => ml,
            None => use_screen.and_then(|s| s.get(m)).map(|w| w.fit.clone()).expect("the fast path runs on screened models"),
        };
        if !ml.ln_l.is_finite() {
            return Err(PipelineError::NonFinite { stage: "composite ML fit".into(), what: format!("ln L of {m}"), value: ml.ln_l }.into());
        }
        let whittle = if fast { whittle_fit(m)? } else { None };
        cands.push(Candidate { model: m.clone(), ml, ml_exact, whittle, fit: None, probability: 0.0 });
        if fast {
            tick();
        }
    }
    // the members the screen left out count as valued
    for _ in models.len()..catalogue {
        tick();
    }
    cands.sort_by(|a, b| b.ml.ln_l.total_cmp(&a.ml.ln_l));
    // the ranking pass: a bank of at most RANK_BUDGET hypotheses from the ML point
    let rank = |model: &Model, ml: &MlFit| {
        let _scope = Scope::enter("ranking pass");
        fit_model(model, z, dt, opt, ml.clone(), default_points(model.dim(), RANK_BUDGET), None)
    };
    // the paper's model and a forced one always get their bank; with exact evidence every model in
    // order of maximum likelihood too, unless its maximum likelihood is below the best evidence so far
    // (Z <= max L: it cannot win); on the fast path the loop below runs the banks that can change the choice
    let mut best = f64::NEG_INFINITY;
    for c in &mut cands {
        let run = (!fast && c.ml.ln_l >= best) || always.contains(&c.model);
        if run {
            let f = rank(&c.model, &c.ml)?;
            best = best.max(f.ln_evidence);
            c.fit = Some(f);
        }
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
        // exact evidence: a model skipped against a ranking evidence that refinement has since lowered
        // is run after all; the fast path: every model whose Whittle value could change the choice
        let skipped: Vec<usize> = if fast {
            decisive(&cands, forced)
        } else {
            (0..cands.len()).filter(|&i| cands[i].fit.is_none() && cands[i].ml.ln_l >= best).collect()
        };
        for &i in &skipped {
            if !cands[i].ml_exact {
                let ml = exact_ml(&cands[i].model, &fitted);
                fitted.push((cands[i].model.clone(), ml.clone()));
                (cands[i].ml, cands[i].ml_exact) = (ml, true);
            }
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
    let (chosen, evidence_best) = choose(&cands, forced, &|f| f.ln_evidence, fast);
    // the chosen model again on the fine grid, from its last pass's final ranges (unless refined there)
    let points = final_points(&cands[chosen].model);
    if refined[chosen] != Some(points) {
        refine(&mut cands[chosen], refined[chosen], points)?;
    }
    tick();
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
    tick();
    let (chosen_if_sampled, _) = choose(&cands, forced, &|f| f.checked_evidence(), fast);
    // posterior model probabilities over the models' evidence: the bank's where run, else (fast path)
    // the Whittle lattice's; with exact evidence a skipped model's maximum likelihood bounds its probability
    let ln_z = |c: &Candidate| c.fit.as_ref().or(c.whittle.as_ref().filter(|_| fast)).map(|f| f.ln_evidence);
    let lse = mmae_core::stats::log_sum_exp(&cands.iter().filter_map(ln_z).collect::<Vec<_>>());
    for i in 0..cands.len() {
        let v = ln_z(&cands[i]).unwrap_or(cands[i].ml.ln_l);
        cands[i].probability = (v - lse).exp().min(1.0);
    }
    Ok(Selection { candidates: cands, chosen, evidence_best, chosen_if_sampled, screen, fast })
}

/// The progress steps of one axis' [`select_ticking`] of `models` members: one per member, the exact banks,
/// the evidence checks.
pub fn selection_steps(models: usize) -> u64 {
    models as u64 + 2
}

/// The choice among `cands` (the forced model, or with `auto` the rule below) and the highest-evidence
/// candidate, with each run fit's evidence read by `ln_z` and, where `whittle`, each model not run entering
/// on its Whittle lattice's evidence and identification ([`Candidate::whittle`]): among the models within a Bayes
/// factor of 20 of the best (Kass and Raftery's "strong"), the fewest unidentified parameters first (the
/// fully identified ones, then, where no model in the window is, the one that leaves the fewest
/// parameters to the prior: on white noise the paper's model with its walk bounded, not a
/// five-parameter model of unseen components), then the highest evidence (no extra preference for fewer
/// parameters among identified models: the evidence carries the Occam factor).
fn choose(cands: &[Candidate], forced: Option<&Model>, ln_z: &dyn Fn(&ModelFit) -> f64, whittle: bool) -> (usize, usize) {
    let forced = forced.map(|m| cands.iter().position(|c| &c.model == m).expect("the forced model is a candidate"));
    choose_among(&entries(cands, ln_z, whittle), forced)
}

/// Each candidate's (ln Z, unidentified parameters) as [`choose`] reads them; None for a model that
/// does not enter.
fn entries(cands: &[Candidate], ln_z: &dyn Fn(&ModelFit) -> f64, whittle: bool) -> Vec<Option<(f64, usize)>> {
    cands
        .iter()
        .map(|c| match (&c.fit, &c.whittle) {
            (Some(f), _) => Some((ln_z(f), f.unidentified())),
            (None, Some(w)) if whittle => Some((w.ln_evidence, w.unidentified())),
            _ => None,
        })
        .collect()
}

/// [`choose`]'s rule on (ln Z, unidentified) per candidate, `forced` the forced model's index.
fn choose_among(entries: &[Option<(f64, usize)>], forced: Option<usize>) -> (usize, usize) {
    let run: Vec<(usize, f64, usize)> = entries.iter().enumerate().filter_map(|(i, e)| e.map(|(z, u)| (i, z, u))).collect();
    let &(evidence_best, best, _) = run.iter().max_by(|a, b| a.1.total_cmp(&b.1)).expect("at least one model enters");
    let chosen = forced.unwrap_or_else(|| {
        run.iter()
            .filter(|e| e.1 >= best - STRONG_EVIDENCE)
            .min_by(|a, b| a.2.cmp(&b.2).then(b.1.total_cmp(&a.1)))
            .map_or(evidence_best, |e| e.0)
    });
    (chosen, evidence_best)
}

/// The models not yet run whose exact bank could change the choice made on the Whittle lattices'
/// values (the fast path): the chosen model itself if not run, and each other one for which the choice
/// changes when its Whittle evidence moves by [`WHITTLE_TOL`] either way. A model that no such change
/// brings into the choice keeps its Whittle value.
fn decisive(cands: &[Candidate], forced: Option<&Model>) -> Vec<usize> {
    let forced = forced.map(|m| cands.iter().position(|c| &c.model == m).expect("the forced model is a candidate"));
    let base = entries(cands, &|f| f.ln_evidence, true);
    let (chosen, _) = choose_among(&base, forced);
    let mut out: Vec<usize> = Vec::new();
    if cands[chosen].fit.is_none() {
        out.push(chosen);
    }
    for i in (0..cands.len()).filter(|&i| i != chosen && cands[i].fit.is_none()) {
        let Some((z, u)) = base[i] else { continue };
        let changes = [z - WHITTLE_TOL, z + WHITTLE_TOL].into_iter().any(|z| {
            let mut e = base.clone();
            e[i] = Some((z, u));
            choose_among(&e, forced).0 != chosen
        });
        if changes {
            out.push(i);
        }
    }
    out
}

/// How far a model's exact ln Z may lie from its Whittle lattice's \[nats\] before the fast path's
/// choice could be wrong (measured: BENCHMARKS.md, "The fast evidence path").
pub const WHITTLE_TOL: f64 = 10.0;
