//! The gyro's time offset against an attitude reference, estimated from the data: against measured
//! attitude (star-tracker or motion-capture readings: [`from_stars`], what `mmae attitude` uses, reading
//! no truth) or against a truth attitude's rate ([`from_truth`], the bias channel's reference and the
//! hindsight oracle's).
//!
//! Convention (the simulator's and BROAD's): gyro reading `g[k]` is the body rate over `[t_k, t_k+1]`,
//! the rate that propagates the truth by `q[k+1] = q[k] (x) exp(g[k] dt / 2)`. A gyro that lags the truth
//! by `offset` reads the rate the truth had `offset` seconds earlier; [`Recording::shift_truth`](mmae_core::model::Recording::shift_truth)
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
use mmae_core::attitude::quat::{self, Quat};
use mmae_core::model::simulate::StarReading;
use mmae_core::model::Recording;

/// The largest offset searched \[s\].
pub const MAX_OFFSET_S: f64 = 0.1;

/// Below this peak correlation the estimate is not used (no motion to align on).
pub const MIN_CORRELATION: f64 = 0.5;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetEstimate {
    /// The gyro's lag behind the truth \[s\].
    pub offset_s: f64,
    /// Pearson correlation at the peak (1 = the gyro is the truth's rate exactly).
    pub correlation: f64,
    /// Sample pairs at the peak lag.
    pub pairs: usize,
}

/// Estimates the offset of a record with a truth attitude (module docs); `None` without one, or when
/// the truth has too few consecutive samples.
pub fn from_truth(rec: &Recording) -> Option<OffsetEstimate> {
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

/// Half-width of the 95 % interval \[s\] below which [`from_stars`] calls the offset resolved (a tenth of
/// the searched range: wider, the record holds too little motion to align on).
pub const RESOLVED_HALF_WIDTH_S: f64 = 0.1 * MAX_OFFSET_S;

/// The least contrast [`from_stars`] calls resolved: the median over the searched lags of the residual sum
/// of squares, over its minimum. Where the readings hold motion a wrong lag costs many times the reading
/// noise (BROAD: thousands); at rest the sum is flat to a percent and its minimum is where the noise put it,
/// however sharp it looks locally.
pub const MIN_CONTRAST: f64 = 1.5;

/// The gyro's lag behind measured attitude (star-tracker or motion-capture readings), estimated from the
/// gyro and those readings alone ([`from_stars`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StarOffset {
    /// The gyro's lag behind the readings' time base \[s\] (the gyro reads at t + offset the rate of t).
    pub offset_s: f64,
    /// Its standard error \[s\] (heteroskedasticity- and autocorrelation-consistent: module docs).
    pub se_s: f64,
    /// Reading pairs used.
    pub pairs: usize,
    /// RMS residual rotation per pair at the estimate and at zero offset \[rad\].
    pub rms_residual_rad: f64,
    pub rms_residual_zero_rad: f64,
    /// The constant gyro bias fitted with it [rad/s].
    pub bias_rad_s: [f64; 3],
    /// The median residual sum of squares over the searched lags, over the minimum's.
    pub contrast: f64,
    /// An interior minimum of the searched range, a 95 % half-width under [`RESOLVED_HALF_WIDTH_S`] and a
    /// contrast of at least [`MIN_CONTRAST`].
    pub resolved: bool,
}

impl StarOffset {
    /// The 95 % interval \[s\] (normal: the estimate is a least-squares fit over hundreds of pairs).
    pub fn interval95(&self) -> (f64, f64) {
        (self.offset_s - 1.96 * self.se_s, self.offset_s + 1.96 * self.se_s)
    }
}

/// The gyro's zero-order hold over the gyro-time interval `[a, b]`, integrated: each piece's rotation.
fn hold_rotations(rec: &Recording, a: f64, b: f64, hint: usize) -> impl Iterator<Item = (Quat, f64)> + '_ {
    rec.hold_pieces(a, b, hint).into_iter().map(|(j, h)| (quat::exp_rotvec(&rec.gyro[j].map(|g| g * h)), h))
}

/// One reading pair's residual rotation \[rad\] at a lag: `log(pred* (x) q_a* (x) q_b)`, `pred` the gyro
/// integrated over `[t_a + lag, t_b + lag]`.
fn pair_residual(rec: &Recording, dt: f64, a: &StarReading, b: &StarReading, lag: f64) -> [f64; 3] {
    let hint = a.index.saturating_sub(1 + (lag.abs() / dt).ceil() as usize);
    let pred = hold_rotations(rec, a.time(&rec.t) + lag, b.time(&rec.t) + lag, hint).fold(quat::identity(), |q, (e, _)| q * e);
    quat::log_rotvec(&(pred.inverse() * (a.q.inverse() * b.q)))
}

/// The pair's residual's Jacobian \[s\] with respect to a constant gyro bias b (r = r0 + J b to first order):
/// `J = sum_j h_j R(B_j)^T`, `B_j` the rotation from the end of hold piece j to the end of the interval
/// (removing `b h_j` at piece j turns the end attitude by `R(B_j)^T b h_j`). It changes little over the
/// searched lags, so it is taken at lag 0.
fn pair_jacobian(rec: &Recording, a: &StarReading, b: &StarReading) -> nalgebra::Matrix3<f64> {
    let steps: Vec<(Quat, f64)> = hold_rotations(rec, a.time(&rec.t), b.time(&rec.t), a.index).collect();
    let (mut jac, mut rest) = (nalgebra::Matrix3::zeros(), quat::identity());
    for (e, h) in steps.iter().rev() {
        jac += rest.to_rotation_matrix().matrix().transpose() * *h;
        rest = e * rest;
    }
    jac
}

/// Estimates the gyro's lag behind the readings `stars` from the gyro and the readings alone.
///
/// Between consecutive readings a and b the measured relative rotation `q_a* (x) q_b` is compared with the
/// gyro's zero-order hold integrated over `[t_a + lag, t_b + lag]` (the gyro reads late by `lag`), less a
/// constant bias fitted by linear least squares at each lag: the residual rotation `r_i(lag)`. A timing
/// error leaves `r_i ~ lag (w(t_b) - w(t_a))`, reading noise a term independent of the lag, so the sum of
/// squared residuals is smallest at the true lag. Searched on whole samples over +-[`MAX_OFFSET_S`], then on
/// tenths of a sample around the best, with a parabola through the three best. Its standard error is the
/// least-squares sandwich `V / H^2`, `H = sum g_i.g_i`, `g_i = dr_i/dlag`, `V` the long-run variance of
/// `u_i = g_i.r_i` with Bartlett weights over two lags (Newey & West, Econometrica 55:703, 1987): consecutive
/// pairs share a reading, so their residuals are correlated. Pairs more than 3 median reading intervals
/// apart (a gap in the readings) are not used. Resolved needs a sum of squares that the lag shapes
/// ([`MIN_CONTRAST`]), not only a local curvature. `None` with fewer than 3 readings.
pub fn from_stars(rec: &Recording, stars: &[StarReading]) -> Option<StarOffset> {
    use nalgebra::{Matrix3, Vector3};
    use rayon::prelude::*;
    let dt = rec.dt();
    if !(dt > 0.0) || rec.len() < 10 || stars.len() < 3 {
        return None;
    }
    let mut gaps: Vec<f64> = stars.windows(2).map(|w| w[1].time(&rec.t) - w[0].time(&rec.t)).collect();
    let med = mmae_core::stats::median(&mut gaps);
    let pairs: Vec<(StarReading, StarReading)> = stars
        .windows(2)
        .filter(|w| {
            let g = w[1].time(&rec.t) - w[0].time(&rec.t);
            g > 0.0 && g <= 3.0 * med
        })
        .map(|w| (w[0], w[1]))
        .collect();
    if pairs.len() < 3 {
        return None;
    }
    let jac: Vec<Matrix3<f64>> = pairs.par_iter().map(|(a, b)| pair_jacobian(rec, a, b)).collect();
    let residuals = |lag: f64| -> Vec<([f64; 3], Matrix3<f64>)> {
        pairs.iter().zip(&jac).map(|((a, b), j)| (pair_residual(rec, dt, a, b, lag), *j)).collect()
    };
    let fit_bias = |rs: &[([f64; 3], Matrix3<f64>)]| -> Vector3<f64> {
        let (mut ata, mut atr) = (Matrix3::zeros(), Vector3::zeros());
        for (r, j) in rs {
            ata += j.transpose() * j;
            atr += j.transpose() * Vector3::from(*r);
        }
        ata.try_inverse().map_or(Vector3::zeros(), |m| -(m * atr))
    };
    let sum_sq = |rs: &[([f64; 3], Matrix3<f64>)], b: &Vector3<f64>| -> f64 {
        rs.iter().map(|(r, j)| (Vector3::from(*r) + j * b).norm_squared()).sum()
    };
    let d = |lag: f64| -> f64 {
        let rs = residuals(lag);
        sum_sq(&rs, &fit_bias(&rs))
    };
    let lmax = (MAX_OFFSET_S / dt).ceil() as i64;
    let coarse: Vec<(f64, f64)> = (-lmax..=lmax).into_par_iter().map(|l| (l as f64 * dt, d(l as f64 * dt))).collect();
    let best = |v: &[(f64, f64)]| (0..v.len()).filter(|&i| v[i].1.is_finite()).min_by(|&a, &b| v[a].1.total_cmp(&v[b].1));
    let ic = best(&coarse)?;
    let interior = ic > 0 && ic + 1 < coarse.len();
    let fine: Vec<(f64, f64)> =
        (-15..=15).collect::<Vec<i64>>().into_par_iter().map(|s| coarse[ic].0 + s as f64 * 0.1 * dt).map(|x| (x, d(x))).collect();
    let i = best(&fine)?;
    let mut lag = fine[i].0;
    if i > 0 && i + 1 < fine.len() {
        let (dm, d0, dp) = (fine[i - 1].1, fine[i].1, fine[i + 1].1);
        let den = dm - 2.0 * d0 + dp;
        if den > 0.0 {
            lag += (0.5 * (dm - dp) / den).clamp(-1.0, 1.0) * 0.1 * dt;
        }
    }
    let rs = residuals(lag);
    let b = fit_bias(&rs);
    let h = 0.1 * dt;
    let (rp, rm) = (residuals(lag + h), residuals(lag - h));
    let at = |v: &[([f64; 3], Matrix3<f64>)], k: usize| Vector3::from(v[k].0) + v[k].1 * b;
    let (mut hh, mut u) = (0.0, Vec::with_capacity(rs.len()));
    for k in 0..rs.len() {
        let g = (at(&rp, k) - at(&rm, k)) / (2.0 * h);
        hh += g.norm_squared();
        u.push(g.dot(&at(&rs, k)));
    }
    let lagged = |l: usize| u.iter().zip(u.iter().skip(l)).map(|(a, b)| a * b).sum::<f64>();
    let v = (lagged(0) + 2.0 * (2.0 / 3.0 * lagged(1) + 1.0 / 3.0 * lagged(2))).max(0.0);
    let se = if hh > 0.0 { v.sqrt() / hh } else { f64::INFINITY };
    let n = rs.len() as f64;
    let rms = (sum_sq(&rs, &b) / n).sqrt();
    // the coarse search already holds lag 0 (whole sample 0, at index lmax)
    let rms0 = (coarse[lmax as usize].1 / n).sqrt();
    let mut ds: Vec<f64> = coarse.iter().map(|c| c.1).filter(|v| v.is_finite()).collect();
    let contrast = mmae_core::stats::median(&mut ds) / fine[i].1.min(coarse[ic].1);
    let resolved = interior && se.is_finite() && 1.96 * se <= RESOLVED_HALF_WIDTH_S && contrast >= MIN_CONTRAST;
    Some(StarOffset {
        offset_s: lag,
        se_s: se,
        pairs: rs.len(),
        rms_residual_rad: rms,
        rms_residual_zero_rad: rms0,
        bias_rad_s: [b.x, b.y, b.z],
        contrast,
        resolved,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmae_core::model::{simulate, Scenario};

    /// Simulated lags of 0, 3.5 and 12 ms (the truth written ahead of the gyro) are recovered within 0.5 ms,
    /// on hand-held-like motion (rates to 0.5 rad/s, periods of 1.7-3.1 s), with a steady bias (Q = 1e-12,
    /// ADIS16405-like) and with the demo's strongly drifting one (Q = 1e-8).
    #[test]
    fn recovers_simulated_lags() {
        let profile = mmae_core::model::RateProfile::hand_held();
        for (lag, seed, q) in
            [(0.0, 1, 1e-12), (0.0035, 2, 1e-12), (0.012, 3, 1e-12), (-0.004, 4, 1e-12), (0.0035, 5, 1e-8), (0.012, 6, 1e-8)]
        {
            let s = Scenario { duration_s: 60.0, gyro_offset_s: lag, q: [q; 3], profile: profile.clone(), ..Scenario::demo(seed) };
            let rec = simulate(&s);
            let e = from_truth(&rec).unwrap();
            assert!((e.offset_s - lag).abs() < 5e-4, "lag {lag}: estimated {} (correlation {})", e.offset_s, e.correlation);
            assert!(e.correlation > 0.9, "{e:?}");
        }
    }

    /// The star-reading estimator on the same lags, reading only the gyro and the star readings (5 Hz,
    /// 1 mrad; the truth is removed from the record it sees): within 0.5 ms, each 95 % interval holding
    /// the true lag, and resolved. A record at rest is not resolved.
    #[test]
    fn recovers_simulated_lags_from_star_readings() {
        use mmae_core::model::simulate::star_readings;
        use mmae_core::model::StarTracker;
        let profile = mmae_core::model::RateProfile::hand_held();
        let st = StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 };
        for (lag, seed, q) in
            [(0.0, 1, 1e-12), (0.0035, 2, 1e-12), (0.012, 3, 1e-12), (-0.004, 4, 1e-12), (0.0035, 5, 1e-8), (0.012, 6, 1e-8)]
        {
            let s = Scenario { duration_s: 60.0, gyro_offset_s: lag, q: [q; 3], profile: profile.clone(), ..Scenario::demo(seed) };
            let rec = simulate(&s);
            let stars = star_readings(&rec, &st, seed);
            let blind = Recording { truth_q: None, truth_rate: None, truth_bias: None, ..rec };
            let e = from_stars(&blind, &stars).unwrap();
            let (lo, hi) = e.interval95();
            assert!((e.offset_s - lag).abs() < 5e-4 && lo <= lag && lag <= hi && e.resolved, "lag {lag}: {e:?}");
        }
        let s = Scenario { duration_s: 60.0, profile: mmae_core::model::RateProfile::Static, ..Scenario::demo(7) };
        let rec = simulate(&s);
        let e = from_stars(&rec, &star_readings(&rec, &st, 7)).unwrap();
        assert!(!e.resolved, "at rest: {e:?}");
    }
}
