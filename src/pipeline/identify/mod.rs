//! `mmae identify`: the noise report of a record: pooled and per-axis banks, the axes test, the Allan
//! report, the composite models with `--model`, exports.
pub mod axes;
pub mod bank;
pub mod noise_report;
pub mod rest;
pub mod warnings;
pub mod wref;

use crate::options::IdentifyOptions;
use crate::pipeline::error::usage;
use crate::pipeline::identify::noise_report as nr;
use crate::pipeline::identify::wref::WRef;
use crate::pipeline::input::{
    check_bank_args, check_input_args, identify_samples, load, per_axis_ids, plan_out, progress, sensor_export, write_exports,
    write_noise_report, write_rest_figure, Input, NOISE_REPORT_FILES, REST_FIGURE,
};
use crate::pipeline::report;
use crate::Result;
use mmae_core::model::AXIS_NAMES;
use serde_json::json;
use std::time::Instant;

pub fn identify(a: IdentifyOptions) -> Result<()> {
    identify_report(a, Input::File)?.print();
    Ok(())
}

/// `identify` on `input` (its file, or a record in memory), its files written, its report returned.
pub fn identify_report(a: IdentifyOptions, input: Input) -> Result<report::Report> {
    let t0 = Instant::now();
    check_input_args(&a.input)?;
    let spec = check_bank_args(&a.bank, a.common.backend)?;
    let choice = a.model.as_deref().map(crate::pipeline::composite::ModelChoice::parse).transpose()?;
    if a.model_points.is_some_and(|n| n < 2) {
        return Err(usage("--model-points", "needs at least 2 points per parameter").into());
    }
    let segments_asked = match (a.segments, &choice) {
        (Some(_), None) => return Err(usage("--segments", "applies to --model only").into()),
        (Some(1), _) => return Err(usage("--segments", "1 segment is the whole record: give 2 or more, or 0 for no segment test").into()),
        (k, _) => k,
    };
    let model_axes = match (&a.model_axes, &choice) {
        (Some(_), None) => return Err(usage("--model-axes", "applies to --model only").into()),
        (Some(s), Some(_)) => crate::pipeline::composite::parse_axes(s)?,
        (None, _) => vec![0, 1, 2],
    };
    match (a.validate, &choice) {
        (Some(_), None) => return Err(usage("--validate", "applies to --model only").into()),
        (Some(f), _) if !(f > 0.0 && f < 1.0) => {
            return Err(usage("--validate", format!("{f} is not a fraction strictly between 0 and 1")).into())
        }
        _ => {}
    }
    let mut files_planned = report::IDENTIFICATION_FILES.to_vec();
    files_planned.extend_from_slice(NOISE_REPORT_FILES);
    files_planned.push(REST_FIGURE);
    if !a.pooled_only {
        files_planned.extend_from_slice(report::PER_AXIS_HEATMAPS);
    }
    let model_files = if choice.is_some() { crate::pipeline::composite::figure_files() } else { Vec::new() };
    files_planned.extend(model_files.iter().map(|s| s.as_str()));
    let out = plan_out(&a.output, a.common.force, &files_planned)?;
    let (rec, w, samples, rest) = load(&a.input, input, a.common.quiet)?;
    // the part the models are fitted on (all of it, or the first FRACTION with --validate)
    let fit_part = validation_cut(&samples, a.validate)?;
    let mut segments_note = None;
    let mut segments = 0;
    if let Some(ch) = &choice {
        (segments, segments_note) = crate::pipeline::composite::segment_count(&samples[..fit_part], &model_axes, segments_asked)?;
        if let Some(p) = a.model_points {
            let n_valid = samples.iter().filter(|s| s.valid).count();
            crate::pipeline::composite::check_points(&ch.candidates().0, p, n_valid, a.common.backend)?;
        }
    }
    let t_load = t0.elapsed().as_secs_f64();
    let id = {
        let _scope = crate::progress::Scope::enter("pooled");
        identify_samples(&rec, &samples, &spec, &a.bank, &a.common, 3)?
    };
    // one bank per axis (the pooled one assumes the axes share their noise), and the test of that assumption
    let per_axis = if a.pooled_only { Vec::new() } else { per_axis_ids(&rec, &samples, &spec, &a.bank, &a.common)? };
    let axes_test = crate::pipeline::identify::axes::AxesTest::from_fits(&id, &per_axis);
    let dt = rec.dt();
    let truth = rec.truth_qr.map(|(q, r)| (q[0], r[0]));
    let mut warnings = crate::pipeline::identify::warnings::spikes(&samples, &rec.t);
    warnings.extend(segments_note);
    warnings.extend(crate::pipeline::identify::warnings::irregular_sampling(&rec.t));
    warnings.extend(crate::pipeline::identify::warnings::gaps_accepted(&rec.t));
    warnings.extend(crate::pipeline::identify::warnings::implausible_noise("identification", id.moments.q_mean, id.moments.r_mean, dt));
    warnings.extend(crate::pipeline::identify::warnings::grid_resolution("pooled bank", &id));
    for (ax, i) in per_axis.iter().enumerate() {
        warnings.extend(crate::pipeline::identify::warnings::grid_resolution(&format!("axis {}", AXIS_NAMES[ax]), i));
        warnings.extend(crate::pipeline::identify::warnings::implausible_noise(
            &format!("axis {}", AXIS_NAMES[ax]),
            i.moments.q_mean,
            i.moments.r_mean,
            dt,
        ));
    }
    if w == WRef::Rest {
        warnings.extend(crate::pipeline::identify::warnings::rest_phases_joined(&rec));
    }
    let ropt = nr::ReportOptions { per_decade: 5, confidence: 0.95, p0: a.bank.bias_prior_sigma.powi(2) };
    let ids = if per_axis.is_empty() { [&id, &id, &id] } else { [&per_axis[0], &per_axis[1], &per_axis[2]] };
    let noise = nr::build(&samples, dt, Some(ids), &ropt);
    warnings.extend(nr::warnings(&noise));
    let t_models = Instant::now();
    let models = match &choice {
        Some(ch) => {
            let opt = crate::pipeline::composite::Options {
                backend: a.common.backend,
                p0: ropt.p0,
                points: a.model_points,
                progress: progress(&a.common),
                screen: a.model_screen == crate::options::ModelScreen::Whittle,
                whittle: a.model_evidence == crate::options::ModelEvidence::Whittle,
            };
            let (fit_noise, held_noise) = match a.validate {
                Some(_) => (Some(nr::build(&samples[..fit_part], dt, None, &ropt)), Some(nr::build(&samples[fit_part..], dt, None, &ropt))),
                None => (None, None),
            };
            let fit_noise = fit_noise.as_ref().unwrap_or(&noise);
            let allan = [&fit_noise[0].allan, &fit_noise[1].allan, &fit_noise[2].allan];
            let held = held_noise.as_ref().map(|h| [&h[0].allan, &h[1].allan, &h[2].allan]);
            Some(crate::pipeline::composite::run_axes(&samples[..fit_part], dt, ch, &model_axes, allan, held, &opt, segments)?)
        }
        None => None,
    };
    let t_models = t_models.elapsed().as_secs_f64();
    if let Some(m) = &models {
        warnings.extend(crate::pipeline::composite::warnings(m));
    }
    crate::pipeline::identify::warnings::print(&warnings);
    let mut files = Vec::new();
    if let Some(o) = &out {
        files = report::write_identification_outputs_with_axes(o, &id, &per_axis, truth)?;
        files.extend(write_noise_report(o, &noise, &rec.source)?);
        if let Some(r) = &rest {
            files.push(write_rest_figure(o, &rec, r)?);
        }
        if let Some(m) = &models {
            files.extend(crate::pipeline::composite::figures(o, m, [&noise[0].allan, &noise[1].allan, &noise[2].allan], &rec.source)?);
        }
    }
    let export = sensor_export(ids, &noise, dt, &rec);
    let (exported, on_stdout) = write_exports(&a.output, out.as_ref(), &export)?;
    files.extend(exported);
    let axes_json: Vec<_> = per_axis
        .iter()
        .enumerate()
        .map(|(ax, i)| {
            let mut v = report::identification_json(i, dt);
            v["axis"] = json!(AXIS_NAMES[ax]);
            v
        })
        .collect();
    let mut ident = report::identification_json(&id, dt);
    if !per_axis.is_empty() {
        ident["axes"] = json!(axes_json);
    }
    ident["axes_equal_test"] = axes_test.map(|t| t.json()).unwrap_or(serde_json::Value::Null);
    let summary = json!({
        "command": "identify",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "source": rec.source,
        "data": {"samples": rec.len(), "topic": rec.topic, "used_samples": samples.iter().filter(|s| s.valid).count(), "dt_s": dt, "duration_s": rec.t[rec.len() - 1] - rec.t[0], "w_ref": w.name(),
            "rest_phases_found": rest.as_ref().map(|r| r.json())},
        "identification": ident,
        "truth": truth.map(|(q, r)| json!({"q": q, "r": r})),
        "allan": nr::json(&noise, &ropt),
        "models": match (&choice, &models) {
            (Some(c), Some(m)) => {
                let mut j = crate::pipeline::composite::json_axes(c, m);
                if let Some(f) = a.validate {
                    j["validation"] = json!({"fraction": f, "fit_readings": fit_part, "held_out_readings": samples.len() - fit_part,
                        "what": "the models fitted on the first readings; each run model's Allan deviation (posterior mean) against the held-out readings' over 0.01-1000 s"});
                }
                j
            }
            _ => serde_json::Value::Null,
        },
        "export": if a.output.export.is_empty() { serde_json::Value::Null } else { export.json() },
        "warnings": warnings,
        "timings_s": {"load_s": t_load, "bank_s": id.bank_seconds + per_axis.iter().map(|i| i.bank_seconds).sum::<f64>(), "models_s": t_models, "total_s": t0.elapsed().as_secs_f64()},
        "files": files,
    });
    // what a user pastes first: per axis N, B, K; then the banks' (Q, R) per axis, the axes test, the
    // paper's pooled bank
    let mut rows =
        vec![("file".into(), rec.source.clone()), ("samples, w_ref".into(), format!("{} at {:.4} s, {}", rec.len(), dt, w.name()))];
    if let Some(r) = &rest {
        rows.push(("rest phases".into(), r.words()));
    }
    rows.extend(nr::rows(&noise));
    for (ax, i) in per_axis.iter().enumerate() {
        rows.push((format!("axis {}", AXIS_NAMES[ax]), report::axis_row(i, dt)));
    }
    if let Some(t) = &axes_test {
        rows.push(("axes equal?".into(), t.words()));
    }
    rows.push(("pooled (the paper: one (Q, R) for all axes)".into(), String::new()));
    rows.extend(report::identification_rows(&id, dt, truth));
    rows.push(("grid".into(), id.grid_how.clone()));
    if let Some(m) = &models {
        rows.extend(crate::pipeline::composite::rows(m));
    }
    if !a.output.export.is_empty() {
        rows.extend(export.rows());
    }
    if on_stdout {
        // the export alone on stdout (no --out, so no summary.json either)
        return Ok(report::Report::printed("mmae identify", summary, rows));
    }
    report::Report::written(out.as_ref(), "mmae identify", summary, rows, a.output.json)
}

/// The readings `--validate FRACTION` fits the models on: the first FRACTION of `samples` (all without
/// it). Refused, before any work, where either part would hold fewer than
/// [`VALIDATE_MIN_READINGS`] valid readings.
fn validation_cut(samples: &[mmae_core::bank::Sample], fraction: Option<f64>) -> Result<usize> {
    let Some(f) = fraction else { return Ok(samples.len()) };
    let cut = (f * samples.len() as f64).round() as usize;
    let valid = |s: &[mmae_core::bank::Sample]| s.iter().filter(|s| s.valid).count();
    let (a, b) = (valid(&samples[..cut]), valid(&samples[cut..]));
    if a.min(b) < VALIDATE_MIN_READINGS {
        return Err(usage(
            "--validate",
            format!("{f} leaves {a} valid readings to fit and {b} to predict; each part needs at least {VALIDATE_MIN_READINGS}"),
        )
        .into());
    }
    Ok(cut)
}

/// The least valid readings of each part of `--validate` (the Allan deviation's first decades and the
/// composite fit both need them).
pub const VALIDATE_MIN_READINGS: usize = 2000;
