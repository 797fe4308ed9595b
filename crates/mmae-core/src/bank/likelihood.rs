//! One hypothesis' scalar bias Kalman filter and its exact log-likelihood (prediction-error decomposition),
//! in f64. The bank's reference engine and the maximum-likelihood fit share [`kf_step`].
use super::types::Sample;

pub use crate::stats::LN_2PI;

/// One filter step for one hypothesis on all three axes (the paper's KF with F = H = G = 1):
/// innovation r = z - b^-, S = P^- + R, K = P^-/S, b^+ = b^- + K r, P^+ = P^- R / S, then the prediction
/// P^- <- P^+ + Q for the next sample. Returns the log-density of the 3-vector innovation (Eq. 4, m = 3,
/// S_i = S I_3): -1/2 (3 ln(2 pi S) + |r|^2 / S). An invalid sample only predicts and returns 0.
///
/// `p` holds the *prior* variance P^- for the current sample.
#[inline]
pub fn kf_step(b: &mut [f64; 3], p: &mut f64, q: f64, r: f64, s: &Sample) -> f64 {
    kf_step_m(b, p, q, r, s, 3.0)
}

/// [`kf_step`] with measurement dimension `m` (3, or 1 for a per-axis bank with the axis in `z[0]` and
/// zeros elsewhere; see [`super::BankConfig::axes`]): -1/2 (m ln(2 pi S) + |r|^2 / S).
#[inline]
pub fn kf_step_m(b: &mut [f64; 3], p: &mut f64, q: f64, r: f64, s: &Sample, m: f64) -> f64 {
    if !s.valid {
        *p += q;
        return 0.0;
    }
    let sv = *p + r;
    let inv = 1.0 / sv;
    let k = *p * inv;
    let mut e2 = 0.0;
    for a in 0..3 {
        let res = s.z[a] - b[a];
        e2 += res * res;
        b[a] += k * res;
    }
    *p = *p * r * inv + q;
    -0.5 * (m * (LN_2PI + sv.ln()) + e2 * inv)
}

/// Total log-likelihood of `samples` under (q, r) with bias prior N(0, p0) per axis.
pub fn log_likelihood(samples: &[Sample], q: f64, r: f64, p0: f64) -> f64 {
    let mut b = [0.0; 3];
    let mut p = p0;
    samples.iter().map(|s| kf_step(&mut b, &mut p, q, r, s)).sum()
}

/// [`log_likelihood`] computed per axis on the cores (rayon), with the covariance recursion's fixed point
/// reused: P does not depend on the data, so once an update leaves it unchanged (to 1e-15 relative) the
/// gain, ln S and 1/S are constants and a step is four flops instead of a logarithm and a division (the
/// fast engine's steady-state shortcut, [`super::bias::fast`]). A missing sample (predict only) changes P and
/// resumes the full recursion. Agrees with [`log_likelihood`] to rounding (tested: 1e-12 relative).
pub fn log_likelihood_fast(samples: &[Sample], q: f64, r: f64, p0: f64) -> f64 {
    log_likelihood_axes(samples, &[0, 1, 2], q, r, p0)
}

/// [`log_likelihood_fast`] summed over the listed axes only (`&[0]` for a per-axis bank's samples, whose
/// axis sits in `z[0]`; see [`super::BankConfig::axes`]).
pub fn log_likelihood_axes(samples: &[Sample], axes: &[usize], q: f64, r: f64, p0: f64) -> f64 {
    use rayon::prelude::*;
    axes.par_iter().map(|&a| axis_log_likelihood(samples, a, q, r, p0)).sum()
}

/// The axes a bank of measurement dimension `m` (1 or 3) reads: `z[0..m]`.
pub fn axes_of(m: usize) -> &'static [usize] {
    &[0, 1, 2][..m.clamp(1, 3)]
}

fn axis_log_likelihood(samples: &[Sample], a: usize, q: f64, r: f64, p0: f64) -> f64 {
    let (mut b, mut p, mut total) = (0.0f64, p0, 0.0f64);
    // steady state: (gain, ln(2 pi S), 1/S), the frozen steps' count and sum of squared residuals
    let mut steady: Option<(f64, f64, f64)> = None;
    let (mut n_steady, mut e2_steady) = (0usize, 0.0f64);
    let flush = |n: &mut usize, e2: &mut f64, st: (f64, f64, f64), total: &mut f64| {
        *total += -0.5 * (*n as f64 * st.1 + *e2 * st.2);
        *n = 0;
        *e2 = 0.0;
    };
    for s in samples {
        if !s.valid {
            if let Some(st) = steady.take() {
                flush(&mut n_steady, &mut e2_steady, st, &mut total);
            }
            p += q;
            continue;
        }
        if let Some((k, _, _)) = steady {
            let res = s.z[a] - b;
            e2_steady += res * res;
            b += k * res;
            n_steady += 1;
            continue;
        }
        let sv = p + r;
        let inv = 1.0 / sv;
        let k = p * inv;
        let res = s.z[a] - b;
        b += k * res;
        total += -0.5 * (LN_2PI + sv.ln() + res * res * inv);
        let next = p * r * inv + q;
        if (next - p).abs() <= 1e-15 * p {
            steady = Some((k, LN_2PI + sv.ln(), inv));
        }
        p = next;
    }
    if let Some(st) = steady {
        flush(&mut n_steady, &mut e2_steady, st, &mut total);
    }
    total
}

/// The normalised innovations (z - b^-) / sqrt(P^- + R) of axis `a`'s filter under (q, r), for each valid
/// sample (for the whiteness test of [`crate::stats::whiteness`]).
pub fn normalised_innovations(samples: &[Sample], a: usize, q: f64, r: f64, p0: f64) -> Vec<f64> {
    let (mut b, mut p) = (0.0f64, p0);
    let mut out = Vec::with_capacity(samples.len());
    for s in samples {
        if !s.valid {
            p += q;
            continue;
        }
        let sv = p + r;
        let res = s.z[a] - b;
        out.push(res / sv.sqrt());
        b += p / sv * res;
        p = p * r / sv + q;
    }
    out
}

/// Steady-state prior variance of the scalar filter: the positive root of P^2 - Q P - Q R = 0
/// (the discrete Riccati equation P = (P R / (P + R)) + Q).
pub fn riccati_prior(q: f64, r: f64) -> f64 {
    0.5 * (q + (q * q + 4.0 * q * r).sqrt())
}

/// Maximum-likelihood (Q, R) for the paper's model, with the Cramer-Rao standard deviations from the
/// observed Fisher information (the negative Hessian of the log-likelihood in (ln Q, ln R) at the maximum).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MlFit {
    /// ML Q [(rad/s)^2 per step].
    pub q: f64,
    /// ML R [(rad/s)^2].
    pub r: f64,
    /// The log-likelihood at the maximum \[nats\].
    pub log_likelihood: f64,
    /// 1-sigma Cramer-Rao bound on Q [(rad/s)^2].
    pub q_crb_std: f64,
    /// 1-sigma Cramer-Rao bound on R [(rad/s)^2].
    pub r_crb_std: f64,
}

/// Maximises the exact log-likelihood over (ln Q, ln R) from a start point: Nelder-Mead (robust on the
/// long flat valleys Q often has), restarted once from its own optimum, then the observed Fisher
/// information from a central-difference Hessian at the optimum. Each evaluation is one pass of
/// [`log_likelihood`].
///
/// `on_pass(passes, best)` is called after each likelihood pass (for a progress counter), with the best
/// log-likelihood so far.
pub fn ml_fit(samples: &[Sample], q0: f64, r0: f64, p0: f64, on_pass: &(dyn Fn(usize, f64) + Sync)) -> MlFit {
    ml_fit_axes(samples, &[0, 1, 2], q0, r0, p0, on_pass)
}

/// [`ml_fit`] of the likelihood summed over `axes` only ([`log_likelihood_axes`]).
pub fn ml_fit_axes(samples: &[Sample], axes: &[usize], q0: f64, r0: f64, p0: f64, on_pass: &(dyn Fn(usize, f64) + Sync)) -> MlFit {
    ml_fit_axes_until(samples, axes, q0, r0, p0, on_pass, &crate::Stop::new())
}

/// [`ml_fit_axes`] that ends within a likelihood pass of `stop`'s request: every pass after it is skipped
/// (the fit's values are then meaningless; the caller, who asked, reports the stop instead).
pub fn ml_fit_axes_until(
    samples: &[Sample],
    axes: &[usize],
    q0: f64,
    r0: f64,
    p0: f64,
    on_pass: &(dyn Fn(usize, f64) + Sync),
    stop: &crate::Stop,
) -> MlFit {
    let passes = std::sync::atomic::AtomicUsize::new(0);
    let best = std::sync::Mutex::new(f64::NEG_INFINITY);
    let f = |x: &[f64]| {
        if stop.is_requested() {
            return f64::NEG_INFINITY;
        }
        let v = log_likelihood_axes(samples, axes, x[0].exp(), x[1].exp(), p0);
        let n = passes.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        let mut b = best.lock().unwrap_or_else(|e| e.into_inner());
        if v > *b {
            *b = v;
        }
        on_pass(n, *b);
        if v.is_finite() {
            v
        } else {
            f64::NEG_INFINITY
        }
    };
    use crate::stats::optimize::{hessian, nelder_mead};
    let mut x = vec![q0.ln(), r0.ln()];
    for scale in [1.0, 0.1] {
        x = nelder_mead(&f, &x, scale, 1e-7, 400);
    }
    let fx = f(&x);
    let hm = hessian(&f, &x, fx, 1e-3);
    // Covariance of (ln Q, ln R) = (-H)^-1; std of Q = Q * std(ln Q).
    let (a, b, d) = (-hm[0][0], -hm[0][1], -hm[1][1]);
    let det = a * d - b * b;
    let (vq, vr) = if det > 0.0 && a > 0.0 { (d / det, a / det) } else { (f64::NAN, f64::NAN) };
    let (q, r) = (x[0].exp(), x[1].exp());
    MlFit { q, r, log_likelihood: fx, q_crb_std: q * vq.sqrt(), r_crb_std: r * vr.sqrt() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ML fit of a long simulated record lands on the truth within 4 of its own CRB sigmas, and the
    /// CRB matches the closed-form large-sample bound for R when Q is negligible: var(R) ~ 2 R^2 / (3 T).
    #[test]
    fn ml_fit_recovers_truth_within_crb() {
        let (q, r, t): (f64, f64, usize) = (1e-8, 1e-4, 200_000);
        let mut g = crate::model::simulate::rng(8, 3);
        let mut b = [0.0; 3];
        let s: Vec<Sample> = (0..t)
            .map(|_| {
                let e = crate::model::simulate::normal3(&mut g);
                let z = std::array::from_fn(|a| b[a] + r.sqrt() * e[a]);
                let e1 = crate::model::simulate::normal3(&mut g);
                (0..3).for_each(|a| b[a] += q.sqrt() * e1[a]);
                Sample::new(z)
            })
            .collect();
        let fit = ml_fit(&s, 3e-8, 2e-4, 1e-4, &|_, _| {});
        assert!(((fit.q - q) / fit.q_crb_std).abs() < 4.0, "{fit:?}");
        assert!(((fit.r - r) / fit.r_crb_std).abs() < 4.0, "{fit:?}");
        let white = (2.0 * r * r / (3.0 * t as f64)).sqrt();
        assert!(fit.r_crb_std > white && fit.r_crb_std < 1.5 * white, "CRB {} vs white-noise bound {white}", fit.r_crb_std);
    }

    #[test]
    fn covariance_converges_to_riccati_steady_state() {
        for (q, r) in [(1e-8, 1e-4), (1e-6, 1e-4), (1e-12, 5e-5), (1e-3, 1e-5)] {
            let mut b = [0.0; 3];
            let mut p = 1e-2;
            let s = Sample::new([0.0; 3]);
            for _ in 0..2_000_000 {
                let before = p;
                kf_step(&mut b, &mut p, q, r, &s);
                if (p - before).abs() <= 1e-15 * p {
                    break;
                }
            }
            let ss = riccati_prior(q, r);
            assert!((p / ss - 1.0).abs() < 1e-9, "Q={q} R={r}: P={p} closed form {ss}");
        }
    }

    /// The recursion's likelihood equals the joint Gaussian density of z[0..T] computed directly:
    /// Cov(z_i, z_j) = P0 + Q min(i, j) + R delta_ij per axis, log-density by Cholesky.
    #[test]
    fn likelihood_equals_joint_gaussian_density() {
        use nalgebra::DMatrix;
        let (q, r, p0) = (3e-6, 2e-4, 1e-3);
        let t = 60;
        let mut g = crate::model::simulate::rng(5, 9);
        let samples: Vec<Sample> = (0..t).map(|_| Sample::new(crate::model::simulate::normal3(&mut g).map(|x| 0.02 * x))).collect();
        let c = DMatrix::from_fn(t, t, |i, j| p0 + q * i.min(j) as f64 + if i == j { r } else { 0.0 });
        let ch = c.clone().cholesky().unwrap();
        let logdet: f64 = ch.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
        let mut direct = 0.0;
        for a in 0..3 {
            let z = nalgebra::DVector::from_iterator(t, samples.iter().map(|s| s.z[a]));
            let quad = z.dot(&ch.solve(&z));
            direct += -0.5 * (t as f64 * LN_2PI + logdet + quad);
        }
        let rec = log_likelihood(&samples, q, r, p0);
        assert!((rec - direct).abs() < 1e-9 * direct.abs(), "recursion {rec} direct {direct}");
    }

    /// The per-axis, steady-state-shortcut likelihood equals the plain recursion, with missing samples
    /// (which leave and re-enter the steady state) and for slow and fast covariance convergence.
    #[test]
    fn fast_likelihood_equals_the_recursion() {
        let mut g = crate::model::simulate::rng(11, 2);
        let mut samples: Vec<Sample> =
            (0..50_000).map(|_| Sample::new(crate::model::simulate::normal3(&mut g).map(|x| 0.01 * x))).collect();
        for k in (0..samples.len()).filter(|k| k % 997 < 3 || (20_000..20_100).contains(k)) {
            samples[k] = Sample::missing();
        }
        for (q, r) in [(1e-8, 1e-4), (1e-12, 1e-4), (1e-5, 1e-4)] {
            let (a, b) = (log_likelihood(&samples, q, r, 1e-2), log_likelihood_fast(&samples, q, r, 1e-2));
            assert!((a - b).abs() < 1e-12 * a.abs(), "Q {q} R {r}: {a} vs {b}");
        }
    }
}
