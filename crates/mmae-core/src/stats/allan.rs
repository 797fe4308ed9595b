//! Overlapping Allan deviation of a rate record, its confidence intervals and the IEEE Std 952
//! coefficients, and the Allan deviation implied by the paper's noise model.
//!
//! Definitions (IEEE Std 952-1997 Annex C; NIST SP 1065, W. J. Riley 2008, Sec. 5.2.4): for rate samples
//! y[0..n] [rad/s] at interval tau0 and the cumulative sum c\[0\] = 0, c\[k\] = y\[0\] + ... + y[k-1] (the angle
//! in units of tau0), the overlapping Allan variance at averaging factor m (tau = m tau0) is
//!
//!   AVAR(m) = sum_{i=0}^{N-2m-1} (c[i+2m] - 2 c[i+m] + c\[i\])^2 / (2 m^2 (N - 2m)),   N = n + 1,
//!
//! the estimator allantools' `oadev` computes (frequency data in, its phase = c tau0 with a leading 0).
//! The first reading is subtracted before the sum ([`CumSum`], the one cumulative sum of the in-memory
//! and the streamed paths): a constant cancels exactly in the second difference, and the angle then
//! stays near zero, so the sum loses no digits to a large bias (agreement with allantools on the same
//! samples: tests/peers.rs, 1e-9 relative).
//!
//! Confidence intervals: chi-square with the equivalent degrees of freedom (EDF) of the noise type that
//! dominates at each tau. The noise type is identified by the lag-1 autocorrelation of the m-averaged
//! rate (Riley & Greenhall, "Power law noise identification using the lag 1 autocorrelation", 2004;
//! SP 1065 Sec. 5.6); the EDF is SP 1065's Table 5 for the overlapping Allan variance (after Howe, Allan
//! & Barnes 1981), the approximations IEEE 952 Annex C and Stable32 use. The interval is
//! [sigma sqrt(edf / chi2_{(1+c)/2}), sigma sqrt(edf / chi2_{(1-c)/2})] for confidence c.
use super::special::chi2_quantile;
use rayon::prelude::*;

/// Power-law exponents alpha of the rate's spectrum S_y(f) ~ f^alpha: white PM (+2), flicker PM (+1),
/// white rate noise / angle random walk (0), flicker rate noise / bias instability (-1), rate random walk
/// (-2).
pub type Alpha = i32;

/// The Allan deviation of one axis.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AllanAxis {
    /// Averaging factors m.
    pub m: Vec<usize>,
    /// Averaging times tau = m tau0 \[s\].
    pub tau_s: Vec<f64>,
    /// Overlapping Allan deviation [rad/s].
    pub adev: Vec<f64>,
    /// Its confidence interval's lower end [rad/s].
    pub lo: Vec<f64>,
    /// Its confidence interval's upper end [rad/s].
    pub hi: Vec<f64>,
    /// Equivalent degrees of freedom.
    pub edf: Vec<f64>,
    /// The noise type the degrees of freedom assume.
    pub alpha: Vec<Alpha>,
    /// The confidence `lo` and `hi` hold at, each tau on its own (e.g. 0.95).
    pub confidence: f64,
}

/// Log-spaced averaging factors m = 1 .. floor(n / 4), about `per_decade` per decade, each m once.
pub fn averaging_factors(n: usize, per_decade: usize) -> Vec<usize> {
    let max = (n / 4).max(1);
    let mut out: Vec<usize> = Vec::new();
    let steps = ((max as f64).log10() * per_decade.max(1) as f64).ceil() as usize;
    for i in 0..=steps {
        let m = (10f64.powf(i as f64 / per_decade.max(1) as f64)).round() as usize;
        let m = m.clamp(1, max);
        if out.last() != Some(&m) {
            out.push(m);
        }
    }
    out
}

/// The overlapping Allan variance [(rad/s)^2] at factor `m` from the cumulative sum `c` (module docs);
/// eight interleaved accumulators so the loop vectorises (plain `x * x + acc`: `f64::mul_add` is a library
/// call on targets built without FMA, 10x slower here).
pub fn oavar_from_cumsum(c: &[f64], m: usize) -> f64 {
    let n = c.len() - 2 * m;
    let (a, b, d) = (&c[..n], &c[m..m + n], &c[2 * m..2 * m + n]);
    let mut acc = [0.0f64; 8];
    let chunks = n / 8;
    for k in 0..chunks {
        for l in 0..8 {
            let i = k * 8 + l;
            let x = d[i] - 2.0 * b[i] + a[i];
            acc[l] += x * x;
        }
    }
    let mut s: f64 = acc.iter().sum();
    for i in chunks * 8..n {
        let x = d[i] - 2.0 * b[i] + a[i];
        s += x * x;
    }
    s / (2.0 * (m * m) as f64 * n as f64)
}

/// Fewest m-averages the lag-1 noise identification uses (Riley & Greenhall recommend at least 30).
pub const MIN_ID_POINTS: usize = 30;

/// The dominant power-law noise at averaging factor m from the lag-1 autocorrelation of the m-averaged
/// rate (Riley & Greenhall 2004, frequency data, d_max = 2): difference the series d times until
/// rho = r1 / (1 + r1) < 0.25, then alpha = -round(2 rho) - 2 d. `None` with fewer than
/// [`MIN_ID_POINTS`] averages.
pub fn noise_id(y: &[f64], m: usize) -> Option<Alpha> {
    noise_id_from_cumsum(&CumSum::of(y).c, m)
}

/// [`noise_id`] from the cumulative sum: the non-overlapping m-averages are (c[(j+1) m] - c[j m]) / m, so
/// the work is n / m, not n.
pub fn noise_id_from_cumsum(c: &[f64], m: usize) -> Option<Alpha> {
    let blocks = (c.len() - 1) / m;
    let mut x: Vec<f64> = (0..blocks).map(|j| (c[(j + 1) * m] - c[j * m]) / m as f64).collect();
    if x.len() < MIN_ID_POINTS {
        return None;
    }
    let mut d = 0;
    loop {
        let r1 = super::whiteness::acf(&x, 1)[0];
        let rho = r1 / (1.0 + r1);
        if rho < 0.25 || d >= 2 {
            return Some((-(2.0 * rho).round() as i32 - 2 * d).clamp(-2, 2));
        }
        x = x.windows(2).map(|w| w[1] - w[0]).collect();
        d += 1;
    }
}

/// Equivalent degrees of freedom of the overlapping Allan variance at factor m for noise `alpha`, with
/// N = n + 1 phase points: NIST SP 1065 Table 5 (after Howe, Allan & Barnes 1981).
pub fn edf_oavar(n_phase: usize, m: usize, alpha: Alpha) -> f64 {
    let (n, m) = (n_phase as f64, m as f64);
    let edf = match alpha {
        2 => (n + 1.0) * (n - 2.0 * m) / (2.0 * (n - m)),
        1 => (((n - 1.0) / (2.0 * m)).ln() * ((2.0 * m + 1.0) * (n - 1.0) / 4.0).ln()).sqrt().exp(),
        0 => (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n) * (4.0 * m * m / (4.0 * m * m + 5.0)),
        -1 if m < 1.5 => 2.0 * (n - 2.0) / (2.3 * n - 4.9),
        -1 => 5.0 * n * n / (4.0 * m * (n + 3.0 * m)),
        _ => (n - 2.0) / (m * (n - 3.0).powi(2)) * ((n - 1.0).powi(2) - 3.0 * m * (n - 1.0) + 4.0 * m * m),
    };
    edf.max(1e-3)
}

/// The overlapping Allan deviation of rate samples `y` [rad/s] at interval `tau0` \[s\], at factors `ms`,
/// with `confidence` (e.g. 0.95) chi-square intervals. The sums for the factors run on the cores.
pub fn allan_axis(y: &[f64], tau0: f64, ms: &[usize], confidence: f64) -> AllanAxis {
    allan_from_cumsum(&CumSum::of(y).c, tau0, ms, confidence)
}

/// The cumulative sum of one axis' readings, built as they arrive (a streamed reader feeds [`CumSum::push`])
/// or from a slice ([`CumSum::of`]): c\[0\] = 0, c\[k\] = sum of (y\[j\] - y\[0\]) for j < k. Centred on the first
/// reading (the mean is unknown until the end of a stream): the angle then drifts by the mean's distance
/// from one reading, a few noise sigmas, so a large bias costs no digits.
#[derive(Debug, Clone, Default)]
pub struct CumSum {
    /// The running sums of the readings (c\[0\] = 0), about the first reading.
    pub c: Vec<f64>,
    origin: Option<f64>,
    acc: f64,
}

impl CumSum {
    /// The sums of `y`.
    pub fn of(y: &[f64]) -> CumSum {
        let mut s = CumSum { c: Vec::with_capacity(y.len() + 1), ..Default::default() };
        y.iter().for_each(|&v| s.push(v));
        s
    }

    /// Adds one reading.
    pub fn push(&mut self, y: f64) {
        let o = *self.origin.get_or_insert(y);
        if self.c.is_empty() {
            self.c.push(0.0);
        }
        self.acc += y - o;
        self.c.push(self.acc);
    }
}

/// [`allan_axis`] from a cumulative sum (length n + 1, c\[0\] = 0; any constant subtracted from the readings
/// first, see [`CumSum`]).
pub fn allan_from_cumsum(c: &[f64], tau0: f64, ms: &[usize], confidence: f64) -> AllanAxis {
    let n_phase = c.len();
    let ms: Vec<usize> = ms.iter().copied().filter(|&m| m >= 1 && 2 * m < n_phase).collect();
    let avar: Vec<f64> = ms.par_iter().map(|&m| oavar_from_cumsum(c, m)).collect();
    // noise type per factor; where too few averages remain, the last identified type carries on
    let ids: Vec<Option<Alpha>> = ms.par_iter().map(|&m| noise_id_from_cumsum(c, m)).collect();
    let mut alpha = Vec::with_capacity(ms.len());
    let mut last = 0;
    for id in ids {
        last = id.unwrap_or(last);
        alpha.push(last);
    }
    let mut out = AllanAxis { m: ms.clone(), tau_s: ms.iter().map(|&m| m as f64 * tau0).collect(), confidence, ..Default::default() };
    for (k, &m) in ms.iter().enumerate() {
        let sd = avar[k].sqrt();
        let edf = edf_oavar(n_phase, m, alpha[k]);
        let (lo, hi) = chi2_interval(sd, edf, confidence);
        out.adev.push(sd);
        out.lo.push(lo);
        out.hi.push(hi);
        out.edf.push(edf);
    }
    out.alpha = alpha;
    out
}

/// The chi-square interval [rad/s] of an Allan deviation `adev` with `edf` equivalent degrees of freedom at
/// `confidence` (module docs): [adev sqrt(edf / chi2_{(1+c)/2}), adev sqrt(edf / chi2_{(1-c)/2})].
pub fn chi2_interval(adev: f64, edf: f64, confidence: f64) -> (f64, f64) {
    let (plo, phi) = (0.5 * (1.0 - confidence), 0.5 * (1.0 + confidence));
    (adev * (edf / chi2_quantile(phi, edf)).sqrt(), adev * (edf / chi2_quantile(plo, edf)).sqrt())
}

/// The confidence each of `k` intervals needs for all `k` to hold together with probability at least
/// `confidence`, whatever their dependence (Bonferroni's inequality: 1 - (1 - c) / k).
pub fn simultaneous_confidence(confidence: f64, k: usize) -> f64 {
    1.0 - (1.0 - confidence) / k.max(1) as f64
}

/// A model's Allan deviation band against the data's intervals ([`band_check`]).
///
/// Why two tests. The data's intervals hold each tau on its own at `data.confidence`, so a correct model's
/// curve falls outside some of 26 of them in most records: in the test
/// `intervals_cover_and_the_simultaneous_band_holds_for_a_correct_model` (200 simulated 1e6-reading
/// records each of the ADIS16405 x axis' wn+gm+ma and of the Monte Carlo's wn+rw+gm), the true curve
/// missed at least one of the 26 taus in 0.01-1000 s in 60.5 % and 51.5 % of records, though each
/// interval covered at its 95 % (5.5 % and 3.9 % of the tau-tests outside). The simultaneous intervals
/// hold for all checked taus together: a correct model misses them in at most 1 - confidence of
/// records (Bonferroni), measured 7.0 % and 3.5 % (+-1.5 %: the binomial standard error of 200 records).
#[derive(Debug, Clone, PartialEq)]
pub struct BandCheck {
    /// The taus checked.
    pub checked: usize,
    /// The confidence of the data's intervals, each tau on its own.
    pub confidence: f64,
    /// The shortest and longest tau checked \[s\] (the record's taus inside the range asked for; (0, 0) when
    /// none is).
    pub taus_s: (f64, f64),
    /// Taus \[s\] where the model's band misses the data's interval (both are uncertain, so they must
    /// overlap).
    pub outside: Vec<f64>,
    /// Taus \[s\] where the model's posterior mean alone lies outside the data's interval (stricter).
    pub mean_outside: Vec<f64>,
    /// Taus \[s\] where the band misses the data's simultaneous intervals: all `checked` taus together at
    /// `confidence` (each at [`simultaneous_confidence`]).
    pub outside_simultaneous: Vec<f64>,
}

impl BandCheck {
    /// The per-tau confidence of the simultaneous intervals.
    pub fn per_tau_simultaneous(&self) -> f64 {
        simultaneous_confidence(self.confidence, self.checked)
    }
}

/// Checks a model's Allan deviation band (`lo`, `hi` [rad/s], posterior `mean`, at the data's taus) against
/// the data's intervals at the taus within `range` \[s\] (ends included, to 0.1 %).
pub fn band_check(data: &AllanAxis, mean: &[f64], lo: &[f64], hi: &[f64], range: (f64, f64)) -> BandCheck {
    let in_range: Vec<usize> =
        (0..data.tau_s.len()).filter(|&k| data.tau_s[k] >= range.0 * 0.999 && data.tau_s[k] <= range.1 * 1.001).collect();
    let meets = |k: usize, (dlo, dhi): (f64, f64)| hi[k] >= dlo && lo[k] <= dhi;
    let c_sim = simultaneous_confidence(data.confidence, in_range.len());
    BandCheck {
        checked: in_range.len(),
        confidence: data.confidence,
        taus_s: match (in_range.first(), in_range.last()) {
            (Some(&a), Some(&b)) => (data.tau_s[a], data.tau_s[b]),
            _ => (0.0, 0.0),
        },
        outside: in_range.iter().filter(|&&k| !meets(k, (data.lo[k], data.hi[k]))).map(|&k| data.tau_s[k]).collect(),
        mean_outside: in_range.iter().filter(|&&k| !(mean[k] >= data.lo[k] && mean[k] <= data.hi[k])).map(|&k| data.tau_s[k]).collect(),
        outside_simultaneous: in_range
            .iter()
            .filter(|&&k| !meets(k, chi2_interval(data.adev[k], data.edf[k], c_sim)))
            .map(|&k| data.tau_s[k])
            .collect(),
    }
}

/// An IEEE 952 coefficient read off the Allan deviation, with the interval of the point it was read at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficient {
    /// The coefficient.
    pub value: f64,
    /// The lower end of the interval of the point it was read at.
    pub lo: f64,
    /// Its upper end.
    pub hi: f64,
    /// The averaging time it was read at \[s\].
    pub tau_s: f64,
    /// The local log-log slope there.
    pub slope: f64,
}

/// The three IEEE Std 952 coefficients (Annex C, Table C.1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Coefficients {
    /// Angle random walk N [rad/s/sqrt(Hz) = rad/sqrt(s)]: the -1/2 slope line at tau = 1 s.
    pub n: Option<Coefficient>,
    /// Bias instability B [rad/s]: the flat minimum / sqrt(2 ln 2 / pi); `None` where the record shows no
    /// minimum (the curve still falls at its longest averaging time, or only rises).
    pub b: Option<Coefficient>,
    /// Where the curve still falls at the longest averaging time: the upper bound on B that gives [rad/s]
    /// (its last point / sqrt(2 ln 2 / pi), at that point's upper 95 % limit).
    pub b_below: Option<f64>,
    /// Rate random walk K [rad/s^2/sqrt(Hz) = rad/s/sqrt(s)]: the +1/2 slope line at tau = 3 s.
    pub k: Option<Coefficient>,
}

/// Averaging times after the smallest Allan deviation that a bias-instability minimum needs (the curve
/// must rise again before the record ends; a minimum at the last tau is not a minimum).
pub const MIN_RISING_POINTS: usize = 2;

/// Largest distance of the local slope from -1/2 or +1/2 at which N or K is still read.
pub const SLOPE_TOLERANCE: f64 = 0.15;

/// Local log-log slope of the Allan deviation at each point (least squares over the point and up to two
/// neighbours on each side).
pub fn local_slopes(a: &AllanAxis) -> Vec<f64> {
    let n = a.tau_s.len();
    (0..n)
        .map(|k| {
            let (lo, hi) = (k.saturating_sub(2), (k + 2).min(n.saturating_sub(1)));
            let xs: Vec<f64> = (lo..=hi).map(|j| a.tau_s[j].ln()).collect();
            let ys: Vec<f64> = (lo..=hi).map(|j| a.adev[j].ln()).collect();
            let (mx, my) = (xs.iter().sum::<f64>() / xs.len() as f64, ys.iter().sum::<f64>() / ys.len() as f64);
            let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
            let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
            if sxx > 0.0 {
                sxy / sxx
            } else {
                0.0
            }
        })
        .collect()
}

/// sqrt(2 ln 2 / pi): the flicker floor of the Allan deviation per unit bias instability.
pub const FLICKER_FLOOR: f64 = 0.664_282_626_5;

/// N, B and K (IEEE Std 952 Annex C): N where the slope is closest to -1/2 (left of the minimum), scaled
/// to tau = 1 s (N = sigma sqrt(tau)); B from the minimum where there is one ([`MIN_RISING_POINTS`]); K where the slope is closest to +1/2 (right of
/// the minimum), scaled to tau = 3 s (K = sigma sqrt(3 / tau)). N or K is `None` when no point's slope is
/// within [`SLOPE_TOLERANCE`] of its value: the record shows no such region (a rate random walk hidden
/// under the bias instability, for one).
pub fn coefficients(a: &AllanAxis) -> Coefficients {
    if a.adev.is_empty() {
        return Coefficients::default();
    }
    let s = local_slopes(a);
    let imin = (0..a.adev.len()).min_by(|&i, &j| a.adev[i].total_cmp(&a.adev[j])).unwrap_or(0);
    let read = |k: usize, scale: f64| Coefficient {
        value: a.adev[k] * scale,
        lo: a.lo[k] * scale,
        hi: a.hi[k] * scale,
        tau_s: a.tau_s[k],
        slope: s[k],
    };
    let pick = |range: std::ops::Range<usize>, target: f64| {
        range.min_by(|&i, &j| (s[i] - target).abs().total_cmp(&(s[j] - target).abs())).filter(|&k| (s[k] - target).abs() <= SLOPE_TOLERANCE)
    };
    // a minimum is one with points on both sides: [`MIN_RISING_POINTS`] after it, one before
    let len = a.adev.len();
    let minimum = imin > 0 && imin + MIN_RISING_POINTS < len;
    Coefficients {
        n: pick(0..imin + 1, -0.5).map(|k| read(k, a.tau_s[k].sqrt())),
        b: minimum.then(|| read(imin, 1.0 / FLICKER_FLOOR)),
        b_below: (!minimum && imin + 1 == len).then(|| a.hi[len - 1] / FLICKER_FLOOR),
        k: pick(imin..len, 0.5).map(|k| read(k, (3.0 / a.tau_s[k]).sqrt())),
    }
}

/// The Allan variance [(rad/s)^2] implied by the paper's model at factor m: white rate noise of variance
/// R per sample gives R / m; a bias random walk with increments of variance Q per sample gives
/// Q (2 m^2 + 1) / (6 m) (the second difference of the m-averages weights the increments 1, 2, .., m, ..,
/// 1; sum of squares m (2 m^2 + 1) / 3, over m^2, halved). For large m these are the continuous forms
/// N^2 / tau and K^2 tau / 3 with N^2 = R tau0, K^2 = Q / tau0.
pub fn model_avar(q: f64, r: f64, m: usize) -> f64 {
    let m = m as f64;
    r / m + q * (2.0 * m * m + 1.0) / (6.0 * m)
}

/// The Allan variance [(rad/s)^2] at factor m of a first-order Gauss-Markov term of stationary variance
/// `var` and lag-1 correlation phi = exp(-dt / tau): with autocovariance var phi^|l|,
/// AVAR = Var(mean of m) - Cov(adjacent means)
///      = var / m^2 [ m (1 + phi) / (1 - phi) - 2 phi (1 - phi^m) / (1 - phi)^2 - phi (1 - phi^m)^2 / (1 - phi)^2 ].
/// For m (1 - phi) < 1e-5 the bracket cancels to rounding and the term is a random walk to that order
/// (relative error <= 1e-5): var (1 - phi^2) (2 m^2 + 1) / (6 m) ([`model_avar`]).
pub fn gm_avar(var: f64, tau: f64, dt: f64, m: usize) -> f64 {
    let u = -(-dt / tau).exp_m1(); // 1 - phi
    let mf = m as f64;
    if mf * u < 1e-5 {
        return model_avar(var * -(-2.0 * dt / tau).exp_m1(), 0.0, m);
    }
    let phi = 1.0 - u;
    let v = -(-mf * dt / tau).exp_m1(); // 1 - phi^m
    var / (mf * mf) * (mf * (1.0 + phi) / u - (2.0 * phi * v + phi * v * v) / (u * u))
}

/// The Allan variance [(rad/s)^2] at factor m of a damped oscillation of stationary variance `var`,
/// frequency `freq` \[Hz\] and damping time `tau` \[s\]: its autocovariance var Re(mu^|l|) with the complex
/// pole mu = rho e^{i w}, rho = exp(-dt / tau), w = 2 pi freq dt, is [`gm_avar`]'s with phi -> mu, and
/// the Allan variance is linear in the autocovariance, so it is the real part of [`gm_avar`]'s closed
/// form at mu (where m |1 - mu| < 1e-5 the same random-walk limit).
pub fn osc_avar(var: f64, freq: f64, tau: f64, dt: f64, m: usize) -> f64 {
    use nalgebra::Complex;
    let w = 2.0 * std::f64::consts::PI * freq * dt;
    let mu = Complex::from_polar((-dt / tau).exp(), w);
    // 1 - r e^{ix} = (1 - r) + r 2 sin^2(x/2) - i r sin x, without cancellation for r -> 1, x -> 0
    let one_minus = |lnr: f64, x: f64| {
        let r = lnr.exp();
        Complex::new(-lnr.exp_m1() + r * 2.0 * (0.5 * x).sin().powi(2), -r * x.sin())
    };
    let u = one_minus(-dt / tau, w);
    let mf = m as f64;
    if mf * u.norm() < 1e-5 {
        return model_avar(var * -(-2.0 * dt / tau).exp_m1(), 0.0, m);
    }
    let v = one_minus(-mf * dt / tau, mf * w);
    let bracket = (1.0 + mu) * mf / u - (2.0 * mu * v + mu * v * v) / (u * u);
    var / (mf * mf) * bracket.re
}

/// The Allan variance [(rad/s)^2] at factor m of a composite model ([`crate::model::composite`]) with
/// parameters `theta` at interval `dt` \[s\]: the sum of its independent components' — white noise R / m,
/// random walk Q (2 m^2 + 1) / (6 m) ([`model_avar`]), each Gauss-Markov term ([`gm_avar`]), and
/// quantization 3 Qn / m^2 (the m-average of u\[k\] - u[k-1] is (u\[end\] - u[start-1]) / m; the difference
/// of two adjacent ones has variance 6 Qn / m^2, halved), and the moving average (4 m - 3) Ma / m^2 (the
/// block sum of u\[k\] + u[k-1] has variance (4 m - 2) Ma, adjacent sums covary by Ma: (2 (4 m - 2) Ma -
/// 2 Ma) / (2 m^2)), and each oscillation ([`osc_avar`]).
pub fn composite_avar(model: &crate::model::composite::Model, theta: &[f64], dt: f64, m: usize) -> f64 {
    use crate::model::composite::Component;
    model
        .split(theta)
        .map(|(c, t)| match c {
            Component::Wn => model_avar(0.0, t[0], m),
            Component::Rw => model_avar(t[0], 0.0, m),
            Component::Gm => gm_avar(t[0], t[1], dt, m),
            Component::Osc => osc_avar(t[0], t[1], t[2], dt, m),
            Component::Ma => (4.0 * m as f64 - 3.0) * t[0] / (m * m) as f64,
            Component::Qn => 3.0 * t[0] / (m * m) as f64,
        })
        .sum()
}

/// The `p`-quantile of (value, weight) pairs sorted by value, weights summing to 1: the first value where
/// the cumulative weight reaches p.
pub fn weighted_quantile(v: &[(f64, f64)], p: f64) -> f64 {
    let mut acc = 0.0;
    for (x, w) in v {
        acc += w;
        if acc >= p {
            return *x;
        }
    }
    v.last().map_or(f64::NAN, |x| x.0)
}

/// The weighted mean and the `p_lo`, `p_hi` weighted quantiles of (value, weight) pairs, weights summing
/// to 1: one tau of a model's Allan deviation band under a posterior ([`model_band`], and the composite
/// models' `allan_check`).
pub fn weighted_band(mut v: Vec<(f64, f64)>, p_lo: f64, p_hi: f64) -> (f64, f64, f64) {
    let mean = v.iter().map(|(x, w)| x * w).sum();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    (mean, weighted_quantile(&v, p_lo), weighted_quantile(&v, p_hi))
}

/// The model's Allan deviation under a posterior over (Q, R) hypotheses: at each factor, the
/// `(1 - c)/2` and `(1 + c)/2` weighted quantiles of sqrt(model_avar) over the hypotheses (the credible
/// band), and its posterior mean.
pub fn model_band(q: &[f64], r: &[f64], w: &[f64], ms: &[usize], credible: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let total: f64 = w.iter().sum();
    let (mut mean, mut lo, mut hi) = (Vec::new(), Vec::new(), Vec::new());
    for &m in ms {
        let v: Vec<(f64, f64)> = (0..q.len()).filter(|&i| w[i] > 0.0).map(|i| (model_avar(q[i], r[i], m).sqrt(), w[i] / total)).collect();
        let (mu, l, h) = weighted_band(v, 0.5 * (1.0 - credible), 0.5 * (1.0 + credible));
        mean.push(mu);
        lo.push(l);
        hi.push(h);
    }
    (mean, lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::simulate::{normal3, rng};

    fn white(n: usize, sigma: f64, seed: u64) -> Vec<f64> {
        let mut g = rng(seed, 1);
        (0..n).map(|_| sigma * normal3(&mut g)[0]).collect()
    }

    /// The cumulative-sum estimator against the definition computed directly from the m-averages
    /// (overlapping: every start i) of a short zero-mean record; the estimator also on the same record
    /// plus a bias of 1e3 noise sigmas (a constant cancels in the definition, and the first-reading
    /// centring keeps the digits).
    #[test]
    fn oavar_equals_the_definition() {
        let y = white(500, 0.3, 4);
        for bias in [0.0, 300.0] {
            let c = CumSum::of(&y.iter().map(|v| v + bias).collect::<Vec<f64>>()).c;
            for m in [1, 3, 17, 100] {
                let n = y.len();
                let avg = |i: usize| y[i..i + m].iter().sum::<f64>() / m as f64;
                let terms: Vec<f64> = (0..=n - 2 * m).map(|i| (avg(i + m) - avg(i)).powi(2)).collect();
                let direct = terms.iter().sum::<f64>() / (2.0 * terms.len() as f64);
                let fast = oavar_from_cumsum(&c, m);
                assert!((fast / direct - 1.0).abs() < 1e-12, "bias {bias}, m {m}: {fast} vs {direct}");
            }
        }
    }

    /// White rate noise: E[AVAR(m)] = R / m (the model's closed form with Q = 0); the estimate lies within
    /// its 95 % interval at (almost) every tau, the noise is identified as white (alpha = 0), and N is
    /// sigma sqrt(tau0) within 3 %.
    #[test]
    fn white_noise_adev_model_and_intervals() {
        let (sigma, tau0) = (0.01, 0.01);
        let y = white(400_000, sigma, 7);
        let ms = averaging_factors(y.len(), 5);
        let a = allan_axis(&y, tau0, &ms, 0.95);
        let inside = (0..ms.len()).filter(|&k| (a.lo[k]..=a.hi[k]).contains(&model_avar(0.0, sigma * sigma, a.m[k]).sqrt())).count();
        // 95 % intervals, correlated across tau: allow two misses
        assert!(inside + 2 >= ms.len(), "{inside} of {} inside", ms.len());
        assert!(a.alpha.iter().take(ms.len() - 3).all(|&al| al == 0), "{:?}", a.alpha);
        let c = coefficients(&a);
        let n = c.n.expect("white noise has a -1/2 slope");
        assert!((n.value / (sigma * tau0.sqrt()) - 1.0).abs() < 0.03, "{n:?}");
    }

    /// The discrete random-walk Allan variance Q (2 m^2 + 1) / (6 m) against a Monte Carlo mean over
    /// records (mean of 200 estimates, each with EDF > 50: 3 % relative is > 4 standard errors).
    #[test]
    fn random_walk_model_avar_matches_monte_carlo() {
        let (q, m, n) = (1e-6f64, 5usize, 4000);
        let mut acc = 0.0;
        let runs = 200;
        for s in 0..runs {
            let inc = white(n, q.sqrt(), 100 + s);
            let mut b = 0.0;
            let y: Vec<f64> = inc
                .iter()
                .map(|e| {
                    b += e;
                    b
                })
                .collect();
            acc += oavar_from_cumsum(&CumSum::of(&y).c, m);
        }
        let mc = acc / runs as f64;
        let model = model_avar(q, 0.0, m);
        assert!((mc / model - 1.0).abs() < 0.03, "Monte Carlo {mc} vs model {model}");
    }

    /// Noise identification on the power laws it must tell apart: white (0) and random walk (-2).
    #[test]
    fn lag1_noise_identification() {
        let y = white(100_000, 1.0, 9);
        assert_eq!(noise_id(&y, 10), Some(0));
        let mut b = 0.0;
        let rw: Vec<f64> = y
            .iter()
            .map(|e| {
                b += e;
                b
            })
            .collect();
        assert_eq!(noise_id(&rw, 10), Some(-2));
        assert_eq!(noise_id(&y[..100], 10), None);
    }

    /// The Gauss-Markov, oscillation, quantization and moving-average closed forms against the definition's double sum over the
    /// autocovariance (AVAR = sum_{|l|<m} (m - |l|) gamma(l) / m^2 - sum_{l=1}^{2m-1} min(l, 2m - l) gamma(l) / m^2),
    /// for fast, slow and near-random-walk terms.
    #[test]
    fn composite_avar_equals_the_autocovariance_sum() {
        use crate::model::composite::Model;
        let dt = 0.01;
        for (name, theta) in [
            ("wn+gm", vec![1e-4, 2e-8, 0.05]),
            ("wn+gm", vec![1e-4, 2e-8, 30.0]),
            ("wn+gm", vec![0.0, 2e-8, 3e4]),
            ("wn+qn", vec![1e-6, 3e-5]),
            ("wn+ma", vec![1e-6, 3e-5]),
            ("wn+osc", vec![1e-6, 3e-5, 20.0, 0.3]),
            ("wn+osc", vec![1e-6, 3e-5, 0.7, 40.0]),
            ("wn+osc", vec![0.0, 2e-8, 0.001, 3e4]),
        ] {
            let model = Model::parse(name).unwrap();
            for m in [1usize, 2, 7, 100, 1000] {
                let g = |l: usize| model.stationary_autocov(&theta, dt, l);
                let mf = m as f64;
                let var_mean: f64 = g(0) / mf + 2.0 * (1..m).map(|l| (mf - l as f64) * g(l)).sum::<f64>() / (mf * mf);
                let cov: f64 = (1..2 * m).map(|l| (l.min(2 * m - l)) as f64 * g(l)).sum::<f64>() / (mf * mf);
                let direct = var_mean - cov;
                let got = composite_avar(&model, &theta, dt, m);
                assert!((got - direct).abs() <= 2e-5 * direct.abs() + 1e-25, "{name} {theta:?} m {m}: {got} vs {direct}");
            }
        }
    }

    /// The intervals' coverage, and the two band tests, on records of a correct model (Monte Carlo:
    /// 200 records of 1e6 readings at 100 Hz per model; the true curve as a band of zero width; the 26
    /// taus in 0.01-1000 s). Two models: the ADIS16405 x axis' wn+gm+ma (docs/composite.md) and the composite Monte
    /// Carlo's wn+rw+gm (tests/composite.rs).
    /// - Each interval covers at its 95 %: over the 26 x 200 tests the fraction outside is within
    ///   [3 %, 7 %]. The tests of one record are correlated, so the pooled fraction's standard error is
    ///   larger than binomial's 0.3 %; +-2 % is over 4 record-level standard errors (one record's miss
    ///   count has sd ~1.5, so the mean of 200 has 0.11 of 26 taus, 0.4 %).
    /// - Per tau, at most 12 % outside (24 of 200; 5 % is 10 +- 3.1): catches an interval wrong at one tau.
    /// - The simultaneous intervals hold together: at most 8 % of records with any tau outside (5 %
    ///   allowed by Bonferroni, +2 binomial sd of 1.5 %).
    /// - The pointwise test is not a 95 % test of the model: over 25 % of records miss one or more taus.
    #[test]
    fn intervals_cover_and_the_simultaneous_band_holds_for_a_correct_model() {
        use crate::model::composite::{simulate_axis, Model};
        let (dt, n, records) = (0.01, 1_000_000usize, 200u64);
        for (name, theta) in [("wn+gm+ma", vec![2.475e-5, 5.99e-8, 186.0, 6.29e-6]), ("wn+rw+gm", vec![4e-5, 1e-11, 1e-7, 20.0])] {
            let model = Model::parse(name).unwrap();
            let ms = averaging_factors(n, 5);
            let truth: Vec<f64> = ms.iter().map(|&m| composite_avar(&model, &theta, dt, m).sqrt()).collect();
            let checks: Vec<BandCheck> = (0..records)
                .into_par_iter()
                .map(|s| {
                    let al = allan_axis(&simulate_axis(&model, &theta, dt, n, 500 + s, 0), dt, &ms, 0.95);
                    band_check(&al, &truth, &truth, &truth, (0.01, 1000.0))
                })
                .collect();
            let k = checks[0].checked;
            assert_eq!(k, 26, "{name}: taus checked");
            let outside: usize = checks.iter().map(|c| c.outside.len()).sum();
            let frac = outside as f64 / (k as f64 * records as f64);
            let per_tau_worst = ms
                .iter()
                .map(|&m| checks.iter().filter(|c| c.outside.iter().any(|&t| (t / (m as f64 * dt) - 1.0).abs() < 1e-9)).count())
                .max()
                .unwrap();
            let any_each = checks.iter().filter(|c| !c.outside.is_empty()).count() as f64 / records as f64;
            let any_sim = checks.iter().filter(|c| !c.outside_simultaneous.is_empty()).count() as f64 / records as f64;
            let two = checks.iter().filter(|c| c.outside.len() >= 2).count() as f64 / records as f64;
            println!(
                "{name}, {records} records of {n}: outside the 95 % interval {:.2} % of tau-tests (worst tau {per_tau_worst} of {records}); records with any tau outside: each tau on its own {:.1} % (two or more {:.1} %), the simultaneous intervals ({:.3} % each) {:.1} %",
                100.0 * frac,
                100.0 * any_each,
                100.0 * two,
                100.0 * checks[0].per_tau_simultaneous(),
                100.0 * any_sim
            );
            assert!((0.03..=0.07).contains(&frac), "{name}: pooled coverage {frac}");
            assert!(per_tau_worst <= 24, "{name}: worst tau {per_tau_worst} of {records}");
            assert!(any_sim <= 0.08, "{name}: simultaneous {any_sim}");
            assert!(any_each > 0.25, "{name}: pointwise any {any_each}");
        }
    }

    /// One tau: the simultaneous interval is the pointwise one; more taus widen it (Bonferroni), so a band
    /// just outside the pointwise interval can meet the simultaneous one, and the check counts each.
    #[test]
    fn band_check_counts_each_test() {
        let ms = [1usize, 10, 100];
        let y = white(100_000, 1.0, 3);
        let al = allan_axis(&y, 0.01, &ms, 0.95);
        // a band just above the upper end at every tau
        let lo: Vec<f64> = al.hi.iter().map(|h| h * 1.0001).collect();
        let one = band_check(&al, &lo, &lo, &lo, (0.01, 0.01));
        assert_eq!((one.checked, one.outside.len(), one.outside_simultaneous.len()), (1, 1, 1));
        assert_eq!(one.per_tau_simultaneous(), 0.95);
        let all = band_check(&al, &lo, &lo, &lo, (0.0, f64::INFINITY));
        assert_eq!((all.checked, all.outside.len(), all.mean_outside.len(), all.outside_simultaneous.len()), (3, 3, 3, 0));
        assert!((all.per_tau_simultaneous() - (1.0 - 0.05 / 3.0)).abs() < 1e-15);
        // the simultaneous interval contains the pointwise one
        for k in 0..3 {
            let (l, h) = chi2_interval(al.adev[k], al.edf[k], all.per_tau_simultaneous());
            assert!(l < al.lo[k] && h > al.hi[k], "tau {}: {l} {h} vs {} {}", al.tau_s[k], al.lo[k], al.hi[k]);
        }
    }

    /// B is read only at a minimum the curve rises from again: on white noise alone (a curve that falls to
    /// the record's end) it is not found and the record's bound is given; with a random walk added (the
    /// curve turns up) it is found at an interior tau.
    #[test]
    fn bias_instability_needs_a_minimum() {
        let falling = |adev: Vec<f64>| AllanAxis {
            m: (1..=adev.len()).collect(),
            tau_s: (1..=adev.len()).map(|k| k as f64).collect(),
            lo: adev.iter().map(|v| 0.9 * v).collect(),
            hi: adev.iter().map(|v| 1.1 * v).collect(),
            edf: vec![10.0; adev.len()],
            alpha: vec![0; adev.len()],
            confidence: 0.95,
            adev,
        };
        let c = coefficients(&falling(vec![5.0, 4.0, 3.0, 2.0, 1.0]));
        assert!(c.b.is_none());
        assert!((c.b_below.unwrap() - 1.1 / FLICKER_FLOOR).abs() < 1e-15);
        // a minimum one point before the end: not one either, and no bound (the curve turned)
        let c = coefficients(&falling(vec![5.0, 4.0, 3.0, 1.0, 2.0]));
        assert!(c.b.is_none() && c.b_below.is_none());
        let c = coefficients(&falling(vec![5.0, 4.0, 1.0, 2.0, 3.0]));
        assert_eq!(c.b.map(|b| b.tau_s), Some(3.0));
        let mut g = crate::model::simulate::rng(3, 9);
        let white: Vec<f64> =
            (0..20_000).map(|_| rand_distr::Distribution::<f64>::sample(&rand_distr::StandardNormal, &mut g) * 0.01).collect();
        let ms = averaging_factors(white.len(), 5);
        let mut walk = 0.0;
        let turned: Vec<f64> = white
            .iter()
            .map(|w| {
                walk += 2e-4 * rand_distr::Distribution::<f64>::sample(&rand_distr::StandardNormal, &mut g);
                w + walk
            })
            .collect();
        let at = allan_axis(&turned, 0.01, &ms, 0.95);
        let ct = coefficients(&at);
        let b = ct.b.expect("a minimum");
        assert!(b.tau_s > at.tau_s[0] && b.tau_s < at.tau_s[at.tau_s.len() - 1] && ct.b_below.is_none(), "{b:?}");
    }
}
