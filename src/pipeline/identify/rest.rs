//! Rest phases found in a record's readings alone, for a log recorded on a moving vehicle or robot that
//! has neither truth attitude nor a `moving` column: where the gyro is still, it reads bias plus noise,
//! the paper's bias channel with w_ref = 0 ([`crate::pipeline::identify::wref::WRef::Rest`]).
//!
//! The test, per window of [`WINDOW_S`] (at least [`MIN_WINDOW_READINGS`] readings), axis by axis:
//! - **the spread**: the window's standard deviation at most [`SPREAD_FACTOR`] times the noise floor, the
//!   floor being the [`FLOOR_QUANTILE`] quantile of all windows' deviations (the quietest windows are the
//!   still ones: the test needs a tenth of the record at rest to know the floor). Under white noise a
//!   window's deviation scatters by 1 / sqrt(2 (n - 1)) of itself, 7 % at n = 100, so still windows stay far
//!   inside the factor and vibration or turning far outside it;
//! - **the level**: the window's mean within [`LEVEL_FACTOR`] floors of the bias, the median of the
//!   spread-quiet windows' means that lie within [`MAX_BIAS_RAD_S`] of zero: a steady turn has a quiet but
//!   offset reading, which the spread alone misses. A steady turn slower than that bound, as long as the rest,
//!   cannot be told from a bias by the gyro alone: give a `moving` column there.
//!
//! Still windows form a rest phase where at least [`MIN_REST_S`] of them run on; the first and the last
//! window of each phase are dropped (the vehicle may be settling or starting). A record whose every window
//! is still is static (the zero reference); one with fewer rest readings than [`MIN_REST_READINGS`] is
//! refused, naming how much rest there is.
use mmae_core::model::Recording;

/// Window length \[s\].
pub const WINDOW_S: f64 = 1.0;
/// Readings a window needs at least (the window is made longer at low rates).
pub const MIN_WINDOW_READINGS: usize = 20;
/// The quantile of the windows' standard deviations taken as the noise floor.
pub const FLOOR_QUANTILE: f64 = 0.1;
/// A still window's standard deviation is at most this many floors.
pub const SPREAD_FACTOR: f64 = 2.0;
/// A still window's mean lies within this many floors of the bias.
pub const LEVEL_FACTOR: f64 = 4.0;
/// The largest gyro bias taken for one [rad/s] (5.7 deg/s, above MEMS datasheets' turn-on bias): a quiet
/// window whose mean is beyond it is a steady turn.
pub const MAX_BIAS_RAD_S: f64 = 0.1;
/// The shortest rest phase kept \[s\].
pub const MIN_REST_S: f64 = 10.0;
/// The fewest rest readings in all for an identification (as the segment test's segments: R is found to a
/// few percent from them).
pub const MIN_REST_READINGS: usize = 2000;

/// The rest phases of a record.
#[derive(Debug, Clone, PartialEq)]
pub struct RestPhases {
    /// (start, end) \[s\] of each phase, in the record's time.
    pub intervals_s: Vec<(f64, f64)>,
    /// Their total length and the record's \[s\].
    pub rest_s: f64,
    pub record_s: f64,
    /// Per reading, true where it is not in a rest phase (the `moving` mask).
    pub moving: Vec<bool>,
    /// The noise floor per axis [rad/s] (one reading's standard deviation at rest).
    pub floor: [f64; 3],
}

impl RestPhases {
    pub fn words(&self) -> String {
        format!(
            "{:.1} s at rest in {} phase(s) of {:.1} s ({:.0} %), found from the readings (windows of {WINDOW_S} s within {SPREAD_FACTOR}x the noise floor and {LEVEL_FACTOR} floors of the bias)",
            self.rest_s,
            self.intervals_s.len(),
            self.record_s,
            100.0 * self.rest_s / self.record_s.max(1e-300)
        )
    }
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "intervals_s": self.intervals_s, "rest_s": self.rest_s, "record_s": self.record_s, "noise_floor_rad_s": self.floor,
            "how": format!("windows of {WINDOW_S} s: standard deviation at most {SPREAD_FACTOR} x the {FLOOR_QUANTILE}-quantile of all windows' on every axis, mean within {LEVEL_FACTOR} of those floors of the quiet windows' median; phases of at least {MIN_REST_S} s, their first and last window dropped"),
        })
    }
}

/// What the readings say: a static record, or rest phases within motion.
#[derive(Debug, Clone, PartialEq)]
pub enum Found {
    Static,
    Phases(RestPhases),
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The rest phases of `rec` from its gyro readings; `Err` with the reason where there is too little rest.
pub fn detect(rec: &Recording) -> Result<Found, String> {
    let n = rec.len();
    let dt = rec.dt();
    let w = ((WINDOW_S / dt).round() as usize).max(MIN_WINDOW_READINGS);
    let nw = n / w;
    if nw < 10 {
        // too short to tell rest from motion by windows: the record is taken as it is (static)
        return Ok(Found::Static);
    }
    let stats: Vec<([f64; 3], [f64; 3])> = (0..nw)
        .map(|k| {
            let rows = &rec.gyro[k * w..(k + 1) * w];
            let mean: [f64; 3] = std::array::from_fn(|a| rows.iter().map(|g| g[a]).sum::<f64>() / w as f64);
            let sd: [f64; 3] =
                std::array::from_fn(|a| (rows.iter().map(|g| (g[a] - mean[a]).powi(2)).sum::<f64>() / (w - 1) as f64).sqrt());
            (mean, sd)
        })
        .collect();
    let floor: [f64; 3] = std::array::from_fn(|a| quantile(&mut stats.iter().map(|s| s.1[a]).collect::<Vec<_>>(), FLOOR_QUANTILE));
    let quiet: Vec<bool> = stats.iter().map(|(_, sd)| (0..3).all(|a| sd[a] <= SPREAD_FACTOR * floor[a])).collect();
    let quiet_means: Vec<[f64; 3]> =
        stats.iter().zip(&quiet).filter(|(s, q)| **q && s.0.iter().all(|m| m.abs() <= MAX_BIAS_RAD_S)).map(|(s, _)| s.0).collect();
    if quiet_means.is_empty() {
        return Err("no window of the record is still: it has no rest phase to identify the noise from".into());
    }
    let bias: [f64; 3] = std::array::from_fn(|a| mmae_core::stats::median(&mut quiet_means.iter().map(|m| m[a]).collect::<Vec<_>>()));
    let still: Vec<bool> =
        stats.iter().zip(&quiet).map(|((m, _), &q)| q && (0..3).all(|a| (m[a] - bias[a]).abs() <= LEVEL_FACTOR * floor[a])).collect();
    if still.iter().all(|&s| s) {
        return Ok(Found::Static);
    }
    let min_run = (MIN_REST_S / (w as f64 * dt)).ceil() as usize;
    let mut moving = vec![true; n];
    let mut intervals = Vec::new();
    let mut k = 0;
    while k < nw {
        if !still[k] {
            k += 1;
            continue;
        }
        let s = k;
        while k < nw && still[k] {
            k += 1;
        }
        // windows s..k are still: keep s+1..k-1 when the run is long enough
        if k - s >= min_run + 2 {
            let (a, b) = ((s + 1) * w, (k - 1) * w);
            moving[a..b].iter_mut().for_each(|m| *m = false);
            intervals.push((rec.t[a], rec.t[b - 1]));
        }
    }
    let rest_s: f64 = intervals.iter().map(|(a, b)| b - a + dt).sum();
    let record_s = rec.t[n - 1] - rec.t[0] + dt;
    let rest_n = moving.iter().filter(|m| !**m).count();
    if rest_n < MIN_REST_READINGS {
        return Err(format!(
            "the record has {rest_s:.1} s of rest ({rest_n} readings) in phases of at least {MIN_REST_S} s (of {record_s:.1} s), and the identification needs {MIN_REST_READINGS} readings at rest; give a `moving` column or a truth attitude, or record the gyro at rest"
        ));
    }
    Ok(Found::Phases(RestPhases { intervals_s: intervals, rest_s, record_s, moving, floor }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// 600 s at 100 Hz of white noise (sd 5e-3 rad/s) on a bias, with two turns (a steady 0.2 rad/s about z
    /// for 100 s, a 1 Hz wobble of 0.05 rad/s for 50 s): the rest is found within a window of the truth,
    /// and the turns are not rest.
    fn record(turns: bool) -> (Recording, Vec<bool>) {
        let dt = 0.01;
        let n = 60_000;
        let mut g = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 5e-3).unwrap();
        let mut truth_moving = vec![false; n];
        let gyro = (0..n)
            .map(|k| {
                let t = k as f64 * dt;
                let mut w = [2e-3 + noise.sample(&mut g), -1e-3 + noise.sample(&mut g), 4e-3 + noise.sample(&mut g)];
                if turns && (100.0..200.0).contains(&t) {
                    w[2] += 0.2;
                    truth_moving[k] = true;
                }
                if turns && (400.0..450.0).contains(&t) {
                    w[0] += 0.05 * (2.0 * std::f64::consts::PI * t).sin();
                    truth_moving[k] = true;
                }
                w
            })
            .collect();
        (Recording { t: (0..n).map(|k| k as f64 * dt).collect(), gyro, ..Default::default() }, truth_moving)
    }

    #[test]
    fn rest_between_turns_is_found_and_a_still_record_is_static() {
        let (rec, truth) = record(true);
        let Found::Phases(p) = detect(&rec).unwrap() else { panic!("phases expected") };
        // no moving reading is called rest, and the rest found is the true rest less a window at each end
        // of each phase (three phases: 0-100, 200-400, 450-600 s; 6 windows of 1 s)
        let wrongly_rest = (0..rec.len()).filter(|&k| truth[k] && !p.moving[k]).count();
        assert_eq!(wrongly_rest, 0);
        assert_eq!(p.intervals_s.len(), 3, "{:?}", p.intervals_s);
        assert!((p.rest_s - (450.0 - 6.0)).abs() <= 2.0, "{}", p.rest_s);
        for a in 0..3 {
            assert!((p.floor[a] / 5e-3 - 1.0).abs() < 0.1, "floor {:?}", p.floor);
        }
        assert_eq!(detect(&record(false).0).unwrap(), Found::Static);
    }

    #[test]
    fn too_little_rest_is_refused_saying_how_much() {
        let (mut rec, _) = record(true);
        // turning all but 15 s
        for (k, g) in rec.gyro.iter_mut().enumerate() {
            if k >= 1500 {
                g[2] += 0.3;
            }
        }
        let e = detect(&rec).unwrap_err();
        assert!(e.contains("s of rest") && e.contains("needs 2000 readings"), "{e}");
    }
}
