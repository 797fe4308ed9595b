//! The checks every reader's rows pass, typed: a CSV's parsed lines, a log's gyro messages and a caller's
//! arrays all become [`Reading`]s (seconds, rad/s, quaternions as given) and meet the same checks with
//! the same messages: finite values, the full scale, time order, unit quaternions, then over the whole
//! record the sample interval and the gaps ([`Checks::finish`]).
use super::header::FieldError;
use super::{ReadOptions, TimeUnit, DT_AGREEMENT, MAX_PLAUSIBLE_DT_S, MIN_PLAUSIBLE_DT_S};
use mmae_core::attitude::quat;
use mmae_core::model::simulate::StarReading;
use mmae_core::model::Recording;

/// A quaternion's four values as a row gives them (w, x, y, z; NaN allowed where the row has none) and
/// the row's flag saying whether it holds one (`truth_ok`, `mq_ok`), where the row has that flag.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Quad {
    pub(crate) v: [f64; 4],
    pub(crate) ok: Option<bool>,
}

/// One row as a reader hands it to the checks.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Reading {
    /// Time \[s\].
    pub(crate) t: f64,
    /// Rates [rad/s].
    pub(crate) gyro: [f64; 3],
    /// The truth attitude q_ref<-body, where the record has that column.
    pub(crate) truth: Option<Quad>,
    /// BROAD's motion mask, where the record has that column.
    pub(crate) moving: Option<bool>,
    /// The measured attitude, where the record has that column.
    pub(crate) meas: Option<Quad>,
}

/// The names the checks' messages give each quantity's fields: a CSV's own column names, or the tool's
/// canonical ones for readers without columns ([`Names::canonical`]).
pub(crate) struct Names {
    pub(crate) time: String,
    pub(crate) gyro: [String; 3],
    pub(crate) truth: [String; 4],
    pub(crate) meas: [String; 4],
}

impl Names {
    /// The tool's own column names (`t_s`, `gx_rad_s`, ..., `qw`, ..., `mq_w`, ...).
    pub(crate) fn canonical() -> Names {
        let s = |v: [&str; 4]| v.map(str::to_string);
        Names {
            time: "t_s".into(),
            gyro: ["gx_rad_s", "gy_rad_s", "gz_rad_s"].map(str::to_string),
            truth: s(["qw", "qx", "qy", "qz"]),
            meas: s(["mq_w", "mq_x", "mq_y", "mq_z"]),
        }
    }
}

/// Which columns the record has: what [`Checks::finish`] puts in the [`Recording`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Columns {
    /// A time per row (else the rows are `opt.dt` apart and the interval checks do not apply).
    pub(crate) time: bool,
    pub(crate) truth: bool,
    pub(crate) moving: bool,
    pub(crate) meas: bool,
}

/// The rows checked so far.
#[derive(Default)]
pub(crate) struct Checks {
    rec: Recording,
    truth: Vec<Option<quat::Quat>>,
    meas: Vec<Option<quat::Quat>>,
    moving: Vec<bool>,
    /// Reader line of each row, stored only where it jumps (after a CSV's comment lines): (row, line).
    line_jumps: Vec<(usize, usize)>,
}

impl Checks {
    /// A record named `source` (the file, or the caller's name for arrays).
    pub(crate) fn new(source: &str) -> Checks {
        Checks { rec: Recording { source: source.to_string(), ..Default::default() }, ..Default::default() }
    }

    /// The rows accepted so far.
    pub(crate) fn rows(&self) -> usize {
        self.rec.t.len()
    }

    /// Checks one row (`lineno`: the reader's line for it, which [`Checks::finish`]'s errors give back) and
    /// keeps it, except its gyro reading [rad/s], which it returns for the caller to keep or hand on.
    /// `raw(a)` is axis `a`'s reading as the reader had it (the full-scale message quotes it).
    pub(crate) fn accept(
        &mut self,
        r: &Reading,
        names: &Names,
        opt: &ReadOptions,
        raw: impl Fn(usize) -> String,
        lineno: usize,
    ) -> Result<[f64; 3], FieldError> {
        if !r.t.is_finite() {
            return Err((Some(names.time.clone()), format!("value {} is not finite", r.t)));
        }
        if let Some(&prev) = self.rec.t.last() {
            if r.t <= prev {
                let what = if r.t == prev { "duplicate timestamp" } else { "timestamp goes backwards" };
                return Err((Some("t_s".into()), format!("{what}: {} after {prev}", r.t)));
            }
        }
        for a in 0..3 {
            let g = r.gyro[a];
            if !g.is_finite() {
                return Err((Some(names.gyro[a].clone()), format!("value {g} is not finite")));
            }
            if g.abs() > opt.full_scale_rad_s {
                return Err((
                    Some(names.gyro[a].clone()),
                    format!(
                        "reading {} = {:.4e} deg/s is beyond the full scale {:.0} deg/s (a corrupt value? raise it with --full-scale DEG_S)",
                        raw(a),
                        g.to_degrees(),
                        opt.full_scale_rad_s.to_degrees()
                    ),
                ));
            }
        }
        if let Some(m) = r.moving {
            self.moving.push(m);
        }
        if let Some(Quad { v, ok }) = r.truth {
            let missing = v.iter().any(|x| x.is_nan());
            if ok == Some(false) || (missing && ok.is_none() && v.iter().all(|x| x.is_nan())) {
                self.truth.push(None);
            } else if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err((Some(names.truth[i].clone()), "truth quaternion value is not finite (mark the row truth_ok = 0)".into()));
            } else {
                let q = quat::from_scalar_first(v[0], v[1], v[2], v[3]).map_err(|n| {
                    (Some(names.truth.join(",")), format!("quaternion norm {n:.6} is not 1 (tolerance {})", quat::UNIT_TOL))
                })?;
                self.truth.push(Some(q));
            }
        }
        if let Some(Quad { v, ok }) = r.meas {
            if ok == Some(false) || v.iter().all(|x| x.is_nan()) {
                self.meas.push(None);
            } else if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err((
                    Some(names.meas[i].clone()),
                    "measured quaternion value is not finite (leave all four NaN, or mq_ok = 0)".into(),
                ));
            } else {
                let q = quat::from_scalar_first(v[0], v[1], v[2], v[3]).map_err(|n| {
                    (Some(names.meas.join(",")), format!("measured quaternion norm {n:.6} is not 1 (tolerance {})", quat::UNIT_TOL))
                })?;
                self.meas.push(Some(q));
            }
        }
        let row = self.rec.t.len();
        if self.line_jumps.last().is_none_or(|&(r, ln)| lineno != ln + (row - r)) {
            self.line_jumps.push((row, lineno));
        }
        self.rec.t.push(r.t);
        Ok(r.gyro)
    }

    /// Keeps a gyro reading [rad/s] [`Checks::accept`] returned.
    pub(crate) fn keep_gyro(&mut self, g: [f64; 3]) {
        self.rec.gyro.push(g);
    }

    /// The record, once its sample interval is plausible (and agrees with a given one) and it has no gap;
    /// an error gives its reader line (0: the whole record), field and message.
    pub(crate) fn finish(mut self, c: Columns, opt: &ReadOptions) -> Result<Recording, (usize, Option<&'static str>, String)> {
        let rec = &mut self.rec;
        if rec.t.len() < 2 {
            return Err((0, None, format!("needs at least 2 data rows, found {}", rec.t.len())));
        }
        let dt = rec.dt();
        if c.time {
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
        if c.truth {
            rec.truth_q = Some(self.truth);
        }
        if c.moving {
            rec.moving = Some(self.moving);
        }
        if c.meas {
            rec.meas = Some(self.meas.iter().enumerate().filter_map(|(k, q)| q.map(|q| StarReading::at(k, q))).collect());
        }
        if opt.gyro_offset_s != 0.0 {
            rec.shift_truth(opt.gyro_offset_s);
        }
        Ok(self.rec)
    }
}
