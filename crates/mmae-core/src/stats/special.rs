//! Special functions the statistics need: ln Gamma, the regularised incomplete gamma function, and the
//! chi-square distribution's CDF and quantiles (for Allan-deviation confidence intervals and the
//! Ljung-Box test).

/// ln Gamma(x) for x > 0 by the Lanczos approximation (g = 7, 9 terms; relative error < 1e-14).
pub fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // reflection
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised lower incomplete gamma function P(a, x) = gamma(a, x) / Gamma(a), a > 0, x >= 0: the
/// power series for x < a + 1, the Lentz continued fraction for Q = 1 - P otherwise (Numerical Recipes
/// 3rd ed., Sec. 6.2, gser/gcf; relative accuracy ~1e-14).
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_pre = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let (mut ap, mut del) = (a, 1.0 / a);
        let mut sum = del;
        for _ in 0..100_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() + ln_pre).exp().min(1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..100_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (h.ln() + ln_pre).exp()).max(0.0)
    }
}

/// CDF of the chi-square distribution with `k` (> 0, not necessarily integer) degrees of freedom.
pub fn chi2_cdf(x: f64, k: f64) -> f64 {
    gamma_p(0.5 * k, 0.5 * x)
}

/// Survival function 1 - CDF of chi-square with `k` degrees of freedom.
pub fn chi2_sf(x: f64, k: f64) -> f64 {
    1.0 - chi2_cdf(x, k)
}

/// The `p` quantile of chi-square with `k` degrees of freedom (0 < p < 1), by bisection on [`chi2_cdf`]
/// (200 halvings of a bracket that holds it: relative accuracy far below 1e-12).
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, k + 40.0 * (2.0 * k).sqrt() + 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, k) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Quantiles against published chi-square tables (Abramowitz & Stegun Table 26.8) and the closed forms
    /// for 2 degrees of freedom (CDF 1 - exp(-x/2)) and large k (Wilson-Hilferty, error O(1/k)).
    #[test]
    fn chi2_quantiles_match_tables() {
        for (p, k, v) in [
            (0.975, 1.0, 5.023_886),
            (0.025, 1.0, 0.000_982_069),
            (0.95, 4.0, 9.487_729),
            (0.05, 10.0, 3.940_299),
            (0.975, 30.0, 46.979_242),
        ] {
            let q = chi2_quantile(p, k);
            assert!((q / v - 1.0).abs() < 1e-5, "chi2 {p} quantile, k {k}: {q} vs {v}");
        }
        for x in [0.1, 1.0, 7.0, 30.0] {
            assert!((chi2_cdf(x, 2.0) - (1.0 - (-0.5 * x).exp())).abs() < 1e-14);
            // 4 degrees of freedom: the Poisson sum exp(-x/2) (1 + x/2), the likelihood-ratio test's
            assert!((chi2_sf(x, 4.0) - (-0.5 * x).exp() * (1.0 + 0.5 * x)).abs() < 1e-13, "x {x}");
        }
        let k = 1e5f64;
        let wh = |z: f64| k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3);
        assert!((chi2_quantile(0.975, k) / wh(1.959_964) - 1.0).abs() < 1e-6);
    }
}
