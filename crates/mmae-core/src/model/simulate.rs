//! Seeded simulator of the paper's gyro model (Eq. 1) and of a star tracker (Eq. 7, applied
//! multiplicatively so every reading is a unit quaternion).
//!
//! Random streams: one ChaCha8 generator per purpose (gyro noise, star tracker, EKF initial error), each
//! seeded from the scenario seed and a fixed stream number, so changing the star tracker does not change
//! the gyro noise, and the same seed gives the same bytes on every platform.
use super::scenario::{Scenario, StarTracker};
use crate::attitude::quat::{self, Quat};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Stream numbers of the generators derived from one seed.
pub mod streams {
    /// The gyro's noise and bias.
    pub const GYRO: u64 = 1;
    /// The star tracker's noise.
    pub const STAR_TRACKER: u64 = 2;
    /// The EKF's initial draws.
    pub const EKF_INIT: u64 = 3;
}

/// A seeded generator for one purpose.
pub fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Draws a standard normal 3-vector.
pub fn normal3(rng: &mut ChaCha8Rng) -> [f64; 3] {
    std::array::from_fn(|_| StandardNormal.sample(rng))
}

/// A gyro record, simulated or read from a file. Angles in rad, rates in rad/s, body (sensor) frame.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Where it came from (file path or "simulated").
    pub source: String,
    /// Sample times \[s\], strictly increasing.
    pub t: Vec<f64>,
    /// Gyro readings w~ [rad/s].
    pub gyro: Vec<[f64; 3]>,
    /// Truth attitude q_ref<-body per sample, `None` where the truth is missing.
    pub truth_q: Option<Vec<Option<Quat>>>,
    /// True body rate [rad/s] (simulator only).
    pub truth_rate: Option<Vec<[f64; 3]>>,
    /// True bias [rad/s] (simulator only).
    pub truth_bias: Option<Vec<[f64; 3]>>,
    /// Motion mask (BROAD's `moving` column): true where the sensor moves.
    pub moving: Option<Vec<bool>>,
    /// True per-step (Q, R) per axis [(rad/s)^2], when known.
    pub truth_qr: Option<([f64; 3], [f64; 3])>,
    /// Measured absolute attitude q_ref<-body (a star tracker's or a motion-capture system's readings) on
    /// the record's clock, in time order: a CSV's `mq_w,mq_x,mq_y,mq_z` columns at their rows (fraction 0),
    /// a bag's attitude topic at its stamps (between two samples where a stamp falls there).
    pub meas: Option<Vec<StarReading>>,
    /// The log topic the gyro readings came from (a bag's or a ULog's), `None` for a CSV or a simulation.
    pub topic: Option<String>,
}

impl Recording {
    /// Samples in the record.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// No sample.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    /// Aligns the truth to a gyro that lags it by `offset` \[s\]: truth\[k\] <- truth(t\[k\] - offset), by slerp
    /// between neighbouring truth samples (None where a neighbour is missing or outside the record). The gyro
    /// samples are left as recorded, so their noise statistics (what the bank identifies) are untouched.
    pub fn shift_truth(&mut self, offset: f64) {
        let rec = self;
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

    /// The pieces of the gyro's zero-order hold over the gyro-time interval `[a, b]` \[s\]: `(sample, seconds)`
    /// pairs, sample k holding over `[t_k, t_k+1]` (the last one over one median interval); the hold is
    /// extended at both ends of the record (the first and last readings). `hint` is a sample index at or
    /// before `a` to start the search from (0 is always valid).
    pub fn hold_pieces(&self, a: f64, b: f64, hint: usize) -> Vec<(usize, f64)> {
        let n = self.len();
        let mut out = Vec::new();
        if n == 0 || !(b > a) {
            return out;
        }
        let end = |k: usize| if k + 1 < n { self.t[k + 1] } else { f64::INFINITY };
        let start = |k: usize| if k == 0 { f64::NEG_INFINITY } else { self.t[k] };
        let mut k = hint.min(n - 1);
        while k > 0 && start(k) > a {
            k -= 1;
        }
        while end(k) <= a {
            k += 1;
        }
        let mut lo = a;
        while lo < b {
            let hi = end(k).min(b);
            if hi > lo {
                out.push((k, hi - lo));
            }
            lo = hi;
            k += 1;
            if k >= n {
                break;
            }
        }
        out
    }

    /// Median sample interval \[s\].
    pub fn dt(&self) -> f64 {
        let mut d: Vec<f64> = self.t.windows(2).map(|w| w[1] - w[0]).collect();
        crate::stats::median(&mut d)
    }
}

/// Simulates the gyro (Eq. 1) and the true attitude.
///
/// Order per sample k: reading w~\[k\] = w\[k\] + b\[k\] + eta2\[k\]; then b[k+1] = b\[k\] + eta1\[k\] and
/// q[k+1] = q\[k\] (x) exp(w\[k\] dt / 2) (the rate held over the interval, so the truth is exact).
pub fn simulate(s: &Scenario) -> Recording {
    let n = s.n_samples();
    let mut g = rng(s.seed, streams::GYRO);
    let b0 = match s.bias0 {
        Some(b) => b,
        None => normal3(&mut g).map(|x| x * s.bias0_sigma),
    };
    let sq = s.q.map(f64::sqrt);
    let sr = s.r.map(f64::sqrt);
    let mut b = b0;
    let mut q = Quat::identity();
    let (mut t, mut gyro, mut tq, mut tr, mut tb) =
        (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    for k in 0..n {
        let tk = k as f64 * s.dt;
        let w = s.profile.rate(tk);
        let e2 = normal3(&mut g);
        let e1 = normal3(&mut g);
        t.push(tk);
        // (I + M) w: scale factor, misalignment ([m x]) and non-orthogonality (symmetric)
        let (sf, m, o) = (s.scale_factor, s.misalignment, s.nonorthogonality);
        let mw = [m[1] * w[2] - m[2] * w[1], m[2] * w[0] - m[0] * w[2], m[0] * w[1] - m[1] * w[0]];
        let ow = [o[0] * w[1] + o[1] * w[2], o[0] * w[0] + o[2] * w[2], o[1] * w[0] + o[2] * w[1]];
        gyro.push(std::array::from_fn(|i| w[i] * (1.0 + sf[i]) + mw[i] + ow[i] + b[i] + sr[i] * e2[i]));
        tq.push(Some(q));
        tr.push(w);
        tb.push(b);
        for i in 0..3 {
            b[i] += sq[i] * e1[i];
        }
        q = quat::propagate(&q, &w, s.dt);
    }
    let mut rec = Recording {
        source: "simulated".into(),
        t,
        gyro,
        truth_q: Some(tq),
        truth_rate: Some(tr),
        truth_bias: Some(tb),
        moving: None,
        truth_qr: Some((s.q, s.r)),
        meas: None,
        topic: None,
    };
    if s.gyro_offset_s != 0.0 {
        // the written attitude runs ahead of the gyro: truth_file(t) = truth(t + offset); the true rate
        // and bias stay those the gyro measured
        rec.shift_truth(-s.gyro_offset_s);
    }
    rec
}

/// One star-tracker reading: where it falls in the gyro record (sample `index`, and `frac` of the interval
/// to the next sample after it) and the measured attitude q_ref<-body.
#[derive(Debug, Clone, Copy)]
pub struct StarReading {
    /// The gyro sample at or before the reading.
    pub index: usize,
    /// Fraction of the sample interval [t_index, t_index+1] at which the reading is taken, in [0, 1).
    pub frac: f64,
    /// The measured attitude q_ref<-body.
    pub q: Quat,
}

impl StarReading {
    /// A reading taken at sample `index` itself.
    pub fn at(index: usize, q: Quat) -> Self {
        StarReading { index, frac: 0.0, q }
    }

    /// A reading taken at time `tg` \[s\] of the record's clock `t` (increasing): at the sample there, or
    /// between the two samples around it; `None` outside the record.
    pub fn at_time(t: &[f64], tg: f64, q: Quat) -> Option<Self> {
        let n = t.len();
        if n == 0 || !(tg >= t[0] && tg <= t[n - 1]) {
            return None;
        }
        let j = t.partition_point(|&x| x <= tg).saturating_sub(1);
        if j + 1 >= n {
            return Some(StarReading { index: n - 1, frac: 0.0, q });
        }
        let f = (tg - t[j]) / (t[j + 1] - t[j]);
        Some(if f < 1e-9 {
            StarReading { index: j, frac: 0.0, q }
        } else if f > 1.0 - 1e-9 {
            StarReading { index: j + 1, frac: 0.0, q }
        } else {
            StarReading { index: j, frac: f, q }
        })
    }

    /// Its time \[s\] on the record's clock `t`.
    pub fn time(&self, t: &[f64]) -> f64 {
        if self.frac == 0.0 {
            t[self.index]
        } else {
            t[self.index] + self.frac * (t[self.index + 1] - t[self.index])
        }
    }
}

/// Readings taken on a reference clock that the gyro lags by `offset` \[s\] (a star tracker's, a
/// motion-capture system's; each reading at sample `index`'s time of that clock), placed on the gyro's
/// clock: at gyro time `t + offset`, between two gyro samples where it falls there. Readings that then fall
/// outside the record are dropped. The gyro's own samples are never changed.
pub fn readings_on_gyro_clock(t: &[f64], stars: &[StarReading], offset: f64) -> Vec<StarReading> {
    stars.iter().filter_map(|s| StarReading::at_time(t, s.time(t) + offset, s.q)).collect()
}

/// Star-tracker readings from a truth attitude stream: every `1/rate_hz` seconds (nearest sample with a
/// truth), q_meas = q_true (x) exp(v/2), v ~ N(0, sigma^2 I_3) (the paper's Eq. 7 noise, multiplicative).
pub fn star_readings(rec: &Recording, st: &StarTracker, seed: u64) -> Vec<StarReading> {
    let Some(truth) = rec.truth_q.as_ref() else { return Vec::new() };
    let mut g = rng(seed, streams::STAR_TRACKER);
    let period = 1.0 / st.rate_hz;
    let mut out = Vec::new();
    let mut next = rec.t.first().copied().unwrap_or(0.0);
    for (k, tk) in rec.t.iter().enumerate() {
        if *tk + 1e-9 < next {
            continue;
        }
        if let Some(q) = truth[k] {
            let v = normal3(&mut g).map(|x| x * st.sigma_rad);
            out.push(StarReading::at(k, quat::mul(&q, &quat::exp_rotvec(&v))));
            next += period;
            while next <= *tk {
                next += period;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Scenario;

    /// Increments of b have variance Q and the rate noise has variance R: Monte Carlo with a 99.9%
    /// chi-square bound. For n samples of N(0, s^2), the sample variance v satisfies
    /// (n-1) v / s^2 ~ chi2(n-1) ~ N(n-1, 2(n-1)); |v/s^2 - 1| < 3.3 sqrt(2/(n-1)) holds with 99.9%.
    #[test]
    fn increments_have_variance_q_and_noise_variance_r() {
        let mut s = Scenario::demo(7);
        s.q = [1e-8, 4e-8, 2.5e-9];
        s.r = [1e-4, 3e-5, 2e-4];
        s.profile = crate::model::RateProfile::Constant { rate: [0.1, -0.2, 0.05] };
        let rec = simulate(&s);
        let n = rec.len();
        let b = rec.truth_bias.as_ref().unwrap();
        let w = rec.truth_rate.as_ref().unwrap();
        let bound = 3.3 * (2.0 / (n as f64 - 2.0)).sqrt();
        for i in 0..3 {
            let db: Vec<f64> = b.windows(2).map(|p| p[1][i] - p[0][i]).collect();
            let e2: Vec<f64> = (0..n).map(|k| rec.gyro[k][i] - w[k][i] - b[k][i]).collect();
            for (x, var, name) in [(&db, s.q[i], "Q"), (&e2, s.r[i], "R")] {
                let m = x.iter().sum::<f64>() / x.len() as f64;
                let v = x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64;
                assert!((v / var - 1.0).abs() < bound, "axis {i} {name}: sample var {v} vs {var}, bound {bound}");
                // the mean is zero within 3.3 sigma as well
                assert!(m.abs() < 3.3 * (var / x.len() as f64).sqrt(), "axis {i} {name}: mean {m}");
            }
        }
    }

    #[test]
    fn same_seed_same_bytes_other_seed_differs() {
        let s = Scenario { duration_s: 5.0, ..Scenario::demo(42) };
        let a = simulate(&s);
        let b = simulate(&s);
        let c = simulate(&Scenario { seed: 43, ..s.clone() });
        let bits = |r: &Recording| r.gyro.iter().flat_map(|g| g.map(f64::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
        assert_ne!(bits(&a), bits(&c));
    }

    #[test]
    fn star_readings_are_unit_and_at_the_rate() {
        let s = Scenario { duration_s: 20.0, ..Scenario::demo(1) };
        let rec = simulate(&s);
        let st = StarTracker { rate_hz: 2.0, sigma_rad: 1e-3 };
        let r = star_readings(&rec, &st, 1);
        assert_eq!(r.len(), 40);
        for w in r.windows(2) {
            assert_eq!(w[1].index - w[0].index, 50);
        }
        for x in &r {
            assert!((x.q.norm() - 1.0).abs() < 1e-12);
        }
    }

    /// Readings on the gyro's clock: 13 ms late on a 10 ms clock is 1.3 samples on, a whole 20 ms is two
    /// samples exactly, and readings pushed past the record's end are dropped.
    #[test]
    fn readings_move_to_the_gyro_clock() {
        let t: Vec<f64> = (0..10).map(|k| 0.01 * k as f64).collect();
        let q = quat::identity();
        let stars = [StarReading::at(2, q), StarReading::at(8, q)];
        let g = readings_on_gyro_clock(&t, &stars, 0.013);
        assert_eq!(g.len(), 1, "the reading at 0.08 s + 13 ms falls after the last sample");
        assert_eq!(g[0].index, 3);
        assert!((g[0].frac - 0.3).abs() < 1e-9 && (g[0].time(&t) - 0.033).abs() < 1e-12, "{:?}", g[0]);
        let w = readings_on_gyro_clock(&t, &[StarReading::at(2, q), StarReading::at(6, q)], 0.02);
        assert_eq!((w[0].index, w[0].frac, w[1].index, w[1].frac), (4, 0.0, 8, 0.0));
        let e = readings_on_gyro_clock(&t, &stars, -0.004);
        assert!(e[0].index == 1 && (e[0].frac - 0.6).abs() < 1e-9, "{:?}", e[0]);
    }
}
