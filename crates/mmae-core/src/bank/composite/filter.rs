//! One hypothesis' composite-model filter and its exact log-likelihood, in f64: the plain recursion (the
//! reference engine's and the tests' oracle) and the steady-state shortcut the ML fit uses.
//!
//! **The turn-on bias is integrated out, not filtered.** The reading is z = b 1 + y with b ~ N(0, p0)
//! and y the stationary-or-walking components of [`StateSpace`]. One innovations filter for y (predictor
//! form, which carries the cross-covariance of quantization noise) is run on z and, with the same gains,
//! on the all-ones regressor; with innovations e_k, x_k and variances S_k,
//! s_ee = sum e^2/S, s_ex = sum e x/S, s_xx = sum x^2/S (so 1' Sigma^-1 z = s_ex etc., Sigma = Cov(y)),
//! Sherman-Morrison on Cov(z) = Sigma + p0 1 1' gives the exact
//!
//!   ln L = -1/2 [ n ln(2 pi) + sum ln S_k + s_ee - s_ex^2 / (s_xx + 1/p0) ] - 1/2 ln(1 + p0 s_xx)
//!
//! (de Jong's diffuse/augmented Kalman filter with a proper prior). The y filter's covariance then
//! converges for every model, with or without a random walk (a constant-bias *state* would have P ~ 1/k
//! and never reach a fixed point), so the steady-state shortcut applies to all of them; and `wn+rw`
//! gives exactly the paper's filter with bias prior N(0, p0) at the first sample (tested against
//! [`crate::bank::likelihood`]).
//!
//! Predictor-form step (W diagonal, F diagonal but for an oscillation's 2 x 2 rotation block; H, M
//! vectors; rm the measurement noise variance):
//! S = H P H' + rm, e = z - H a, x = 1 - H c, G = (F P H' + M) / S,
//! a <- F a + G e, c <- F c + G x, P <- F P F' + W - G S G'. A missing reading only predicts.
use super::super::likelihood::LN_2PI;
use crate::model::composite::{StateSpace, MAX_STATES as S};

/// The running sums of one hypothesis' filter (see the [module docs](self)).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    /// Readings used.
    pub n: f64,
    /// sum ln S_k.
    pub ln_s: f64,
    /// sum e_k^2 / S_k (the innovations e_k of the y-filter).
    pub ee: f64,
    /// sum e_k x_k / S_k (x_k the regressor filter's innovation for the turn-on bias).
    pub ex: f64,
    /// sum x_k^2 / S_k.
    pub xx: f64,
}

impl Sums {
    /// The exact log-likelihood with the turn-on bias ~ N(0, `p0`) integrated out ([module docs](self)).
    pub fn log_likelihood(&self, p0: f64) -> f64 {
        -0.5 * (self.n * LN_2PI + self.ln_s + self.ee - self.ex * self.ex / (self.xx + 1.0 / p0)) - 0.5 * (p0 * self.xx).ln_1p()
    }
}

/// The filter's state for one hypothesis with `N` = `ss.n` states: y-filter mean `a`, regressor filter
/// `c`, covariance `p`.
///
/// Decision: the arrays are sized by the model's own state count, not [`S`]. With [`S`]-sized
/// arrays every fit did five-state work (a 5 x 5 F P F', five-wide frozen loops) even for `wn+rw`: the ML
/// fit's likelihood was 1.3x slower after `MAX_STATES` went from four to five. The states past `ss.n`
/// are identically zero, so dropping them changes no operation on the others: the values are
/// bit-identical. [`log_likelihood`] and [`log_likelihood_fast`] dispatch on `ss.n`.
#[derive(Debug, Clone, Copy)]
pub struct Filter<const N: usize> {
    /// The y-filter's state mean.
    pub a: [f64; N],
    /// The regressor filter's state (the response to a unit turn-on bias).
    pub c: [f64; N],
    /// The state covariance (shared by both filters).
    pub p: [[f64; N]; N],
}

/// F v for the first `N` states ([`StateSpace::apply_f`]; the rotation block is on states 0 and 1).
#[inline(always)]
fn apply_f<const N: usize>(ss: &StateSpace, v: &[f64; N]) -> [f64; N] {
    let mut out: [f64; N] = std::array::from_fn(|j| ss.f[j] * v[j]);
    if N >= 2 {
        out[0] += ss.rot * v[1];
        out[1] -= ss.rot * v[0];
    }
    out
}

/// F P F' ([`apply_f`] on P's columns, then on the rows of the product).
#[inline(always)]
fn fpf<const N: usize>(ss: &StateSpace, p: &[[f64; N]; N]) -> [[f64; N]; N] {
    let cols: [[f64; N]; N] = std::array::from_fn(|k| apply_f(ss, &std::array::from_fn(|i| p[i][k])));
    // cols[k][i] = (F P)[i][k]; row i of F P F' is F (row i of F P)
    std::array::from_fn(|i| apply_f(ss, &std::array::from_fn(|k| cols[k][i])))
}

impl<const N: usize> Filter<N> {
    /// The filter at the first reading. `N` must be `ss.n`.
    pub fn new(ss: &StateSpace) -> Filter<N> {
        assert_eq!(N, ss.n, "Filter<N> needs N = ss.n");
        let mut p = [[0.0; N]; N];
        for (j, row) in p.iter_mut().enumerate() {
            row[j] = ss.p0[j];
        }
        Filter { a: [0.0; N], c: [0.0; N], p }
    }

    /// Predict only (a missing reading).
    pub fn predict(&mut self, ss: &StateSpace) {
        self.a = apply_f(ss, &self.a);
        self.c = apply_f(ss, &self.c);
        self.p = fpf(ss, &self.p);
        for i in 0..N {
            self.p[i][i] += ss.w[i];
        }
    }

    /// One reading `z`: returns (S, e, x, G) and advances the filter to the next prediction.
    #[inline]
    pub fn step(&mut self, ss: &StateSpace, z: f64) -> (f64, f64, f64, [f64; N]) {
        let mut ph = [0.0; N];
        let (mut s, mut e, mut x) = (ss.rm, z, 1.0);
        for i in 0..N {
            for j in 0..N {
                ph[i] += self.p[i][j] * ss.h[j];
            }
            s += ss.h[i] * ph[i];
            e -= ss.h[i] * self.a[i];
            x -= ss.h[i] * self.c[i];
        }
        let inv = 1.0 / s;
        let fph = apply_f(ss, &ph);
        let g: [f64; N] = std::array::from_fn(|i| (fph[i] + ss.m[i]) * inv);
        let (fa, fc) = (apply_f(ss, &self.a), apply_f(ss, &self.c));
        for i in 0..N {
            self.a[i] = fa[i] + g[i] * e;
            self.c[i] = fc[i] + g[i] * x;
        }
        let fp = fpf(ss, &self.p);
        for i in 0..N {
            for j in 0..N {
                self.p[i][j] = fp[i][j] - g[i] * g[j] * s;
            }
            self.p[i][i] += ss.w[i];
        }
        (s, e, x, g)
    }
}

/// Calls `$f::<N>(args)` with `N` = `$ss.n` (1 to [`S`]; `Model::parse` admits no other).
macro_rules! by_states {
    ($f:ident, $ss:expr, $($arg:expr),*) => {
        match $ss.n {
            1 => $f::<1>($ss, $($arg),*),
            2 => $f::<2>($ss, $($arg),*),
            3 => $f::<3>($ss, $($arg),*),
            4 => $f::<4>($ss, $($arg),*),
            5 => $f::<5>($ss, $($arg),*),
            n => unreachable!("{n} filter states; at most MAX_STATES = {S} (Model::parse)"),
        }
    };
}

/// S after `steps` covariance steps (the readings do not enter S): the GPU engine's ln S reference.
pub fn innovation_variance_after(ss: &StateSpace, steps: usize) -> f64 {
    fn run<const N: usize>(ss: &StateSpace, steps: usize) -> f64 {
        let mut f = Filter::<N>::new(ss);
        let mut s = ss.rm;
        for _ in 0..steps {
            s = f.step(ss, 0.0).0;
        }
        s
    }
    by_states!(run, ss, steps)
}

/// Exact log-likelihood of one axis' readings `z` (NaN = missing) under `ss`, turn-on bias prior
/// N(0, `p0`): the plain recursion, a logarithm and a division per reading.
pub fn log_likelihood(ss: &StateSpace, z: &[f64], p0: f64) -> f64 {
    by_states!(log_likelihood_n, ss, z, p0)
}

fn log_likelihood_n<const N: usize>(ss: &StateSpace, z: &[f64], p0: f64) -> f64 {
    let mut f = Filter::<N>::new(ss);
    let mut sums = Sums::default();
    for &zk in z {
        if !zk.is_finite() {
            f.predict(ss);
            continue;
        }
        let (s, e, x, _) = f.step(ss, zk);
        sums.n += 1.0;
        sums.ln_s += s.ln();
        sums.ee += e * e / s;
        sums.ex += e * x / s;
        sums.xx += x * x / s;
    }
    sums.log_likelihood(p0)
}

/// Is the covariance at its fixed point? P unchanged to [`CONVERGED`] of its largest diagonal entry:
/// then S and G are constants (the regressor filter c, and so x, still converge; see
/// [`log_likelihood_fast`]).
pub fn converged<const N: usize>(before: &Filter<N>, after: &Filter<N>) -> bool {
    let scale = (0..N).map(|i| after.p[i][i]).fold(0.0, f64::max);
    (0..N).all(|i| (0..N).all(|j| (after.p[i][j] - before.p[i][j]).abs() <= CONVERGED * scale))
}

/// Fixed-point tolerance: relative for P (its own rounding floor is near 1e-16). The regressor
/// innovation x (it starts at 1 and, with a random walk, decays geometrically to 0, so no relative
/// criterion holds) is frozen once it moves by less than [`X_CONVERGED`] between readings: that moves
/// s_ex and s_xx by about 1e-12 / (1 - rho) of their size (rho the filter's slowest pole), below 1e-6
/// nats of ln L on 1e6 readings.
pub const CONVERGED: f64 = 1e-13;
/// Relative change of the regressor state below which [`log_likelihood_fast`] freezes it.
pub const X_CONVERGED: f64 = 1e-12;

/// [`log_likelihood`] in three phases: the full recursion until P is at its fixed point
/// ([`converged`]); then, with S and G frozen, the mean and regressor updates (no logarithm, division
/// or covariance) until x settles ([`X_CONVERGED`]); then only the mean update and two sums (sum e,
/// sum e^2). A missing reading returns to the full recursion. Equal to the plain recursion to rounding
/// (tested, 1e-10 relative). A pure function: a caller that must stop between passes checks its
/// [`crate::Stop`] before each.
pub fn log_likelihood_fast(ss: &StateSpace, z: &[f64], p0: f64) -> f64 {
    by_states!(log_likelihood_fast_n, ss, z, p0)
}

fn log_likelihood_fast_n<const N: usize>(ss: &StateSpace, z: &[f64], p0: f64) -> f64 {
    let mut f = Filter::<N>::new(ss);
    let mut sums = Sums::default();
    let mut k = 0;
    while k < z.len() {
        let zk = z[k];
        k += 1;
        if !zk.is_finite() {
            f.predict(ss);
            continue;
        }
        let before = f;
        let (s, e, x, g) = f.step(ss, zk);
        let inv = 1.0 / s;
        sums.n += 1.0;
        sums.ln_s += s.ln();
        sums.ee += e * e * inv;
        sums.ex += e * x * inv;
        sums.xx += x * x * inv;
        if !converged(&before, &f) {
            continue;
        }
        let lns = s.ln();
        let (mut a, mut c) = (f.a, f.c);
        // P frozen, the regressor still moving
        let (mut see, mut sex, mut sxx, mut cnt) = (0.0, 0.0, 0.0, 0.0);
        let mut x_last = x;
        let mut x_frozen = None;
        while k < z.len() && z[k].is_finite() {
            let (mut e, mut x) = (z[k], 1.0);
            for i in 0..N {
                e -= ss.h[i] * a[i];
                x -= ss.h[i] * c[i];
            }
            let (fa, fc) = (apply_f(ss, &a), apply_f(ss, &c));
            for i in 0..N {
                a[i] = fa[i] + g[i] * e;
                c[i] = fc[i] + g[i] * x;
            }
            see += e * e;
            sex += e * x;
            sxx += x * x;
            cnt += 1.0;
            k += 1;
            if (x - x_last).abs() <= X_CONVERGED {
                x_frozen = Some(x);
                break;
            }
            x_last = x;
        }
        sums.n += cnt;
        sums.ln_s += cnt * lns;
        sums.ee += see * inv;
        sums.ex += sex * inv;
        sums.xx += sxx * inv;
        // everything frozen
        if let Some(x) = x_frozen {
            let (mut se, mut see, mut cnt) = (0.0, 0.0, 0.0);
            while k < z.len() && z[k].is_finite() {
                let mut e = z[k];
                for i in 0..N {
                    e -= ss.h[i] * a[i];
                }
                let fa = apply_f(ss, &a);
                for i in 0..N {
                    a[i] = fa[i] + g[i] * e;
                }
                se += e;
                see += e * e;
                cnt += 1.0;
                k += 1;
            }
            sums.n += cnt;
            sums.ln_s += cnt * lns;
            sums.ee += see * inv;
            sums.ex += se * x * inv;
            sums.xx += cnt * x * x * inv;
        }
        f.a = a;
        f.c = c;
    }
    sums.log_likelihood(p0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::composite::{simulate_axis, Model};

    /// The recursion equals the joint Gaussian density of the readings computed directly from the
    /// model's covariance (p0 + Q min(i, j) + sum of stationary autocovariances, by Cholesky), for every
    /// catalogue member and models with quantization, moving-average noise and an oscillation, with a
    /// missing reading.
    #[test]
    fn likelihood_equals_joint_gaussian_density() {
        use nalgebra::{DMatrix, DVector};
        let dt = 0.1;
        let p0 = 0.3;
        for (name, theta) in [
            ("wn+rw", vec![0.5, 0.01]),
            ("wn+gm", vec![0.5, 0.7, 0.4]),
            ("wn+rw+gm", vec![0.5, 0.02, 0.7, 1.5]),
            ("wn+gm+gm", vec![0.5, 0.7, 0.3, 0.2, 3.0]),
            ("wn+rw+gm+gm", vec![0.5, 0.02, 0.7, 0.3, 0.2, 3.0]),
            ("wn+rw+qn", vec![0.5, 0.02, 0.3]),
            ("wn+gm+qn", vec![0.5, 0.7, 0.4, 0.3]),
            ("wn+gm+ma", vec![0.5, 0.7, 0.4, 0.3]),
            ("wn+rw+gm+ma", vec![0.5, 0.02, 0.7, 0.4, 0.3]),
            ("wn+osc", vec![0.5, 0.7, 1.3, 2.0]),
            ("wn+rw+gm+osc", vec![0.5, 0.02, 0.7, 0.4, 0.6, 2.1, 1.5]),
            ("wn+gm+osc+ma", vec![0.5, 0.7, 0.4, 0.6, 2.1, 1.5, 0.3]),
            // five states, with and without the rotation block
            ("wn+rw+gm+osc+ma", vec![0.5, 0.02, 0.7, 0.4, 0.6, 2.1, 1.5, 0.3]),
            ("wn+rw+gm+gm+gm+ma", vec![0.5, 0.02, 0.7, 0.4, 0.3, 2.0, 0.2, 9.0, 0.3]),
        ] {
            let m = Model::parse(name).unwrap();
            let ss = m.state_space(&theta, dt);
            let t = 40;
            let mut z = simulate_axis(&m, &theta, dt, t, 4, 1);
            z[17] = f64::NAN;
            let keep: Vec<usize> = (0..t).filter(|&i| z[i].is_finite()).collect();
            let q = if m.components.contains(&crate::model::composite::Component::Rw) { theta[1] } else { 0.0 };
            let cov = |i: usize, j: usize| p0 + q * i.min(j) as f64 + m.stationary_autocov(&theta, dt, i.abs_diff(j));
            let c = DMatrix::from_fn(keep.len(), keep.len(), |a, b| cov(keep[a], keep[b]));
            let ch = c.cholesky().unwrap();
            let logdet: f64 = ch.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
            let zv = DVector::from_iterator(keep.len(), keep.iter().map(|&i| z[i] + 0.8));
            let direct = -0.5 * (keep.len() as f64 * LN_2PI + logdet + zv.dot(&ch.solve(&zv)));
            let zb: Vec<f64> = z.iter().map(|v| v + 0.8).collect();
            let rec = log_likelihood(&ss, &zb, p0);
            assert!((rec - direct).abs() < 1e-9 * direct.abs(), "{name}: recursion {rec} direct {direct}");
        }
    }

    /// `wn+rw` is the paper's filter: the same log-likelihood as bank::likelihood with bias prior p0.
    #[test]
    fn paper_model_equals_the_bias_filter() {
        use crate::bank::Sample;
        let m = Model::paper();
        let theta = [1e-4, 1e-8];
        let z = simulate_axis(&m, &theta, 0.01, 20_000, 7, 0);
        let samples: Vec<Sample> = z.iter().map(|&v| Sample::new([v + 0.01, 0.0, 0.0])).collect();
        let want = crate::bank::likelihood::log_likelihood_axes(&samples, &[0], theta[1], theta[0], 1e-2);
        let zb: Vec<f64> = z.iter().map(|v| v + 0.01).collect();
        let got = log_likelihood(&m.state_space(&theta, 0.01), &zb, 1e-2);
        assert!((got - want).abs() < 1e-9 * want.abs(), "{got} vs {want}");
    }

    /// The steady-state shortcut equals the plain recursion (slow and fast convergence, missing runs).
    #[test]
    fn fast_likelihood_equals_the_recursion() {
        for (name, theta) in [
            ("wn+rw", vec![1e-4, 1e-10]),
            ("wn+gm", vec![1e-4, 1e-8, 50.0]),
            ("wn+rw+gm", vec![1e-4, 1e-12, 2e-8, 100.0]),
            ("wn+rw+gm+gm", vec![1e-4, 1e-12, 2e-8, 100.0, 1e-5, 0.03]),
            ("wn+rw+qn", vec![1e-4, 1e-10, 1e-5]),
            ("wn+gm+gm+ma", vec![1e-6, 2e-8, 100.0, 1e-5, 0.01, 1e-5]),
            ("wn+rw+osc", vec![1e-4, 1e-12, 1e-5, 3.0, 10.0]),
            ("wn+gm+osc+ma", vec![1e-6, 2e-8, 100.0, 1e-5, 20.0, 0.5, 1e-5]),
            ("wn+rw+gm+osc+ma", vec![1e-6, 1e-12, 2e-8, 100.0, 1e-5, 20.0, 0.5, 1e-5]),
            ("wn+rw+gm+gm+gm+ma", vec![1e-6, 1e-12, 2e-8, 100.0, 1e-6, 3.0, 1e-5, 0.03, 1e-5]),
        ] {
            let m = Model::parse(name).unwrap();
            let mut z = simulate_axis(&m, &theta, 0.01, 200_000, 9, 0);
            for k in (0..z.len()).filter(|k| k % 9973 < 2 || (50_000..50_050).contains(k)) {
                z[k] = f64::NAN;
            }
            let ss = m.state_space(&theta, 0.01);
            let (a, b) = (log_likelihood(&ss, &z, 1e-2), log_likelihood_fast(&ss, &z, 1e-2));
            assert!((a - b).abs() < 1e-10 * a.abs(), "{name}: {a} vs {b}");
        }
    }
}
