//! A CSV file's header: its fields split (quotes allowed), its text checked (binary data, CR-only line
//! endings, another separator), and the [`Layout`] of the columns the reader uses.
use super::{RateUnits, ReadOptions, TimeUnit};
use crate::error::cap;
use std::borrow::Cow;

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
pub(super) fn skipped(line: &str) -> bool {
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

/// The header line's text is a comma-separated header: not binary data (an image, an archive not named
/// .gz, UTF-16: say so, not "separated by a tab"), not CR-only line endings (classic Mac: the whole file
/// reads as one line; say so instead of echoing it), not another separator.
pub(super) fn check_header_text(header: &str) -> Result<(), String> {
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
pub(super) type FieldError = (Option<String>, String);

/// Where each quantity stands in a file's rows, and the gyro's scale to rad/s per axis.
pub(super) struct Layout {
    pub(super) time: Option<usize>,
    /// Seconds per unit of the time column.
    pub(super) time_scale: f64,
    pub(super) gyro: [usize; 3],
    pub(super) scale: [f64; 3],
    pub(super) truth: Option<[usize; 4]>,
    pub(super) truth_ok: Option<usize>,
    pub(super) moving: Option<usize>,
    pub(super) meas: Option<[usize; 4]>,
    pub(super) meas_ok: Option<usize>,
}

impl Layout {
    /// The layout of a header's columns `cols`: each column the reader uses at most once, one quantity in
    /// one column, each gyro axis in its own column's unit (a file may mix rad/s and deg/s columns).
    pub(super) fn of(cols: &[String], opt: &ReadOptions) -> Result<Layout, FieldError> {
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
