//! Per-axis identification and the test of whether the three axes share their noise.
//!
//! The paper's bank pools the axes: one (Q, R) for all three, each sample adding the three axes'
//! log-likelihoods. Real gyros' axes differ (the ADIS16405 record's white noise differs by ~15 % between
//! axes), and then the pooled posterior spread is the Cramer-Rao bound of a model that is false. So
//! `identify` also runs one bank per axis (measurement dimension 1, [`mmae_core::bank::BankConfig::axes`]) and
//! compares the two models by their maximised likelihoods.
use crate::pipeline::identify::bank::Identification;

/// The likelihood-ratio test of "the axes share (Q, R)" (2 parameters) against "each axis has its own"
/// (6 parameters): Wilks' statistic 2 (sum_a ln L_a - ln L_pooled) is chi-square with 4 degrees of freedom
/// when the axes share their noise (the pooled model is the per-axis model restricted to a 4-dimensional
/// subspace; the ML points are interior).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxesTest {
    /// Maximised log-likelihoods: pooled, and the sum of the three axes'.
    pub ln_l_pooled: f64,
    pub ln_l_axes: f64,
    /// 2 (ln_l_axes - ln_l_pooled).
    pub statistic: f64,
    pub dof: usize,
    /// P(chi2_4 > statistic).
    pub p_value: f64,
}

/// Significance below which the test says the axes differ.
pub const ALPHA: f64 = 0.01;

impl AxesTest {
    /// The test from the pooled and per-axis identifications' ML fits (`None` without them: a grid given in
    /// full runs no fit).
    pub fn from_fits(pooled: &Identification, axes: &[Identification]) -> Option<AxesTest> {
        let lp = pooled.ml?.log_likelihood;
        let la: Option<f64> = axes.iter().map(|a| a.ml.map(|f| f.log_likelihood)).sum();
        let la = la?;
        // the pooled optimum is a restriction, so the statistic is >= 0 up to the optimiser's tolerance
        let statistic = (2.0 * (la - lp)).max(0.0);
        Some(AxesTest { ln_l_pooled: lp, ln_l_axes: la, statistic, dof: 4, p_value: mmae_core::stats::special::chi2_sf(statistic, 4.0) })
    }

    pub fn axes_differ(&self) -> bool {
        self.p_value < ALPHA
    }

    /// The verdict in words.
    pub fn words(&self) -> String {
        if self.axes_differ() {
            format!(
                "the axes' noise differs (likelihood ratio 2 ln LR = {:.1}, chi2_4 p = {:.2e} < {ALPHA}): use the per-axis values; the pooled spread understates the uncertainty of any one axis",
                self.statistic, self.p_value
            )
        } else {
            format!(
                "the axes are consistent with one shared (Q, R) (2 ln LR = {:.2}, chi2_4 p = {:.3} >= {ALPHA}): the pooled values apply to every axis",
                self.statistic, self.p_value
            )
        }
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "test": "likelihood ratio, pooled (Q, R) vs per-axis (Q, R), chi-square 4 dof",
            "ln_l_pooled": self.ln_l_pooled, "ln_l_axes": self.ln_l_axes,
            "statistic": self.statistic, "dof": self.dof, "p_value": self.p_value,
            "axes_differ": self.axes_differ(), "alpha": ALPHA, "verdict": self.words(),
        })
    }
}
