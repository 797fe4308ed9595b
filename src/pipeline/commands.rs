//! The commands: check the arguments (before any work), run the pipeline, write what a person reads.
//! Every failure is a [`crate::Error`]; `main` alone turns it into the exit status.
use super::error::{usage, PipelineError};
use super::identify::{auto_grid, run_bank, GridSpec, Identification, RunOptions, AUTO_SHAPE};
use super::wref::{bias_channel, WRef};
use super::{demo, noise_report as nr, report};
use crate::bank::{grid, memory, Backend, BankConfig, Grid, Sample};
use crate::cli::{AllanArgs, BankArgs, BenchArgs, BenchMode, Common, DemoArgs, GyroOffset, IdentifyArgs, InputArgs, Profile, SimulateArgs};
use crate::io::out::{check_new_file, write_recording, OutDir};
use crate::io::{read_recording, ReadOptions};
use crate::model::{RateProfile, Recording, Scenario, AXIS_NAMES};
use crate::Result;
use serde_json::json;
use std::time::Instant;

mod attitude;
pub use attitude::{attitude, ATTITUDE_FILES};

/// The fewest usable samples an identification runs on.
pub const MIN_SAMPLES: usize = 10;

/// Progress unless --quiet: a bar on a terminal, plain lines otherwise ([`super::progress`]).
pub(super) fn progress(c: &Common) -> bool {
    !c.quiet
}

pub(super) fn positive(option: &str, v: f64) -> Result<()> {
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
pub(super) fn check_input_args(i: &InputArgs) -> Result<()> {
    if let Some(dt) = i.dt {
        positive("--dt", dt)?;
    }
    positive("--full-scale", i.full_scale)?;
    Ok(())
}

/// The grid the options ask for, checked against this machine's memory before anything is read.
pub(super) fn check_bank_args(b: &BankArgs, backend: Backend) -> Result<GridSpec> {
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
pub(super) fn check_channel(rec: &Recording, samples: &[Sample], w: WRef) -> Result<()> {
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
pub(super) fn read_options(i: &InputArgs) -> ReadOptions {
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
        used = match super::offset::from_truth(&rec) {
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
pub(super) fn identify_samples(
    rec: &Recording,
    samples: &[Sample],
    spec: &GridSpec,
    b: &BankArgs,
    c: &Common,
    axes: usize,
) -> Result<Identification> {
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
pub(super) fn plan_out(o: &crate::cli::OutputArgs, force: bool, files: &[&str]) -> Result<Option<OutDir>> {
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
pub(super) fn write_exports(
    o: &crate::cli::OutputArgs,
    out: Option<&OutDir>,
    noise: &crate::io::export::ExportNoise,
) -> Result<(Vec<String>, bool)> {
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

pub(super) const RGB_PURPLE: plotters::style::RGBColor = plotters::style::RGBColor(148, 103, 189);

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
