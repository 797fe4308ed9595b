//! Does the record's noise stay put? A model fitted to a whole record gives one parameter set; where the
//! sensor's noise changed during the recording (the brief: Q and R drift with temperature and supply
//! voltage) that set is an average, and a stationary model's Allan deviation cannot follow the data's at
//! every averaging time whatever its components. This test says which case a record is in.
//!
//! **The test.** The record is cut into K consecutive segments of equal length (K = [`SEGMENTS`] by
//! default). Each segment's exact log-likelihood ln L_k(theta) is the composite filter's
//! ([`filter::log_likelihood_fast`]) on that segment alone, its turn-on bias integrated out afresh. The
//! likelihood-ratio statistic of "one theta for every segment" against "a theta per segment",
//!
//!   Lambda = 2 [ sum_k max ln L_k(theta_k) - max_theta sum_k ln L_k(theta) ],
//!
//! is chi-square with p (K - 1) degrees of freedom under stationarity (Wilks 1938; p the model's
//! parameters). Both sides restart the filter at every segment boundary, so the restarts cost the test
//! nothing. A parameter that a segment cannot identify (its ML at a prior bound: a random walk on a
//! quarter of a short record) makes the statistic's law a chi-bar-square that is stochastically smaller
//! than the chi-square (Self and Liang 1987). But where a segment barely identifies a component (a walk
//! against a slow Gauss-Markov term on a quarter of the record) the likelihood is far from quadratic and
//! the ratio can run above the chi-square law: on the composite Monte Carlo's model (wn+rw+gm, 1e6 readings)
//! it rejected 6 of 100 stationary records at 5 %, its p-values' quartiles 0.13, 0.41 and 0.68 against
//! a uniform law's 0.25, 0.5 and 0.75, and the test with its Monte Carlo confirmation 3 (the ignored
//! test below). So where the chi-square law rejects, a Monte Carlo
//! test ([`Bootstrap`]: records simulated under the pooled fit, their ratios computed as the record's)
//! decides; where it does not, the record is not rejected (the Monte Carlo test would cost up to 19
//! refits, and a law that runs high errs towards rejecting). The level is [`LEVEL`]; the tests in this
//! module measure it on stationary records.
//!
//! **What it presumes.** Wilks' law and the Monte Carlo test both presume that the model describes each
//! segment. Where the fit tests reject the model itself (the Allan check, Ljung-Box), a moderate ratio
//! can come from the misfit; a parameter that moves by many of its sigmas (ADIS16405 z's line, Wald
//! chi-square 1.3e4 on 3 dof) does not.
//!
//! **Which parameter moves.** Per parameter, the segments' ML values x_k = ln theta_k with their
//! observed-information sigmas s_k give the Wald statistic sum_k (x_k - xbar)^2 / s_k^2 (xbar their
//! inverse-variance mean), chi-square with K - 1 degrees of freedom when the parameter stays put; it is
//! computed where every segment identifies the parameter (a positive-definite information and the ML at
//! least two sigmas inside the prior). A parameter "moves" when the whole test rejects and its p-value is
//! below [`LEVEL`] divided by the number of parameters tested (Bonferroni; the Wald statistic runs high
//! where the likelihood ratio does, so it names what moves in a record found not stationary, and does
//! not by itself call one so).
//!
//! **The piecewise Allan check.** Where the test rejects, the question the Allan check leaves is whether
//! the drift explains the chosen model's misses. [`Stationarity::allan_check`] answers it: the Allan
//! deviation of a record made of the K segments, each its own stationary process with its own ML
//! parameters, against the data's intervals, the same check ([`AllanCheck::from_weighted`]) as every
//! candidate's.
//! The overlapping estimator averages (ybar_2 - ybar_1)^2 / 2 over windows of 2m readings, so its
//! expectation is the windows' mean of each window's own; a window inside segment k has model k's Allan
//! variance, and each window is given to the segment that holds its midpoint ([`window_weights`]):
//!
//!   AVAR(m) = sum_k w_k(m) AVAR_k(m),   w_k(m) = (windows whose midpoint lies in segment k) / (n - 2m + 1),
//!
//! exact for windows wholly inside a segment, and for white noise, whose windows' expectations are linear
//! in the readings' variances, to within one reading's share per end segment (the test
//! `the_piecewise_allan_variance_is_the_records`). A window that straddles a boundary sees a state carried
//! across it, which this mixture does not model: at tau near the segments' length (2500 s of the
//! ADIS16405 record's quarters) the mixture is an approximation. The band: [`PIECEWISE_DRAWS`] draws of
//! each segment's ln theta from its ML fit's Gaussian (the inverse observed information; the ML point
//! where that is not positive definite), clipped to the prior, their 2.5 and 97.5 % quantiles.
use super::allan_check::AllanCheck;
use super::ml::{ml_polish, MlFit};
use mmae_core::bank::composite::filter;
use mmae_core::model::composite::Model;
use mmae_core::stats::allan::{composite_avar, AllanAxis};
use mmae_core::stats::special::chi2_sf;
use serde_json::{json, Value};

/// Segments of the default test (`identify --segments`).
pub const SEGMENTS: usize = 4;
/// The test's level: the probability that a stationary record is called non-stationary.
pub const LEVEL: f64 = 0.05;
/// The fewest valid readings a segment may hold.
pub const MIN_SEGMENT: usize = 1000;

/// One parameter across the segments.
#[derive(Debug, Clone)]
pub struct SegmentParam {
    pub name: String,
    pub unit: &'static str,
    /// Each segment's ML value (natural units).
    pub ml: Vec<f64>,
    /// Each segment's observed-information sigma of ln theta (NaN where the information is not positive
    /// definite).
    pub ln_sd: Vec<f64>,
    /// The one value of all segments together (the pooled fit).
    pub pooled: f64,
    /// Wald chi-square, its degrees of freedom and p-value, where every segment identifies the parameter.
    pub wald: Option<(f64, usize, f64)>,
    /// Why there is no Wald statistic.
    pub why_not: Option<String>,
    /// The whole test rejects and the Wald p-value is below [`LEVEL`] / (parameters tested).
    pub moves: bool,
}

/// The segment test of one model on one axis ([module docs](self)).
#[derive(Debug, Clone)]
pub struct Stationarity {
    pub model: Model,
    /// Each segment's time span \[s\] from the record's first reading.
    pub ranges_s: Vec<(f64, f64)>,
    /// The maximum of the segments' summed log-likelihood under one theta.
    pub pooled_ln_l: f64,
    pub lr: f64,
    pub dof: usize,
    /// The ratio's p-value under the chi-square law.
    pub p_chi2: f64,
    /// The Monte Carlo test, run where the chi-square law rejects and its p is at least [`MC_BEYOND_P`].
    pub bootstrap: Option<Bootstrap>,
    /// The test's p-value: the Monte Carlo test's where it ran, else the chi-square law's.
    pub p_value: f64,
    pub params: Vec<SegmentParam>,
    /// Each segment's ML fit (natural units; the piecewise Allan check draws from its covariance).
    pub fits: Vec<MlFit>,
    pub passes: usize,
    pub seconds: f64,
}

impl Stationarity {
    /// The test does not reject one parameter set for the whole record (rejects: p <= [`LEVEL`], so
    /// that the Monte Carlo test's 1 / 20 rejects at 5 %).
    pub fn stationary(&self) -> bool {
        self.p_value > LEVEL
    }
    /// Each segment's maximum log-likelihood (its fit's).
    pub fn segment_ln_l(&self) -> Vec<f64> {
        self.fits.iter().map(|f| f.ln_l).collect()
    }
    /// The parameters that move, most significant first.
    pub fn moving(&self) -> Vec<&SegmentParam> {
        let mut m: Vec<&SegmentParam> = self.params.iter().filter(|p| p.moves).collect();
        m.sort_by(|a, b| {
            let s = |p: &SegmentParam| p.wald.map_or(0.0, |w| w.0 / w.1 as f64);
            s(b).total_cmp(&s(a))
        });
        m
    }
    /// A p-value in words ("p < 1e-15" below what the chi-square survival function resolves).
    pub fn p_words(p: f64) -> String {
        if p < 1e-15 {
            "p < 1e-15".into()
        } else {
            format!("p {p:.2e}")
        }
    }
    pub fn words(&self) -> String {
        let k = self.ranges_s.len();
        let span = self.ranges_s.first().map_or(0.0, |r| r.1 - r.0);
        let law = match &self.bootstrap {
            None if self.p_chi2 < MC_BEYOND_P => {
                format!("chi-square {}, beyond what a Monte Carlo draw of the pooled fit reaches: not run", Self::p_words(self.p_chi2))
            }
            None => Self::p_words(self.p_value),
            Some(b) if b.reached() => format!(
                "chi-square {}, but Monte Carlo draw {} of the pooled fit reaches it{}: p {:.2}",
                Self::p_words(self.p_chi2),
                b.ratios.len(),
                b.statistic_words(),
                b.p_value
            ),
            Some(b) => format!(
                "chi-square {}; all {} Monte Carlo draws of the pooled fit below it{}: p {:.2}",
                Self::p_words(self.p_chi2),
                b.ratios.len(),
                b.statistic_words(),
                b.p_value
            ),
        };
        let head = format!("{} segments of {span:.0} s: likelihood ratio {:.1} on {} dof ({law})", k, self.lr, self.dof);
        let moving: Vec<String> = self
            .moving()
            .iter()
            .map(|p| {
                let w = p.wald.expect("a moving parameter has its statistic");
                let vals = p.ml.iter().map(|v| format!("{v:.4e}")).collect::<Vec<_>>().join(", ");
                format!("{} ({vals} {}; Wald {:.1} on {} dof, {})", p.name, p.unit, w.0, w.1, Self::p_words(w.2))
            })
            .collect();
        if self.stationary() {
            format!("the noise stays put over the record: {head}")
        } else if moving.is_empty() {
            format!("the noise changes over the record: {head}; no single parameter moves at the Bonferroni level")
        } else {
            format!("the noise changes over the record: {head}; moving: {}", moving.join("; "))
        }
    }
    pub fn json(&self) -> Value {
        json!({
            "model": self.model.name(),
            "segments": self.ranges_s.len(),
            "ranges_s": self.ranges_s.iter().map(|r| [r.0, r.1]).collect::<Vec<_>>(),
            "segment_ln_l": self.segment_ln_l(),
            "pooled_ln_l": self.pooled_ln_l,
            "likelihood_ratio": self.lr,
            "dof": self.dof,
            "p_value": self.p_value,
            "p_chi2": self.p_chi2,
            "monte_carlo": self.bootstrap.as_ref().map(|b| json!({"ratios": b.ratios, "p_value": b.p_value, "seconds": b.seconds, "seeds_from": b.seed,
                "statistic": if b.whittle { "Whittle's likelihood ratio (each segment's binned periodogram)" } else { "the exact likelihood ratio" }, "record_ratio": b.record_ratio,
                "how": "draws simulated under the pooled fit (same length, same missing readings), stopped at the first ratio that reaches the record's (p = 1 / draws) or after 19 below it (p = 0.05)"})),
            "monte_carlo_not_run_below_p": MC_BEYOND_P,
            "level": LEVEL,
            "stationary": self.stationary(),
            "test": "2 [sum_k max ln L_k - max sum_k ln L_k] against chi-square with p (K - 1) dof (Wilks), and where that rejects with p of at least monte_carlo_not_run_below_p, a Monte Carlo test of the pooled fit decides; per parameter the Wald chi-square of the segments' ln theta with K - 1 dof, moving below level / parameters tested",
            "params": self.params.iter().map(|p| json!({
                "name": p.name, "unit": p.unit, "segment_ml": p.ml, "segment_ln_std": p.ln_sd, "pooled_ml": p.pooled,
                "wald_chi2": p.wald.map(|w| w.0), "wald_dof": p.wald.map(|w| w.1), "wald_p": p.wald.map(|w| w.2),
                "moves": p.moves, "why_not_tested": p.why_not,
            })).collect::<Vec<_>>(),
            "passes": self.passes,
            "seconds": self.seconds,
            "words": self.words(),
        })
    }
}

/// The index ranges of `k` equal consecutive segments of `n` readings.
pub fn bounds(n: usize, k: usize) -> Vec<(usize, usize)> {
    (0..k).map(|i| (i * n / k, (i + 1) * n / k)).collect()
}

/// Checks that `k` segments of `z` (NaN = missing) each hold at least [`MIN_SEGMENT`] readings; the
/// error says why not.
pub fn check_segments(z: &[f64], k: usize) -> Result<(), String> {
    if k < 2 {
        return Err(format!("{k} segment(s): the test needs at least 2"));
    }
    for (i, (a, b)) in bounds(z.len(), k).into_iter().enumerate() {
        let valid = z[a..b].iter().filter(|v| v.is_finite()).count();
        if valid < MIN_SEGMENT {
            return Err(format!("segment {} of {k} holds {valid} valid readings, fewer than {MIN_SEGMENT}: use fewer segments", i + 1));
        }
    }
    Ok(())
}

/// The likelihood ratio of `k` segments of `z`: the pooled fit (from `start`) and each segment's (from
/// the pooled optimum). `label`: the progress lines' name, None for none.
fn ratio(model: &Model, start: &[f64], z: &[f64], dt: f64, p0: f64, k: usize, label: Option<&str>) -> (f64, MlFit, Vec<MlFit>) {
    use rayon::prelude::*;
    let progress = label.is_some();
    let label = label.unwrap_or("");
    let segs: Vec<&[f64]> = bounds(z.len(), k).into_iter().map(|(a, b)| &z[a..b]).collect();
    let pooled_ll =
        |ss: &mmae_core::model::composite::StateSpace| segs.par_iter().map(|s| filter::log_likelihood_fast(ss, s, p0)).sum::<f64>();
    let pooled = ml_polish(model, dt, &pooled_ll, vec![start.to_vec()], 1, &format!("{label}: one theta"), progress);
    let labels = crate::progress::scopes();
    let fits: Vec<MlFit> = segs
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let _labels = crate::progress::Adopted::new(labels.clone());
            let ll = |ss: &mmae_core::model::composite::StateSpace| filter::log_likelihood_fast(ss, s, p0);
            ml_polish(model, dt, &ll, vec![pooled.theta.clone()], 1, &format!("{label}: segment {}", i + 1), progress)
        })
        .collect();
    // each segment's optimum is at least its value at the pooled point (its start); a small negative
    // difference would be the pooled optimiser's excess, not evidence
    let lr = (2.0 * (fits.iter().map(|f| f.ln_l).sum::<f64>() - pooled.ln_l)).max(0.0);
    (lr, pooled, fits)
}

/// The segments' likelihood ratio on Whittle's likelihood of each segment ([`super::screen::Whittle`]): the pooled fit (from
/// `start`) maximises the segments' summed Whittle log-likelihood, each segment's fit starts from the
/// pooled optimum; 0 where a segment's periodogram cannot be made. The Monte Carlo test's statistic on
/// long segments ([`Bootstrap`]).
pub fn whittle_ratio(model: &Model, start: &[f64], z: &[f64], dt: f64, p0: f64, k: usize) -> f64 {
    use rayon::prelude::*;
    let Some(liks) = bounds(z.len(), k).into_iter().map(|(a, b)| super::screen::Whittle::new(&z[a..b], dt, p0)).collect::<Option<Vec<_>>>()
    else {
        return 0.0;
    };
    let pooled_ll = |theta: &[f64]| liks.iter().map(|w| w.ln_l(model, theta)).sum::<f64>();
    let pooled = super::ml::ml_polish_theta(model, dt, &pooled_ll, vec![start.to_vec()], 1, "", false);
    let own: f64 = liks
        .par_iter()
        .map(|w| super::ml::ml_polish_theta(model, dt, &|t: &[f64]| w.ln_l(model, t), vec![pooled.theta.clone()], 1, "", false).ln_l)
        .sum();
    (2.0 * (own - pooled.ln_l)).max(0.0)
}

/// The Monte Carlo test's draws at most ([`Bootstrap`]).
pub const BOOTSTRAP_DRAWS: usize = 19;

/// Below this chi-square p-value the Monte Carlo test is not run: its draws could not reach the record's
/// ratio. Why the bound holds: with at most 19 draws the test accepts only where a stationary draw's ratio
/// reaches the record's with a chance of about a percent or more, and a ratio beyond the chi-square law's
/// 1 - 1e-12 point is 3.5 times its 99 % point at 9 dof (76.0 against 21.7), 2.9 times at 15 and 2.1 at
/// 45 (scipy.stats.chi2); the law the
/// draws follow runs above the chi-square by far less than that where it is least sure (the composite Monte
/// Carlo's model at 1e6 readings: p-value quartiles 0.13, 0.41, 0.68 against 0.25, 0.5, 0.75, the
/// `level_where` test below; on the ADIS16405 record's z axis 19 draws on 18 dof averaged 17.6, the
/// largest under 36, against the record's 12,128), so such a record is rejected whatever its draws. What
/// it saves: all 19 refits of a record whose noise plainly moves.
pub const MC_BEYOND_P: f64 = 1e-12;
/// The draws' seed: draw i of a record is simulated with seed `BOOTSTRAP_SEED ^ h + i`, h the record's
/// [`fingerprint`], so a run repeats and two records do not share their draws (with one seed for all,
/// one large draw would decide every record that a Monte Carlo study tests).
pub const BOOTSTRAP_SEED: u64 = 0x5e6_0000;

/// FNV-1a over the readings' bits (NaN included): the record's fingerprint for its draws' seed.
pub fn fingerprint(z: &[f64]) -> u64 {
    z.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, v| (h ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3))
}

/// The Monte Carlo test that decides where the chi-square law rejects (a parametric bootstrap; Barnard
/// 1963, stopped sequentially as Besag and Clifford 1991). Why: the chi-square law is asymptotic, and
/// where a segment barely identifies a component (a walk against a slow Gauss-Markov term on a quarter
/// of 1e6 readings) the ratio can run above it (on the composite Monte Carlo's model its p-values' median
/// was 0.41 over 100 stationary records: [module docs](self)). Each draw simulates the
/// record under the pooled fit (the same length and the same missing readings) and computes its ratio
/// as the record's; the test stops at the first draw whose ratio reaches the record's (p = 1 / draws
/// then) or after [`BOOTSTRAP_DRAWS`] draws below it (p = 1 / 20 = 0.05: rejected at 5 %).
///
/// **The statistic.** Where every segment holds enough readings for Whittle's likelihood
/// ([`super::screen::applies`]: 50,000 readings, at most 1 % missing) the draws and the record are
/// compared on Whittle's likelihood ratio ([`whittle_ratio`]: the same segments and fits, each
/// segment's binned periodogram instead of its Kalman filter; about 0.3 s a draw of 1e6 readings
/// against 6 s), else on the exact one. Either is a valid Monte Carlo test of "one theta for the whole
/// record" (Barnard's test holds for any statistic computed alike on the record and on draws from the
/// null); Whittle's is asymptotically the same statistic (Whittle's and the exact likelihood share
/// their Fisher information), so the power is the exact one's on long records.
#[derive(Debug, Clone)]
pub struct Bootstrap {
    /// Each draw's likelihood ratio, in order.
    pub ratios: Vec<f64>,
    /// The record's value of the statistic the draws are compared with.
    pub record_ratio: f64,
    /// The statistic is Whittle's likelihood ratio (else the exact one).
    pub whittle: bool,
    pub p_value: f64,
    /// Draw i's seed is `seed + i`.
    pub seed: u64,
    pub seconds: f64,
}

impl Bootstrap {
    /// The test from its draws' `ratios` against the record's `lr`: p = 1 / draws where the last one
    /// reached it, else 1 / ([`BOOTSTRAP_DRAWS`] + 1).
    fn from_draws(ratios: Vec<f64>, lr: f64, whittle: bool, seed: u64, seconds: f64) -> Bootstrap {
        let mut b = Bootstrap { ratios, record_ratio: lr, whittle, p_value: 1.0 / (BOOTSTRAP_DRAWS + 1) as f64, seed, seconds };
        if b.reached() {
            b.p_value = 1.0 / b.ratios.len() as f64;
        }
        b
    }
    /// Its last draw's ratio reached the record's (the test stopped there).
    pub fn reached(&self) -> bool {
        self.ratios.last().is_some_and(|r| *r >= self.record_ratio)
    }
    /// The statistic in words, where it is not the exact ratio the table prints.
    fn statistic_words(&self) -> String {
        if self.whittle {
            format!(" (on Whittle's ratio, the record's {:.1})", self.record_ratio)
        } else {
            String::new()
        }
    }
}

/// The segment test of `model` on the readings `z` (interval `dt` \[s\], NaN = missing, turn-on bias prior
/// variance `p0`), in `k` segments ([`check_segments`] must pass), the pooled fit started from `start`
/// (natural units: the whole record's ML) and each segment's fit from the pooled optimum; where the
/// chi-square law rejects at [`LEVEL`], the [`Bootstrap`] decides.
pub fn test(model: &Model, start: &[f64], z: &[f64], dt: f64, p0: f64, k: usize, progress: bool) -> Stationarity {
    let t0 = std::time::Instant::now();
    let name = format!("segments {}", model.name());
    let (lr, pooled, fits) = ratio(model, start, z, dt, p0, k, progress.then_some(name.as_str()));
    let params = model.params(dt);
    let dim = params.len();
    let dof = dim * (k - 1);
    let p_chi2 = chi2_sf(lr, dof as f64);
    let bootstrap = (MC_BEYOND_P..=LEVEL).contains(&p_chi2).then(|| {
        let tb = std::time::Instant::now();
        let whittle = bounds(z.len(), k).iter().all(|&(a, b)| super::screen::applies(&z[a..b]));
        let record = if whittle { whittle_ratio(model, &pooled.theta, z, dt, p0, k) } else { lr };
        let pb = crate::progress::Progress::new(BOOTSTRAP_DRAWS as u64, &format!("{name}: Monte Carlo test"), progress);
        let mut ratios = Vec::new();
        let seed = BOOTSTRAP_SEED ^ fingerprint(z);
        for i in 0..BOOTSTRAP_DRAWS {
            let mut y = mmae_core::model::composite::simulate_axis(model, &pooled.theta, dt, z.len(), seed.wrapping_add(i as u64), 0);
            for (v, orig) in y.iter_mut().zip(z) {
                if !orig.is_finite() {
                    *v = f64::NAN;
                }
            }
            let r = if whittle {
                whittle_ratio(model, &pooled.theta, &y, dt, p0, k)
            } else {
                ratio(model, &pooled.theta, &y, dt, p0, k, None).0
            };
            ratios.push(r);
            pb.set(i as u64 + 1);
            if r >= record {
                break;
            }
        }
        pb.finish();
        Bootstrap::from_draws(ratios, record, whittle, seed, tb.elapsed().as_secs_f64())
    });
    let p_value = bootstrap.as_ref().map_or(p_chi2, |b| b.p_value);
    let mut out: Vec<SegmentParam> = params
        .iter()
        .enumerate()
        .map(|(d, p)| {
            let x: Vec<f64> = fits.iter().map(|f| f.theta[d].ln()).collect();
            let s: Vec<f64> = fits.iter().map(|f| f.ln_cov.as_ref().map_or(f64::NAN, |c| c[d][d].sqrt())).collect();
            let (lo, hi) = (p.prior.0.ln(), p.prior.1.ln());
            let why_not = if let Some(i) = s.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                Some(format!("segment {} has no positive-definite information", i + 1))
            } else {
                x.iter()
                    .zip(&s)
                    .position(|(x, s)| x - 2.0 * s < lo || x + 2.0 * s > hi)
                    .map(|i| format!("segment {} puts it within two sigmas of its prior bound (not identified there)", i + 1))
            };
            let wald = why_not.is_none().then(|| {
                let w: Vec<f64> = s.iter().map(|v| 1.0 / (v * v)).collect();
                let mean = x.iter().zip(&w).map(|(x, w)| x * w).sum::<f64>() / w.iter().sum::<f64>();
                let chi2: f64 = x.iter().zip(&w).map(|(x, w)| w * (x - mean).powi(2)).sum();
                (chi2, k - 1, chi2_sf(chi2, (k - 1) as f64))
            });
            SegmentParam {
                name: p.name.clone(),
                unit: p.unit,
                ml: fits.iter().map(|f| f.theta[d]).collect(),
                ln_sd: s,
                pooled: pooled.theta[d],
                wald,
                why_not,
                moves: false,
            }
        })
        .collect();
    let tested = out.iter().filter(|p| p.wald.is_some()).count().max(1);
    // only once the whole test rejects (it guards the family: a parameter is named only where the
    // record is not stationary as a whole), then Bonferroni over the parameters tested
    for p in &mut out {
        p.moves = p_value <= LEVEL && p.wald.is_some_and(|w| w.2 < LEVEL / tested as f64);
    }
    let passes = pooled.passes * k + fits.iter().map(|f| f.passes).sum::<usize>();
    Stationarity {
        model: model.clone(),
        ranges_s: bounds(z.len(), k).into_iter().map(|(a, b)| (a as f64 * dt, b as f64 * dt)).collect(),
        pooled_ln_l: pooled.ln_l,
        lr,
        dof,
        p_chi2,
        bootstrap,
        p_value,
        params: out,
        fits,
        passes,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// Draws of each segment's parameters for the piecewise Allan band ([`Stationarity::allan_check`]).
pub const PIECEWISE_DRAWS: usize = 400;
/// Their seed (stream = segment).
pub const PIECEWISE_SEED: u64 = 0x9ec_e815e;

/// The share of the overlapping Allan estimator's windows of 2 `m` readings, in a record of `n`, whose
/// midpoint (the boundary between its two averages) lies in each of `k` segments ([`bounds`]); they sum
/// to 1 where the record holds a window (n >= 2 m).
pub fn window_weights(n: usize, k: usize, m: usize) -> Vec<f64> {
    let windows = (n + 1).saturating_sub(2 * m);
    bounds(n, k)
        .into_iter()
        .map(|(a, b)| {
            // window j = 0 ..= n - 2m has its midpoint at j + m
            let (lo, hi) = (a.max(m), b.min(m + windows));
            hi.saturating_sub(lo) as f64 / windows.max(1) as f64
        })
        .collect()
}

/// The Allan variance [(rad/s)^2] at factor `m` of an `n`-reading record whose `thetas.len()` equal
/// segments each follow `model` with its own parameters (natural units): the window-weighted mean of the
/// segments' ([module docs](self), "The piecewise Allan check").
pub fn piecewise_avar(model: &Model, thetas: &[&[f64]], n: usize, dt: f64, m: usize) -> f64 {
    window_weights(n, thetas.len(), m).iter().zip(thetas).map(|(w, t)| w * composite_avar(model, t, dt, m)).sum()
}

impl Stationarity {
    /// The piecewise model's Allan deviation (one parameter set per segment, each segment's ML with a
    /// band from its fit's covariance) against the data's intervals, on a record of `n` readings at `dt`
    /// \[s\] ([module docs](self), "The piecewise Allan check").
    pub fn allan_check(&self, data: &AllanAxis, n: usize, dt: f64) -> AllanCheck {
        piecewise_check(&self.model, &self.fits, data, n, dt)
    }
}

/// The widest posterior sd of a segment's ln theta the piecewise check draws from (a factor e^3 = 20 at one
/// sigma); a wider one is a parameter the segment does not identify ([`piecewise_check`]).
pub const MAX_DRAW_LN_SD: f64 = 3.0;

/// [`Stationarity::allan_check`] of `model` with one ML fit per segment (`fits`, in order).
pub fn piecewise_check(model: &Model, fits: &[MlFit], data: &AllanAxis, n: usize, dt: f64) -> AllanCheck {
    use rand_distr::{Distribution, StandardNormal};
    let params = model.params(dt);
    let dim = params.len();
    // each segment's draws of theta: ln theta ~ N(ML, inverse observed information), clipped to the prior
    let draws: Vec<Vec<Vec<f64>>> = fits
        .iter()
        .enumerate()
        .map(|(k, f)| {
            // a covariance that leaves some ln theta wider than MAX_DRAW_LN_SD is no Gaussian posterior (the
            // parameter is not identified on the segment, the Hessian near singular): its draws would be the
            // prior's bounds, set by rounding in the Hessian. Such a segment gives its ML point, as one whose
            // Hessian failed.
            let usable = |c: &&Vec<Vec<f64>>| (0..dim).all(|d| c[d][d].is_finite() && c[d][d].sqrt() <= MAX_DRAW_LN_SD);
            let chol = f
                .ln_cov
                .as_ref()
                .filter(usable)
                .and_then(|c| nalgebra::DMatrix::from_fn(dim, dim, |i, j| c[i][j]).cholesky())
                .map(|c| c.l());
            let mut g = mmae_core::model::simulate::rng(PIECEWISE_SEED, k as u64);
            (0..PIECEWISE_DRAWS)
                .map(|_| {
                    let xi = nalgebra::DVector::from_fn(dim, |_, _| StandardNormal.sample(&mut g));
                    let shift = chol.as_ref().map_or(nalgebra::DVector::zeros(dim), |l| l * xi);
                    (0..dim).map(|d| (f.theta[d].ln() + shift[d]).exp().clamp(params[d].prior.0, params[d].prior.1)).collect()
                })
                .collect()
        })
        .collect();
    let w = 1.0 / PIECEWISE_DRAWS as f64;
    AllanCheck::from_weighted(data, |m| {
        (0..PIECEWISE_DRAWS)
            .map(|i| {
                let thetas: Vec<&[f64]> = draws.iter().map(|d| d[i].as_slice()).collect();
                (piecewise_avar(model, &thetas, n, dt, m).sqrt(), w)
            })
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmae_core::model::composite::simulate_axis;
    use mmae_core::stats::allan;

    #[test]
    fn segments_cover_the_record_and_short_ones_are_refused() {
        assert_eq!(bounds(10, 3), vec![(0, 3), (3, 6), (6, 10)]);
        let mut z = vec![0.0; 4000];
        assert!(check_segments(&z, 4).is_ok());
        assert!(check_segments(&z, 5).unwrap_err().contains("segment 1 of 5 holds 800"));
        assert!(check_segments(&z, 1).unwrap_err().contains("at least 2"));
        // missing readings do not count
        for v in &mut z[3000..3500] {
            *v = f64::NAN;
        }
        assert!(check_segments(&z, 4).unwrap_err().contains("segment 4 of 4 holds 500"));
    }

    /// The piecewise Allan variance against the records': 200 records of 2e4 readings in 4 segments, each
    /// segment white noise plus a short Gauss-Markov term (tau 0.1 s, 10 readings) of its own, simulated
    /// independently and joined. At each factor the records' mean overlapping Allan variance is the
    /// estimator's expectation to within its standard error (the records' spread / sqrt 200); asserted
    /// within 4 standard errors at m = 1 .. 4000. The end segments' R is 16x the middle ones', so at m = 4000
    /// (end-segment share 0.083, not 0.25) the equal-weight mixture is off by many standard errors, which
    /// the test also asserts: a wrong weighting fails it. And with one theta for all, the mixture is the
    /// stationary model's.
    #[test]
    fn the_piecewise_allan_variance_is_the_records() {
        let m = Model::parse("wn+gm").unwrap();
        let dt = 0.01;
        let n = 20_000;
        let thetas: Vec<Vec<f64>> = vec![vec![1.6e-4, 2e-6, 0.1], vec![1e-5, 1e-6, 0.1], vec![1e-5, 4e-6, 0.1], vec![1.6e-4, 1e-6, 0.1]];
        let ms = [1usize, 10, 100, 1000, 4000];
        for &mm in &ms {
            let w = window_weights(n, 4, mm);
            assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12, "m {mm}: {w:?}");
            let same = piecewise_avar(&m, &[thetas[0].as_slice(); 4], n, dt, mm);
            assert!((same / composite_avar(&m, &thetas[0], dt, mm) - 1.0).abs() < 1e-12);
        }
        let records = 200;
        let mut est = vec![Vec::new(); ms.len()];
        for r in 0..records {
            let z: Vec<f64> = bounds(n, 4)
                .into_iter()
                .zip(&thetas)
                .enumerate()
                .flat_map(|(k, ((a, b), t))| simulate_axis(&m, t, dt, b - a, 7300 + r, k as u64))
                .collect();
            let c = allan::CumSum::of(&z).c;
            for (e, &mm) in est.iter_mut().zip(&ms) {
                e.push(allan::oavar_from_cumsum(&c, mm));
            }
        }
        for (e, &mm) in est.iter().zip(&ms) {
            let mean = e.iter().sum::<f64>() / records as f64;
            let se = (e.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (records - 1) as f64 / records as f64).sqrt();
            let want = piecewise_avar(&m, &thetas.iter().map(Vec::as_slice).collect::<Vec<_>>(), n, dt, mm);
            let equal: f64 = thetas.iter().map(|t| 0.25 * composite_avar(&m, t, dt, mm)).sum();
            println!(
                "m {mm}: records {mean:.4e} +- {se:.1e}, piecewise {want:.4e} ({:+.1} se), equal weights {equal:.4e} ({:+.1} se)",
                (mean - want) / se,
                (mean - equal) / se
            );
            assert!((mean - want).abs() < 4.0 * se, "m {mm}: {mean:.4e} +- {se:.1e} against {want:.4e}");
            if mm == 4000 {
                assert!((mean - equal).abs() > 8.0 * se, "the equal-weight mixture should be far off at m = 4000");
            }
        }
    }

    /// Whittle's likelihood ratio, the Monte Carlo test's statistic on long segments: on 40 stationary
    /// wn+gm records of 2e5 readings in 4 segments (5e4 each, the shortest it is used on) its mean is
    /// the chi-square law's 9 dof within 3 standard errors (the records' own sd over sqrt(40); the law
    /// the Monte Carlo test needs is whatever it is, but a statistic far from its asymptotic law would
    /// say the fits fail), and on 8 records whose white noise is 1.2x larger in the second half every
    /// ratio lies above the largest stationary one (the power the Monte Carlo test then has).
    #[test]
    fn whittle_ratio_follows_its_law_and_sees_a_step() {
        let m = Model::parse("wn+gm").unwrap();
        let (dt, theta, n) = (0.01, [4e-5, 1e-6, 0.5], 200_000);
        let still: Vec<f64> =
            (0..40).map(|seed| whittle_ratio(&m, &theta, &simulate_axis(&m, &theta, dt, n, 9700 + seed, 0), dt, 1e-2, 4)).collect();
        let mean = still.iter().sum::<f64>() / 40.0;
        let sd = (still.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / 39.0).sqrt();
        let top = still.iter().copied().fold(0.0, f64::max);
        let moved: Vec<f64> = (0..8)
            .map(|seed| {
                let mut z = simulate_axis(&m, &theta, dt, n, 9800 + seed, 0);
                let extra = simulate_axis(&m, &[0.2 * 4e-5, 1e-14, 0.5], dt, n / 2, 9900 + seed, 1);
                for (v, e) in z[n / 2..].iter_mut().zip(&extra) {
                    *v += e;
                }
                whittle_ratio(&m, &theta, &z, dt, 1e-2, 4)
            })
            .collect();
        println!("Whittle's ratio, stationary: mean {mean:.2} (sd {sd:.2}, largest {top:.1}) against 9 dof; moving: {moved:.1?}");
        assert!((mean - 9.0).abs() < 3.0 * sd / 40f64.sqrt(), "mean {mean} against 9");
        assert!(moved.iter().all(|&r| r > top), "{moved:?} against the stationary records' largest {top}");
    }

    /// The test's level and power, by Monte Carlo. 200 stationary wn+gm records (R 4e-5 (rad/s)^2, a
    /// Gauss-Markov term of 1e-6 (rad/s)^2 and 0.5 s, 4e4 readings at 100 Hz, 4 segments): the chi-square
    /// law at 5 % rejects a binomial(200, 0.05) count, mean 10, sd 3.1, so at most 20 (3.2 sd) is
    /// asserted, and the test with its Monte Carlo confirmation rejects no more than that; R's Wald
    /// p-value falls below its Bonferroni level 0.05 / 3 in at most 10 (binomial mean 3.3, sd 1.8). 12
    /// records whose white noise is 1.2 times larger in the second half (ln 1.2 = 0.18, about 13 of a
    /// segment's sigmas of ln R, 0.014): every one rejected, by all 19 Monte Carlo draws (p = 0.05), and
    /// R the first parameter named as moving in all.
    #[test]
    fn the_segment_test_holds_its_level_and_finds_a_moving_parameter() {
        let m = Model::parse("wn+gm").unwrap();
        let dt = 0.01;
        let theta = [4e-5, 1e-6, 0.5];
        let n = 40_000;
        let (mut chi2_rejected, mut rejected, mut r_moves) = (0, 0, 0);
        let mut ps = Vec::new();
        for seed in 0..200 {
            let z = simulate_axis(&m, &theta, dt, n, 9100 + seed, 0);
            let s = test(&m, &theta, &z, dt, 1e-2, 4, false);
            assert_eq!(s.dof, 9, "seed {seed}: {s:?}");
            assert!(s.segment_ln_l().iter().sum::<f64>() >= s.pooled_ln_l - 1e-6);
            // the Monte Carlo test runs exactly where the chi-square law rejects, short of MC_BEYOND_P
            assert_eq!(s.bootstrap.is_some(), (MC_BEYOND_P..=LEVEL).contains(&s.p_chi2));
            chi2_rejected += usize::from(s.p_chi2 <= LEVEL);
            rejected += usize::from(!s.stationary());
            // R's Wald statistic alone at its Bonferroni level (of 3): binomial(200, 0.0167), mean 3.3
            r_moves += usize::from(s.params[0].wald.is_some_and(|w| w.2 < LEVEL / 3.0));
            ps.push(s.p_chi2);
        }
        ps.sort_by(f64::total_cmp);
        println!(
            "stationary: the chi-square law rejects {chi2_rejected}/200 at 5 %, the test {rejected}; R's Wald p below 0.05 / 3 in {r_moves}; chi-square p quartiles {:.3} {:.3} {:.3}",
            ps[50], ps[100], ps[150]
        );
        assert!(chi2_rejected <= 20 && rejected <= chi2_rejected, "{chi2_rejected}, {rejected} of 200 stationary records rejected");
        assert!(r_moves <= 10, "R's Wald statistic below 0.05 / 3 in {r_moves} of 200");
        let (mut first_r, mut beyond) = (0, 0);
        for seed in 0..12 {
            let mut z = simulate_axis(&m, &theta, dt, n, 9500 + seed, 0);
            let extra = simulate_axis(&Model::parse("wn+gm").unwrap(), &[0.2 * 4e-5, 1e-14, 0.5], dt, n / 2, 9600 + seed, 1);
            for (v, e) in z[n / 2..].iter_mut().zip(&extra) {
                *v += e;
            }
            let s = test(&m, &theta, &z, dt, 1e-2, 4, false);
            assert!(!s.stationary(), "seed {seed}: a drifting record passed: {}", s.words());
            // rejected by all 19 draws, or beyond their reach and not drawn
            let want = (s.p_chi2 >= MC_BEYOND_P).then_some((BOOTSTRAP_DRAWS, 0.05));
            assert_eq!(s.bootstrap.as_ref().map(|b| (b.ratios.len(), b.p_value)), want, "{}", s.words());
            beyond += usize::from(want.is_none());
            first_r += usize::from(s.moving().first().is_some_and(|p| p.name == "R"));
        }
        println!("drifting: 12/12 rejected ({beyond} beyond the Monte Carlo test's reach), R named first in {first_r}");
        assert_eq!(first_r, 12);
    }

    /// The level where segments do not identify everything: the composite Monte Carlo's model (wn+rw+gm, R
    /// 4e-5, Q 1e-11, a Gauss-Markov term of 1e-7 (rad/s)^2 at 20 s) on 1e6 readings, 4 segments of 2.5e5,
    /// on which the random walk and the slow term trade for each other and the likelihood is far from
    /// quadratic (the regime where the chi-square law is least sure). `MMAE_SEG_RECORDS` records (default
    /// 100); the test's rejections (the Monte Carlo test deciding where the chi-square law rejects) are
    /// asserted at most a binomial(100, 0.05) count's mean + 3.2 sd (12). About 6 s a record on 2 cores,
    /// and up to 19 times that where the Monte Carlo test runs to the end.
    /// `cargo test --release --lib level_where -- --ignored --nocapture`.
    #[test]
    #[ignore = "minutes: run by hand"]
    fn level_where_the_segments_do_not_identify_everything() {
        let m = Model::parse("wn+rw+gm").unwrap();
        let theta = [4e-5, 1e-11, 1e-7, 20.0];
        let records: u64 = std::env::var("MMAE_SEG_RECORDS").ok().and_then(|v| v.parse().ok()).unwrap_or(100);
        let (mut chi2_rejected, mut rejected, mut untested) = (0, 0, 0);
        let mut ps = Vec::new();
        for seed in 0..records {
            let z = simulate_axis(&m, &theta, 0.01, 1_000_000, 9700 + seed, 0);
            let s = test(&m, &theta, &z, 0.01, 1e-2, 4, false);
            chi2_rejected += usize::from(s.p_chi2 <= LEVEL);
            rejected += usize::from(!s.stationary());
            untested += s.params.iter().filter(|p| p.wald.is_none()).count();
            ps.push(s.p_chi2);
            println!("record {seed}: LR {:.1} on {}, chi-square p {:.3}, p {:.3}", s.lr, s.dof, s.p_chi2, s.p_value);
        }
        ps.sort_by(f64::total_cmp);
        let q = |f: f64| ps[((ps.len() - 1) as f64 * f) as usize];
        println!(
            "the chi-square law rejects {chi2_rejected}/{records} at 5 %, the test {rejected}; chi-square p quartiles {:.3} {:.3} {:.3}; parameters without a Wald test {untested}",
            q(0.25),
            q(0.5),
            q(0.75)
        );
        assert!(rejected as f64 <= 0.05 * records as f64 + 3.2 * (0.0475 * records as f64).sqrt(), "{rejected} of {records}");
    }
}
