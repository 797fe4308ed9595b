//! Derivative-free maximisation for the maximum-likelihood fits: Nelder-Mead in any dimension, and the
//! observed information (negative Hessian) by central differences.

/// Nelder-Mead maximisation of `f` from `x0` (standard coefficients: reflection 1, expansion 2,
/// contraction 0.5, shrink 0.5; initial simplex x0 + `scale` e_i); stops when the simplex values agree
/// within `ftol` (absolute, in the units of f) or after `max_iter` iterations. Non-finite values count as
/// -infinity (a point outside the domain).
pub fn nelder_mead(f: &dyn Fn(&[f64]) -> f64, x0: &[f64], scale: f64, ftol: f64, max_iter: usize) -> Vec<f64> {
    let n = x0.len();
    let val = |x: &[f64]| {
        let v = f(x);
        if v.is_finite() {
            v
        } else {
            f64::NEG_INFINITY
        }
    };
    let mut s: Vec<Vec<f64>> = std::iter::once(x0.to_vec())
        .chain((0..n).map(|i| {
            let mut y = x0.to_vec();
            y[i] += scale;
            y
        }))
        .collect();
    let mut v: Vec<f64> = s.iter().map(|x| val(x)).collect();
    let lin = |a: &[f64], b: &[f64], t: f64| a.iter().zip(b).map(|(a, b)| a + t * (b - a)).collect::<Vec<f64>>();
    for _ in 0..max_iter {
        // best (largest) first
        let mut idx: Vec<usize> = (0..=n).collect();
        idx.sort_by(|&i, &j| v[j].total_cmp(&v[i]));
        s = idx.iter().map(|&i| s[i].clone()).collect();
        v = idx.iter().map(|&i| v[i]).collect();
        if (v[0] - v[n]).abs() < ftol {
            break;
        }
        let c: Vec<f64> = (0..n).map(|d| s[..n].iter().map(|x| x[d]).sum::<f64>() / n as f64).collect();
        let xr = lin(&c, &s[n], -1.0);
        let fr = val(&xr);
        if fr > v[0] {
            let xe = lin(&c, &s[n], -2.0);
            let fe = val(&xe);
            if fe > fr {
                s[n] = xe;
                v[n] = fe;
            } else {
                s[n] = xr;
                v[n] = fr;
            }
        } else if fr > v[n - 1] {
            s[n] = xr;
            v[n] = fr;
        } else {
            let xc = if fr > v[n] { lin(&c, &xr, 0.5) } else { lin(&c, &s[n], 0.5) };
            let fc = val(&xc);
            if fc > v[n].max(fr) {
                s[n] = xc;
                v[n] = fc;
            } else {
                for i in 1..=n {
                    s[i] = lin(&s[0], &s[i], 0.5);
                    v[i] = val(&s[i]);
                }
            }
        }
    }
    let best = (0..=n).max_by(|&i, &j| v[i].total_cmp(&v[j])).unwrap_or(0);
    s[best].clone()
}

/// The Hessian of `f` at `x` by central differences with step `h` (2 n^2 + 1 evaluations at most;
/// `fx` = f(x)).
pub fn hessian(f: &dyn Fn(&[f64]) -> f64, x: &[f64], fx: f64, h: f64) -> Vec<Vec<f64>> {
    let n = x.len();
    let at = |d: &[(usize, f64)]| {
        let mut y = x.to_vec();
        for &(i, s) in d {
            y[i] += s;
        }
        f(&y)
    };
    let mut hm = vec![vec![0.0; n]; n];
    for i in 0..n {
        hm[i][i] = (at(&[(i, h)]) - 2.0 * fx + at(&[(i, -h)])) / (h * h);
        for j in 0..i {
            let v = (at(&[(i, h), (j, h)]) - at(&[(i, h), (j, -h)]) - at(&[(i, -h), (j, h)]) + at(&[(i, -h), (j, -h)])) / (4.0 * h * h);
            hm[i][j] = v;
            hm[j][i] = v;
        }
    }
    hm
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4-D quadratic with correlated axes: the maximum and the Hessian are recovered.
    #[test]
    fn finds_the_maximum_and_its_curvature() {
        let centre = [1.0, -2.0, 0.5, 3.0];
        let f = |x: &[f64]| {
            let d: Vec<f64> = x.iter().zip(&centre).map(|(a, b)| a - b).collect();
            -(d[0] * d[0] + 2.0 * d[1] * d[1] + 0.5 * d[2] * d[2] + d[3] * d[3] + 0.8 * d[0] * d[1])
        };
        let mut x = vec![0.0; 4];
        for s in [1.0, 0.1] {
            x = nelder_mead(&f, &x, s, 1e-14, 5000);
        }
        for (a, b) in x.iter().zip(&centre) {
            assert!((a - b).abs() < 1e-5, "{x:?}");
        }
        let h = hessian(&f, &x, f(&x), 1e-3);
        assert!((h[0][0] + 2.0).abs() < 1e-6 && (h[1][1] + 4.0).abs() < 1e-6 && (h[0][1] + 0.8).abs() < 1e-6, "{h:?}");
    }
}
