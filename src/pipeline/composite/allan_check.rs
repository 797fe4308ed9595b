//! The check of a model's Allan deviation against the data's intervals.
use super::posterior::ModelFit;
use mmae_core::stats::allan::{self, composite_avar, AllanAxis};

/// The averaging times \[s\] over which a model's Allan deviation is checked against the data's intervals.
pub const ALLAN_CHECK_S: (f64, f64) = (0.01, 1000.0);

/// A model's Allan deviation against the data's intervals.
#[derive(Debug, Clone)]
pub struct AllanCheck {
    /// Posterior mean and 95 % credible band of the model's Allan deviation [rad/s] at the data's taus.
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// The band against the data's intervals at the taus within [`ALLAN_CHECK_S`], each tau on its own
    /// (the target) and all together ([`allan::BandCheck`] says why both).
    pub band: allan::BandCheck,
}

impl AllanCheck {
    /// The check of a model's Allan deviation given, at each of the data's averaging factors m, as
    /// (value [rad/s], weight) pairs with weights summing to 1 (`at(m)`): their mean and 95 % band
    /// ([`allan::weighted_band`]) against the data's intervals within [`ALLAN_CHECK_S`].
    pub fn from_weighted(data: &AllanAxis, at: impl Fn(usize) -> Vec<(f64, f64)>) -> AllanCheck {
        let (mut mean, mut lo, mut hi) = (Vec::new(), Vec::new(), Vec::new());
        for &m in &data.m {
            let (mu, l, h) = allan::weighted_band(at(m), 0.025, 0.975);
            mean.push(mu);
            lo.push(l);
            hi.push(h);
        }
        let band = allan::band_check(data, &mean, &lo, &hi, ALLAN_CHECK_S);
        AllanCheck { mean, lo, hi, band }
    }
    /// The band meets the data's interval at every checked tau, each on its own.
    pub fn passes(&self) -> bool {
        self.band.outside.is_empty()
    }
    /// The band meets the data's simultaneous intervals (all checked taus together).
    pub fn passes_simultaneous(&self) -> bool {
        self.band.outside_simultaneous.is_empty()
    }
    pub fn words(&self) -> String {
        let b = &self.band;
        let pct = 100.0 * b.confidence;
        let taus = |v: &[f64]| v.iter().map(|t| format!("{t:.3}")).collect::<Vec<_>>().join(", ");
        // the taus the record has inside ALLAN_CHECK_S, not the range asked for: a 10 s record is checked
        // up to 2.5 s
        let (t0, t1) = (short_tau(b.taus_s.0), short_tau(b.taus_s.1));
        let each = if self.passes() {
            format!(
                "band meets the data's {pct:.0} % interval at all {} taus in {t0}-{t1} s (mean outside at {})",
                b.checked,
                b.mean_outside.len()
            )
        } else {
            format!(
                "band misses the data's {pct:.0} % interval at {} of {} taus in {t0}-{t1} s ({} s; mean outside at {})",
                b.outside.len(),
                b.checked,
                taus(&b.outside),
                b.mean_outside.len()
            )
        };
        let together = if self.passes_simultaneous() {
            "meets them all".to_string()
        } else {
            format!("misses them at {} ({} s)", b.outside_simultaneous.len(), taus(&b.outside_simultaneous))
        };
        format!(
            "{each}; the simultaneous {pct:.0} % intervals (all {} taus together, {:.2} % each): {together}",
            b.checked,
            100.0 * b.per_tau_simultaneous()
        )
    }
}

/// A tau \[s\] in at most four significant digits without trailing zeros (0.01, 2.5, 1000).
fn short_tau(t: f64) -> String {
    let s = format!("{t:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() {
        "0".into()
    } else {
        s.to_string()
    }
}

/// The Allan deviation `fit`'s posterior implies, at the data's averaging factors, and its check.
pub fn allan_check(fit: &ModelFit, data: &AllanAxis, dt: f64) -> AllanCheck {
    // hypotheses holding all but 1e-9 of the posterior
    let mut idx: Vec<usize> = (0..fit.weights.len()).collect();
    idx.sort_by(|&a, &b| fit.weights[b].total_cmp(&fit.weights[a]));
    let mut acc = 0.0;
    let keep: Vec<usize> = idx
        .into_iter()
        .take_while(|&i| {
            let before = acc;
            acc += fit.weights[i];
            before < 1.0 - 1e-9
        })
        .collect();
    let total: f64 = keep.iter().map(|&i| fit.weights[i]).sum();
    AllanCheck::from_weighted(data, |m| {
        keep.iter().map(|&i| (composite_avar(&fit.model, &fit.points[i], dt, m).sqrt(), fit.weights[i] / total)).collect()
    })
}

/// How well a model's Allan deviation predicts another record's (the held-out part of `--validate`):
/// over the data's averaging times within [`ALLAN_CHECK_S`], the median |ln(model / data)| of the
/// posterior-mean Allan deviation, and how many of those taus have it inside the data's 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    pub median_abs_ln_ratio: f64,
    pub inside: usize,
    pub taus: usize,
}

impl Prediction {
    /// Of `check` (a model's band at `data`'s taus, [`allan_check`] against the held-out record).
    pub fn of(check: &AllanCheck, data: &AllanAxis) -> Prediction {
        let (mut ratios, mut inside) = (Vec::new(), 0);
        for (i, &t) in data.tau_s.iter().enumerate() {
            if t < ALLAN_CHECK_S.0 || t > ALLAN_CHECK_S.1 || !(data.adev[i] > 0.0 && check.mean[i] > 0.0) {
                continue;
            }
            ratios.push((check.mean[i] / data.adev[i]).ln().abs());
            inside += usize::from(check.mean[i] >= data.lo[i] && check.mean[i] <= data.hi[i]);
        }
        let taus = ratios.len();
        Prediction { median_abs_ln_ratio: mmae_core::stats::median(&mut ratios), inside, taus }
    }
    pub fn words(&self) -> String {
        format!("median |ln ratio| {:.3}, inside the 95 % interval at {} of {} taus", self.median_abs_ln_ratio, self.inside, self.taus)
    }
}
