//! The per-axis driver: each axis' selection, Allan checks and segment test.
use super::allan_check::{allan_check, AllanCheck, Prediction};
use super::choice::Selection;
use super::ml::axis_readings;
use super::options::{ModelChoice, Options};
use super::posterior::{Agreement, Identified, ModelFit};
use crate::pipeline::error::{usage, PipelineError};
use crate::progress::Scope;
use crate::Result;
use mmae_core::bank::Sample;
use mmae_core::model::composite::Model;
use mmae_core::stats::allan::AllanAxis;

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
    /// With `--validate`: per candidate (same order), how its Allan deviation predicts the held-out
    /// part's, where the model was run.
    pub predictions: Option<Vec<Option<Prediction>>>,
    /// The sample interval \[s\].
    pub dt: f64,
}

impl AxisModels {
    /// The piecewise Allan check in words, where it ran (the table's row and the segment warning's tail).
    pub fn piecewise_words(&self) -> Option<String> {
        self.piecewise.as_ref().map(|c| format!("one parameter set per segment: {}", c.words()))
    }
    /// The axis' name (x, y, z).
    pub fn axis(&self) -> &'static str {
        mmae_core::model::AXIS_NAMES[self.index]
    }
    /// Some run model's grid ln Z is contradicted by its importance-sampling check.
    pub fn evidence_disputed(&self) -> bool {
        self.sampled_agreements().iter().any(|(_, _, a)| a.contradicts())
    }
    /// (model, its fit, the check's verdict) for each run model that was checked.
    fn sampled_agreements(&self) -> Vec<(&Model, &ModelFit, Agreement)> {
        self.selection
            .candidates
            .iter()
            .filter_map(|c| c.fit.as_ref().and_then(|f| f.sampled.as_ref().map(|e| (&c.model, f, e.agreement(f.ln_evidence)))))
            .collect()
    }
    /// What the verdict line carries beside the chosen model: each reason to hold the choice or its values
    /// loosely (parameters the record does not identify, with the simplest run model it identifies fully;
    /// a correlation time under two samples; a grid that left the posterior unresolved, an
    /// evidence check that disagrees or cannot tell, a segment test that rejects the model, an Allan
    /// deviation that misses the data's). Empty when none applies.
    pub fn caveats(&self) -> Vec<String> {
        let sel = &self.selection;
        let f = sel.chosen();
        let mut c = Vec::new();
        let n = f.unidentified();
        if n > 0 {
            let mut words = format!("{n} of {} parameters not identified from this record", f.params.len());
            // the simplest run model the record does identify fully, for the user who needs one
            let simplest = sel
                .candidates
                .iter()
                .filter_map(|c| c.fit.as_ref().filter(|g| g.all_identified()))
                .min_by(|a, b| a.params.len().cmp(&b.params.len()).then(b.ln_evidence.total_cmp(&a.ln_evidence)));
            match simplest {
                Some(g) => {
                    words += &format!(
                        " (the simplest model it identifies fully is {}, ln Z {:.1} below)",
                        g.model,
                        f.ln_evidence - g.ln_evidence
                    )
                }
                None => words += " (no run model is identified fully)",
            }
            c.push(words);
        }
        // a correlation time under two samples: the term is a relabelling of the white (or averaged)
        // reading noise, not a component of its own
        // (identified, or cut by the grid; not one the data bound only from below)
        let short = |p: &&super::posterior::ParamPosterior| {
            p.param.name.ends_with("_tau")
                && !matches!(p.identified, Identified::LowerBound(_) | Identified::Neither)
                && p.mean < 2.0 * self.dt
        };
        for p in f.params.iter().filter(short) {
            c.push(format!(
                "{} {:.3e} s is under two samples ({:.3e} s): that term restates the white noise",
                p.param.name,
                p.mean,
                2.0 * self.dt
            ));
        }
        if !f.unresolved.is_empty() {
            c.push(format!("grid left unresolved: {}", f.unresolved.join(", ")));
        }
        let on_whittle = sel.candidates.iter().filter(|c| c.fit.is_none() && c.whittle.is_some()).count();
        if sel.fast && on_whittle > 0 {
            c.push(format!(
                "{on_whittle} of {} models entered the choice on Whittle lattices' evidence, not exact banks (--model-evidence exact runs them)",
                sel.candidates.len()
            ));
        }
        if sel.chosen_if_sampled != sel.chosen {
            c.push(format!("on the sampled evidence the choice would be {}", sel.candidates[sel.chosen_if_sampled].model));
        } else if let Some(e) = &f.sampled {
            if e.agreement(f.ln_evidence) == Agreement::Inconclusive {
                c.push(format!("its evidence check is inconclusive (ESS {:.0} of {})", e.ess, e.draws));
            }
        }
        if let Some(s) = self.segments.as_ref().filter(|s| !s.stationary()) {
            c.push(format!(
                "its parameters change over the record (segment test, {})",
                super::stationarity::Stationarity::p_words(s.p_value)
            ));
        }
        if let Some(chk) = self.checks[sel.chosen].as_ref().filter(|chk| !chk.passes_simultaneous()) {
            c.push(format!(
                "its Allan deviation misses the data's at {} of {} taus",
                chk.band.outside_simultaneous.len(),
                chk.band.checked
            ));
        }
        c
    }
    /// The importance-sampling check of the run models' ln Z in words (the table's `ln Z, sampled` row
    /// and the warning): how many agree with their grids and the largest gap among those, each one that
    /// does not or cannot be checked, and what the choice would be on the checked values.
    pub fn evidence_check_words(&self) -> Option<String> {
        let all = self.sampled_agreements();
        if all.is_empty() {
            return None;
        }
        let agree: Vec<_> = all.iter().filter(|(_, _, a)| *a == Agreement::Agrees).collect();
        let unsampled = self.selection.candidates.iter().filter(|c| c.fit.as_ref().is_some_and(|f| f.sampled.is_none())).count();
        let mut parts = vec![if unsampled == 0 {
            format!("{} of {} run models agree with their grids", agree.len(), all.len())
        } else {
            format!(
                "{} of {} sampled models agree with their grids ({unsampled} run model{} not sampled: a maximum likelihood more than ln 20 below the chosen model's evidence, which no check could bring into the choice)",
                agree.len(),
                all.len(),
                if unsampled == 1 { "" } else { "s" }
            )
        }];
        if let Some((m, f, _)) = agree.iter().max_by(|a, b| {
            let gap = |f: &ModelFit| (f.ln_evidence - f.sampled.as_ref().map_or(f.ln_evidence, |e| e.ln_z)).abs();
            gap(a.1).total_cmp(&gap(b.1))
        }) {
            let e = f.sampled.as_ref().expect("checked");
            parts[0] += &format!(" (the largest gap {:.2} nats, {m}: sampled {:.2} +- {:.2})", f.ln_evidence - e.ln_z, e.ln_z, e.se);
        }
        for (m, f, _) in all.iter().filter(|(_, _, a)| *a != Agreement::Agrees) {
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

/// Runs `choice` on the axes `axes` (0 = x) of `samples` (interval `dt` \[s\]); `allan[a]` is axis a's
/// Allan deviation (the noise report's), against which each model is checked; `held_out[a]`, where
/// given, that of a record the models were not fitted on (`--validate`), which each run model's Allan
/// deviation is asked to predict ([`Prediction`]); the chosen model is then tested on `segments`
/// consecutive segments ([`super::stationarity`]; 0: not tested).
#[allow(clippy::too_many_arguments)]
pub fn run_axes(
    samples: &[Sample],
    dt: f64,
    choice: &ModelChoice,
    axes: &[usize],
    allan: [&AllanAxis; 3],
    held_out: Option<[&AllanAxis; 3]>,
    opt: &Options,
    segments: usize,
) -> Result<Vec<AxisModels>> {
    let (models, forced) = choice.candidates();
    // refused before the first bank, not after an hour of them
    check_segments(samples, axes, segments)?;
    // one progress line over the whole selection: per axis each member valued, the exact banks, the
    // evidence checks, the Allan checks and segment test, with the time left at its pace; the stages
    // within it end without a line of their own (their periodic lines, a Python caller's sink, remain)
    let steps = axes.len() as u64 * (super::choice::selection_steps(models.len()) + 1);
    let pb = crate::progress::Progress::new(steps, "model selection", opt.progress);
    let _one_line = crate::progress::Scope::within_one_line();
    let done = std::sync::atomic::AtomicU64::new(0);
    let tick = || pb.set(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
    let out = axes
        .iter()
        .map(|&a| {
            let _scope = Scope::enter(&format!("axis {}", mmae_core::model::AXIS_NAMES[a]));
            let z = axis_readings(samples, a);
            let selection = super::choice::select_ticking(&models, forced.as_ref(), &z, dt, opt, &tick)?;
            let checks = selection.candidates.iter().map(|c| c.fit.as_ref().map(|f| allan_check(f, allan[a], dt))).collect();
            let chosen = &selection.candidates[selection.chosen];
            let segments =
                (segments > 0).then(|| super::stationarity::test(&chosen.model, &chosen.ml.theta, &z, dt, opt.p0, segments, opt.progress));
            let piecewise = segments.as_ref().map(|s| s.allan_check(allan[a], z.len(), dt));
            let predictions = held_out.map(|h| {
                selection.candidates.iter().map(|c| c.fit.as_ref().map(|f| Prediction::of(&allan_check(f, h[a], dt), h[a]))).collect()
            });
            tick();
            Ok(AxisModels { index: a, selection, checks, segments, piecewise, predictions, dt })
        })
        .collect();
    pb.finish();
    out
}

/// The segment test's count: `asked` (`--segments`, checked by [`check_segments`]: a count the record cannot
/// hold is refused), or by default [`super::stationarity::SEGMENTS`], lowered to what every axis in `axes`
/// holds (at least [`super::stationarity::MIN_SEGMENT`] valid readings a segment; 0, no test, under two),
/// with a note saying so. A default the user never set is never a reason to refuse a record.
pub fn segment_count(
    samples: &[Sample],
    axes: &[usize],
    asked: Option<usize>,
) -> std::result::Result<(usize, Option<String>), PipelineError> {
    use super::stationarity::{MIN_SEGMENT, SEGMENTS};
    if let Some(k) = asked {
        check_segments(samples, axes, k)?;
        return Ok((k, None));
    }
    let fits = |k: usize| axes.iter().all(|&a| super::stationarity::check_segments(&axis_readings(samples, a), k).is_ok());
    let k = (2..=SEGMENTS).rev().find(|&k| fits(k)).unwrap_or(0);
    let note = (k < SEGMENTS).then(|| match k {
        0 => format!(
            "segment test not run: it needs 2 segments of at least {MIN_SEGMENT} valid readings on each axis, and this record has fewer"
        ),
        k => format!(
            "segment test on {k} segments, not {SEGMENTS}: the record holds {k} of at least {MIN_SEGMENT} valid readings on each axis"
        ),
    });
    Ok((k, note))
}

/// `--segments`: `segments` (0: no test) segments of each of `axes` hold enough readings
/// ([`super::stationarity::check_segments`]).
pub fn check_segments(samples: &[Sample], axes: &[usize], segments: usize) -> std::result::Result<(), PipelineError> {
    if segments == 0 {
        return Ok(());
    }
    for &a in axes {
        super::stationarity::check_segments(&axis_readings(samples, a), segments)
            .map_err(|m| usage("--segments", format!("axis {}: {m}", mmae_core::model::AXIS_NAMES[a])))?;
    }
    Ok(())
}
