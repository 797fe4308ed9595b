//! The gyro's time offset against the truth attitude, estimated from the data.
//!
//! Convention (the simulator's and BROAD's): gyro reading `g[k]` is the body rate over `[t_k, t_k+1]`,
//! the rate that propagates the truth by `q[k+1] = q[k] (x) exp(g[k] dt / 2)`. A gyro that lags the truth
//! by `offset` reads the rate the truth had `offset` seconds earlier; [`crate::io::csv_in::shift_truth`]
//! undoes it by resampling the truth at `t - offset`.
//!
//! Estimate: the truth's own rate `w_t[k] = log(q[k]* (x) q[k+1]) / dt` (the same interval convention);
//! for integer lags `|L| dt <= MAX_OFFSET_S` the mean squared difference `D(L)` between the gyro
//! `g[k + L]` and `w_t[k]` after removing their mean difference (the bias), over the three axes; its
//! minimum `L*`, refined to a fraction of a sample by the parabola through `D(L* - 1), D(L*), D(L* + 1)`;
//! `offset = (L* + delta) dt`. Near the true lag `tau`, `E[D] = tau^2 E|dw/dt|^2 + noise`, a parabola
//! whose noise term does not depend on the lag, so the parabola's vertex is unbiased. (A normalised
//! correlation is not: its normalisation changes with the overlapping window and moved the peak by
//! 70 ms on a slow slew.) A record at rest has no motion to align on; [`OffsetEstimate::correlation`]
//! (the Pearson correlation at the minimum) says how much motion there was.
use crate::attitude::quat;
use crate::model::Recording;

/// The largest offset searched [s].
pub const MAX_OFFSET_S: f64 = 0.1;

/// Below this peak correlation the estimate is not used (no motion to align on).
pub const MIN_CORRELATION: f64 = 0.5;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetEstimate {
    /// The gyro's lag behind the truth [s].
    pub offset_s: f64,
    /// Pearson correlation at the peak (1 = the gyro is the truth's rate exactly).
    pub correlation: f64,
    /// Sample pairs at the peak lag.
    pub pairs: usize,
}

/// Estimates the offset of a record with a truth attitude (module docs); `None` without one, or when
/// the truth has too few consecutive samples.
pub fn estimate(rec: &Recording) -> Option<OffsetEstimate> {
    let tq = rec.truth_q.as_ref()?;
    let n = rec.len();
    let dt = rec.dt();
    if !(dt > 0.0) || n < 10 {
        return None;
    }
    let wt: Vec<Option<[f64; 3]>> = (0..n)
        .map(|k| match (tq[k], tq.get(k + 1).copied().flatten()) {
            (Some(a), Some(b)) => {
                let d = quat::error_rotvec(&a, &b);
                let h = rec.t[k + 1] - rec.t[k];
                Some(d.map(|x| x / h))
            }
            _ => None,
        })
        .collect();
    let lmax = ((MAX_OFFSET_S / dt).ceil() as i64).min(n as i64 / 4).max(1);
    let (wt, gyro) = (&wt, &rec.gyro);
    // (mean squared bias-removed difference, Pearson correlation, pairs) at lag l
    let stats = |l: i64| -> (f64, f64, usize) {
        let (mut sg, mut sw, mut c) = ([0.0; 3], [0.0; 3], 0usize);
        let pairs = || {
            (0..n).filter_map(move |k| {
                let j = k as i64 + l;
                if j < 0 || j >= n as i64 {
                    return None;
                }
                wt[k].map(|w| (gyro[j as usize], w))
            })
        };
        for (g, w) in pairs() {
            for a in 0..3 {
                sg[a] += g[a];
                sw[a] += w[a];
            }
            c += 1;
        }
        if c < 10 {
            return (f64::NAN, f64::NAN, c);
        }
        let mg = sg.map(|v| v / c as f64);
        let mw = sw.map(|v| v / c as f64);
        let (mut d2, mut sgg, mut sww, mut sgw) = (0.0, 0.0, 0.0, 0.0);
        for (g, w) in pairs() {
            for a in 0..3 {
                let (x, y) = (g[a] - mg[a], w[a] - mw[a]);
                d2 += (x - y) * (x - y);
                sgg += x * x;
                sww += y * y;
                sgw += x * y;
            }
        }
        (d2 / c as f64, sgw / (sgg * sww).sqrt(), c)
    };
    let cs: Vec<(i64, (f64, f64, usize))> = (-lmax..=lmax).map(|l| (l, stats(l))).collect();
    let (i, &(l0, (d0, c0, pairs))) =
        cs.iter().enumerate().filter(|(_, c)| c.1 .0.is_finite()).min_by(|a, b| a.1 .1 .0.total_cmp(&b.1 .1 .0))?;
    let mut delta = 0.0;
    if i > 0 && i + 1 < cs.len() {
        let (dm, dp) = (cs[i - 1].1 .0, cs[i + 1].1 .0);
        let den = dm - 2.0 * d0 + dp;
        if den > 0.0 && dm.is_finite() && dp.is_finite() {
            delta = (0.5 * (dm - dp) / den).clamp(-0.5, 0.5);
        }
    }
    Some(OffsetEstimate { offset_s: (l0 as f64 + delta) * dt, correlation: c0, pairs })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{simulate, Scenario};

    /// Simulated lags of 0, 3.5 and 12 ms (the truth written ahead of the gyro) are recovered within 0.5 ms,
    /// on hand-held-like motion (rates to 0.5 rad/s, periods of 1.7-3.1 s), with a steady bias (Q = 1e-12,
    /// ADIS16405-like) and with the demo's strongly drifting one (Q = 1e-8).
    #[test]
    fn recovers_simulated_lags() {
        let profile = crate::model::RateProfile::hand_held();
        for (lag, seed, q) in
            [(0.0, 1, 1e-12), (0.0035, 2, 1e-12), (0.012, 3, 1e-12), (-0.004, 4, 1e-12), (0.0035, 5, 1e-8), (0.012, 6, 1e-8)]
        {
            let s = Scenario { duration_s: 60.0, gyro_offset_s: lag, q: [q; 3], profile: profile.clone(), ..Scenario::demo(seed) };
            let rec = simulate(&s);
            let e = estimate(&rec).unwrap();
            assert!((e.offset_s - lag).abs() < 5e-4, "lag {lag}: estimated {} (correlation {})", e.offset_s, e.correlation);
            assert!(e.correlation > 0.9, "{e:?}");
        }
    }
}
