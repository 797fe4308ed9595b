//! Reading gyro records from CSV (plain or .gz).
//!
//! Columns (header required, any order, extra columns ignored):
//! * `t_s` — time [s], strictly increasing (or pass `dt` in [`ReadOptions`] for files without it);
//! * gyro: `gx_rad_s,gy_rad_s,gz_rad_s` [rad/s], or `gx_deg_s,..` [deg/s], or `gx,gy,gz` in
//!   [`ReadOptions::units`];
//! * optional truth attitude `qw,qx,qy,qz`: Hamilton, scalar first, q_ref<-body (BROAD's convention);
//!   NaN allowed only on rows whose `truth_ok` is 0;
//! * optional `truth_ok` (0/1) and `moving` (0/1, BROAD's motion mask);
//! * optional measured attitude `mq_w,mq_x,mq_y,mq_z` (a real star tracker or motion-capture log, same
//!   convention as the truth) on the rows that have a reading: the other rows hold NaN, or `mq_ok` = 0.
use super::error::{cap, InputError};
use crate::attitude::quat;
use crate::model::simulate::StarReading;
use crate::model::Recording;
use std::borrow::Cow;
use std::io::{BufRead, BufReader, Read};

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

/// The longest plausible sample interval of a MEMS-gyro record [s]: a file whose median interval is
/// longer almost certainly has its times in milliseconds or finer.
pub const MAX_PLAUSIBLE_DT_S: f64 = 1.0;

/// A given sample interval and the file's median interval must agree to this relative tolerance.
pub const DT_AGREEMENT: f64 = 0.01;

/// The longest interval, in median intervals, the reader accepts by default (`--max-gap`): a longer one is
/// a gap, an error naming it.
pub const DEFAULT_MAX_GAP: f64 = 2.5;

#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    pub units: RateUnits,
    /// Sample interval [s]: for files without a `t_s` column; with one, checked against its median interval.
    pub dt: Option<f64>,
    /// Unit of the `t_s` column.
    pub time_unit: TimeUnit,
    /// Gyro time offset [s]: the gyro lags the truth by this much (BROAD: about +0.005). Applied to the truth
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

/// (time [s], rates [rad/s]): a gyro reading, the columns `t_s,gx_rad_s,gy_rad_s,gz_rad_s`.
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

/// A row of [`Arrays`]: time [s], rates [rad/s], and the truth and measured quaternions where given.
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
        Some(None) => None,
        Some(Some(f)) => Some((f, f.file_in(p))),
    };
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

/// Splits one CSV line at commas; a field may be enclosed in double quotes (spreadsheet exports quote
/// header names), inside which commas are literal and `""` is a quote. Fields are trimmed.
pub fn split_fields(line: &str) -> Result<Vec<Cow<'_, str>>, String> {
    if !line.contains('"') {
        return Ok(line.split(',').map(|f| Cow::Borrowed(f.trim())).collect());
    }
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut was_quoted = false;
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', false) if cur.trim().is_empty() && !was_quoted => {
                quoted = true;
                was_quoted = true;
                cur.clear();
            }
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                cur.push('"');
            }
            ('"', true) => quoted = false,
            (',', false) => {
                out.push(Cow::Owned(std::mem::take(&mut cur).trim().to_string()));
                was_quoted = false;
            }
            (c, _) => {
                if was_quoted && !quoted && !c.is_whitespace() {
                    return Err(format!("text after a closing quote in field {}", out.len() + 1));
                }
                cur.push(c);
            }
        }
    }
    if quoted {
        return Err(format!("unterminated quote in field {}", out.len() + 1));
    }
    out.push(Cow::Owned(cur.trim().to_string()));
    Ok(out)
}

/// A comment line (`# ...`, as loggers and spreadsheet exports write above the header) or a blank one.
fn skipped(line: &str) -> bool {
    let t = line.trim_start_matches('\u{feff}').trim();
    t.is_empty() || t.starts_with('#')
}

/// The separator a header uses when it is not a comma, by name, if it looks like one.
fn other_separator(header: &str) -> Option<&'static str> {
    if header.contains(',') {
        return None;
    }
    [(';', "';' (semicolon)"), ('\t', "a tab"), ('|', "'|' (vertical bar)")].into_iter().find(|(c, _)| header.contains(*c)).map(|(_, n)| n)
}

/// The columns the reader uses besides the gyro's: each may stand once in a header.
const KNOWN_COLUMNS: &[&str] = &["t_s", "qw", "qx", "qy", "qz", "truth_ok", "moving", "mq_w", "mq_x", "mq_y", "mq_z", "mq_ok"];

fn is_gyro_column(c: &str) -> bool {
    ["gx", "gy", "gz"].iter().any(|a| c == *a || c == format!("{a}_rad_s") || c == format!("{a}_deg_s"))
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
    for (li, line) in lines {
        let lineno = li + 1;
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

/// The header line's text is a comma-separated header: not binary data (an image, an archive not named
/// .gz, UTF-16: say so, not "separated by a tab"), not CR-only line endings (classic Mac: the whole file
/// reads as one line; say so instead of echoing it), not another separator.
fn check_header_text(header: &str) -> Result<(), String> {
    let controls = header.chars().filter(|c| c.is_control() && !matches!(c, '\t' | '\r')).count();
    if header.contains('\0') || controls * 10 > header.chars().count().max(1) || header.contains('\u{fffd}') {
        return Err("the file is not text (its first line holds binary data or NUL bytes: an image, an archive, UTF-16?); mmae reads comma-separated text, .gz compressed or not".into());
    }
    if header.trim_end_matches('\r').contains('\r') {
        return Err(
            "the file's lines end in CR alone (classic Mac line endings); convert them to LF or CR LF (e.g. `tr '\\r' '\\n'`)".into()
        );
    }
    if let Some(sep) = other_separator(header) {
        return Err(format!(
            "the header is separated by {sep}, not by commas; save the file as comma-separated CSV (decimal points, not commas)"
        ));
    }
    Ok(())
}

/// An error in a header or a row: the field it names (if any) and the message.
type FieldError = (Option<String>, String);

/// Where each quantity stands in a file's rows, and the gyro's scale to rad/s per axis.
struct Layout {
    time: Option<usize>,
    /// Seconds per unit of the time column.
    time_scale: f64,
    gyro: [usize; 3],
    scale: [f64; 3],
    truth: Option<[usize; 4]>,
    truth_ok: Option<usize>,
    moving: Option<usize>,
    meas: Option<[usize; 4]>,
    meas_ok: Option<usize>,
}

impl Layout {
    /// The layout of a header's columns `cols`: each column the reader uses at most once, one quantity in
    /// one column, each gyro axis in its own column's unit (a file may mix rad/s and deg/s columns).
    fn of(cols: &[String], opt: &ReadOptions) -> Result<Layout, FieldError> {
        let find = |n: &str| cols.iter().position(|c| c == n);
        let fields = || cap(&cols.join(", "), 200);
        for (i, c) in cols.iter().enumerate() {
            if let Some(j) = cols[..i].iter().position(|d| d == c).filter(|_| KNOWN_COLUMNS.contains(&c.as_str()) || is_gyro_column(c)) {
                return Err((Some(c.clone()), format!("the header has '{}' twice (fields {} and {}); keep one", cap(c, 80), j + 1, i + 1)));
            }
        }
        for axis in ["gx", "gy", "gz"] {
            let given: Vec<(usize, &String)> = cols
                .iter()
                .enumerate()
                .filter(|(_, c)| [format!("{axis}_rad_s"), format!("{axis}_deg_s"), axis.to_string()].contains(c))
                .collect();
            if given.len() > 1 {
                let names: Vec<String> = given.iter().map(|(i, c)| format!("'{c}' (field {})", i + 1)).collect();
                return Err((Some(given[0].1.clone()), format!("{} all give the {axis} gyro reading; keep one", names.join(" and "))));
            }
        }
        if let Some(l) = Self::named(cols, opt)? {
            return Ok(l);
        }
        let time = find("t_s");
        if time.is_none() && opt.dt.is_none() {
            let near = cols
                .iter()
                .find(|c| c.to_ascii_lowercase().starts_with('t'))
                .map(|c| format!(" (found '{}')", cap(c, 80)))
                .unwrap_or_default();
            return Err((
                Some("t_s".into()),
                format!("missing time column t_s{near}; header fields: {} (or give the sample interval with --dt)", fields()),
            ));
        }
        let mut gyro = [0usize; 3];
        let mut scale = [1.0; 3];
        for (a, axis) in ["gx", "gy", "gz"].iter().enumerate() {
            if let Some(i) = find(&format!("{axis}_rad_s")) {
                gyro[a] = i;
            } else if let Some(i) = find(&format!("{axis}_deg_s")) {
                gyro[a] = i;
                scale[a] = std::f64::consts::PI / 180.0;
            } else if let Some(i) = find(axis) {
                gyro[a] = i;
                if opt.units == RateUnits::DegPerS {
                    scale[a] = std::f64::consts::PI / 180.0;
                }
            } else {
                return Err((
                    Some(format!("{axis}_rad_s")),
                    format!("missing gyro column ({axis}_rad_s, {axis}_deg_s or {axis}); header fields: {}", fields()),
                ));
            }
        }
        let quad = |names: [&str; 4], what: &str| -> Result<Option<[usize; 4]>, FieldError> {
            match names.map(find) {
                [Some(w), Some(x), Some(y), Some(z)] => Ok(Some([w, x, y, z])),
                [None, None, None, None] => Ok(None),
                _ => Err((Some(names.join(",")), format!("{what} needs all four columns {}", names.join(",")))),
            }
        };
        Ok(Layout {
            time,
            time_scale: opt.time_unit.seconds(),
            gyro,
            scale,
            truth: quad(["qw", "qx", "qy", "qz"], "truth quaternion")?,
            truth_ok: find("truth_ok"),
            moving: find("moving"),
            meas: quad(["mq_w", "mq_x", "mq_y", "mq_z"], "measured attitude")?,
            meas_ok: find("mq_ok"),
        })
    }
}

impl Layout {
    /// The layout of a header named by `--columns`, or of a EuRoC / ASL header (`#timestamp [ns]`,
    /// `w_RS_S_x [rad s^-1]`, ...: ns and rad/s, as the EuRoC MAV dataset's imu0/data.csv); `None` for
    /// the tool's own header.
    fn named(cols: &[String], opt: &ReadOptions) -> Result<Option<Layout>, FieldError> {
        let by_name = |n: &str| cols.iter().position(|c| c == n);
        // `--columns` takes a name, or a 1-based field number where no column has that name
        let find = |n: &str| {
            by_name(n).or_else(|| {
                let k: usize = n.parse().ok().filter(|_| opt.columns.is_some())?;
                (1..=cols.len()).contains(&k).then(|| k - 1)
            })
        };
        let fields = || cap(&cols.join(", "), 200);
        let deg = opt.units.to_rad_per_s();
        let (time, time_scale, names, scale) = if let Some((t, g)) = &opt.columns {
            let time =
                match t {
                    Some(t) => Some(find(t).ok_or_else(|| {
                        (Some("--columns".to_string()), format!("no column '{}'; header fields: {}", cap(t, 80), fields()))
                    })?),
                    None => None,
                };
            (time, opt.time_unit.seconds(), g.clone(), deg)
        } else if let Some(t) = by_name("#timestamp [ns]").or_else(|| by_name("timestamp [ns]")) {
            if opt.time_unit != TimeUnit::S || opt.units != RateUnits::RadPerS {
                return Err((
                    Some("--time-unit".into()),
                    "a EuRoC / ASL header states its units (ns, rad/s): drop --time-unit and --units".into(),
                ));
            }
            (Some(t), 1e-9, ["w_RS_S_x [rad s^-1]", "w_RS_S_y [rad s^-1]", "w_RS_S_z [rad s^-1]"].map(String::from), 1.0)
        } else {
            return Ok(None);
        };
        if time.is_none() && opt.dt.is_none() {
            return Err((Some("--columns".into()), "no time column named: give the sample interval with --dt or --rate-hz".into()));
        }
        let mut gyro = [0usize; 3];
        for (a, n) in names.iter().enumerate() {
            gyro[a] =
                find(n).ok_or_else(|| (Some(n.clone()), format!("missing gyro column '{}'; header fields: {}", cap(n, 80), fields())))?;
        }
        Ok(Some(Layout { time, time_scale, gyro, scale: [scale; 3], truth: None, truth_ok: None, moving: None, meas: None, meas_ok: None }))
    }
}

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
                return Err((
                    line_of(k + 1),
                    Some("t_s"),
                    format!("gap of {:.6} s after t = {} (median interval {:.6} s; limit {}x)", w[1] - w[0], w[0], dt, opt.max_gap_factor),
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
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Recording, InputError> {
        read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &ReadOptions::default())
    }

    /// A EuRoC MAV imu0/data.csv (its header a comment line; ns and rad/s), two rows as the dataset has them.
    #[test]
    fn reads_a_euroc_header() {
        let text = "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n\
            1403636579758555392,-0.099134701513277898,0.14032447186034408,0.029321531433504733,8.1476917083333333,-0.37592158333333331,-2.4026292499999999\n\
            1403636579763555584,-0.099134701513277898,0.13264502315566119,0.026527379443078447,8.033280791666666,-0.40861041666666664,-2.4026292499999999\n\
            1403636579768555520,-0.098436574439167391,0.12426711876335524,0.02513103599703326,7.8855751250000002,-0.42495483333333334,-2.2037040833333332\n";
        let r = read(text).unwrap();
        assert_eq!(r.gyro[1], [-0.099134701513277898, 0.13264502315566119, 0.026527379443078447]);
        // ns stamps near 1.4e18 are read as f64 (256 ns steps there): the interval to within 1 us
        assert!((r.t[1] - r.t[0] - 5.000192e-3).abs() < 1e-6, "{}", r.t[1] - r.t[0]);
        let bad = ReadOptions { time_unit: TimeUnit::Ms, ..Default::default() };
        let e = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &bad).unwrap_err();
        assert!(e.to_string().contains("EuRoC"), "{e}");
    }

    /// `--columns` names the time and gyro columns of another header, in --time-unit and --units.
    #[test]
    fn columns_name_an_unknown_header() {
        let text = "time,wx,wy,wz,temp\n0,1,2,3,25\n10,4,5,6,25\n20,7,8,9,25\n";
        let opt = ReadOptions {
            columns: Some((Some("time".into()), ["wx".into(), "wy".into(), "wz".into()])),
            time_unit: TimeUnit::Ms,
            units: RateUnits::DegPerS,
            ..Default::default()
        };
        let r = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &opt).unwrap();
        assert!((r.dt() - 0.01).abs() < 1e-15);
        assert!((r.gyro[2][2] - 9f64.to_radians()).abs() < 1e-15);
        let missing = ReadOptions { columns: Some((Some("time".into()), ["wx".into(), "wy".into(), "w_z".into()])), ..opt.clone() };
        let e = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &missing).unwrap_err();
        assert!(e.to_string().contains("'w_z'") && e.to_string().contains("header fields: time, wx"), "{e}");
        let no_time = ReadOptions { columns: Some((None, ["wx".into(), "wy".into(), "wz".into()])), dt: Some(0.005), ..opt.clone() };
        let r = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &no_time).unwrap();
        assert!((r.dt() - 0.005).abs() < 1e-15);
        // 1-based field numbers: 1,4,3,2 is time, then wz, wy, wx as x, y, z
        let numbered = ReadOptions { columns: Some((Some("1".into()), ["4".into(), "3".into(), "2".into()])), ..opt.clone() };
        let r = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &numbered).unwrap();
        assert!((r.gyro[1][0] - 6f64.to_radians()).abs() < 1e-15 && (r.gyro[1][2] - 4f64.to_radians()).abs() < 1e-15);
        let beyond = ReadOptions { columns: Some((Some("1".into()), ["4".into(), "3".into(), "9".into()])), ..opt };
        let e = read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &beyond).unwrap_err();
        assert!(e.to_string().contains("'9'"), "{e}");
    }

    #[test]
    fn reads_deg_and_rad() {
        let r = read("t_s,gx_deg_s,gy_deg_s,gz_deg_s\n0,180,0,0\n0.01,0,90,0\n").unwrap();
        assert!((r.gyro[0][0] - std::f64::consts::PI).abs() < 1e-15);
        assert!((r.dt() - 0.01).abs() < 1e-15);
    }

    #[test]
    fn reads_measured_attitude_where_present() {
        let r = read("t_s,gx,gy,gz,mq_w,mq_x,mq_y,mq_z\n0,0,0,0,1,0,0,0\n0.01,0,0,0,NaN,NaN,NaN,NaN\n0.02,0,0,0,0,1,0,0\n").unwrap();
        let m = r.meas.unwrap();
        assert_eq!(m.iter().map(|s| (s.index, s.frac)).collect::<Vec<_>>(), vec![(0, 0.0), (2, 0.0)]);
        assert!((m[1].q.i - 1.0).abs() < 1e-15);
        let e = read("t_s,gx,gy,gz,mq_w,mq_x,mq_y,mq_z\n0,0,0,0,1,0,0,0\n0.01,0,0,0,0.5,0,0,0\n").unwrap_err();
        assert_eq!((e.line, e.field.as_deref()), (3, Some("mq_w,mq_x,mq_y,mq_z")));
    }

    /// A bag's attitude readings land at their stamps on the gyro's clock: on a sample, a quarter of the
    /// way to the next, or outside the record (counted, left out); a norm off 1 or a stamp that repeats is
    /// an error naming the message.
    #[test]
    fn attitude_readings_are_placed_at_their_stamps() {
        let t = [0.0, 0.01, 0.02, 0.03];
        let (t0, q) = (5_000_000_000i128, [1.0, 0.0, 0.0, 0.0]);
        let a = |ns: &[i128], q: [f64; 4]| crate::io::logs::AttitudeReadings {
            source: "x".into(),
            stamp: "header.stamp",
            readings: ns.iter().map(|&n| (t0 + n, q)).collect(),
        };
        let (m, outside) = place_attitude(&t, t0, &a(&[-1_000_000, 10_000_000, 22_500_000, 30_000_000, 31_000_000], q)).unwrap();
        assert_eq!(outside, 2);
        let got: Vec<(usize, f64)> = m.iter().map(|s| (s.index, s.frac)).collect();
        assert_eq!(got.len(), 3);
        assert_eq!((got[0], got[2]), ((1, 0.0), (3, 0.0)));
        assert_eq!(got[1].0, 2);
        assert!((got[1].1 - 0.25).abs() < 1e-9, "{got:?}");
        assert!((m[1].time(&t) - 0.0225).abs() < 1e-12);
        assert_eq!(place_attitude(&t, t0, &a(&[0, 10_000_000], [0.9, 0.0, 0.0, 0.0])).unwrap_err().0, 1);
        let e = place_attitude(&t, t0, &a(&[0, 10_000_000, 10_000_000], q)).unwrap_err();
        assert!(e.0 == 3 && e.1.contains("does not increase"), "{e:?}");
    }

    #[test]
    fn offset_slerps_the_truth() {
        // truth rotating about z at 1 rad/s: shifting by 0.25 s gives angle t - 0.25
        let mut text = String::from("t_s,gx,gy,gz,qw,qx,qy,qz\n");
        for k in 0..5 {
            let a = k as f64 * 0.5;
            text += &format!("{},0,0,1,{},0,0,{}\n", k as f64, (a / 2.0).cos() * 0.0 + (k as f64 * 0.5).cos(), (k as f64 * 0.5).sin());
        }
        let mut r = read(&text).unwrap();
        r.shift_truth(0.25);
        let tq = r.truth_q.unwrap();
        assert!(tq[0].is_none());
        for k in 1..5 {
            let ang = 2.0 * tq[k].unwrap().k.atan2(tq[k].unwrap().w);
            assert!((ang - (k as f64 - 0.25)).abs() < 1e-12, "k {k}: {ang}");
        }
        assert_eq!(r.gyro[2], [0.0, 0.0, 1.0]);
    }

    /// Units per column: gx in rad/s, gy in rad/s, gz in deg/s reads each axis in its own unit.
    #[test]
    fn mixed_unit_columns_read_each_in_its_own_unit() {
        let r = read("t_s,gx_rad_s,gy_rad_s,gz_deg_s\n0,1,2,180\n0.01,1,2,90\n").unwrap();
        assert_eq!(r.gyro[0][0], 1.0);
        assert_eq!(r.gyro[0][1], 2.0);
        assert!((r.gyro[0][2] - std::f64::consts::PI).abs() < 1e-15 && (r.gyro[1][2] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    }

    /// A column given twice, or one gyro axis given by two columns, is refused naming both; so is every
    /// ordering of those headers (a permutation of a duplicated and a conflicting set).
    #[test]
    fn ambiguous_headers_are_refused_naming_both() {
        let e = read("t_s,gx_rad_s,gy_rad_s,gz_rad_s,gx_rad_s\n0,1,2,3,4\n").unwrap_err().to_string();
        assert!(e.contains("'gx_rad_s' twice (fields 2 and 5)"), "{e}");
        let e = read("t_s,gx_rad_s,gy_rad_s,gz_rad_s,gx_deg_s\n0,1,2,3,4\n").unwrap_err().to_string();
        assert!(e.contains("'gx_rad_s' (field 2) and 'gx_deg_s' (field 5)"), "{e}");
        let e = read("t_s,t_s,gx,gy,gz\n0,0,1,2,3\n").unwrap_err().to_string();
        assert!(e.contains("'t_s' twice"), "{e}");
        // an unknown column may repeat (the reader ignores it)
        assert!(read("t_s,gx_rad_s,gy_rad_s,gz_rad_s,note,note\n0,1,2,3,a,b\n0.01,1,2,3,a,b\n").is_ok());
        let names = ["t_s", "gx_rad_s", "gy_rad_s", "gz_rad_s", "gy_deg_s"];
        for rot in 0..names.len() {
            let head: Vec<&str> = names.iter().cycle().skip(rot).take(names.len()).copied().collect();
            let text = format!("{}\n{}\n", head.join(","), vec!["1"; head.len()].join(","));
            let e = read(&text).unwrap_err().to_string();
            assert!(e.contains("gy_rad_s") && e.contains("gy_deg_s"), "{head:?}: {e}");
        }
    }

    /// CR-only line endings are named, and no message quotes more than 80 characters of a field.
    #[test]
    fn cr_only_files_and_long_fields_give_short_messages() {
        let mut text = String::from("t_s,gx_rad_s,gy_rad_s,gz_rad_s\r");
        for k in 0..20_000 {
            text += &format!("{},0.1,0.2,0.3\r", k as f64 * 0.01);
        }
        let e = read(&text).unwrap_err().to_string();
        assert!(e.contains("CR alone") && e.len() < 300, "{} characters: {}", e.len(), cap(&e, 300));
        let long = "x".repeat(5000);
        let e = read(&format!("t_s,gx_rad_s,gy_rad_s,gz_rad_s\n0,{long},0,0\n")).unwrap_err().to_string();
        assert!(e.contains("is not a number") && e.len() < 300, "{} characters", e.len());
        let e = read(&format!("{long},gx\n0,1\n")).unwrap_err().to_string();
        assert!(e.contains("missing time column") && e.len() < 600, "{} characters", e.len());
    }

    /// Binary data is named as such (it used to be "a header separated by a tab").
    #[test]
    fn binary_files_are_not_called_csv() {
        let bytes: Vec<u8> = (0..400u32).map(|i| ((i * 37 + 11) % 256) as u8).collect();
        let text = String::from_utf8_lossy(&bytes).replace('\n', " ") + "\n1,2\n";
        let e = read(&text).unwrap_err().to_string();
        assert!(e.contains("not text"), "{}", cap(&e, 200));
        let utf16: String = "t_s,gx_rad_s,gy_rad_s,gz_rad_s".chars().flat_map(|c| [c, '\0']).collect();
        let e = read(&format!("{utf16}\n")).unwrap_err().to_string();
        assert!(e.contains("not text"), "{}", cap(&e, 200));
    }
}
