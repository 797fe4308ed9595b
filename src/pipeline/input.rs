//! What the commands share: the record's input (a file or arrays) and its checks, loading with the bias
//! channel, output planning, the exports and the noise report's files.
//! Every failure is a [`crate::Error`]; `main` alone turns it into the exit status.
use crate::io::out::OutDir;
use crate::io::{read_recording, ReadOptions};
use crate::options::{BiasBankOptions, CommonOptions, GyroOffset, InputOptions};
use crate::pipeline::error::{usage, PipelineError};
use crate::pipeline::identify::bank::{auto_grid, run_bank, GridSpec, Identification, RunOptions, AUTO_SHAPE};
use crate::pipeline::identify::noise_report as nr;
use crate::pipeline::identify::wref::{bias_channel, WRef};
use crate::pipeline::report;
use crate::Result;
use mmae_core::bank::{grid, memory, Backend, BankConfig, Grid, Sample};
use mmae_core::model::{Recording, AXIS_NAMES};

/// Where a command's record comes from: its file argument, read as the CLI reads it, or a record already
/// in memory (the Python package's arrays, read through the same checks: [`crate::io::csv_in::read_arrays`]).
pub enum Input {
    File,
    Record(Box<Recording>),
}

/// The fewest usable samples an identification runs on.
pub const MIN_SAMPLES: usize = 10;

/// Progress unless --quiet: a bar on a terminal, plain lines otherwise ([`crate::progress`]).
pub(crate) fn progress(c: &CommonOptions) -> bool {
    !c.quiet
}

pub(crate) fn positive(option: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(usage(option, format!("{v} must be a positive finite number")).into())
    }
}

/// Checks the options of a file command that need no data (so a bad one fails before the file is read).
pub fn check_input_args(i: &InputOptions) -> Result<()> {
    if let Some(dt) = i.dt {
        positive("--dt", dt)?;
        crate::io::csv_in::plausible_dt(dt).map_err(|m| usage("--dt", m))?;
    }
    if let Some(hz) = i.rate_hz {
        positive("--rate-hz", hz)?;
        if i.dt.is_some() {
            return Err(usage("--rate-hz", "gives the sample interval as --dt does: give one of them").into());
        }
        crate::io::csv_in::plausible_dt(1.0 / hz).map_err(|m| usage("--rate-hz", format!("{hz} Hz: {m}")))?;
    }
    read_options(i, true)?;
    positive("--full-scale", i.full_scale)?;
    if !(i.max_gap >= 1.5) {
        return Err(usage("--max-gap", format!("{} must be at least 1.5 median intervals", i.max_gap)).into());
    }
    Ok(())
}

/// The grid the options ask for, checked against this machine's memory before anything is read.
pub(crate) fn check_bank_args(b: &BiasBankOptions, backend: Backend) -> Result<GridSpec> {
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
pub(crate) fn check_channel(rec: &Recording, samples: &[Sample], w: WRef) -> Result<()> {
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
pub(crate) fn check_usable(rec: &Recording, used: usize, w: WRef, ranges: &[(f64, f64); 3], what: &str) -> Result<()> {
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

/// `--columns T,X,Y,Z` (or `X,Y,Z`): the time column's name (if any) and the gyro columns'.
pub(crate) fn columns(i: &InputOptions) -> Result<Option<(Option<String>, [String; 3])>> {
    let Some(s) = &i.columns else { return Ok(None) };
    let v: Vec<String> = s.split(',').map(|x| x.trim().to_string()).collect();
    if v.iter().any(String::is_empty) {
        return Err(usage("--columns", format!("'{s}' has an empty name")).into());
    }
    let (t, g) = match v.as_slice() {
        [t, x, y, z] => (Some(t.clone()), [x.clone(), y.clone(), z.clone()]),
        [x, y, z] => (None, [x.clone(), y.clone(), z.clone()]),
        _ => return Err(usage("--columns", format!("'{s}': give T,X,Y,Z (time and gyro columns) or X,Y,Z")).into()),
    };
    let mut all: Vec<&String> = g.iter().chain(t.as_ref()).collect();
    all.sort();
    if all.windows(2).any(|w| w[0] == w[1]) {
        return Err(usage("--columns", format!("'{s}' names a column twice")).into());
    }
    Ok(Some((t, g)))
}

/// The reader's options from the input arguments (the given gyro offset; `auto` reads with 0), with progress
/// on a large file's read unless `quiet`; `--columns` refused here when malformed.
pub fn read_options(i: &InputOptions, quiet: bool) -> Result<ReadOptions> {
    let given = match i.gyro_offset {
        GyroOffset::Seconds(s) => s,
        GyroOffset::Auto => 0.0,
    };
    Ok(ReadOptions {
        units: i.units,
        dt: i.dt.or(i.rate_hz.map(|hz| 1.0 / hz)),
        time_unit: i.time_unit,
        gyro_offset_s: given,
        full_scale_rad_s: i.full_scale.to_radians(),
        topic: match (i.instance, &i.topic) {
            (None, t) => t.clone(),
            (Some(_), Some(t)) if t.contains('.') => {
                return Err(usage("--instance", format!("--topic {t} names its instance already")).into());
            }
            (Some(0), t) => Some(t.clone().unwrap_or_else(|| "sensor_gyro".into())),
            (Some(n), t) => Some(format!("{}.{n}", t.as_deref().unwrap_or("sensor_gyro"))),
        },
        ulog_only: i.instance.map(|_| "--instance"),
        format: {
            use crate::io::logs::Format as L;
            use crate::options::InputFormat as F;
            match i.format {
                F::Auto => None,
                F::Csv => Some(None),
                F::Ros1 => Some(Some(L::Ros1)),
                F::Mcap => Some(Some(L::Mcap)),
                F::Sqlite => Some(Some(L::Sqlite)),
                F::Ulog => Some(Some(L::Ulog)),
            }
        },
        time_source: i.time_source,
        attitude_topic: None,
        max_gap_factor: i.max_gap,
        columns: columns(i)?,
        progress: !quiet,
    })
}

/// Reads the input, places the truth on the gyro's clock (`--gyro-offset`), and builds the bias channel: the
/// reference `--w-ref`, else the record's default; a record with neither truth nor a `moving` column whose
/// readings show motion gets its rest phases found from the readings ([`crate::pipeline::identify::rest`]), returned beside it;
/// `quiet`: no progress while the file is read.
pub(crate) fn load(
    i: &InputOptions,
    input: Input,
    quiet: bool,
) -> Result<(Recording, WRef, Vec<Sample>, Option<crate::pipeline::identify::rest::RestPhases>)> {
    let opt = read_options(i, quiet)?;
    let path = i.file.display().to_string();
    let mut rec = match input {
        Input::File => read_recording(&path, &opt)?,
        Input::Record(r) => *r,
    };
    if i.gyro_offset == GyroOffset::Auto {
        match crate::pipeline::attitude::offset::from_truth(&rec) {
            None => {}
            Some(e) if e.correlation >= crate::pipeline::attitude::offset::MIN_CORRELATION && e.offset_s.abs() < crate::pipeline::attitude::offset::MAX_OFFSET_S => {
                rec.shift_truth(e.offset_s);
                // shown with --quiet as the warnings are; kept out of stderr where the caller keeps them
                if crate::run::prints_warnings() {
                    eprintln!(
                    "gyro offset: {:.2} ms behind the truth (estimated from the truth's rate, correlation {:.4}; --gyro-offset SECONDS sets it)",
                    e.offset_s * 1e3,
                    e.correlation
                    );
                }
            }
            Some(_) if !crate::run::prints_warnings() => {}
            Some(e) => eprintln!(
                "warning: gyro offset not estimated (correlation {:.3} of the gyro with the truth's rate at {:.1} ms: too little motion); using 0",
                e.correlation,
                e.offset_s * 1e3
            ),
        }
    }
    let mut w = i.w_ref.unwrap_or_else(|| WRef::default_for(&rec));
    let mut rest = None;
    if i.w_ref.is_none() && w == WRef::Zero {
        match crate::pipeline::identify::rest::detect(&rec).map_err(|m| PipelineError::Data { file: rec.source.clone(), message: m })? {
            crate::pipeline::identify::rest::Found::Static => {}
            crate::pipeline::identify::rest::Found::Phases(p) => {
                if crate::run::prints_warnings() {
                    eprintln!("rest phases: {} (--w-ref zero takes the whole record as static)", p.words());
                }
                rec.moving = Some(p.moving.clone());
                w = WRef::Rest;
                rest = Some(p);
            }
        }
    }
    let samples = bias_channel(&rec, w)?;
    check_channel(&rec, &samples, w)?;
    Ok((rec, w, samples, rest))
}

/// Identifies (Q, R) from `samples` with a bank of measurement dimension `axes` (3 pooled; 1 for one
/// axis' [`crate::pipeline::identify::bank::axis_samples`]).
pub(crate) fn identify_samples(
    rec: &Recording,
    samples: &[Sample],
    spec: &GridSpec,
    b: &BiasBankOptions,
    c: &CommonOptions,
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
/// The `--export` formats, each once in the order first given (`kalibr,kalibr` is `kalibr`).
pub(crate) fn export_formats(o: &crate::options::OutputOptions) -> Vec<crate::io::export::Format> {
    let mut v = Vec::new();
    for f in &o.export {
        if !v.contains(f) {
            v.push(*f);
        }
    }
    v
}

pub(crate) fn plan_out(o: &crate::options::OutputOptions, force: bool, files: &[&str]) -> Result<Option<OutDir>> {
    let formats = export_formats(o);
    let mut all = vec!["summary.json", crate::pipeline::report::html::REPORT];
    all.extend_from_slice(files);
    all.extend(formats.iter().map(|f| f.file_name()));
    if o.out.is_none() && formats.len() > 1 {
        return Err(
            usage("--export", "more than one format needs --out (one file per format); without it a single format goes to stdout").into()
        );
    }
    if o.out.is_none() && formats.len() == 1 && o.json {
        return Err(usage("--export", "a format on stdout and --json on stdout exclude each other: give --out").into());
    }
    Ok(o.out.as_ref().map(|p| OutDir::plan(p, force, &all)).transpose()?)
}

/// The sensor's noise to export: each axis' E\[Q\], E\[R\] (a per-axis bank's, or the pooled one thrice),
/// less the values the tool flags ([`crate::pipeline::identify::warnings::export_withheld`]; `reports`: the
/// noise report's axes, for the model's fit and the Allan deviation's slopes).
pub(crate) fn sensor_export(
    ids: [&Identification; 3],
    reports: &[nr::AxisReport],
    dt: f64,
    rec: &Recording,
) -> crate::io::export::ExportNoise {
    let qr = |i: &Identification| (i.moments.q_mean, i.moments.r_mean);
    let mut e = crate::io::export::ExportNoise::from_banks(dt, ids.map(qr), None, &rec.source);
    for (ax, id) in ids.iter().enumerate() {
        for (term, why) in crate::pipeline::identify::warnings::export_withheld(id, reports.get(ax), dt).into_iter().enumerate() {
            if let Some(why) = why {
                e.withhold(ax, term, why);
            }
        }
    }
    e.topic = rec.topic.clone();
    e
}

/// The export of `mmae allan`: each axis' IEEE 952 N and K read off its Allan deviation, none where the
/// curve shows no such slope.
pub(crate) fn allan_export(noise: &[nr::AxisReport], dt: f64, rec: &Recording) -> crate::io::export::ExportNoise {
    let axes = [0, 1, 2].map(|k| (noise[k].coef.n.map(|c| c.value), noise[k].coef.k.map(|c| c.value)));
    crate::io::export::ExportNoise {
        dt,
        axes,
        estimate: "the Allan deviation's IEEE 952 coefficients (N: the -1/2 slope line at tau = 1 s; K: the +1/2 slope line at tau = 3 s), each only where the curve shows its slope".into(),
        effective: None,
        source: rec.source.clone(),
        withheld: Default::default(),
        topic: rec.topic.clone(),
        gyro_matrix: None,
    }
}

/// Writes the exports: files into `out`, or the single format on stdout (then `true`: the table is not
/// printed, so the output can be redirected into the tool's file).
pub(crate) fn write_exports(
    o: &crate::options::OutputOptions,
    out: Option<&OutDir>,
    noise: &crate::io::export::ExportNoise,
) -> Result<(Vec<String>, bool)> {
    match (out, export_formats(o).as_slice()) {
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

/// One identification per axis, each with its own bank ([`crate::pipeline::identify::bank::axis_samples`], measurement
/// dimension 1).
pub(crate) fn per_axis_ids(
    rec: &Recording,
    samples: &[Sample],
    spec: &GridSpec,
    b: &BiasBankOptions,
    c: &CommonOptions,
) -> Result<Vec<Identification>> {
    (0..3)
        .map(|ax| {
            let _scope = crate::progress::Scope::enter(&format!("axis {}", AXIS_NAMES[ax]));
            identify_samples(rec, &crate::pipeline::identify::bank::axis_samples(samples, ax), spec, b, c, 1)
        })
        .collect()
}

/// The files of the noise report.
pub const NOISE_REPORT_FILES: &[&str] = &["allan.png", "allan.csv"];

/// The figure of the rest phases found from the readings ([`crate::pipeline::identify::rest`]), written where there are any.
pub const REST_FIGURE: &str = "rest_phases.png";

/// rest_phases.png: the record's rates [deg/s] with the rest phases found shaded.
pub(crate) fn write_rest_figure(o: &OutDir, rec: &Recording, rest: &crate::pipeline::identify::rest::RestPhases) -> Result<String> {
    let name = crate::pipeline::report::figure_name(&rec.source);
    let deg: [Vec<f64>; 3] = std::array::from_fn(|ax| rec.gyro.iter().map(|g| g[ax].to_degrees()).collect());
    let title = format!(
        "Rest phases found: {:.1} s of {:.1} s in {} phase(s): {}",
        rest.rest_s,
        rest.record_s,
        rest.intervals_s.len(),
        crate::io::error::cap(&name, 40)
    );
    crate::pipeline::report::figure(o, REST_FIGURE, |p| {
        crate::plot::rest_phases(p, &title, &rec.t, [&deg[0], &deg[1], &deg[2]], "deg/s", &rest.intervals_s)
    })
}

/// allan.png and allan.csv (one row per axis and averaging time).
pub(crate) fn write_noise_report(o: &OutDir, noise: &[nr::AxisReport], source: &str) -> Result<Vec<String>> {
    let name = crate::pipeline::report::figure_name(source);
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

pub(crate) const RGB_PURPLE: plotters::style::RGBColor = plotters::style::RGBColor(148, 103, 189);
