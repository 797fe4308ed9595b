//! Whiteness of a filter's normalised innovations: sample autocorrelations and the Ljung-Box test.
//!
//! For a filter whose model is right, the normalised innovations e_k / sqrt(S_k) are white with unit
//! variance. Ljung & Box (1978): Q_LB = n (n + 2) sum_{k=1}^{L} rho_k^2 / (n - k) is chi-square with L
//! degrees of freedom under whiteness; each rho_k alone lies within +-1.96 / sqrt(n) with 95 %
//! probability.
use super::special::chi2_sf;

/// Autocorrelations rho_1 .. rho_L of `x` (mean removed, biased normalisation as in Ljung-Box).
pub fn acf(x: &[f64], lags: usize) -> Vec<f64> {
    // no mean-removed copy: the noise identification calls this on series as long as the record
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n.max(1) as f64;
    let c0: f64 = x.iter().map(|v| (v - mean) * (v - mean)).sum();
    (1..=lags)
        .map(
            |k| {
                if k < n && c0 > 0.0 {
                    x[..n - k].iter().zip(&x[k..]).map(|(a, b)| (a - mean) * (b - mean)).sum::<f64>() / c0
                } else {
                    0.0
                }
            },
        )
        .collect()
}

/// The Ljung-Box test of `x` over lags 1..L.
#[derive(Debug, Clone, PartialEq)]
pub struct LjungBox {
    /// Sample autocorrelations at lags 1..L.
    pub acf: Vec<f64>,
    /// The 95 % band of a single autocorrelation under whiteness, 1.96 / sqrt(n).
    pub band: f64,
    /// The Ljung-Box Q statistic.
    pub statistic: f64,
    /// L, the lags tested (the chi-square's degrees of freedom).
    pub lags: usize,
    /// P(chi2_L > Q): small means not white.
    pub p_value: f64,
}

/// The Ljung-Box test of `x` over lags 1..`lags` (Ljung & Box 1978).
pub fn ljung_box(x: &[f64], lags: usize) -> LjungBox {
    let n = x.len() as f64;
    let r = acf(x, lags);
    let statistic = n * (n + 2.0) * r.iter().enumerate().map(|(k, rk)| rk * rk / (n - (k + 1) as f64)).sum::<f64>();
    LjungBox { band: 1.96 / n.sqrt(), statistic, lags, p_value: chi2_sf(statistic, lags as f64), acf: r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::simulate::{normal3, rng};

    /// White noise passes at the stated rate (Monte Carlo: 200 records, p < 0.05 in at most 10 % of them,
    /// expected 5 %, binomial sd 1.5 %); an AR(1) series with coefficient 0.1 fails.
    #[test]
    fn ljung_box_size_and_power() {
        let mut g = rng(3, 3);
        let mut rejected = 0;
        for _ in 0..200 {
            let x: Vec<f64> = (0..2000).map(|_| normal3(&mut g)[0]).collect();
            if ljung_box(&x, 20).p_value < 0.05 {
                rejected += 1;
            }
        }
        assert!(rejected <= 20, "{rejected} of 200 white records rejected");
        let mut prev = 0.0;
        let ar: Vec<f64> = (0..20_000)
            .map(|_| {
                prev = 0.1 * prev + normal3(&mut g)[0];
                prev
            })
            .collect();
        let t = ljung_box(&ar, 20);
        assert!(t.p_value < 1e-6 && (t.acf[0] - 0.1).abs() < 4.0 / (20_000f64).sqrt(), "{t:?}");
    }
}
