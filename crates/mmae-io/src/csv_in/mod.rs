//! Reading gyro records from CSV (plain or .gz).
//!
//! Columns (header required, any order, extra columns ignored):
//! * `t_s` — time \[s\], strictly increasing (or pass `dt` in [`ReadOptions`] for files without it);
//! * gyro: `gx_rad_s,gy_rad_s,gz_rad_s` [rad/s], or `gx_deg_s,..` [deg/s], or `gx,gy,gz` in
//!   [`ReadOptions::units`];
//! * optional truth attitude `qw,qx,qy,qz`: Hamilton, scalar first, q_ref<-body (BROAD's convention);
//!   NaN allowed only on rows whose `truth_ok` is 0;
//! * optional `truth_ok` (0/1) and `moving` (0/1, BROAD's motion mask);
//! * optional measured attitude `mq_w,mq_x,mq_y,mq_z` (a real star tracker or motion-capture log, same
//!   convention as the truth) on the rows that have a reading: the other rows hold NaN, or `mq_ok` = 0.
use super::error::{cap, InputError};
use mmae_core::attitude::quat;
use mmae_core::model::simulate::StarReading;
use mmae_core::model::Recording;
use std::borrow::Cow;
use std::io::{BufRead, BufReader, Read};

mod checks;
mod header;
use checks::{Checks, Columns, Names, Quad, Reading};
pub use header::split_fields;
use header::{check_header_text, skipped, FieldError, Layout};

/// Units of unsuffixed gyro columns `gx,gy,gz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RateUnits {
    /// rad/s (`--units rad`).
    #[default]
    RadPerS,
    /// deg/s (`--units deg`).
    DegPerS,
}

impl RateUnits {
    /// rad/s per unit.
    pub fn to_rad_per_s(self) -> f64 {
        match self {
            RateUnits::RadPerS => 1.0,
            RateUnits::DegPerS => std::f64::consts::PI / 180.0,
        }
    }
}

/// Unit of the `t_s` column (the name says seconds, but loggers often write milliseconds or nanoseconds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TimeUnit {
    /// Seconds.
    #[default]
    S,
    /// Milliseconds.
    Ms,
    /// Microseconds.
    Us,
    /// Nanoseconds.
    Ns,
}

impl TimeUnit {
    /// The name `--time-unit` reads.
    pub fn name(self) -> &'static str {
        match self {
            TimeUnit::S => "s",
            TimeUnit::Ms => "ms",
            TimeUnit::Us => "us",
            TimeUnit::Ns => "ns",
        }
    }

    /// Seconds per unit.
    pub fn seconds(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
            TimeUnit::Ns => 1e-9,
        }
    }
}

/// The default full scale of a gyro reading: 2000 deg/s, the largest range of common MEMS gyros
/// (ADIS16405: 300 deg/s; BMI088, ICM-42688: 2000 deg/s). A reading beyond it is a corrupt value.
pub const DEFAULT_FULL_SCALE_DEG_S: f64 = 2000.0;

/// The longest plausible sample interval of a MEMS-gyro record \[s\]: a file whose median interval is
/// longer almost certainly has its times in milliseconds or finer.
pub const MAX_PLAUSIBLE_DT_S: f64 = 1.0;

/// The shortest plausible sample interval \[s\]: 100 kHz, above any MEMS gyro's output rate (the fastest
/// parts output 32 kHz). Shorter medians are times in a coarser unit than the one read (seconds read as
/// microseconds, say).
pub const MIN_PLAUSIBLE_DT_S: f64 = 1e-5;

/// Whether `dt` \[s\] is a plausible MEMS-gyro sample interval ([`MIN_PLAUSIBLE_DT_S`] to
/// [`MAX_PLAUSIBLE_DT_S`]); the error says which bound it passes.
pub fn plausible_dt(dt: f64) -> Result<(), String> {
    if dt > MAX_PLAUSIBLE_DT_S {
        Err(format!("a sample interval of {dt:e} s is implausible for a MEMS gyro (over {MAX_PLAUSIBLE_DT_S:e} s, under 1 Hz)"))
    } else if dt < MIN_PLAUSIBLE_DT_S {
        Err(format!("a sample interval of {dt:e} s is implausible for a MEMS gyro (under {MIN_PLAUSIBLE_DT_S:e} s, over 100 kHz)"))
    } else {
        Ok(())
    }
}

/// A given sample interval and the file's median interval must agree to this relative tolerance.
pub const DT_AGREEMENT: f64 = 0.01;

/// The longest interval, in median intervals, the reader accepts by default (`--max-gap`): a longer one is
/// a gap, an error naming it.
pub const DEFAULT_MAX_GAP: f64 = 2.5;

/// How to read a recording ([`read_recording`]): units, the sample interval, the gap and range checks,
/// the topics of a log; `Default` is a CSV in rad/s and seconds with the default checks.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Units of unsuffixed gyro columns (`--units`).
    pub units: RateUnits,
    /// Sample interval \[s\]: for files without a `t_s` column; with one, checked against its median interval.
    pub dt: Option<f64>,
    /// Unit of the `t_s` column.
    pub time_unit: TimeUnit,
    /// Gyro time offset \[s\]: the gyro lags the truth by this much (BROAD: about +0.005). Applied to the truth
    /// (see [`Recording::shift_truth`]).
    pub gyro_offset_s: f64,
    /// An interval longer than this many median intervals is a gap, reported as an error.
    pub max_gap_factor: f64,
    /// Largest plausible |reading| [rad/s]; a larger value is an error naming its line and field.
    pub full_scale_rad_s: f64,
    /// The gyro topic of a bag or flight log ([`crate::logs`]; by default its only gyro topic).
    pub topic: Option<String>,
    /// The format to read the input as (`--format`): `None` finds it from the content ([`crate::logs::Format::of`]),
    /// `Some(None)` reads it as CSV, `Some(Some(f))` as the log format `f`.
    pub format: Option<Option<crate::logs::Format>>,
    /// Which time a bag's message is read at (`--time-source`): its header stamp or the record time.
    pub time_source: crate::logs::TimeSource,
    /// The option that set `topic` where it applies to a ULog only (`--instance`): refused for other inputs.
    pub ulog_only: Option<&'static str>,
    /// The attitude topic of a bag (`--attitude-topic`): its orientations become the record's measured
    /// attitude ([`Recording::meas`]), placed at their stamps on the gyro's clock.
    pub attitude_topic: Option<String>,
    /// The names of the time and x, y, z gyro columns (`--columns`), for a header the reader does not know;
    /// `None` for the time: no time column (then [`ReadOptions::dt`]). Units: `units` and `time_unit`.
    pub columns: Option<(Option<String>, [String; 3])>,
    /// Progress while a large file is read (a bar on a terminal, plain lines otherwise;
    /// [`crate::progress::Counted`]); off by default, on in the commands unless `--quiet`.
    pub progress: bool,
}

impl ReadOptions {
    /// The options typed rows are checked with: they are in seconds and rad/s already (the caller's units
    /// applied), and the log options have done their work; the checks (`dt`, gaps, full scale, the gyro
    /// offset) stay the caller's.
    fn for_typed_rows(&self) -> ReadOptions {
        ReadOptions {
            units: RateUnits::RadPerS,
            time_unit: TimeUnit::S,
            topic: None,
            format: None,
            time_source: crate::logs::TimeSource::Header,
            ulog_only: None,
            attitude_topic: None,
            ..self.clone()
        }
    }
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            units: RateUnits::RadPerS,
            dt: None,
            time_unit: TimeUnit::S,
            gyro_offset_s: 0.0,
            max_gap_factor: DEFAULT_MAX_GAP,
            full_scale_rad_s: DEFAULT_FULL_SCALE_DEG_S.to_radians(),
            topic: None,
            format: None,
            time_source: crate::logs::TimeSource::Header,
            ulog_only: None,
            attitude_topic: None,
            columns: None,
            progress: false,
        }
    }
}

fn open(path: &str, progress: bool) -> Result<Box<dyn BufRead>, InputError> {
    let f = crate::progress::Counted::file(std::path::Path::new(path), progress)
        .map_err(|e| InputError::new(path, 0, None, format!("cannot open: {e}")))?;
    let r: Box<dyn Read> = if path.ends_with(".gz") { Box::new(flate2::read::MultiGzDecoder::new(f)) } else { Box::new(f) };
    Ok(Box::new(BufReader::with_capacity(1 << 20, r)))
}

/// Reads a record from `path`: a CSV, or a bag or flight log ([`crate::logs`], found by its first
/// bytes), whose gyro topic is read as the same CSV would be.
pub fn read_recording(path: &str, opt: &ReadOptions) -> Result<Recording, InputError> {
    match log_format(path, opt)? {
        Some((format, file)) => read_log(format, &file, path, opt),
        None => read_from(open(path, opt.progress)?, path, opt),
    }
}

/// An attitude topic's readings on the gyro's clock `t` [s from the gyro's first stamp `t0_ns`]: each at its
/// stamp, between two gyro samples where it falls there ([`StarReading::at_time`]); readings outside the
/// gyro's span are counted and left out. A quaternion whose norm is not 1 ([`quat::UNIT_TOL`]) or a stamp
/// that does not increase is an error naming the message (1-based).
fn place_attitude(t: &[f64], t0_ns: i128, a: &crate::logs::AttitudeReadings) -> Result<(Vec<StarReading>, usize), (usize, String)> {
    let mut out = Vec::with_capacity(a.readings.len());
    let mut outside = 0;
    for (k, (ns, v)) in a.readings.iter().enumerate() {
        if k > 0 && *ns <= a.readings[k - 1].0 {
            return Err((k + 1, format!("{} {ns} ns does not increase (the message before: {} ns)", a.stamp, a.readings[k - 1].0)));
        }
        let q = quat::from_scalar_first(v[0], v[1], v[2], v[3])
            .map_err(|n| (k + 1, format!("quaternion norm {n:.6} is not 1 (tolerance {})", quat::UNIT_TOL)))?;
        match StarReading::at_time(t, (ns - t0_ns) as f64 / 1e9, q) {
            Some(s) => out.push(s),
            None => outside += 1,
        }
    }
    Ok((out, outside))
}

/// A record in memory (the Python package): the gyro and what a CSV's columns would add to it.
#[derive(Debug, Clone, Copy)]
pub struct Arrays<'a> {
    /// Times in the options' `time_unit`, or `None` for the options' `dt` from 0.
    pub t: Option<&'a [f64]>,
    /// Rates in the options' `units`.
    pub gyro: &'a [[f64; 3]],
    /// Truth attitude q_ref<-body per reading (w, x, y, z), a non-finite row where there is none: the
    /// `qw,qx,qy,qz` columns (`truth_ok` 0 on those rows).
    pub truth: Option<&'a [[f64; 4]]>,
    /// Measured attitude (a star tracker, motion capture) per reading (w, x, y, z), NaN rows where there is
    /// none: the `mq_w,mq_x,mq_y,mq_z` columns.
    pub measured: Option<&'a [[f64; 4]]>,
}

/// A record from arrays in memory (the Python package): times (or, without them, `opt.dt`'s sample
/// interval from 0) in `opt.time_unit`, rates in `opt.units`, and the truth and measured attitude where
/// given, as typed rows through the CSV reader's checks (every check a file of those rows meets, the same
/// messages, `name` in place of the file's name and the row's index from 0 in place of its line).
pub fn read_arrays(a: &Arrays, name: &str, opt: &ReadOptions) -> Result<Recording, InputError> {
    let n = a.gyro.len();
    for (what, len) in [("t", a.t.map(<[f64]>::len)), ("truth", a.truth.map(<[_]>::len)), ("measured", a.measured.map(<[_]>::len))] {
        if let Some(len) = len.filter(|&l| l != n) {
            return Err(InputError::new(name, 0, Some(what), format!("{len} rows for {n} gyro readings")));
        }
    }
    let (scale, ts) = (opt.units.to_rad_per_s(), opt.time_unit.seconds());
    let times: Box<dyn Iterator<Item = f64> + '_> = match (a.t, opt.dt) {
        (Some(t), _) => Box::new(t.iter().map(move |v| v * ts)),
        (None, Some(dt)) => Box::new((0..n).map(move |k| k as f64 * dt)),
        (None, None) => return Err(InputError::new(name, 0, Some("dt"), "give the times t or the sample interval dt")),
    };
    let rows = times.enumerate().map(move |(k, t)| Reading {
        t,
        gyro: a.gyro[k].map(|v| v * scale),
        // a truth row with a non-finite value is a row without truth (as `truth_ok` = 0)
        truth: a.truth.map(|q| Quad { v: q[k], ok: Some(q[k].iter().all(|v| v.is_finite())) }),
        moving: None,
        meas: a.measured.map(|q| Quad { v: q[k], ok: None }),
    });
    let columns = Columns { time: true, truth: a.truth.is_some(), moving: false, meas: a.measured.is_some() };
    read_typed(rows, name, &opt.for_typed_rows(), columns).map_err(|e| {
        // row k's line is k + 2
        match e.line {
            0 | 1 => e,
            l => InputError::new(name, 0, e.field.as_deref(), format!("row {}: {}", l - 2, e.message)),
        }
    })
}

/// Typed rows through the checks ([`Checks`]), row k numbered as line k + 2 (as a CSV of these rows under
/// one header line would number it), the gyro readings kept.
fn read_typed(rows: impl Iterator<Item = Reading>, name: &str, opt: &ReadOptions, columns: Columns) -> Result<Recording, InputError> {
    let names = Names::canonical();
    let mut checks = Checks::new(name);
    let stop = crate::run::stop();
    for (k, r) in rows.enumerate() {
        let line = k + 2;
        if k % STOP_EVERY_LINES == 0 && k > 0 && stop.is_requested() {
            return Err(InputError::new(name, line, None, "stopped on request while reading"));
        }
        let g = checks
            .accept(&r, &names, opt, |a| format!("{:e}", r.gyro[a]), line)
            .map_err(|(field, m)| InputError::new(name, line, field.as_deref(), m))?;
        checks.keep_gyro(g);
    }
    checks.finish(columns, opt).map_err(|(line, field, m)| InputError::new(name, line, field, m))
}

/// The log format of `path` and the file to read ([`crate::logs::Format::of`]), or `None` for a CSV,
/// where `--topic` is refused.
fn log_format(path: &str, opt: &ReadOptions) -> Result<Option<(crate::logs::Format, std::path::PathBuf)>, InputError> {
    let p = std::path::Path::new(path);
    let found = match opt.format {
        None => crate::logs::Format::of(p),
        Some(None) => Ok(None),
        Some(Some(f)) => f.file_in(p).map(|file| Some((f, file))),
    }
    .map_err(|m| InputError::new(path, 0, None, m))?;
    if found.is_none() && p.is_dir() {
        return Err(InputError::new(path, 0, None, "a folder, and --format csv reads a file: give the CSV file's path"));
    }
    if let Some((f, _)) = &found {
        // a log's messages carry their own fields, units and stamps: the CSV's column options do not apply
        let csv_only = [
            (opt.columns.is_some(), "--columns"),
            (opt.units != RateUnits::default(), "--units"),
            (opt.time_unit != TimeUnit::default(), "--time-unit"),
        ];
        if let Some((_, option)) = csv_only.iter().find(|(given, _)| *given) {
            return Err(InputError::new(
                path,
                0,
                Some(option),
                format!("applies to CSV files; this is a {}, whose gyro fields, units (rad/s) and stamps its messages define", f.name()),
            ));
        }
    }
    if found.is_none() && opt.topic.is_some() {
        return Err(InputError::new(path, 0, Some("--topic"), "applies to bags and flight logs; this file is read as CSV"));
    }
    if let Some(option) = opt.ulog_only.filter(|_| found.as_ref().is_none_or(|(f, _)| *f != crate::logs::Format::Ulog)) {
        return Err(InputError::new(path, 0, Some(option), "applies to a PX4 ULog's topic instances; this file is not a ULog"));
    }
    if found.is_none() && opt.time_source == crate::logs::TimeSource::Receive {
        return Err(InputError::new(
            path,
            0,
            Some("--time-source"),
            "applies to bags; this file is read as CSV, whose times are its t_s column",
        ));
    }
    if found.is_none() && opt.attitude_topic.is_some() {
        return Err(InputError::new(
            path,
            0,
            Some("--attitude-topic"),
            "applies to bags; this file is read as CSV, whose measured attitude is its mq_w,mq_x,mq_y,mq_z columns",
        ));
    }
    Ok(found)
}

/// A log's gyro topic through the CSV reader's checks as typed rows ([`crate::logs::on_clock`]), its
/// errors naming the message and the message's field instead of a line and a column.
fn read_log(format: crate::logs::Format, file: &std::path::Path, path: &str, opt: &ReadOptions) -> Result<Recording, InputError> {
    let named = |record: Option<usize>, m: String| match record {
        Some(k) => InputError::new(path, 0, None, format!("{} message {k}: {m}", format.name())),
        None => InputError::new(path, 0, None, format!("{}: {m}", format.name())),
    };
    if opt.attitude_topic.is_some() && format == crate::logs::Format::Ulog {
        // refused before the gyro is read
        return Err(named(None, crate::logs::ULOG_HAS_NO_ATTITUDE.to_string()));
    }
    let mut r =
        crate::logs::read(format, file, opt.topic.as_deref(), opt.time_source, opt.progress).map_err(|e| named(e.record, e.message))?;
    let t0 = r.readings.first().map_or(0, |x| x.t_ns);
    let n = r.readings.len();
    let checking = crate::progress::Progress::new(
        n as u64,
        &format!("checking {n} readings"),
        opt.progress && n >= crate::progress::ROWS_PROGRESS_MIN,
    );
    let rows = crate::logs::on_clock(std::mem::take(&mut r.readings), &checking).map(|(t, gyro)| Reading {
        t,
        gyro,
        truth: None,
        moving: None,
        meas: None,
    });
    let columns = Columns { time: true, truth: false, moving: false, meas: false };
    let mut rec = read_typed(rows, &r.source, &opt.for_typed_rows(), columns).map_err(|e| {
        // row k (line k + 2) is the topic's message k + 1; its columns are the message's fields
        let field = e.field.as_deref().map(|f| match f {
            "t_s" => r.fields[0],
            "gx_rad_s" => r.fields[1],
            "gy_rad_s" => r.fields[2],
            "gz_rad_s" => r.fields[3],
            _ => "",
        });
        let at = if e.line >= 2 { format!("message {} of the topic", e.line - 1) } else { "the topic".to_string() };
        InputError::new(&r.source, 0, field.filter(|f| !f.is_empty()), format!("{at}: {}", e.message))
    })?;
    checking.finish_at(n as u64);
    rec.source = r.source;
    rec.topic = Some(r.topic);
    if let Some(topic) = &opt.attitude_topic {
        let a = crate::logs::read_attitude(format, file, topic, opt.time_source, opt.progress).map_err(|e| named(e.record, e.message))?;
        let (meas, outside) = place_attitude(&rec.t, t0, &a)
            .map_err(|(k, m)| InputError::new(&rec.source, 0, Some("orientation"), format!("{}, message {k}: {m}", a.source)))?;
        rec.source = format!("{}; attitude from {}, {} readings", rec.source, a.source, meas.len());
        if outside > 0 {
            rec.source += &format!(" ({outside} outside the gyro's time span left out)");
        }
        rec.meas = Some(meas);
    }
    Ok(rec)
}

/// Reads a record from `path`, handing each gyro reading [rad/s] to `gyro` as it is read instead of keeping
/// it: the returned record's `gyro` is empty (every other column and check as [`read_recording`]). For
/// long records whose consumer keeps only a running reduction (the Allan deviation's cumulative sums).
pub fn read_recording_streamed(path: &str, opt: &ReadOptions, gyro: &mut dyn FnMut([f64; 3])) -> Result<Recording, InputError> {
    match log_format(path, opt)? {
        Some((format, file)) => {
            // a log's readings are held once as they are decoded; handed on from there
            let mut rec = read_log(format, &file, path, opt)?;
            rec.gyro.drain(..).for_each(gyro);
            Ok(rec)
        }
        None => read_from_into(open(path, opt.progress)?, path, opt, Some(gyro)),
    }
}

/// Reads a record from any reader; `name` is used in error messages.
pub fn read_from(reader: Box<dyn BufRead + '_>, name: &str, opt: &ReadOptions) -> Result<Recording, InputError> {
    read_from_into(reader, name, opt, None)
}

fn read_from_into(
    reader: Box<dyn BufRead + '_>,
    name: &str,
    opt: &ReadOptions,
    mut gyro_sink: Option<&mut dyn FnMut([f64; 3])>,
) -> Result<Recording, InputError> {
    let err = |line: usize, field: Option<&str>, m: String| InputError::new(name, line, field, m);
    let mut lines = reader.lines().enumerate();
    let (header_line, header) = loop {
        match lines.next() {
            // EuRoC / ASL (and Kalibr's imu0.csv) put the header in a comment: "#timestamp [ns],w_RS_S_x [rad s^-1],..."
            Some((i, Ok(h))) if h.trim_start_matches('\u{feff}').starts_with("#timestamp") && h.contains(',') => break (i + 1, h),
            Some((_, Ok(h))) if skipped(&h) => continue,
            Some((i, Ok(h))) => break (i + 1, h),
            Some((i, Err(e))) if e.kind() == std::io::ErrorKind::InvalidData => return Err(err(
                i + 1,
                None,
                "the file is not text (not UTF-8: an image, an archive, UTF-16?); mmae reads comma-separated text, .gz compressed or not"
                    .into(),
            )),
            Some((i, Err(e))) => return Err(err(i + 1, None, format!("cannot read: {e}"))),
            None => return Err(err(0, None, "file is empty (no header line)".into())),
        }
    };
    check_header_text(&header).map_err(|m| err(header_line, None, m))?;
    let cols: Vec<String> = split_fields(header.trim_start_matches('\u{feff}'))
        .map_err(|m| err(header_line, None, m))?
        .into_iter()
        .map(Cow::into_owned)
        .collect();
    let layout = Layout::of(&cols, opt).map_err(|(field, m)| err(header_line, field.as_deref(), m))?;
    let names = Names {
        time: layout.time.map_or("t_s".to_string(), |c| cols[c].clone()),
        gyro: layout.gyro.map(|c| cols[c].clone()),
        truth: layout.truth.map_or_else(|| Names::canonical().truth, |q| q.map(|c| cols[c].clone())),
        meas: layout.meas.map_or_else(|| Names::canonical().meas, |q| q.map(|c| cols[c].clone())),
    };
    let columns = Columns {
        time: layout.time.is_some(),
        truth: layout.truth.is_some(),
        moving: layout.moving.is_some(),
        meas: layout.meas.is_some(),
    };
    let mut checks = Checks::new(name);
    // a long read ends at the run's stop (Ctrl-C in Python, where the read runs before the work)
    let stop = crate::run::stop();
    for (li, line) in lines {
        let lineno = li + 1;
        if lineno % STOP_EVERY_LINES == 0 && stop.is_requested() {
            return Err(err(lineno, None, "stopped on request while reading".into()));
        }
        let line = line.map_err(|e| err(lineno, None, format!("cannot read: {e}")))?;
        if skipped(&line) {
            continue;
        }
        let fields = split_fields(&line).map_err(|m| err(lineno, None, m))?;
        if fields.len() != cols.len() {
            return Err(err(lineno, None, format!("expected {} fields as in the header, found {}", cols.len(), fields.len())));
        }
        let g = parse_row(&layout, opt, &cols, &fields, checks.rows())
            .and_then(|r| checks.accept(&r, &names, opt, |a| fields[layout.gyro[a]].to_string(), lineno))
            .map_err(|(field, m)| err(lineno, field.as_deref(), m))?;
        match gyro_sink.as_mut() {
            Some(f) => f(g),
            None => checks.keep_gyro(g),
        }
    }
    checks.finish(columns, opt).map_err(|(line, field, m)| err(line, field, m))
}

/// A CSV row's fields (`row`: the rows before it) as a [`Reading`]: numbers parsed, the time and the rates
/// finite and in seconds and rad/s, the 0/1 flags read; the checks are [`Checks::accept`]'s.
fn parse_row(l: &Layout, opt: &ReadOptions, cols: &[String], fields: &[Cow<'_, str>], row: usize) -> Result<Reading, FieldError> {
    let at = |i: usize, m: String| (Some(cols[i].clone()), m);
    let num = |i: usize| -> Result<f64, FieldError> {
        fields[i].parse::<f64>().map_err(|_| at(i, format!("'{}' is not a number", cap(&fields[i], 80))))
    };
    let finite = |i: usize| -> Result<f64, FieldError> {
        let v = num(i)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(at(i, format!("value {v} is not finite")))
        }
    };
    let flag = |c: Option<usize>| -> Result<Option<bool>, FieldError> {
        match c {
            None => Ok(None),
            Some(i) => match fields[i].as_ref() {
                "0" => Ok(Some(false)),
                "1" => Ok(Some(true)),
                v => Err(at(i, format!("'{}' is not 0 or 1", cap(v, 80)))),
            },
        }
    };
    let t = match l.time {
        Some(c) => finite(c)? * l.time_scale,
        None => row as f64 * opt.dt.unwrap_or(1.0),
    };
    let mut gyro = [0.0; 3];
    for a in 0..3 {
        gyro[a] = finite(l.gyro[a])? * l.scale[a];
    }
    let truth_ok = flag(l.truth_ok)?;
    let moving = flag(l.moving)?;
    let quad = |c: [usize; 4]| -> Result<[f64; 4], FieldError> { Ok([num(c[0])?, num(c[1])?, num(c[2])?, num(c[3])?]) };
    let truth = match l.truth {
        Some(c) => Some(Quad { v: quad(c)?, ok: truth_ok }),
        None => None,
    };
    let meas = match l.meas {
        Some(c) => Some(Quad { v: quad(c)?, ok: flag(l.meas_ok)? }),
        None => None,
    };
    Ok(Reading { t, gyro, truth, moving, meas })
}

/// Lines between two looks at the run's stop token while a file is read (2^16: about 10 ms of reading).
const STOP_EVERY_LINES: usize = 1 << 16;

#[cfg(test)]
mod tests;
