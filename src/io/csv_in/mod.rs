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

mod header;
pub use header::split_fields;
use header::{check_header_text, skipped, FieldError, Layout};

/// Units of unsuffixed gyro columns `gx,gy,gz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum RateUnits {
    #[default]
    #[value(name = "rad/s", alias = "rad_s")]
    RadPerS,
    #[value(name = "deg/s", alias = "deg_s")]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum TimeUnit {
    #[default]
    S,
    Ms,
    Us,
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

#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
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
    /// The gyro topic of a bag or flight log ([`crate::io::logs`]; by default its only gyro topic).
    pub topic: Option<String>,
    /// The format to read the input as (`--format`): `None` finds it from the content ([`crate::io::logs::Format::of`]),
    /// `Some(None)` reads it as CSV, `Some(Some(f))` as the log format `f`.
    pub format: Option<Option<crate::io::logs::Format>>,
    /// Which time a bag's message is read at (`--time-source`): its header stamp or the record time.
    pub time_source: crate::io::logs::TimeSource,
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
    /// The options the CSV reader reads [`RowsText`] with: its text is in seconds and rad/s already (the
    /// caller's units applied), and it is CSV (the log options have done their work); the checks (`dt`,
    /// gaps, full scale, the gyro offset) stay the caller's.
    fn for_rows_text(&self) -> ReadOptions {
        ReadOptions {
            units: RateUnits::RadPerS,
            time_unit: TimeUnit::S,
            topic: None,
            format: None,
            time_source: crate::io::logs::TimeSource::Header,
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
            time_source: crate::io::logs::TimeSource::Header,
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

/// Reads a record from `path`: a CSV, or a bag or flight log ([`crate::io::logs`], found by its first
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
fn place_attitude(t: &[f64], t0_ns: i128, a: &crate::io::logs::AttitudeReadings) -> Result<(Vec<StarReading>, usize), (usize, String)> {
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

/// One row of the tool's CSV text ([`RowsText`]): its fields written after one another, comma-separated,
/// each number in the shortest form that reads back to the same f64.
pub trait Row {
    fn write(&self, line: &mut Vec<u8>) -> std::io::Result<()>;
}

/// (time \[s\], rates [rad/s]): a gyro reading, the columns `t_s,gx_rad_s,gy_rad_s,gz_rad_s`.
impl Row for (f64, [f64; 3]) {
    fn write(&self, line: &mut Vec<u8>) -> std::io::Result<()> {
        use std::io::Write;
        let (t, g) = self;
        write!(line, "{t:e},{:e},{:e},{:e}", g[0], g[1], g[2])
    }
}

/// The header of a gyro reading's row.
pub const GYRO_HEADER: &str = "t_s,gx_rad_s,gy_rad_s,gz_rad_s";

/// Rows as the tool's CSV text, made line by line as it is read (never held whole): how a log's readings
/// and a caller's arrays pass through the CSV reader's checks ([`read_arrays`],
/// [`crate::io::logs::csv_rows`]).
pub struct RowsText<I> {
    rows: I,
    line: Vec<u8>,
    at: usize,
}

impl<R: Row, I: Iterator<Item = R>> RowsText<I> {
    /// The text of `header` (the column names, comma-separated), then `rows`.
    pub fn new(header: &str, rows: I) -> Self {
        RowsText { rows, line: format!("{header}\n").into_bytes(), at: 0 }
    }
}

impl<R: Row, I: Iterator<Item = R>> Read for RowsText<I> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.at == self.line.len() {
            let Some(row) = self.rows.next() else { return Ok(0) };
            self.line.clear();
            self.at = 0;
            row.write(&mut self.line)?;
            self.line.push(b'\n');
        }
        let n = buf.len().min(self.line.len() - self.at);
        buf[..n].copy_from_slice(&self.line[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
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

/// A row of [`Arrays`]: time \[s\], rates [rad/s], and the truth and measured quaternions where given.
struct ArrayRow {
    t: f64,
    gyro: [f64; 3],
    truth: Option<[f64; 4]>,
    measured: Option<[f64; 4]>,
}

impl Row for ArrayRow {
    fn write(&self, line: &mut Vec<u8>) -> std::io::Result<()> {
        use std::io::Write;
        (self.t, self.gyro).write(line)?;
        if let Some(q) = self.truth {
            match q.iter().all(|v| v.is_finite()) {
                true => write!(line, ",{:e},{:e},{:e},{:e},1", q[0], q[1], q[2], q[3])?,
                false => write!(line, ",NaN,NaN,NaN,NaN,0")?,
            }
        }
        if let Some(q) = self.measured {
            write!(line, ",{:e},{:e},{:e},{:e}", q[0], q[1], q[2], q[3])?;
        }
        Ok(())
    }
}

/// A record from arrays in memory (the Python package): times (or, without them, `opt.dt`'s sample
/// interval from 0) in `opt.time_unit`, rates in `opt.units`, and the truth and measured attitude where
/// given, read through the CSV reader as a file of those rows would be (every check, the same messages,
/// `name` in place of the file's name and the row's index from 0 in place of its line).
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
    let mut header = GYRO_HEADER.to_string();
    if a.truth.is_some() {
        header += ",qw,qx,qy,qz,truth_ok";
    }
    if a.measured.is_some() {
        header += ",mq_w,mq_x,mq_y,mq_z";
    }
    let rows = times.enumerate().map(move |(k, t)| ArrayRow {
        t,
        gyro: a.gyro[k].map(|v| v * scale),
        truth: a.truth.map(|q| q[k]),
        measured: a.measured.map(|q| q[k]),
    });
    read_from(Box::new(BufReader::with_capacity(1 << 16, RowsText::new(&header, rows))), name, &opt.for_rows_text()).map_err(|e| {
        // the text's line L >= 2 is the arrays' row L - 2
        match e.line {
            0 | 1 => e,
            l => InputError::new(name, 0, e.field.as_deref(), format!("row {}: {}", l - 2, e.message)),
        }
    })
}

/// The log format of `path` and the file to read ([`crate::io::logs::Format::of`]), or `None` for a CSV,
/// where `--topic` is refused.
fn log_format(path: &str, opt: &ReadOptions) -> Result<Option<(crate::io::logs::Format, std::path::PathBuf)>, InputError> {
    let p = std::path::Path::new(path);
    let found = match opt.format {
        None => crate::io::logs::Format::of(p),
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
    if let Some(option) = opt.ulog_only.filter(|_| found.as_ref().is_none_or(|(f, _)| *f != crate::io::logs::Format::Ulog)) {
        return Err(InputError::new(path, 0, Some(option), "applies to a PX4 ULog's topic instances; this file is not a ULog"));
    }
    if found.is_none() && opt.time_source == crate::io::logs::TimeSource::Receive {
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

/// A log's gyro topic through the CSV reader ([`crate::io::logs::csv_rows`], made as it is read), its errors naming the
/// message and the message's field instead of the CSV text's line and column.
fn read_log(format: crate::io::logs::Format, file: &std::path::Path, path: &str, opt: &ReadOptions) -> Result<Recording, InputError> {
    let named = |record: Option<usize>, m: String| match record {
        Some(k) => InputError::new(path, 0, None, format!("{} message {k}: {m}", format.name())),
        None => InputError::new(path, 0, None, format!("{}: {m}", format.name())),
    };
    if opt.attitude_topic.is_some() && format == crate::io::logs::Format::Ulog {
        // refused before the gyro is read
        return Err(named(None, crate::io::logs::ULOG_HAS_NO_ATTITUDE.to_string()));
    }
    let mut r =
        crate::io::logs::read(format, file, opt.topic.as_deref(), opt.time_source, opt.progress).map_err(|e| named(e.record, e.message))?;
    let t0 = r.readings.first().map_or(0, |x| x.t_ns);
    let n = r.readings.len();
    let checking = crate::progress::Progress::new(
        n as u64,
        &format!("checking {n} readings"),
        opt.progress && n >= crate::progress::ROWS_PROGRESS_MIN,
    );
    let text = crate::io::logs::csv_rows(std::mem::take(&mut r.readings), &checking);
    let mut rec = read_from(Box::new(BufReader::with_capacity(1 << 16, text)), &r.source, &opt.for_rows_text()).map_err(|e| {
        // the text's line L is the topic's message L - 1; its columns are the message's fields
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
        let a =
            crate::io::logs::read_attitude(format, file, topic, opt.time_source, opt.progress).map_err(|e| named(e.record, e.message))?;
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
    let mut rows = Rows { rec: Recording { source: name.to_string(), ..Default::default() }, ..Default::default() };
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
        let g = rows.push(&layout, opt, &cols, &fields, lineno).map_err(|(field, m)| err(lineno, field.as_deref(), m))?;
        match gyro_sink.as_mut() {
            Some(f) => f(g),
            None => rows.rec.gyro.push(g),
        }
    }
    rows.finish(&layout, opt).map_err(|(line, field, m)| err(line, field, m))
}

/// Lines between two looks at the run's stop token while a file is read (2^16: about 10 ms of reading).
const STOP_EVERY_LINES: usize = 1 << 16;

/// The rows read so far.
#[derive(Default)]
struct Rows {
    rec: Recording,
    truth: Vec<Option<quat::Quat>>,
    meas: Vec<Option<quat::Quat>>,
    moving: Vec<bool>,
    /// File line of each data row, stored only where it jumps (after comment lines): (row, line).
    line_jumps: Vec<(usize, usize)>,
}

impl Rows {
    /// Reads one data row (`fields`, file line `lineno`) into the record, except its gyro reading [rad/s],
    /// which it returns for the caller to keep or hand on.
    fn push(
        &mut self,
        l: &Layout,
        opt: &ReadOptions,
        cols: &[String],
        fields: &[Cow<'_, str>],
        lineno: usize,
    ) -> Result<[f64; 3], FieldError> {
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
        let t = match l.time {
            Some(c) => finite(c)? * l.time_scale,
            None => self.rec.t.len() as f64 * opt.dt.unwrap_or(1.0),
        };
        if let Some(&prev) = self.rec.t.last() {
            if t <= prev {
                let what = if t == prev { "duplicate timestamp" } else { "timestamp goes backwards" };
                return Err((Some("t_s".into()), format!("{what}: {t} after {prev}")));
            }
        }
        let mut g = [0.0; 3];
        for a in 0..3 {
            g[a] = finite(l.gyro[a])? * l.scale[a];
            if g[a].abs() > opt.full_scale_rad_s {
                return Err(at(
                    l.gyro[a],
                    format!(
                        "reading {} = {:.4e} deg/s is beyond the full scale {:.0} deg/s (a corrupt value? raise it with --full-scale DEG_S)",
                        fields[l.gyro[a]],
                        g[a].to_degrees(),
                        opt.full_scale_rad_s.to_degrees()
                    ),
                ));
            }
        }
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
        let ok = flag(l.truth_ok)?;
        if let Some(m) = flag(l.moving)? {
            self.moving.push(m);
        }
        if let Some(qc) = l.truth {
            let v = [num(qc[0])?, num(qc[1])?, num(qc[2])?, num(qc[3])?];
            let missing = v.iter().any(|x| x.is_nan());
            if ok == Some(false) || (missing && ok.is_none() && v.iter().all(|x| x.is_nan())) {
                self.truth.push(None);
            } else if missing || v.iter().any(|x| !x.is_finite()) {
                let i = v.iter().position(|x| !x.is_finite()).unwrap_or(0);
                return Err(at(qc[i], "truth quaternion value is not finite (mark the row truth_ok = 0)".into()));
            } else {
                let q = quat::from_scalar_first(v[0], v[1], v[2], v[3])
                    .map_err(|n| (Some("qw,qx,qy,qz".into()), format!("quaternion norm {n:.6} is not 1 (tolerance {})", quat::UNIT_TOL)))?;
                self.truth.push(Some(q));
            }
        }
        if let Some(mc) = l.meas {
            let v = [num(mc[0])?, num(mc[1])?, num(mc[2])?, num(mc[3])?];
            if flag(l.meas_ok)? == Some(false) || v.iter().all(|x| x.is_nan()) {
                self.meas.push(None);
            } else if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(at(mc[i], "measured quaternion value is not finite (leave all four NaN, or mq_ok = 0)".into()));
            } else {
                let q = quat::from_scalar_first(v[0], v[1], v[2], v[3]).map_err(|n| {
                    (Some("mq_w,mq_x,mq_y,mq_z".into()), format!("measured quaternion norm {n:.6} is not 1 (tolerance {})", quat::UNIT_TOL))
                })?;
                self.meas.push(Some(q));
            }
        }
        let row = self.rec.t.len();
        if self.line_jumps.last().is_none_or(|&(r, ln)| lineno != ln + (row - r)) {
            self.line_jumps.push((row, lineno));
        }
        self.rec.t.push(t);
        Ok(g)
    }

    /// The record, once its sample interval is plausible (and agrees with a given one) and it has no gap;
    /// an error gives its file line (0: the whole file), field and message.
    fn finish(mut self, l: &Layout, opt: &ReadOptions) -> Result<Recording, (usize, Option<&'static str>, String)> {
        let rec = &mut self.rec;
        if rec.t.len() < 2 {
            return Err((0, None, format!("needs at least 2 data rows, found {}", rec.t.len())));
        }
        let dt = rec.dt();
        if l.time.is_some() {
            if dt > MAX_PLAUSIBLE_DT_S {
                let hint = match opt.time_unit {
                    TimeUnit::S if dt >= 1e6 => " (nanoseconds? pass --time-unit ns)",
                    TimeUnit::S if dt >= 1e3 => " (microseconds? pass --time-unit us)",
                    TimeUnit::S => " (milliseconds? pass --time-unit ms, or us / ns)",
                    _ => " (check --time-unit)",
                };
                return Err((
                    0,
                    Some("t_s"),
                    format!("median sample interval {dt} s is implausible for a MEMS gyro (over {MAX_PLAUSIBLE_DT_S} s){hint}"),
                ));
            }
            if dt < MIN_PLAUSIBLE_DT_S {
                let hint = match opt.time_unit {
                    TimeUnit::S => " (check the times' unit)".to_string(),
                    u => format!(" (times in seconds read as {}? drop --time-unit, or give the file's own unit)", u.name()),
                };
                return Err((
                    0,
                    Some("t_s"),
                    format!(
                        "median sample interval {dt:e} s is implausible for a MEMS gyro (under {MIN_PLAUSIBLE_DT_S:e} s, over 100 kHz){hint}"
                    ),
                ));
            }
            if let Some(given) = opt.dt {
                if (dt / given - 1.0).abs() > DT_AGREEMENT {
                    return Err((
                        0,
                        Some("t_s"),
                        format!(
                            "the given sample interval {given} s disagrees with the file's median interval {dt} s (by more than {}%); drop --dt or check the time unit",
                            DT_AGREEMENT * 100.0
                        ),
                    ));
                }
            }
        }
        let jumps = &self.line_jumps;
        let line_of = |row: usize| {
            let j = jumps.partition_point(|&(r, _)| r <= row) - 1;
            jumps[j].1 + (row - jumps[j].0)
        };
        for (k, w) in rec.t.windows(2).enumerate() {
            if w[1] - w[0] > opt.max_gap_factor * dt {
                // a little over the gap, rounded up to a tenth: the option accepts intervals up to and at it
                let need = ((w[1] - w[0]) / dt * 1.001 * 10.0).ceil() / 10.0;
                return Err((
                    line_of(k + 1),
                    Some("t_s"),
                    format!(
                        "gap of {:.6} s after t = {} (median interval {:.6} s; limit {}x); --max-gap {need} or more accepts it (the readings across a gap are then taken as consecutive)",
                        w[1] - w[0],
                        w[0],
                        dt,
                        opt.max_gap_factor
                    ),
                ));
            }
        }
        if l.truth.is_some() {
            rec.truth_q = Some(self.truth);
        }
        if l.moving.is_some() {
            rec.moving = Some(self.moving);
        }
        if l.meas.is_some() {
            rec.meas = Some(self.meas.iter().enumerate().filter_map(|(k, q)| q.map(|q| StarReading::at(k, q))).collect());
        }
        if opt.gyro_offset_s != 0.0 {
            rec.shift_truth(opt.gyro_offset_s);
        }
        Ok(self.rec)
    }
}

#[cfg(test)]
mod tests;
