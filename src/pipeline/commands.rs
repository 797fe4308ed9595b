//! The commands: check the arguments (before any work), run the pipeline, write what a person reads.
//! Every failure is a [`crate::Error`]; `main` alone turns it into the exit status.
use super::error::{ensure_finite, usage, PipelineError};
use super::identify::{auto_grid, run_bank, GridSpec, Identification, RunOptions, AUTO_SHAPE};
use super::wref::{bias_channel, WRef};
use super::{demo, noise_report as nr, report};
use crate::attitude::GyroNoise;
use crate::bank::attitude::InnovationLikelihood;
use crate::bank::{grid, memory, Backend, BankConfig, Grid, Sample};
use crate::cli::{
    AllanArgs, AttitudeArgs, BankArgs, BenchArgs, BenchMode, Common, DemoArgs, GyroOffset, IdentifyArgs, InputArgs, Profile, SimulateArgs,
};
use crate::io::out::{check_new_file, write_recording, OutDir};
use crate::io::{read_recording, ReadOptions};
use crate::model::{RateProfile, Recording, Scenario, StarTracker, AXIS_NAMES};
use crate::plot::{self, Series};
use crate::Result;
use serde_json::json;
use std::time::Instant;

/// The fewest usable samples an identification runs on.
pub const MIN_SAMPLES: usize = 10;

/// Progress unless --quiet: a bar on a terminal, plain lines otherwise ([`super::progress`]).
fn progress(c: &Common) -> bool {
    !c.quiet
}

fn positive(option: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(usage(option, format!("{v} must be a positive finite number")).into())
    }
}

pub fn demo(a: DemoArgs) -> Result<()> {
    let t0 = Instant::now();
    if a.grid_n == 0 || a.grid_n.is_multiple_of(2) {
        return Err(usage("--grid-n", format!("{} must be odd (the truth is the centre point)", a.grid_n)).into());
    }
    let n = memory::grid_count(a.grid_n, a.grid_n)?;
    let s = Scenario::demo(a.seed);
    // the histories: E[Q], E[R] per sample and, for small grids, each hypothesis' bias and weight
    let extra = (s.n_samples() as u64).saturating_mul(16);
    memory::check_named(&format!("grid {0}x{0}", a.grid_n), n, a.common.backend, extra)?;
    let out = OutDir::plan(&a.out, a.common.force, demo::DEMO_FILES)?;
    let opt =
        demo::DemoOptions { backend: a.common.backend, grid_n: a.grid_n, progress: progress(&a.common), record_hypotheses: a.grid_n <= 15 };
    let d = demo::run(&s, &opt)?;
    demo::write_outputs(&d, &out, t0.elapsed().as_secs_f64())
}

fn three(s: &str, what: &str) -> Result<[f64; 3]> {
    let v: std::result::Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v.map_err(|_| usage(what, format!("'{s}' is not a number list")))?.as_slice() {
        [x] => Ok([*x; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(usage(what, format!("'{s}': give one value or three comma-separated")).into()),
    }
}

pub fn simulate(a: SimulateArgs) -> Result<()> {
    check_new_file(&a.out, a.force)?;
    if let Some(name) = &a.noise_model {
        return simulate_composite(&a, name);
    }
    if a.theta.is_some() {
        return Err(usage("--theta", "is the parameter list of --noise-model; give the model too").into());
    }
    let profile = match a.profile {
        Profile::Static => RateProfile::Static,
        Profile::Constant => RateProfile::Constant { rate: three(&a.rate, "--rate")? },
        Profile::Slew => RateProfile::default_slew(),
        Profile::HandHeld => RateProfile::hand_held(),
    };
    if !(a.gyro_offset.is_finite() && a.gyro_offset.abs() <= 1.0) {
        return Err(usage("--gyro-offset", format!("{} must be a number of seconds within +-1", a.gyro_offset)).into());
    }
    let s = Scenario {
        dt: a.dt,
        duration_s: a.duration,
        q: three(&a.q, "--q")?,
        r: three(&a.r, "--r")?,
        profile,
        gyro_offset_s: a.gyro_offset,
        scale_factor: three(&a.scale_factor, "--scale-factor")?,
        misalignment: three(&a.misalignment, "--misalignment")?,
        ..Scenario::demo(a.seed)
    };
    s.validate()?;
    let mut rec = crate::model::simulate(&s);
    if a.gyro_only {
        (rec.truth_q, rec.truth_rate, rec.truth_bias) = (None, None, None);
    }
    write_recording(&a.out, &rec)?;
    report::print_table(
        "mmae simulate",
        &[
            ("file".into(), a.out.display().to_string()),
            ("samples".into(), rec.len().to_string()),
            ("Q per axis".into(), format!("{:?}", s.q)),
            ("R per axis".into(), format!("{:?}", s.r)),
        ],
    );
    Ok(())
}

/// `--theta` for composite `model` at interval `dt` [s] (`given_with`: the option that named the model,
/// for the error): comma-separated values in [`Model::params`](crate::model::composite::Model::params)
/// order, natural units, each positive and finite.
pub(crate) fn composite_theta(model: &crate::model::composite::Model, text: Option<&str>, dt: f64, given_with: &str) -> Result<Vec<f64>> {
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

/// `simulate --noise-model`: a static gyro record under a composite model, one independent stream per axis.
fn simulate_composite(a: &SimulateArgs, name: &str) -> Result<()> {
    use crate::model::composite::{simulate_axis, Model};
    let model = Model::parse(name).map_err(|m| usage("--noise-model", m))?;
    let theta = composite_theta(&model, a.theta.as_deref(), a.dt, "--noise-model")?;
    let params = model.params(a.dt);
    positive("--dt", a.dt)?;
    positive("--duration", a.duration)?;
    let n = (a.duration / a.dt).round() as usize;
    let axes: Vec<Vec<f64>> = (0..3).map(|ax| simulate_axis(&model, &theta, a.dt, n, a.seed, 100 + ax as u64)).collect();
    let rec = Recording {
        source: "simulated".into(),
        t: (0..n).map(|k| k as f64 * a.dt).collect(),
        gyro: (0..n).map(|k| [axes[0][k], axes[1][k], axes[2][k]]).collect(),
        ..Default::default()
    };
    write_recording(&a.out, &rec)?;
    report::print_table(
        "mmae simulate",
        &[
            ("file".into(), a.out.display().to_string()),
            ("samples".into(), rec.len().to_string()),
            ("noise model".into(), model.name()),
            (
                "parameters".into(),
                params.iter().zip(&theta).map(|(p, v)| format!("{} {v:e} {}", p.name, p.unit)).collect::<Vec<_>>().join(", "),
            ),
        ],
    );
    Ok(())
}

/// Checks the options of a file command that need no data (so a bad one fails before the file is read).
fn check_input_args(i: &InputArgs) -> Result<()> {
    if let Some(dt) = i.dt {
        positive("--dt", dt)?;
    }
    positive("--full-scale", i.full_scale)?;
    Ok(())
}

/// The grid the options ask for, checked against this machine's memory before anything is read.
fn check_bank_args(b: &BankArgs, backend: Backend) -> Result<GridSpec> {
    let spec = GridSpec {
        shape: b.grid.as_deref().map(grid::parse_shape).transpose().map_err(|e| usage("--grid", e))?,
        q_range: b.q_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage("--q-range", e))?,
        r_range: b.r_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage("--r-range", e))?,
    };
    positive("--bias-prior-sigma", b.bias_prior_sigma)?;
    if b.block == 0 {
        return Err(usage("--block", "must be at least 1").into());
    }
    if !(b.floor.is_finite() && b.floor >= 0.0 && b.floor < 1.0) {
        return Err(usage("--floor", format!("{} must be in [0, 1)", b.floor)).into());
    }
    let (nq, nr) = spec.shape.unwrap_or(AUTO_SHAPE);
    memory::check_named(&format!("grid {nq}x{nr}"), memory::grid_count(nq, nr)?, backend, 0)?;
    Ok(spec)
}

/// Per-axis checks of the bias channel that the model needs: no axis may be constant (a stuck or saturated
/// sensor gives the bank nothing to weigh and the fit a zero variance).
fn check_channel(rec: &Recording, samples: &[Sample], w: WRef) -> Result<()> {
    let used = samples.iter().filter(|s| s.valid).count();
    let mut ranges = [(f64::INFINITY, f64::NEG_INFINITY); 3];
    for s in samples.iter().filter(|s| s.valid) {
        for a in 0..3 {
            ranges[a] = (ranges[a].0.min(s.z[a]), ranges[a].1.max(s.z[a]));
        }
    }
    check_usable(rec, used, w, &ranges, "usable reading minus the reference rate")
}

/// Refuses a channel the model cannot use: fewer than [`MIN_SAMPLES`] usable samples (`used` of the
/// record's), or an axis whose values (`what`, with per-axis (min, max) `ranges`) are all equal.
fn check_usable(rec: &Recording, used: usize, w: WRef, ranges: &[(f64, f64); 3], what: &str) -> Result<()> {
    let data = |m: String| PipelineError::Data { file: rec.source.clone(), message: m };
    if used < MIN_SAMPLES {
        let m = if rec.len() < MIN_SAMPLES {
            format!("the file has {} samples; at least {MIN_SAMPLES} are needed", rec.len())
        } else {
            format!(
                "the file has {} samples, but only {used} are usable with the '{}' reference rate; at least {MIN_SAMPLES} are needed",
                rec.len(),
                w.name()
            )
        };
        return Err(data(m).into());
    }
    for (&(lo, hi), axis) in ranges.iter().zip(AXIS_NAMES) {
        if hi <= lo {
            return Err(data(format!(
                "the gyro's {axis} channel has zero variance (every {what} is {lo:e} rad/s): a stuck or saturated sensor?"
            ))
            .into());
        }
    }
    Ok(())
}

/// What the record's gyro offset is and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetUsed {
    pub offset_s: f64,
    /// "given", "estimated" or "none (no truth)" / "none (no motion)".
    pub how: &'static str,
    pub estimate: Option<super::offset::OffsetEstimate>,
}

/// The reader's options from the input arguments (the given gyro offset; `auto` reads with 0).
fn read_options(i: &InputArgs) -> ReadOptions {
    let given = match i.gyro_offset {
        GyroOffset::Seconds(s) => s,
        GyroOffset::Auto => 0.0,
    };
    ReadOptions {
        units: i.units,
        dt: i.dt,
        time_unit: i.time_unit,
        gyro_offset_s: given,
        full_scale_rad_s: i.full_scale.to_radians(),
        ..Default::default()
    }
}

fn load(i: &InputArgs) -> Result<(Recording, WRef, Vec<Sample>, OffsetUsed)> {
    let opt = read_options(i);
    let given = opt.gyro_offset_s;
    let path = i.file.display().to_string();
    let mut rec = read_recording(&path, &opt)?;
    let mut used = OffsetUsed { offset_s: given, how: "given", estimate: None };
    if i.gyro_offset == GyroOffset::Auto {
        used = match super::offset::estimate(&rec) {
            None => OffsetUsed { offset_s: 0.0, how: "none (no truth attitude)", estimate: None },
            Some(e) if e.correlation >= super::offset::MIN_CORRELATION && e.offset_s.abs() < super::offset::MAX_OFFSET_S => {
                rec.shift_truth(e.offset_s);
                eprintln!(
                    "gyro offset: {:.2} ms behind the truth (estimated from the truth's rate, correlation {:.4}; --gyro-offset SECONDS sets it)",
                    e.offset_s * 1e3,
                    e.correlation
                );
                OffsetUsed { offset_s: e.offset_s, how: "estimated", estimate: Some(e) }
            }
            Some(e) => {
                eprintln!(
                    "warning: gyro offset not estimated (correlation {:.3} of the gyro with the truth's rate at {:.1} ms: too little motion); using 0",
                    e.correlation,
                    e.offset_s * 1e3
                );
                OffsetUsed { offset_s: 0.0, how: "none (too little motion to estimate)", estimate: Some(e) }
            }
        };
    }
    let w = i.w_ref.unwrap_or_else(|| WRef::default_for(&rec));
    let samples = bias_channel(&rec, w)?;
    check_channel(&rec, &samples, w)?;
    Ok((rec, w, samples, used))
}

/// Identifies (Q, R) from `samples` with a bank of measurement dimension `axes` (3 pooled; 1 for one
/// axis' [`super::identify::axis_samples`]).
fn identify_samples(rec: &Recording, samples: &[Sample], spec: &GridSpec, b: &BankArgs, c: &Common, axes: usize) -> Result<Identification> {
    let p0 = b.bias_prior_sigma * b.bias_prior_sigma;
    let (nq, nr) = spec.shape.unwrap_or(AUTO_SHAPE);
    // again with the data's size: the histories hold E[Q], E[R] per sample
    memory::check_named(&format!("grid {nq}x{nr}"), memory::grid_count(nq, nr)?, c.backend, (samples.len() as u64).saturating_mul(16))?;
    let (grid, ml, how) = match (spec.shape, spec.q_range, spec.r_range) {
        (Some((nq, nr)), Some(q), Some(r)) => {
            let g = Grid::log_spaced(nq, nr, q, r)?;
            (g, None, format!("{nq}x{nr} log-spaced over the given ranges"))
        }
        _ => {
            let (g, ml, how) = auto_grid(samples, spec, p0, progress(c), &rec.source, axes)?;
            (g, Some(ml), how)
        }
    };
    let cfg = BankConfig { p0, floor: b.floor, block_len: b.block, axes };
    let opt = RunOptions { cfg, backend: c.backend, record_hypotheses: false, max_points: 2000, progress: progress(c) };
    let id = run_bank(samples, &rec.t, grid, how, ml, &opt)?;
    report::check_identification(&id, rec.dt())?;
    Ok(id)
}

/// The output folder of a file command, checked (not created) before any work: summary.json, `files` and
/// the exports asked for. Several exports need a folder; a single one without --out goes to stdout.
fn plan_out(o: &crate::cli::OutputArgs, force: bool, files: &[&str]) -> Result<Option<OutDir>> {
    let mut all = vec!["summary.json", super::html::REPORT];
    all.extend_from_slice(files);
    all.extend(o.export.iter().map(|f| f.file_name()));
    if o.out.is_none() && o.export.len() > 1 {
        return Err(
            usage("--export", "more than one format needs --out (one file per format); without it a single format goes to stdout").into()
        );
    }
    if o.out.is_none() && o.export.len() == 1 && o.json {
        return Err(usage("--export", "a format on stdout and --json on stdout exclude each other: give --out").into());
    }
    Ok(o.out.as_ref().map(|p| OutDir::plan(p, force, &all)).transpose()?)
}

/// The sensor's noise to export: each axis' E[Q], E[R] (a per-axis bank's, or the pooled one thrice).
fn sensor_export(ids: [&Identification; 3], dt: f64, source: &str) -> crate::io::export::ExportNoise {
    let qr = |i: &Identification| (i.moments.q_mean, i.moments.r_mean);
    crate::io::export::ExportNoise { dt, axes: ids.map(qr), effective: None, source: source.to_string() }
}

/// Writes the exports: files into `out`, or the single format on stdout (then `true`: the table is not
/// printed, so the output can be redirected into the tool's file).
fn write_exports(o: &crate::cli::OutputArgs, out: Option<&OutDir>, noise: &crate::io::export::ExportNoise) -> Result<(Vec<String>, bool)> {
    match (out, o.export.as_slice()) {
        (_, []) => Ok((Vec::new(), false)),
        (Some(d), formats) => {
            Ok((formats.iter().map(|f| d.text(f.file_name(), &noise.render(*f))).collect::<std::result::Result<_, _>>()?, false))
        }
        (None, [f]) => {
            print!("{}", noise.render(*f));
            Ok((Vec::new(), true))
        }
        (None, _) => unreachable!("plan_out refuses several exports without --out"),
    }
}

pub fn identify(a: IdentifyArgs) -> Result<()> {
    let t0 = Instant::now();
    check_input_args(&a.input)?;
    let spec = check_bank_args(&a.bank, a.common.backend)?;
    let choice = a.model.as_deref().map(super::composite::ModelChoice::parse).transpose()?;
    if a.model_points.is_some_and(|n| n < 2) {
        return Err(usage("--model-points", "needs at least 2 points per parameter").into());
    }
    let segments = match (a.segments, &choice) {
        (Some(_), None) => return Err(usage("--segments", "applies to --model only").into()),
        (Some(1), _) => return Err(usage("--segments", "1 segment is the whole record: give 2 or more, or 0 for no segment test").into()),
        (k, _) => k.unwrap_or(super::stationarity::SEGMENTS),
    };
    let model_axes = match (&a.model_axes, &choice) {
        (Some(_), None) => return Err(usage("--model-axes", "applies to --model only").into()),
        (Some(s), Some(_)) => super::composite::parse_axes(s)?,
        (None, _) => vec![0, 1, 2],
    };
    let mut files_planned = report::IDENTIFICATION_FILES.to_vec();
    files_planned.extend_from_slice(NOISE_REPORT_FILES);
    let model_files = if choice.is_some() { super::composite::figure_files() } else { Vec::new() };
    files_planned.extend(model_files.iter().map(|s| s.as_str()));
    let out = plan_out(&a.output, a.common.force, &files_planned)?;
    let (rec, w, samples, _offset) = load(&a.input)?;
    if let Some(ch) = &choice {
        super::composite::check_segments(&samples, &model_axes, segments)?;
        if let Some(p) = a.model_points {
            let n_valid = samples.iter().filter(|s| s.valid).count();
            super::composite::check_points(&ch.candidates().0, p, n_valid, a.common.backend)?;
        }
    }
    let t_load = t0.elapsed().as_secs_f64();
    let id = {
        let _scope = super::progress::Scope::enter("pooled");
        identify_samples(&rec, &samples, &spec, &a.bank, &a.common, 3)?
    };
    // one bank per axis (the pooled one assumes the axes share their noise), and the test of that assumption
    let per_axis = if a.pooled_only { Vec::new() } else { per_axis_ids(&rec, &samples, &spec, &a.bank, &a.common)? };
    let axes_test = super::axes::AxesTest::from_fits(&id, &per_axis);
    let dt = rec.dt();
    let truth = rec.truth_qr.map(|(q, r)| (q[0], r[0]));
    let mut warnings = super::warnings::spikes(&samples, &rec.t);
    warnings.extend(super::warnings::implausible_noise("identification", id.moments.q_mean, id.moments.r_mean, dt));
    for (ax, i) in per_axis.iter().enumerate() {
        warnings.extend(super::warnings::implausible_noise(&format!("axis {}", AXIS_NAMES[ax]), i.moments.q_mean, i.moments.r_mean, dt));
    }
    if w == WRef::Rest {
        warnings.extend(super::warnings::rest_phases_joined(&rec));
    }
    let ropt = nr::ReportOptions { per_decade: 5, confidence: 0.95, p0: a.bank.bias_prior_sigma.powi(2) };
    let ids = if per_axis.is_empty() { [&id, &id, &id] } else { [&per_axis[0], &per_axis[1], &per_axis[2]] };
    let noise = nr::build(&samples, dt, Some(ids), &ropt);
    warnings.extend(nr::warnings(&noise));
    let t_models = Instant::now();
    let models = match &choice {
        Some(ch) => {
            let opt =
                super::composite::Options { backend: a.common.backend, p0: ropt.p0, points: a.model_points, progress: progress(&a.common) };
            let allan = [&noise[0].allan, &noise[1].allan, &noise[2].allan];
            Some(super::composite::run_axes(&samples, dt, ch, &model_axes, allan, &opt, segments)?)
        }
        None => None,
    };
    let t_models = t_models.elapsed().as_secs_f64();
    if let Some(m) = &models {
        warnings.extend(super::composite::warnings(m));
    }
    super::warnings::print(&warnings);
    let mut files = Vec::new();
    if let Some(o) = &out {
        files = report::write_identification_outputs(o, &id, truth)?;
        files.extend(write_noise_report(o, &noise, &rec.source)?);
        if let Some(m) = &models {
            files.extend(super::composite::figures(o, m, [&noise[0].allan, &noise[1].allan, &noise[2].allan], &rec.source)?);
        }
    }
    let (exported, on_stdout) = write_exports(&a.output, out.as_ref(), &sensor_export(ids, dt, &rec.source))?;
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
        "data": {"samples": rec.len(), "used_samples": samples.iter().filter(|s| s.valid).count(), "dt_s": dt, "duration_s": rec.t[rec.len() - 1] - rec.t[0], "w_ref": w.name()},
        "identification": ident,
        "truth": truth.map(|(q, r)| json!({"q": q, "r": r})),
        "allan": nr::json(&noise, &ropt),
        "models": match (&choice, &models) { (Some(c), Some(m)) => super::composite::json_axes(c, m), _ => serde_json::Value::Null },
        "warnings": warnings,
        "timings_s": {"load_s": t_load, "bank_s": id.bank_seconds + per_axis.iter().map(|i| i.bank_seconds).sum::<f64>(), "models_s": t_models, "total_s": t0.elapsed().as_secs_f64()},
        "files": files,
    });
    let mut rows =
        vec![("file".into(), rec.source.clone()), ("samples, w_ref".into(), format!("{} at {:.4} s, {}", rec.len(), dt, w.name()))];
    rows.push(("pooled (the paper: one (Q, R) for all axes)".into(), String::new()));
    rows.extend(report::identification_rows(&id, dt, truth));
    rows.push(("grid".into(), id.grid_how.clone()));
    for (ax, i) in per_axis.iter().enumerate() {
        rows.push((format!("axis {}", AXIS_NAMES[ax]), report::axis_row(i, dt)));
    }
    if let Some(t) = &axes_test {
        rows.push(("axes equal?".into(), t.words()));
    }
    rows.extend(nr::rows(&noise));
    if let Some(m) = &models {
        rows.extend(super::composite::rows(m));
    }
    if on_stdout {
        // the export alone on stdout (no --out, so no summary.json either)
        return Ok(());
    }
    report::finish(out.as_ref(), &summary, a.output.json, "mmae identify", &rows)
}

/// One identification per axis, each with its own bank ([`super::identify::axis_samples`], measurement
/// dimension 1).
fn per_axis_ids(rec: &Recording, samples: &[Sample], spec: &GridSpec, b: &BankArgs, c: &Common) -> Result<Vec<Identification>> {
    (0..3)
        .map(|ax| {
            let _scope = super::progress::Scope::enter(&format!("axis {}", AXIS_NAMES[ax]));
            identify_samples(rec, &super::identify::axis_samples(samples, ax), spec, b, c, 1)
        })
        .collect()
}

/// The files of the noise report.
pub const NOISE_REPORT_FILES: &[&str] = &["allan.png", "allan.csv"];

/// allan.png and allan.csv (one row per axis and averaging time).
fn write_noise_report(o: &OutDir, noise: &[nr::AxisReport], source: &str) -> Result<Vec<String>> {
    let name = std::path::Path::new(source).file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut files = vec![nr::figure(o, noise, &format!("Allan deviation per axis: {name}"))?];
    let nan = f64::NAN;
    files.push(o.csv(
        "allan.csv",
        &[
            "axis",
            "tau_s",
            "adev_rad_s",
            "lo_rad_s",
            "hi_rad_s",
            "edf",
            "noise_alpha",
            "model_adev_rad_s",
            "model_lo_rad_s",
            "model_hi_rad_s",
        ],
        noise.iter().enumerate().flat_map(|(ax, r)| {
            (0..r.allan.tau_s.len()).map(move |k| {
                let m = r.model.as_ref();
                vec![
                    ax as f64,
                    r.allan.tau_s[k],
                    r.allan.adev[k],
                    r.allan.lo[k],
                    r.allan.hi[k],
                    r.allan.edf[k],
                    r.allan.alpha[k] as f64,
                    m.map_or(nan, |m| m.mean[k]),
                    m.map_or(nan, |m| m.lo[k]),
                    m.map_or(nan, |m| m.hi[k]),
                ]
            })
        }),
    )?);
    Ok(files)
}

pub fn allan(a: AllanArgs) -> Result<()> {
    let t0 = Instant::now();
    check_input_args(&a.input)?;
    let spec = check_bank_args(&a.bank, a.common.backend)?;
    if a.per_decade == 0 || a.per_decade > 100 {
        return Err(usage("--per-decade", format!("{} must be between 1 and 100", a.per_decade)).into());
    }
    if !(a.confidence > 0.0 && a.confidence < 1.0) {
        return Err(usage("--confidence", format!("{} must be in (0, 1)", a.confidence)).into());
    }
    if a.no_model && !a.output.export.is_empty() {
        return Err(usage("--export", "exports the identified noise, which --no-model skips").into());
    }
    let out = plan_out(&a.output, a.common.force, NOISE_REPORT_FILES)?;
    let ropt = nr::ReportOptions { per_decade: a.per_decade, confidence: a.confidence, p0: a.bank.bias_prior_sigma.powi(2) };
    // the Allan deviation alone of a file whose reference rate is zero: streamed into the cumulative sums,
    // the readings never held
    if a.no_model && matches!(a.input.w_ref, None | Some(WRef::Zero)) {
        if let Some(done) = allan_streamed(&a, out.as_ref(), &ropt, t0)? {
            return Ok(done);
        }
    }
    let (rec, w, samples, _offset) = load(&a.input)?;
    let dt = rec.dt();
    let t_load = t0.elapsed().as_secs_f64();
    let per_axis = if a.no_model { Vec::new() } else { per_axis_ids(&rec, &samples, &spec, &a.bank, &a.common)? };
    let t_model = t0.elapsed().as_secs_f64() - t_load;
    let ids = (!per_axis.is_empty()).then(|| [&per_axis[0], &per_axis[1], &per_axis[2]]);
    let t1 = Instant::now();
    let noise = nr::build(&samples, dt, ids, &ropt);
    let t_allan = t1.elapsed().as_secs_f64();
    finish_allan(&a, out.as_ref(), &ropt, &noise, &rec, dt, w.name(), &per_axis, (t_load, t_model, t_allan), t0)
}

/// `mmae allan --no-model` on a file with no truth or motion columns (reference rate zero): the gyro
/// readings go straight into per-axis cumulative sums as they are read (held once, as the sums; the
/// record keeps only its times). `None` when the file turns out to have a nonzero default reference rate
/// (truth or a moving mask): the caller then reads it the usual way.
fn allan_streamed(a: &AllanArgs, out: Option<&OutDir>, ropt: &nr::ReportOptions, t0: Instant) -> Result<Option<()>> {
    let mut sums: [crate::stats::allan::CumSum; 3] = Default::default();
    let mut range = [(f64::INFINITY, f64::NEG_INFINITY); 3];
    let path = a.input.file.display().to_string();
    let rec = crate::io::csv_in::read_recording_streamed(&path, &read_options(&a.input), &mut |g| {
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
    finish_allan(a, out, ropt, &noise, &rec, dt, WRef::Zero.name(), &[], (t_load, 0.0, t_allan), t0)?;
    Ok(Some(()))
}

/// The table, files and summary.json of `mmae allan`.
#[allow(clippy::too_many_arguments)]
fn finish_allan(
    a: &AllanArgs,
    out: Option<&OutDir>,
    ropt: &nr::ReportOptions,
    noise: &[nr::AxisReport],
    rec: &Recording,
    dt: f64,
    w_ref: &str,
    per_axis: &[Identification],
    (t_load, t_model, t_allan): (f64, f64, f64),
    t0: Instant,
) -> Result<()> {
    let warnings = nr::warnings(noise);
    super::warnings::print(&warnings);
    let mut files = match out {
        Some(o) => write_noise_report(o, noise, &rec.source)?,
        None => Vec::new(),
    };
    let mut on_stdout = false;
    if let [x, y, z] = per_axis {
        let (exported, stdout) = write_exports(&a.output, out, &sensor_export([x, y, z], dt, &rec.source))?;
        files.extend(exported);
        on_stdout = stdout;
    }
    let summary = json!({
        "command": "allan",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "source": rec.source,
        "data": {"samples": rec.len(), "dt_s": dt, "duration_s": rec.t[rec.len() - 1] - rec.t[0], "w_ref": w_ref, "streamed": per_axis.is_empty() && rec.gyro.is_empty()},
        "allan": nr::json(noise, ropt),
        "identification": {"axes": per_axis.iter().map(|i| report::identification_json(i, dt)).collect::<Vec<_>>()},
        "warnings": warnings,
        "timings_s": {"load_s": t_load, "model_s": t_model, "allan_s": t_allan, "total_s": t0.elapsed().as_secs_f64()},
        "files": files,
    });
    let mut rows = vec![
        ("file".into(), rec.source.clone()),
        ("samples, w_ref".into(), format!("{} at {:.4} s, {} (longest valid run: {})", rec.len(), dt, w_ref, noise[0].n_used)),
    ];
    rows.extend(nr::rows(noise));
    rows.push(("times".into(), format!("load {t_load:.2} s, model {t_model:.2} s, Allan {t_allan:.2} s")));
    if on_stdout {
        return Ok(());
    }
    report::finish(out, &summary, a.output.json, "mmae allan", &rows)
}

/// The files `mmae attitude` writes beside the identification's.
pub const ATTITUDE_FILES: &[&str] = &["attitude_error.png", "attitude.csv", "attitude_bank_posterior.png", "rms_over_grid.png"];

/// One way of choosing the attitude EKF's noise, and its run.
struct Method {
    /// Key in summary.json and the CSV.
    key: &'static str,
    label: String,
    noise: String,
    run: super::ekf_run::EkfRun,
    color: plotters::style::RGBColor,
}

pub fn attitude(a: AttitudeArgs) -> Result<()> {
    use super::attitude_bank as ab;
    use crate::cli::AttPoint;
    let t0 = Instant::now();
    check_input_args(&a.input)?;
    positive("--star-rate", a.star_rate)?;
    positive("--star-sigma", a.star_sigma)?;
    positive("--att-nu", a.att_nu)?;
    let preset = a.preset;
    let user = match (a.user_q, a.user_r) {
        (Some(q), Some(r)) if q > 0.0 && r > 0.0 && q.is_finite() && r.is_finite() => Some(GyroNoise { q, r }),
        (None, None) => None,
        _ => return Err(usage("--user-q, --user-r", "go together and must be positive finite numbers").into()),
    };
    let spec = check_bank_args(&a.bank, a.common.backend)?;
    let (anq, anr) =
        a.att_grid.as_deref().map(grid::parse_shape).transpose().map_err(|e| usage("--att-grid", e))?.unwrap_or(ab::DEFAULT_SHAPE);
    let aq =
        a.att_q_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage("--att-q-range", e))?.unwrap_or(ab::DEFAULT_Q_RANGE);
    let ar =
        a.att_r_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage("--att-r-range", e))?.unwrap_or(ab::DEFAULT_R_RANGE);
    let be = a.common.backend;
    memory::check_bytes(
        &format!("attitude grid {anq}x{anr}"),
        memory::grid_count(anq, anr)?,
        be.attitude_bytes_per_hypothesis(),
        be.name(),
        0,
    )?;
    let att_grid = Grid::log_spaced(anq, anr, aq, ar)?;
    if a.att_block == 0 {
        return Err(usage("--att-block", "must be at least 1").into());
    }
    let sigmas = match a.att_star_sigmas.as_str() {
        "auto" => ab::star_sigma_candidates(a.star_sigma),
        "off" => vec![a.star_sigma],
        list => {
            let v: Vec<f64> = list
                .split(',')
                .map(|x| x.trim().parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0))
                .collect::<Option<_>>()
                .ok_or_else(|| usage("--att-star-sigmas", format!("'{list}': expected auto, off or positive numbers, comma-separated")))?;
            v
        }
    };
    let mut files_planned = report::IDENTIFICATION_FILES.to_vec();
    files_planned.extend_from_slice(ATTITUDE_FILES);
    let out = plan_out(&a.output, a.common.force, &files_planned)?;
    let (rec, w, samples, offset) = load(&a.input)?;
    let data = |m: &str| PipelineError::Data { file: rec.source.clone(), message: m.to_string() };
    let truth = rec.truth_q.as_ref();
    let has_truth = truth.is_some();
    let dt = rec.dt();
    let st = StarTracker { rate_hz: a.star_rate, sigma_rad: a.star_sigma };
    let (stars, star_source) = match &rec.meas_q {
        Some(m) => (
            m.iter().enumerate().filter_map(|(k, q)| q.map(|q| crate::model::simulate::StarReading { index: k, q })).collect::<Vec<_>>(),
            "measured (the file's mq_w,mq_x,mq_y,mq_z columns)",
        ),
        None if has_truth => (crate::model::simulate::star_readings(&rec, &st, a.seed), "simulated from the truth"),
        None => return Err(data("field 'qw,qx,qy,qz': attitude needs a truth attitude (to simulate star-tracker readings) or measured attitude columns mq_w,mq_x,mq_y,mq_z").into()),
    };
    if stars.len() < 2 {
        return Err(data("fewer than 2 star-tracker readings (measured or simulated from the truth)").into());
    }
    if a.best_fixed && !has_truth {
        return Err(usage("--best-fixed", "needs a truth attitude to score the tunings against").into());
    }
    let moving = rec.moving.clone();
    let eval = move |k: usize| truth.is_some_and(|t| t[k].is_some()) && moving.as_ref().is_none_or(|m| m[k]);
    let evaluated = (0..rec.len()).filter(|&k| eval(k)).count();
    if has_truth && evaluated == 0 {
        return Err(data("no sample has both a truth attitude and motion to score the attitude error on").into());
    }
    let (sig, sb0) = (a.star_sigma, a.bank.bias_prior_sigma);
    // the paper's two-stage scheme, the bias channel's online E[Q], E[R]: it needs a reference rate (the
    // truth's, or rest phases), so without a truth it runs only when --w-ref says how
    let run_bias_channel = has_truth || a.input.w_ref.is_some() || rec.moving.is_some();
    if !run_bias_channel && !a.output.export.is_empty() {
        return Err(usage(
            "--export",
            "needs the sensor's noise from the bias channel: give --w-ref (or a file with truth or a moving mask)",
        )
        .into());
    }
    let id = if run_bias_channel { Some(identify_samples(&rec, &samples, &spec, &a.bank, &a.common, 3)?) } else { None };
    // the attitude bank
    let how = format!("{anq}x{anr} log-spaced over Q {:e}:{:e}, R {:e}:{:e}", aq.0, aq.1, ar.0, ar.1);
    let lik = match a.att_likelihood {
        crate::cli::AttLikelihood::Gaussian => InnovationLikelihood::Gaussian,
        crate::cli::AttLikelihood::StudentT => InnovationLikelihood::StudentT { nu: a.att_nu },
    };
    let how = format!("{how}; {lik:?} innovation likelihood");
    let run = ab::BankRun {
        floor: a.att_floor,
        block_len: a.att_block,
        progress: progress(&a.common),
        ..ab::BankRun::new(sb0, lik, a.common.backend)
    };
    let search = ab::identify_over_star_sigma(&rec, &stars, &att_grid, &how, &sigmas, &run)?;
    let ida = search.id;
    let sig_bank = search.sigmas[search.best];
    report::check_identification(&ida, dt)?;
    let pts = ab::point_estimates(&ida);
    let ekf = |n: GyroNoise| ab::ekf_with(&rec, &stars, n, sig, sb0, &eval);
    let ekf_bank = |n: GyroNoise| ab::ekf_with(&rec, &stars, n, sig_bank, sb0, &eval);
    let online = super::ekf_run::run_ekf(&rec, &stars, &super::ekf_run::NoiseSchedule::PerSample(&ida.per_sample), sig_bank, sb0, &eval);
    let variants = [
        (AttPoint::Map, "map", pts.map, ekf_bank(pts.map)),
        (AttPoint::Mean, "mean", pts.mean, ekf_bank(pts.mean)),
        (AttPoint::LogMean, "log_mean", pts.log_mean, ekf_bank(pts.log_mean)),
        (AttPoint::Online, "online", GyroNoise { q: ida.moments.q_mean, r: ida.moments.r_mean }, online),
    ];
    let chosen = variants.iter().find(|v| v.0 == a.att_point).expect("every AttPoint has a variant");
    let (fq, fr) = preset.spec().qr(dt);
    let fixed = GyroNoise { q: fq, r: fr };
    let mut methods = vec![
        Method {
            key: "mmae",
            label: "attitude MMAE bank".into(),
            noise: format!("{} of the attitude bank: Q {:.3e}, R {:.3e}, star sigma {sig_bank:.3e} rad", chosen.1, chosen.2.q, chosen.2.r),
            run: chosen.3.clone(),
            color: plot::MMAE,
        },
        Method {
            key: "fixed",
            label: format!("{} datasheet", preset.name()),
            noise: format!("Q {fq:.3e}, R {fr:.3e}"),
            run: ekf(fixed),
            color: plot::FIXED,
        },
    ];
    if let Some(id) = &id {
        methods.insert(
            1,
            Method {
                key: "bias_channel",
                label: "bias-channel MMAE (paper)".into(),
                noise: format!("online E[Q], E[R] of the bias channel: final Q {:.3e}, R {:.3e}", id.moments.q_mean, id.moments.r_mean),
                run: super::ekf_run::run_ekf(&rec, &stars, &super::ekf_run::NoiseSchedule::PerSample(&id.per_sample), sig, sb0, &eval),
                color: RGB_PURPLE,
            },
        );
    }
    if let Some(u) = user {
        methods.push(Method {
            key: "user",
            label: "user noise".into(),
            noise: format!("Q {:.3e}, R {:.3e}", u.q, u.r),
            run: ekf(u),
            color: plot::ORACLE,
        });
    }
    let best = a.best_fixed.then(|| ab::best_fixed(&rec, &stars, &ida.grid, sig, sb0, &eval));
    if let Some((rms, i)) = &best {
        let n = GyroNoise { q: ida.grid.q[*i], r: ida.grid.r[*i] };
        methods.push(Method {
            key: "best_fixed",
            label: "best fixed in hindsight (oracle: needs the truth)".into(),
            noise: format!("Q {:.3e}, R {:.3e} (RMS {:.4e} over {} grid points)", n.q, n.r, rms[*i], rms.len()),
            run: ekf(n),
            color: plot::TRUTH,
        });
    }
    if has_truth {
        let finite: Vec<(&str, f64)> = methods.iter().map(|m| (m.key, m.run.rms)).collect();
        ensure_finite("attitude EKF", &finite)?;
    }
    let fixed_rms = methods.iter().find(|m| m.key == "fixed").map_or(f64::NAN, |m| m.run.rms);
    let mut files = Vec::new();
    if let Some(o) = &out {
        let n = rec.len();
        let stride = n.div_ceil(4000).max(1);
        let ks: Vec<usize> = (0..n).step_by(stride).collect();
        let t: Vec<f64> = ks.iter().map(|&k| rec.t[k]).collect();
        let pick = |v: &[f64]| ks.iter().map(|&k| v[k]).collect::<Vec<f64>>();
        // 2 s moving RMS of the scored samples (the raw error is in attitude.csv); the default method on top
        let half = ((1.0 / dt).round() as usize).max(1);
        let moving_rms = |e: &[f64]| -> Vec<f64> {
            let mut c2 = vec![0.0; e.len() + 1];
            let mut cn = vec![0usize; e.len() + 1];
            for (k, v) in e.iter().enumerate() {
                let ok = eval(k) && v.is_finite();
                c2[k + 1] = c2[k] + if ok { v * v } else { 0.0 };
                cn[k + 1] = cn[k] + usize::from(ok);
            }
            let n = e.len();
            (0..n)
                .map(|k| {
                    let (a, b) = (k.saturating_sub(half), (k + half + 1).min(n));
                    let c = cn[b] - cn[a];
                    if c * 2 > b - a {
                        ((c2[b] - c2[a]) / c as f64).sqrt()
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        };
        let s: Vec<Series> = methods
            .iter()
            .rev()
            .map(|m| Series {
                name: format!("EKF, {}", m.label),
                x: &t,
                y: pick(&moving_rms(&m.run.err_angle)),
                color: m.color,
                width: if m.key == "mmae" { 2 } else { 1 },
                legend: true,
            })
            .collect();
        if let Some(id) = &id {
            files = report::write_identification_outputs(o, id, None)?;
        }
        files.push(report::figure(o, "attitude_error.png", |p| {
            plot::lines(
                p,
                "Attitude error against the truth, 2 s moving RMS where scored (paper Fig. 10)",
                "time [s]",
                "RMS error [rad]",
                &s,
                true,
            )
        })?);
        let header: Vec<String> = std::iter::once("t_s".to_string()).chain(methods.iter().map(|m| format!("err_{}_rad", m.key))).collect();
        let header: Vec<&str> = header.iter().map(String::as_str).collect();
        files.push(o.csv(
            "attitude.csv",
            &header,
            ks.iter().map(|&k| std::iter::once(rec.t[k]).chain(methods.iter().map(|m| m.run.err_angle[k])).collect()),
        )?);
        let title = format!("Attitude bank: final posterior over {} hypotheses", ida.grid.len());
        if let Some((rms, ib)) = &best {
            // how much worse than the hindsight best each fixed tuning is, with every method's point
            let g = &ida.grid;
            let vals: Vec<f64> = rms.iter().map(|r| -(r / rms[*ib]).log10()).collect();
            let mut marks = vec![plot::Mark {
                name: format!("attitude bank ({})", chosen.1),
                q: chosen.2.q,
                r: chosen.2.r,
                color: plot::MMAE,
                ring: false,
            }];
            if let Some(id) = &id {
                marks.push(plot::Mark {
                    name: "bias channel (final)".into(),
                    q: id.moments.q_mean,
                    r: id.moments.r_mean,
                    color: RGB_PURPLE,
                    ring: false,
                });
            }
            marks.push(plot::Mark {
                name: format!("{} datasheet", preset.name()),
                q: fixed.q,
                r: fixed.r,
                color: plot::FIXED,
                ring: false,
            });
            if let Some(u) = user {
                marks.push(plot::Mark { name: "user".into(), q: u.q, r: u.r, color: plot::ORACLE, ring: false });
            }
            marks.push(plot::Mark { name: "best fixed (hindsight)".into(), q: g.q[*ib], r: g.r[*ib], color: plot::TRUTH, ring: true });
            let title = format!("RMS attitude error over the {}-point grid", g.len());
            files.push(report::figure(o, "rms_over_grid.png", |p| {
                plot::grid_heatmap(
                    p,
                    &title,
                    &g.q_axis,
                    &g.r_axis,
                    &vals,
                    (-0.5, 0.0),
                    "colour: -log10(RMS / best RMS); bright = best, dark = 3.2x worse or more",
                    &marks,
                )
            })?);
        }
        files.push(report::figure(o, "attitude_bank_posterior.png", |p| {
            plot::posterior_heatmap(
                p,
                &title,
                &ida.grid.q_axis,
                &ida.grid.r_axis,
                &ida.posterior,
                best.as_ref().map(|(_, i)| (ida.grid.q[*i], ida.grid.r[*i])),
            )
        })?);
    }
    let mean_nis = |r: &super::ekf_run::EkfRun| r.nis.iter().sum::<f64>() / r.nis.len().max(1) as f64;
    let mut warnings = Vec::new();
    if let Some(id) = &id {
        warnings.extend(super::warnings::implausible_noise("bias channel", id.moments.q_mean, id.moments.r_mean, dt));
        if w == WRef::Rest {
            warnings.extend(super::warnings::rest_phases_joined(&rec));
        }
    }
    warnings.extend(super::warnings::nis_inconsistent("attitude bank's EKF", mean_nis(&methods[0].run), methods[0].run.nis.len()));
    super::warnings::print(&warnings);
    // the exports: the attitude bank's effective noise as the values a filter should use, the bias
    // channel's sensor noise beside it
    if let (false, Some(id)) = (a.output.export.is_empty(), &id) {
        let sensor = (id.moments.q_mean, id.moments.r_mean);
        let noise =
            crate::io::export::ExportNoise { dt, axes: [sensor; 3], effective: Some((chosen.2.q, chosen.2.r)), source: rec.source.clone() };
        let (exported, on_stdout) = write_exports(&a.output, out.as_ref(), &noise)?;
        files.extend(exported);
        if on_stdout {
            return Ok(());
        }
    }
    let obj = |f: &dyn Fn(&Method) -> serde_json::Value| -> serde_json::Value {
        serde_json::Value::Object(methods.iter().map(|m| (m.key.to_string(), f(m))).collect())
    };
    let mut rms_json = obj(&|m| json!(m.run.rms));
    if user.is_none() {
        rms_json["user"] = serde_json::Value::Null;
    }
    let m0 = &ida.moments;
    let summary = json!({
        "command": "attitude",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "source": rec.source,
        "data": {"samples": rec.len(), "dt_s": dt, "w_ref": w.name(), "evaluated_samples": evaluated, "gyro_offset_s": offset.offset_s, "gyro_offset_how": offset.how,
                 "gyro_offset_correlation": offset.estimate.map(|e| e.correlation)},
        "star_tracker": {"source": star_source, "rate_hz": if rec.meas_q.is_some() { serde_json::Value::Null } else { json!(st.rate_hz) }, "sigma_rad": st.sigma_rad, "seed": a.seed, "readings": stars.len()},
        "identification": id.as_ref().map(|id| report::identification_json(id, dt)),
        "attitude_bank": {
            "q_hat": m0.q_mean, "r_hat": m0.r_mean, "q_std": m0.q_std(), "r_std": m0.r_std(),
            "map_q": ida.grid.q[m0.map_index], "map_r": ida.grid.r[m0.map_index], "map_p": m0.map_p,
            "n_hypotheses": ida.grid.len(), "engine": ida.engine, "grid": ida.grid_how, "bank_s": ida.bank_seconds,
            "point": chosen.1,
            "star_sigma_rad": sig_bank,
            "star_sigma_search": {"sigmas_rad": search.sigmas, "ln_evidence": search.ln_evidence, "posterior": search.posterior},
            "points": variants.iter().map(|v| (v.1.to_string(), json!({"q": v.2.q, "r": v.2.r, "rms_error_rad": v.3.rms, "mean_nis": mean_nis(&v.3)}))).collect::<serde_json::Map<_, _>>(),
        },
        "truth": null,
        "attitude": {
            "rms_error_rad": rms_json,
            "mean_error_rad": obj(&|m| json!(m.run.mean)),
            "mean_nis": obj(&|m| json!(mean_nis(&m.run))),
            "noise": obj(&|m| json!(m.noise)),
            "improvement_pct": has_truth.then(|| 100.0 * (1.0 - methods[0].run.rms / fixed_rms)),
            "fixed_noise": {"q": fixed.q, "r": fixed.r, "how": format!("{} datasheet preset", preset.name())},
            "user_noise": user.map(|u| json!({"q": u.q, "r": u.r})),
        },
        "warnings": warnings,
        "timings_s": {"total_s": t0.elapsed().as_secs_f64(), "bank_s": id.as_ref().map(|id| id.bank_seconds), "attitude_bank_s": ida.bank_seconds},
        "files": files,
    });
    let mut rows = vec![
        ("file".into(), rec.source.clone()),
        ("samples evaluated".into(), evaluated.to_string()),
        ("gyro offset".into(), format!("{:.2} ms ({})", offset.offset_s * 1e3, offset.how)),
    ];
    if let Some(id) = &id {
        rows.extend(report::identification_rows(id, dt, None));
    }
    rows.push(("star-tracker readings".into(), format!("{} ({star_source})", stars.len())));
    rows.push((
        "attitude bank".into(),
        format!(
            "{} hypotheses, {:.1} s; MAP (Q {:.3e}, R {:.3e}) p = {:.3}",
            ida.grid.len(),
            ida.bank_seconds,
            pts.map.q,
            pts.map.r,
            m0.map_p
        ),
    ));
    for m in &methods {
        let err = if has_truth { format!("{:.4e} rad (mean {:.4e})", m.run.rms, m.run.mean) } else { "n/a (no truth)".into() };
        rows.push((format!("RMS error, {}", m.label), format!("{err}, NIS {:.2}; {}", mean_nis(&m.run), m.noise)));
    }
    if has_truth {
        rows.push(("improvement MMAE vs preset".into(), format!("{:.1}%", 100.0 * (1.0 - methods[0].run.rms / fixed_rms))));
    }
    report::finish(out.as_ref(), &summary, a.output.json, "mmae attitude", &rows)
}

const RGB_PURPLE: plotters::style::RGBColor = plotters::style::RGBColor(148, 103, 189);

pub fn bench(a: BenchArgs) -> Result<()> {
    use super::{bench, peers};
    if a.bank == crate::cli::BankKind::Composite {
        return bench::composite(&a);
    }
    for (given, name) in [(a.model.is_some(), "--model"), (a.theta.is_some(), "--theta")] {
        if given {
            return Err(usage(name, "is the composite model of --bank composite; give that bank too").into());
        }
    }
    let mut ns = Vec::with_capacity(a.n.len());
    for &n in &a.n {
        ns.push(bench::peer_side(n).map(|k| k * k)?);
    }
    if a.backends.contains(&Backend::Auto) {
        return Err(usage("--backends", "name the backends to time (reference, cpu, gpu), not auto").into());
    }
    let attitude = a.bank == crate::cli::BankKind::Attitude;
    for &b in &a.backends {
        for &n in &ns {
            if attitude {
                memory::check_bytes(&format!("bench N = {n}"), n as u64, b.attitude_bytes_per_hypothesis(), b.name(), 0)?;
            } else {
                memory::check_named(&format!("bench N = {n}"), n as u64, b, 0)?;
            }
        }
    }
    let (batch, streaming) = match a.mode {
        BenchMode::Both => (true, true),
        BenchMode::Batch => (true, false),
        BenchMode::Streaming => (false, true),
    };
    if a.block == 0 {
        return Err(usage("--block", "must be at least 1").into());
    }
    positive("--budget", a.budget)?;
    let out = OutDir::plan(&a.out, a.force, bench::BENCH_FILES)?;
    let show = !a.quiet;
    let opt = bench::BenchOptions {
        attitude,
        ns: ns.clone(),
        backends: a.backends.clone(),
        batch,
        streaming,
        block: a.block,
        budget: std::time::Duration::from_secs_f64(a.budget),
        seed: a.seed,
        progress: show,
    };
    let machine = bench::machine();
    // the peers first: a failure there (no python3, no network for pip) costs nothing of the sweep
    let popt = peers::PeerOptions { dir: a.peers_dir.clone(), venv: a.venv.clone() };
    let peers = if a.peers && attitude {
        peers::run_mekf(&popt, &a.peers_data, !a.quiet).map_err(PipelineError::Peers)?
    } else if a.peers {
        peers::run(&popt, &ns, !a.quiet).map_err(PipelineError::Peers)?
    } else {
        serde_json::Value::Null
    };
    let (rows, notes) = bench::run(&opt)?;
    println!("machine: {machine}");
    for n in &notes {
        println!("note: {n}");
    }
    print!("{}", bench::table(&rows));
    if let Some(p) = peers.as_object() {
        println!("\npeers (same run, same N):");
        for (name, pts) in p {
            for pt in pts.as_array().into_iter().flatten() {
                let n = pt["n"].as_u64().unwrap_or(0) as usize;
                let rate = pt["hyp_steps_per_s"].as_f64().unwrap_or(f64::NAN);
                let ours = rows.iter().find(|r| r.backend == "cpu" && r.n == n && r.mode == "batch").and_then(|r| r.hyp_steps_per_s);
                let ratio = ours.map(|o| format!("cpu/{name} = {:.3e}", o / rate)).unwrap_or_default();
                let steps = pt["steps"].as_u64().map(|s| format!("{s} steps, ")).unwrap_or_default();
                println!("  {name:<9} N={n:<7} {rate:.3e} hyp-steps/s ({steps}{})  {ratio}", pt["validation"].as_str().unwrap_or("?"));
            }
        }
    }
    bench::write_outputs(&rows, &notes, &peers, &out, &machine)?;
    println!("outputs: {}", out.path.display());
    Ok(())
}
