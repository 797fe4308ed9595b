//! The periodogram of a record (or of its first differences), binned for Whittle's likelihood.
//!
//! Whittle's approximation to a stationary Gaussian series' log-likelihood (Whittle 1953; Brockwell
//! and Davis, *Time Series: Theory and Methods*, 2nd ed., sec. 10.8): with I_j = |sum_k x_k e^{-i w_j k}|^2
//! / m the periodogram of the m values at the Fourier frequencies w_j = 2 pi j / m and S the series'
//! spectral density, ln L_W = -(m/2) ln 2 pi - sum_{0 < j < m/2} [ln S(w_j) + I_j / S(w_j)] - the
//! halves of that term at w = 0 and (m even) at pi, which have no pair. It differs from the exact
//! likelihood by O(1) edge terms against O(m) and costs one spectrum evaluation per frequency instead of
//! a filter step per reading. A model with a random walk is stationary only in its differences
//! ([`crate::model::composite::Model::differenced_spectrum`]); one without is taken on the readings
//! themselves ([`crate::model::composite::Model::stationary_spectrum`]), whose differences' spectrum
//! vanishes at zero frequency, where the record's two ends leak into the lowest ordinates. The values
//! are tapered first ([`taper`]) for the same leakage.
//!
//! **Bins.** The lowest [`SINGLE`] frequencies are kept one by one (where slow terms and the walk
//! live, and a spectrum changes fastest in relative terms); above them adjacent frequencies are pooled
//! into bins no wider than [`REL_WIDTH`] of their frequency, each bin's term c_b ln S(w_b) + (sum I) /
//! S(w_b) at its mean frequency w_b. The pooled term is exact for a spectrum constant over the bin and
//! off by O((width / curvature scale)^2) otherwise; on 1e6 readings the record's 5e5 frequencies become
//! about 2,100 bins. The bins serve the screening of a model catalogue, where a few nats do not matter;
//! the exact Kalman likelihood decides everything reported.
use rustfft::{num_complex::Complex, FftPlanner};

/// Frequencies kept one by one above zero.
pub const SINGLE: usize = 512;

/// The widest bin above [`SINGLE`], relative to its frequency.
pub const REL_WIDTH: f64 = 0.004;

/// The share of the record at each end that the taper ([`taper`]) ramps over.
pub const TAPER: f64 = 0.1;

/// The split cosine bell (Tukey window) over m values: a half cosine from 0 to 1 over the first and the
/// last [`TAPER`] of them, 1 between (Bloomfield, *Fourier Analysis of Time Series*, sec. 5.2). Why: a
/// record's two ends are a step for the periodogram, whose leakage (of order the variance / m at every
/// frequency) swamps a spectrum as small as a walk's at the lowest frequencies; the bell's leakage falls
/// with the square of the ramp's length. The periodogram is rescaled by m / sum w^2, so that its mean
/// is still the spectrum.
pub fn taper(m: usize) -> Vec<f64> {
    let ramp = ((TAPER * m as f64) as usize).max(1);
    (0..m)
        .map(|k| {
            let e = k.min(m - 1 - k);
            if e >= ramp {
                1.0
            } else {
                0.5 - 0.5 * (std::f64::consts::PI * (e as f64 + 0.5) / ramp as f64).cos()
            }
        })
        .collect()
}

/// A run of adjacent Fourier frequencies pooled.
#[derive(Debug, Clone, Copy)]
pub struct Bin {
    /// Mean angular frequency [rad/sample].
    pub omega: f64,
    /// Frequencies pooled.
    pub count: f64,
    /// Sum of their periodogram ordinates [(rad/s)^2].
    pub power: f64,
}

/// A binned periodogram.
#[derive(Debug, Clone)]
pub struct Periodogram {
    /// The bins, in frequency order.
    pub bins: Vec<Bin>,
    /// Values transformed (m).
    pub len: usize,
    /// The ordinate at zero frequency, m mean^2 (the mean is removed from every other ordinate).
    pub zero: f64,
    /// The ordinate at pi, for an even m.
    pub nyquist: Option<f64>,
}

impl Periodogram {
    /// Of the series `x` (one axis' readings, or their first differences; NaN where one is missing),
    /// its mean removed. A missing value is set to the mean (zero once it is removed): the series stays
    /// on its time grid at the cost of a slight whitening where values are missing (for screening; the
    /// exact likelihood skips them properly). `None` under 16 finite values.
    pub fn of(x: &[f64]) -> Option<Periodogram> {
        let m = x.len();
        let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
        if finite.len() < 16 {
            return None;
        }
        let mean = finite.iter().sum::<f64>() / finite.len() as f64;
        let w = taper(m);
        let norm = m as f64 / w.iter().map(|v| v * v).sum::<f64>();
        let mut buf: Vec<Complex<f64>> =
            x.iter().zip(&w).map(|(&v, t)| Complex::new(if v.is_finite() { (v - mean) * t * norm.sqrt() } else { 0.0 }, 0.0)).collect();
        FftPlanner::new().plan_fft_forward(m).process(&mut buf);
        let top = m.div_ceil(2); // frequencies 1..top-1 lie strictly below m/2
        let mut bins = Vec::new();
        let mut j = 1;
        while j < top {
            let width = if j <= SINGLE { 1 } else { ((j as f64 * REL_WIDTH) as usize).max(1) };
            let end = (j + width).min(top);
            let (mut w, mut p) = (0.0, 0.0);
            for (k, c) in buf.iter().enumerate().take(end).skip(j) {
                w += 2.0 * std::f64::consts::PI * k as f64 / m as f64;
                p += c.norm_sqr() / m as f64;
            }
            let count = (end - j) as f64;
            bins.push(Bin { omega: w / count, count, power: p });
            j = end;
        }
        let nyquist = m.is_multiple_of(2).then(|| buf[m / 2].norm_sqr() / m as f64);
        Some(Periodogram { bins, len: m, zero: m as f64 * mean * mean, nyquist })
    }

    /// Of the first differences of `z` (NaN where a reading is missing).
    pub fn of_differences(z: &[f64]) -> Option<Periodogram> {
        Periodogram::of(&z.windows(2).map(|w| w[1] - w[0]).collect::<Vec<f64>>())
    }

    /// Whittle's log-likelihood (module docs) of a spectral density `s(omega)` [(rad/s)^2, omega in
    /// rad/sample], with every term, so that the values of a series and of its differences compare:
    /// the constant -(m/2) ln 2 pi, the single ordinates at pi (m even) and at zero, the latter with
    /// the variance rate `zero_var` (the spectrum at zero plus what a random mean adds, m times its
    /// variance). NEG_INFINITY where a density is not positive and finite.
    pub fn whittle(&self, s: &dyn Fn(f64) -> f64, zero_var: f64) -> f64 {
        let single = |v: f64, i: f64| if v > 0.0 && v.is_finite() { -0.5 * (v.ln() + i / v) } else { f64::NEG_INFINITY };
        let mut ll = -0.5 * self.len as f64 * (2.0 * std::f64::consts::PI).ln() + single(zero_var, self.zero);
        if let Some(i) = self.nyquist {
            ll += single(s(std::f64::consts::PI), i);
        }
        for b in &self.bins {
            let v = s(b.omega);
            if !(v > 0.0 && v.is_finite()) {
                return f64::NEG_INFINITY;
            }
            ll -= b.count * v.ln() + b.power / v;
        }
        ll
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// The periodogram's ordinates of white noise are exponential with the variance as mean: their
    /// mean over the lowest frequencies is the variance (within 4 standard errors) and the Whittle
    /// likelihood peaks at it (argmax_s -sum c ln s + P / s = sum P / sum c); the same for the
    /// differences of a random walk (white, of variance Q). (The differences of white noise are not such
    /// a case: their spectrum vanishes at zero frequency, and the record's two ends leak into the lowest
    /// ordinates, which is why the screen uses the readings themselves for a model without a walk.)
    #[test]
    fn white_ordinates_average_to_the_spectrum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let sd = 0.3;
        let n = 100_001;
        let e: Vec<f64> = Normal::new(0.0, sd).unwrap().sample_iter(&mut rng).take(n).collect();
        let walk: Vec<f64> = e
            .iter()
            .scan(0.0, |acc, v| {
                *acc += v;
                Some(*acc)
            })
            .collect();
        for (what, pg) in
            [("white noise", Periodogram::of(&e).unwrap()), ("a walk's differences", Periodogram::of_differences(&walk).unwrap())]
        {
            let count: f64 = pg.bins.iter().map(|b| b.count).sum();
            assert_eq!(count as usize, pg.len.div_ceil(2) - 1, "{what}: every frequency strictly inside (0, pi) once");
            assert!(pg.bins.len() < 2000 && pg.bins.len() > SINGLE, "{what}: {} bins", pg.bins.len());
            let mean: f64 = pg.bins.iter().filter(|b| b.count == 1.0).map(|b| b.power).sum::<f64>() / SINGLE as f64;
            let se = sd * sd / (SINGLE as f64).sqrt();
            assert!((mean - sd * sd).abs() < 4.0 * se, "{what}: mean ordinate {mean} against {}", sd * sd);
            let best = (1..400)
                .map(|i| sd * sd * (0.9 + 0.0005 * i as f64))
                .max_by(|a, b| pg.whittle(&|_| *a, *a).total_cmp(&pg.whittle(&|_| *b, *b)))
                .unwrap();
            assert!((best / (sd * sd) - 1.0).abs() < 0.02, "{what}: Whittle's optimum {best} against {}", sd * sd);
        }
    }

    #[test]
    fn too_short_or_all_missing_gives_none() {
        assert!(Periodogram::of(&[1.0; 10]).is_none() && Periodogram::of_differences(&[1.0; 16]).is_none());
        assert!(Periodogram::of(&[f64::NAN; 100]).is_none());
    }
}
