//! `mmae allan`: the Allan deviation and the IEEE 952 coefficients of a record (streamed where it can be).
use crate::io::out::OutDir;
use crate::options::AllanOptions;
use crate::pipeline::error::usage;
use crate::pipeline::identify::bank::Identification;
use crate::pipeline::identify::noise_report as nr;
use crate::pipeline::identify::wref::WRef;
use crate::pipeline::input::{
    allan_export, check_bank_args, check_input_args, check_usable, load, per_axis_ids, plan_out, read_options, write_exports,
    write_noise_report, write_rest_figure, Input, NOISE_REPORT_FILES, REST_FIGURE,
};
use crate::pipeline::report;
use crate::Result;
use mmae_core::model::Recording;
use serde_json::json;
use std::time::Instant;

pub fn allan(a: AllanOptions) -> Result<()> {
    allan_report(a, Input::File)?.print();
    Ok(())
}

/// `allan` on `input` (its file, or a record in memory), its files written, its report returned.
pub fn allan_report(a: AllanOptions, input: Input) -> Result<report::Report> {
    let t0 = Instant::now();
    check_input_args(&a.input)?;
    let spec = check_bank_args(&a.bank, a.common.backend)?;
    if a.per_decade == 0 || a.per_decade > 100 {
        return Err(usage("--per-decade", format!("{} must be between 1 and 100", a.per_decade)).into());
    }
    if !(a.confidence > 0.0 && a.confidence < 1.0) {
        return Err(usage("--confidence", format!("{} must be in (0, 1)", a.confidence)).into());
    }
    let mut planned = NOISE_REPORT_FILES.to_vec();
    planned.push(REST_FIGURE);
    let out = plan_out(&a.output, a.common.force, &planned)?;
    let ropt = nr::ReportOptions { per_decade: a.per_decade, confidence: a.confidence, p0: a.bank.bias_prior_sigma.powi(2) };
    // the Allan deviation alone of a file whose reference rate is zero: streamed into the cumulative sums,
    // the readings never held
    if a.no_model && matches!(a.input.w_ref, None | Some(WRef::Zero)) && matches!(input, Input::File) {
        if let Some(done) = allan_streamed(&a, out.as_ref(), &ropt, t0)? {
            return Ok(done);
        }
    }
    let (rec, w, samples, rest) = load(&a.input, input, a.common.quiet)?;
    if let Some(r) = &rest {
        eprintln!("allan: the Allan deviation is of the longest rest phase ({:.1} s of rest in all)", r.rest_s);
    }
    let dt = rec.dt();
    let t_load = t0.elapsed().as_secs_f64();
    let per_axis = if a.no_model { Vec::new() } else { per_axis_ids(&rec, &samples, &spec, &a.bank, &a.common)? };
    let t_model = t0.elapsed().as_secs_f64() - t_load;
    let ids = (!per_axis.is_empty()).then(|| [&per_axis[0], &per_axis[1], &per_axis[2]]);
    let t1 = Instant::now();
    let noise = nr::build(&samples, dt, ids, &ropt);
    let t_allan = t1.elapsed().as_secs_f64();
    finish_allan(&a, out.as_ref(), &ropt, &noise, &rec, dt, w.name(), &per_axis, rest.as_ref(), (t_load, t_model, t_allan), t0)
}

/// `mmae allan --no-model` on a file with no truth or motion columns (reference rate zero): the gyro
/// readings go straight into per-axis cumulative sums as they are read (held once, as the sums; the
/// record keeps only its times). `None` when the file turns out to have a nonzero default reference rate
/// (truth or a moving mask): the caller then reads it the usual way.
fn allan_streamed(a: &AllanOptions, out: Option<&OutDir>, ropt: &nr::ReportOptions, t0: Instant) -> Result<Option<report::Report>> {
    let mut sums: [mmae_core::stats::allan::CumSum; 3] = Default::default();
    let mut range = [(f64::INFINITY, f64::NEG_INFINITY); 3];
    let path = a.input.file.display().to_string();
    let rec = crate::io::csv_in::read_recording_streamed(&path, &read_options(&a.input, a.common.quiet)?, &mut |g| {
        for k in 0..3 {
            sums[k].push(g[k]);
            range[k] = (range[k].0.min(g[k]), range[k].1.max(g[k]));
        }
    })?;
    if a.input.w_ref.is_none() && WRef::default_for(&rec) != WRef::Zero {
        return Ok(None);
    }
    check_usable(&rec, rec.len(), WRef::Zero, &range, "reading")?;
    let dt = rec.dt();
    let t_load = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let noise = nr::build_streamed(&sums, dt, ropt);
    drop(sums);
    let t_allan = t1.elapsed().as_secs_f64();
    finish_allan(a, out, ropt, &noise, &rec, dt, WRef::Zero.name(), &[], None, (t_load, 0.0, t_allan), t0).map(Some)
}

/// The table, files and summary.json of `mmae allan`.
#[allow(clippy::too_many_arguments)]
fn finish_allan(
    a: &AllanOptions,
    out: Option<&OutDir>,
    ropt: &nr::ReportOptions,
    noise: &[nr::AxisReport],
    rec: &Recording,
    dt: f64,
    w_ref: &str,
    per_axis: &[Identification],
    rest: Option<&crate::pipeline::identify::rest::RestPhases>,
    (t_load, t_model, t_allan): (f64, f64, f64),
    t0: Instant,
) -> Result<report::Report> {
    let mut warnings = nr::warnings(noise);
    warnings.extend(crate::pipeline::identify::warnings::gaps_accepted(&rec.t));
    crate::pipeline::identify::warnings::print(&warnings);
    let mut files = match out {
        Some(o) => write_noise_report(o, noise, &rec.source)?,
        None => Vec::new(),
    };
    if let (Some(o), Some(r)) = (out, rest) {
        files.push(write_rest_figure(o, rec, r)?);
    }
    let export = allan_export(noise, dt, rec);
    let (exported, on_stdout) = write_exports(&a.output, out, &export)?;
    files.extend(exported);
    let summary = json!({
        "command": "allan",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "source": rec.source,
        "data": {"samples": rec.len(), "dt_s": dt, "duration_s": rec.t[rec.len() - 1] - rec.t[0], "w_ref": w_ref, "streamed": per_axis.is_empty() && rec.gyro.is_empty(),
            "rest_phases_found": rest.map(|r| r.json())},
        "allan": nr::json(noise, ropt),
        "identification": {"axes": per_axis.iter().map(|i| report::identification_json(i, dt)).collect::<Vec<_>>()},
        "export": if a.output.export.is_empty() { serde_json::Value::Null } else { export.json() },
        "warnings": warnings,
        "timings_s": {"load_s": t_load, "model_s": t_model, "allan_s": t_allan, "total_s": t0.elapsed().as_secs_f64()},
        "files": files,
    });
    let mut rows = vec![
        ("file".into(), rec.source.clone()),
        ("samples, w_ref".into(), format!("{} at {:.4} s, {} (longest valid run: {})", rec.len(), dt, w_ref, noise[0].n_used)),
    ];
    rows.extend(nr::rows(noise));
    if !a.output.export.is_empty() {
        rows.extend(export.rows());
    }
    rows.push(("times".into(), format!("load {t_load:.2} s, model {t_model:.2} s, Allan {t_allan:.2} s")));
    if on_stdout {
        return Ok(report::Report::printed("mmae allan", summary, rows));
    }
    report::Report::written(out, "mmae allan", summary, rows, a.output.json)
}
