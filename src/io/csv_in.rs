//! Reading gyro records from CSV (plain or .gz).
//!
//! Columns (header required, any order, extra columns ignored):
//! * `t_s` — time [s], strictly increasing (or pass `dt` in [`ReadOptions`] for files without it);
//! * gyro: `gx_rad_s,gy_rad_s,gz_rad_s` [rad/s], or `gx_deg_s,..` [deg/s], or `gx,gy,gz` in
//!   [`ReadOptions::units`];
//! * optional truth attitude `qw,qx,qy,qz`: Hamilton, scalar first, q_ref<-body (BROAD's convention);
//!   NaN allowed only on rows whose `truth_ok` is 0;
//! * optional `truth_ok` (0/1) and `moving` (0/1, BROAD's motion mask).
use super::error::InputError;
use crate::attitude::quat;
use crate::model::Recording;
use std::io::{BufRead, BufReader, Read};

/// Units of unsuffixed gyro columns `gx,gy,gz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RateUnits {
    #[default]
    RadPerS,
    DegPerS,
}

impl RateUnits {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "rad/s" | "rad_s" => Ok(RateUnits::RadPerS),
            "deg/s" | "deg_s" => Ok(RateUnits::DegPerS),
            _ => Err(format!("unknown units '{s}' (expected rad/s or deg/s)")),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadOptions {
    pub units: RateUnits,
    /// Sample interval [s] for files without a `t_s` column.
    pub dt: Option<f64>,
    /// Gyro time offset [s]: the gyro lags the truth by this much (BROAD: about +0.005). Applied to the truth
    /// (see [`shift_truth`]).
    pub gyro_offset_s: f64,
    /// An interval longer than this many median intervals is a gap, reported as an error.
    pub max_gap_factor: f64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions { units: RateUnits::RadPerS, dt: None, gyro_offset_s: 0.0, max_gap_factor: 2.5 }
    }
}

fn open(path: &str) -> Result<Box<dyn BufRead>, InputError> {
    let f = std::fs::File::open(path).map_err(|e| InputError::new(path, 0, None, format!("cannot open: {e}")))?;
    let r: Box<dyn Read> = if path.ends_with(".gz") { Box::new(flate2::read::MultiGzDecoder::new(f)) } else { Box::new(f) };
    Ok(Box::new(BufReader::with_capacity(1 << 20, r)))
}

/// Reads a record from `path`.
pub fn read_recording(path: &str, opt: &ReadOptions) -> Result<Recording, InputError> {
    read_from(open(path)?, path, opt)
}

/// Reads a record from any reader; `name` is used in error messages.
pub fn read_from(reader: Box<dyn BufRead>, name: &str, opt: &ReadOptions) -> Result<Recording, InputError> {
    let mut lines = reader.lines();
    let header = match lines.next() {
        Some(Ok(h)) => h,
        Some(Err(e)) => return Err(InputError::new(name, 1, None, format!("cannot read: {e}"))),
        None => return Err(InputError::new(name, 0, None, "file is empty (no header line)")),
    };
    let cols: Vec<String> = header.trim_start_matches('\u{feff}').split(',').map(|c| c.trim().to_string()).collect();
    let find = |n: &str| cols.iter().position(|c| c == n);
    let time_col = find("t_s");
    if time_col.is_none() && opt.dt.is_none() {
        return Err(InputError::new(name, 1, Some("t_s"), "missing time column t_s (or give the sample interval with --dt)"));
    }
    let mut gyro_cols = [0usize; 3];
    let mut scale = 1.0;
    for (a, axis) in ["gx", "gy", "gz"].iter().enumerate() {
        if let Some(i) = find(&format!("{axis}_rad_s")) {
            gyro_cols[a] = i;
        } else if let Some(i) = find(&format!("{axis}_deg_s")) {
            gyro_cols[a] = i;
            scale = std::f64::consts::PI / 180.0;
        } else if let Some(i) = find(axis) {
            gyro_cols[a] = i;
            if opt.units == RateUnits::DegPerS {
                scale = std::f64::consts::PI / 180.0;
            }
        } else {
            return Err(InputError::new(
                name,
                1,
                Some(&format!("{axis}_rad_s")),
                format!("missing gyro column ({axis}_rad_s, {axis}_deg_s or {axis})"),
            ));
        }
    }
    let qcols: Option<[usize; 4]> = match (find("qw"), find("qx"), find("qy"), find("qz")) {
        (Some(w), Some(x), Some(y), Some(z)) => Some([w, x, y, z]),
        (None, None, None, None) => None,
        _ => return Err(InputError::new(name, 1, Some("qw,qx,qy,qz"), "truth quaternion needs all four columns qw,qx,qy,qz")),
    };
    let ok_col = find("truth_ok");
    let moving_col = find("moving");

    let mut rec = Recording { source: name.to_string(), ..Default::default() };
    let mut truth: Vec<Option<quat::Quat>> = Vec::new();
    let mut moving = Vec::new();
    for (li, line) in lines.enumerate() {
        let lineno = li + 2;
        let line = line.map_err(|e| InputError::new(name, lineno, None, format!("cannot read: {e}")))?;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(InputError::new(
                name,
                lineno,
                None,
                format!("expected {} fields as in the header, found {}", cols.len(), fields.len()),
            ));
        }
        let num = |i: usize| -> Result<f64, InputError> {
            fields[i].parse::<f64>().map_err(|_| InputError::new(name, lineno, Some(&cols[i]), format!("'{}' is not a number", fields[i])))
        };
        let finite = |i: usize| -> Result<f64, InputError> {
            let v = num(i)?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(InputError::new(name, lineno, Some(&cols[i]), format!("value {v} is not finite")))
            }
        };
        let t = match time_col {
            Some(c) => finite(c)?,
            None => rec.t.len() as f64 * opt.dt.unwrap_or(1.0),
        };
        if let Some(&prev) = rec.t.last() {
            if t <= prev {
                let what = if t == prev { "duplicate timestamp" } else { "timestamp goes backwards" };
                return Err(InputError::new(name, lineno, Some("t_s"), format!("{what}: {t} after {prev}")));
            }
        }
        let g = [finite(gyro_cols[0])? * scale, finite(gyro_cols[1])? * scale, finite(gyro_cols[2])? * scale];
        let flag = |c: Option<usize>| -> Result<Option<bool>, InputError> {
            match c {
                None => Ok(None),
                Some(i) => match fields[i] {
                    "0" => Ok(Some(false)),
                    "1" => Ok(Some(true)),
                    v => Err(InputError::new(name, lineno, Some(&cols[i]), format!("'{v}' is not 0 or 1"))),
                },
            }
        };
        let ok = flag(ok_col)?;
        if let Some(m) = flag(moving_col)? {
            moving.push(m);
        }
        if let Some(qc) = qcols {
            let v = [num(qc[0])?, num(qc[1])?, num(qc[2])?, num(qc[3])?];
            let missing = v.iter().any(|x| x.is_nan());
            if ok == Some(false) || (missing && ok.is_none() && v.iter().all(|x| x.is_nan())) {
                truth.push(None);
            } else if missing || v.iter().any(|x| !x.is_finite()) {
                let i = v.iter().position(|x| !x.is_finite()).unwrap_or(0);
                return Err(InputError::new(
                    name,
                    lineno,
                    Some(&cols[qc[i]]),
                    "truth quaternion value is not finite (mark the row truth_ok = 0)",
                ));
            } else {
                match quat::from_scalar_first(v[0], v[1], v[2], v[3]) {
                    Ok(q) => truth.push(Some(q)),
                    Err(n) => {
                        return Err(InputError::new(
                            name,
                            lineno,
                            Some("qw,qx,qy,qz"),
                            format!("quaternion norm {n:.6} is not 1 (tolerance {})", quat::UNIT_TOL),
                        ))
                    }
                }
            }
        }
        rec.t.push(t);
        rec.gyro.push(g);
    }
    if rec.t.len() < 2 {
        return Err(InputError::new(name, 0, None, format!("needs at least 2 data rows, found {}", rec.t.len())));
    }
    let dt = rec.dt();
    for (k, w) in rec.t.windows(2).enumerate() {
        if w[1] - w[0] > opt.max_gap_factor * dt {
            return Err(InputError::new(
                name,
                k + 3,
                Some("t_s"),
                format!("gap of {:.6} s after t = {} (median interval {:.6} s; limit {}x)", w[1] - w[0], w[0], dt, opt.max_gap_factor),
            ));
        }
    }
    if qcols.is_some() {
        rec.truth_q = Some(truth);
    }
    if moving_col.is_some() {
        rec.moving = Some(moving);
    }
    if opt.gyro_offset_s != 0.0 {
        shift_truth(&mut rec, opt.gyro_offset_s);
    }
    Ok(rec)
}

/// Aligns the truth to a gyro that lags it by `offset` [s]: truth[k] <- truth(t[k] - offset), by slerp
/// between neighbouring truth samples (None where a neighbour is missing or outside the record). The gyro
/// samples are left as recorded, so their noise statistics (what the bank identifies) are untouched.
pub fn shift_truth(rec: &mut Recording, offset: f64) {
    let Some(src) = rec.truth_q.clone() else { return };
    let n = src.len();
    let mut j = 0;
    let out = rec.truth_q.as_mut().unwrap();
    for k in 0..n {
        let t = rec.t[k] - offset;
        if t < rec.t[0] || t > rec.t[n - 1] {
            out[k] = None;
            continue;
        }
        while j + 2 < n && rec.t[j + 1] < t {
            j += 1;
        }
        while j > 0 && rec.t[j] > t {
            j -= 1;
        }
        let (t0, t1) = (rec.t[j], rec.t[j + 1]);
        let a = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        out[k] = match (src[j], src[j + 1]) {
            (Some(q0), Some(q1)) => Some(q0.slerp(&q1, a)),
            _ => None,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Recording, InputError> {
        read_from(Box::new(std::io::Cursor::new(text.to_string())), "x.csv", &ReadOptions::default())
    }

    #[test]
    fn reads_deg_and_rad() {
        let r = read("t_s,gx_deg_s,gy_deg_s,gz_deg_s\n0,180,0,0\n0.01,0,90,0\n").unwrap();
        assert!((r.gyro[0][0] - std::f64::consts::PI).abs() < 1e-15);
        assert!((r.dt() - 0.01).abs() < 1e-15);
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
        shift_truth(&mut r, 0.25);
        let tq = r.truth_q.unwrap();
        assert!(tq[0].is_none());
        for k in 1..5 {
            let ang = 2.0 * tq[k].unwrap().k.atan2(tq[k].unwrap().w);
            assert!((ang - (k as f64 - 0.25)).abs() < 1e-12, "k {k}: {ang}");
        }
        assert_eq!(r.gyro[2], [0.0, 0.0, 1.0]);
    }
}
