//! The attitude filter's gyro model, chosen by evidence: the paper's 6-state filter, or the filter with
//! the gyro's calibration as states (scale factors: 9; scale factors and misalignments: 15;
//! [`mmae_core::attitude::calibrated`]).
//!
//! Each model's evidence is its star innovations' likelihood integrated over its (star sigma, Q, R)
//! search at one gyro offset ([`super::search::AttitudeSearch::ln_evidence`]): the 6-state search finds
//! the offset, each calibrated model is searched at it, starting from the 6-state search's final ranges
//! on coarser grids ([`CALIBRATED_REFINE`]).
//! The calibration's own prior (N(0, sigma0^2) per entry) is integrated by its filter: the
//! predictive likelihood of a Kalman filter is the marginal over its states' prior, so a model whose
//! extra states explain nothing pays for them (Occam's factor) and the simpler model keeps the higher
//! evidence. sigma0 itself is a hyperparameter chosen by evidence (empirical Bayes, MacKay 1992): each
//! model is searched with the middle of `--att-cal-sigma`'s values, each other value is weighed on that
//! search's final grid, and the highest-evidence prior is kept (searched in full when it is not the
//! middle one), so a gyro whose M is larger than the middle prior allows is not shrunk to it. `--att-model auto` keeps the simplest model unless a richer one's evidence is strongly
//! higher ([`STRONG_EVIDENCE`]); a named model is run alone beside the 6-state one.
use super::bank::BankRun;
use super::search::{self, AttitudeSearch, OffsetStart};
use crate::options::{AttModel, AttitudeOptions};
use crate::Result;
use mmae_core::attitude::{Calibration, CalibrationModel};
use mmae_core::model::simulate::StarReading;
use mmae_core::model::Recording;
use serde_json::json;

/// A calibrated model's search lays its star-sigma, Q and R axes as the 6-state search lays its star
/// sigma: 7 points over +-3.5 posterior sds (a step of 1.17 sd, resolved: [`search::RESOLVED_STEPS`]; the
/// ends at e^-6.1 of the peak, below [`search::EDGE_SHARE`]), its first grid the 6-state search's final
/// ranges on 7 points: 343 hypotheses a round against the 6-state search's 567.
pub const CALIBRATED_REFINE: (usize, f64) = (search::POINTS_PER_BANK, search::HALF_WIDTH_PER_BANK);

/// `points` thinned to `n` evenly spaced in ln (the axes of the noise are log-spaced), ends kept.
fn thinned(points: &[f64], n: usize) -> Vec<f64> {
    if points.len() <= n {
        return points.to_vec();
    }
    let (lo, hi) = (points[0].ln(), points[points.len() - 1].ln());
    (0..n).map(|i| (lo + (hi - lo) * i as f64 / (n - 1) as f64).exp()).collect()
}

/// How much higher \[nats\] a richer model's evidence must be than the simpler one's to be chosen:
/// Kass & Raftery's "strong" evidence (JASA 90:773, 1995: 2 ln B > 6). Below it the simpler model is
/// kept: where the motion does not excite M its states change no prediction, and the evidences differ
/// only by the grids' quadrature (tenths of a nat).
pub const STRONG_EVIDENCE: f64 = 3.0;

/// An entry of M is resolved when the record shrinks its prior sd to less than this share.
pub const RESOLVED_SHARE: f64 = 0.5;

/// One model searched: its calibration (`None`: the paper's; with the prior kept), its evidence and its
/// search, and each prior weighed (sigma0, ln evidence on the first search's final grid).
pub struct Candidate {
    pub calibration: Option<Calibration>,
    pub search: AttitudeSearch,
    pub priors: Vec<(f64, f64)>,
    /// Each random walk weighed with the prior kept (walk [1/sqrt(s)], ln evidence on the same grid).
    pub walks: Vec<(f64, f64)>,
}

impl Candidate {
    /// The model's name in the table and summary.json.
    pub fn name(&self) -> &'static str {
        name(self.calibration.map(|c| c.model))
    }
}

/// `paper`, `scale` or `full`.
pub fn name(m: Option<CalibrationModel>) -> &'static str {
    match m {
        None => "paper",
        Some(CalibrationModel::Scale) => "scale",
        Some(CalibrationModel::Full) => "full",
    }
}

/// The models searched and the one chosen.
pub struct ModelChoice {
    /// Every model searched, the 6-state one first.
    pub candidates: Vec<Candidate>,
    /// Index of the chosen one.
    pub chosen: usize,
    /// Whether the user named the model (`--att-model` other than auto).
    pub forced: bool,
}

impl ModelChoice {
    /// The chosen model's candidate.
    pub fn chosen(&self) -> &Candidate {
        &self.candidates[self.chosen]
    }

    /// The chosen model's calibration prior sigma0 (0 for the paper's filter).
    pub fn prior_sigma(&self) -> f64 {
        self.chosen().calibration.map_or(0.0, |c| c.sigma0)
    }

    /// Why the chosen model won, in words.
    pub fn words(&self) -> String {
        let c = self.chosen();
        let z0 = self.candidates[0].search.ln_evidence;
        let others: Vec<String> = self.candidates.iter().map(|x| format!("{} {:+.1}", x.name(), x.search.ln_evidence - z0)).collect();
        let how = if self.forced {
            "named by --att-model".to_string()
        } else {
            format!("the simplest model no richer one beats by {STRONG_EVIDENCE} nats of evidence")
        };
        let mut w = format!("{} ({how}; ln evidence against the paper's: {})", c.name(), others.join(", "));
        if let (Some(cal), true) = (c.calibration, c.priors.len() > 1) {
            let pct = |s: f64| format!("{:.3}", s * 100.0).trim_end_matches('0').trim_end_matches('.').to_string();
            let all: Vec<String> = c.priors.iter().map(|(s, _)| pct(*s)).collect();
            w += &format!("; calibration prior sd {} % per entry, the highest evidence of {} %", pct(cal.sigma0), all.join(", "));
            if c.walks.len() > 1 {
                let e = |w: f64| if w == 0.0 { "0".to_string() } else { format!("{w:e}") };
                let all: Vec<String> = c.walks.iter().map(|(w, _)| e(*w)).collect();
                w += &format!(
                    "; random walk {} /sqrt(s) of {} (a walk kept where it beats a constant calibration by {STRONG_EVIDENCE} nats)",
                    e(cal.walk),
                    all.join(", ")
                );
            }
        }
        if !self.forced && self.chosen == 0 && self.candidates.len() > 1 {
            w += "; the record does not resolve the gyro's calibration (slow or one-axis motion?): the simpler model kept";
        }
        w
    }

    /// summary.json's `attitude_bank.model`.
    pub fn json(&self) -> serde_json::Value {
        let z0 = self.candidates[0].search.ln_evidence;
        json!({
            "chosen": self.chosen().name(),
            "forced": self.forced,
            "words": self.words(),
            "ln_evidence": self.candidates.iter().map(|c| (c.name().to_string(), json!(c.search.ln_evidence))).collect::<serde_json::Map<_, _>>(),
            "ln_evidence_vs_paper": self.candidates.iter().map(|c| (c.name().to_string(), json!(c.search.ln_evidence - z0))).collect::<serde_json::Map<_, _>>(),
            "map": self.candidates.iter().map(|c| (c.name().to_string(), json!({
                "star_sigma_rad": c.search.map[1], "q": c.search.map[2], "r": c.search.map[3],
                "hypotheses": c.search.hypotheses_total(), "seconds": c.search.seconds(), "converged": c.search.converged,
                "prior_sigma": c.calibration.map(|c| c.sigma0),
                "prior_ln_evidence": c.priors.iter().map(|(s, z)| json!({"prior_sigma": s, "ln_evidence": z})).collect::<Vec<_>>(),
                "walk": c.calibration.map(|c| c.walk),
                "walk_ln_evidence": c.walks.iter().map(|(w, z)| json!({"walk": w, "ln_evidence": z})).collect::<Vec<_>>(),
                "posterior": {"gyro_offset_s": c.search.marginals[0].json(), "star_sigma_rad": c.search.marginals[1].json(),
                              "q": c.search.marginals[2].json(), "r": c.search.marginals[3].json()},
            }))).collect::<serde_json::Map<_, _>>(),
        })
    }
}

/// The range the calibration's prior sd is extended to where the best of `--att-cal-sigma`'s values is
/// at an end: 1e-4 (0.01 %: below any MEMS gyro's scale-factor and alignment errors, where the filter is
/// the 6-state one) to 0.1 (10 %: past the first-order model's validity).
pub const PRIOR_LIMITS: (f64, f64) = (1e-4, 0.1);

/// The range a calibration entry's random walk \[1/sqrt(s)\] is extended to past the largest of
/// `--att-cal-walk`'s values where that one wins: up to 3e-3 (4 %, 1 sigma, over 3 minutes: no longer
/// a calibration).
pub const WALK_LIMITS: (f64, f64) = (0.0, 3e-3);

/// The middle of `--att-cal-sigma`'s values (the one searched first) and the others.
fn prior_values(a: &AttitudeOptions) -> (f64, Vec<f64>) {
    let mut v = a.att_cal_sigma.clone();
    v.sort_by(f64::total_cmp);
    v.dedup();
    let mid = v.remove(v.len() / 2);
    (mid, v)
}

/// The models `--att-model` asks for besides the paper's, each with the middle prior.
fn calibrations(a: &AttitudeOptions) -> Vec<Calibration> {
    let cal = |model| Calibration { model, sigma0: prior_values(a).0, walk: 0.0 };
    match a.att_model {
        AttModel::Auto => vec![cal(CalibrationModel::Scale), cal(CalibrationModel::Full)],
        AttModel::Paper => vec![],
        AttModel::Scale => vec![cal(CalibrationModel::Scale)],
        AttModel::Full => vec![cal(CalibrationModel::Full)],
    }
}

/// Searches the calibrated models at the 6-state search's MAP offset and chooses (module docs).
pub fn choose(
    a: &AttitudeOptions,
    rec: &Recording,
    stars: &[StarReading],
    paper: AttitudeSearch,
    run: &BankRun,
    progress: bool,
) -> Result<ModelChoice> {
    let mut candidates = vec![Candidate { calibration: None, search: paper, priors: Vec::new(), walks: Vec::new() }];
    // a search at the 6-state search's offset starting from `from`'s final axes (on coarser grids)
    let start_from = |from: &AttitudeSearch, max_rounds: usize| search::Start {
        // the offset `from` was searched at: the 6-state search's MAP
        offset: OffsetStart::Fixed(from.map[0]),
        sigmas: thinned(&from.axes[1].points, CALIBRATED_REFINE.0),
        sigma_searched: !from.axes[1].fixed,
        grid_q: thinned(&from.axes[2].points, CALIBRATED_REFINE.0),
        grid_r: thinned(&from.axes[3].points, CALIBRATED_REFINE.0),
        limits: search::Limits::DEFAULT,
        max_rounds,
        refine: Some(CALIBRATED_REFINE),
    };
    for cal in calibrations(a) {
        if progress {
            eprintln!("attitude bank: the filter with {} as states", cal.model.name());
        }
        let searched = search::search(
            rec,
            stars,
            start_from(&candidates[0].search, a.att_refine),
            &BankRun { calibration: Some(cal), ..*run },
            progress,
        )
        .and_then(|s| with_best_prior(a, rec, stars, run, cal, s, &start_from, progress));
        match searched {
            Ok(c) => candidates.push(c),
            // a model whose every filter fails (an innovation covariance no longer positive definite) is
            // left out with a word; a stop ends the run
            Err(e) if !crate::run::stop().is_requested() && a.att_model == AttModel::Auto => {
                eprintln!("warning: attitude bank: the filter with {} as states failed and is left out: {e}", cal.model.name());
            }
            Err(e) => return Err(e),
        }
    }
    let forced = a.att_model != AttModel::Auto;
    // from the simplest: a richer model replaces the one kept when its evidence is strongly higher
    let chosen = if forced {
        candidates.len() - 1
    } else {
        (1..candidates.len()).fold(0, |kept, i| {
            if candidates[i].search.ln_evidence > candidates[kept].search.ln_evidence + STRONG_EVIDENCE {
                i
            } else {
                kept
            }
        })
    };
    Ok(ModelChoice { candidates, chosen, forced })
}

/// `s` (a calibrated model's search with the middle prior) with each other prior weighed by one bank on
/// its final grid; where one has the higher evidence, that prior searched in full from there (module
/// docs): the model's candidate with the prior kept, and every prior's (sigma0, ln evidence).
#[allow(clippy::too_many_arguments)]
fn with_best_prior(
    a: &AttitudeOptions,
    rec: &Recording,
    stars: &[StarReading],
    run: &BankRun,
    cal: Calibration,
    s: AttitudeSearch,
    start_from: &dyn Fn(&AttitudeSearch, usize) -> search::Start,
    progress: bool,
) -> Result<Candidate> {
    let weigh = |c: Calibration| -> Result<f64> {
        if progress {
            eprintln!("attitude bank: the filter with {} as states, prior sd {}, walk {:e}", c.model.name(), c.sigma0, c.walk);
        }
        Ok(search::search(rec, stars, start_from(&s, 0), &BankRun { calibration: Some(c), ..*run }, progress)?.ln_evidence)
    };
    // the prior sd (walk 0), then the walk with the prior kept (0 unless another is strongly better)
    let mut priors = vec![(cal.sigma0, s.ln_evidence)];
    for sigma0 in prior_values(a).1 {
        priors.push((sigma0, weigh(Calibration { sigma0, ..cal })?));
    }
    let sigma0 = best_of(&mut priors, PRIOR_LIMITS, |sigma0| weigh(Calibration { sigma0, ..cal }))?;
    let kept = Calibration { sigma0, ..cal };
    let z_kept = priors.iter().find(|p| p.0 == sigma0).map_or(f64::NEG_INFINITY, |p| p.1);
    let mut walks = vec![(0.0, z_kept)];
    for &walk in a.att_cal_walk.iter().filter(|w| **w > 0.0) {
        walks.push((walk, weigh(Calibration { walk, ..kept })?));
    }
    let walk = best_of(&mut walks, WALK_LIMITS, |walk| weigh(Calibration { walk, ..kept }))?;
    // a walking calibration is the richer model: it must beat the constant one strongly, as a model must
    let z = |w: f64| walks.iter().find(|x| x.0 == w).map_or(f64::NEG_INFINITY, |x| x.1);
    let walk = if z(walk) > z(0.0) + STRONG_EVIDENCE { walk } else { 0.0 };
    let kept = Calibration { walk, ..kept };
    Ok(if kept == cal {
        Candidate { calibration: Some(cal), search: s, priors, walks }
    } else {
        let full = search::search(rec, stars, start_from(&s, a.att_refine), &BankRun { calibration: Some(kept), ..*run }, progress)?;
        Candidate { calibration: Some(kept), search: full, priors, walks }
    })
}

/// The value of `weighed` (value, ln evidence) with the highest evidence, after extending the values past
/// an end that wins (by its neighbour's ratio, within `limits`; not past 0) until the evidence falls.
fn best_of(weighed: &mut Vec<(f64, f64)>, limits: (f64, f64), weigh: impl Fn(f64) -> Result<f64>) -> Result<f64> {
    weighed.sort_by(|x, y| x.0.total_cmp(&y.0));
    weighed.dedup_by(|x, y| x.0 == y.0);
    loop {
        let n = weighed.len();
        let ib = (0..n).max_by(|&x, &y| weighed[x].1.total_cmp(&weighed[y].1)).expect("one value at least");
        let next = match ib {
            _ if n < 2 => None,
            0 if weighed[0].0 > 0.0 => Some(weighed[0].0 * weighed[0].0 / weighed[1].0).filter(|v| *v >= limits.0),
            i if i == n - 1 && weighed[n - 2].0 > 0.0 => {
                Some(weighed[n - 1].0 * weighed[n - 1].0 / weighed[n - 2].0).filter(|v| *v <= limits.1)
            }
            // next to 0 (a walk): the step is a decade
            i if i == n - 1 => Some(weighed[n - 1].0 * 10.0).filter(|v| *v <= limits.1),
            _ => None,
        };
        let Some(v) = next else { return Ok(weighed[ib].0) };
        let z = weigh(v)?;
        weighed.push((v, z));
        weighed.sort_by(|x, y| x.0.total_cmp(&y.0));
    }
}

/// The calibration an EKF run ended with, as summary.json's `attitude_bank.calibration`: M's entries with
/// their standard deviations and whether the record resolved each (its sd below [`RESOLVED_SHARE`] of
/// the prior's).
pub fn calibration_json(cal: &(CalibrationModel, [f64; 9], [f64; 9]), prior: f64) -> serde_json::Value {
    let (model, s, sd) = cal;
    let entries: Vec<serde_json::Value> = CalibrationModel::ENTRIES[..model.params()]
        .iter()
        .enumerate()
        .map(|(k, &(i, j))| {
            json!({"row": i, "col": j, "name": entry_name(i, j), "value": s[k], "sd": sd[k], "resolved": sd[k] < RESOLVED_SHARE * prior})
        })
        .collect();
    let m = model.matrix(s);
    json!({
        "model": name(Some(*model)),
        "convention": "w_meas = (I + M) w + b + noise; M's diagonal the scale-factor errors, its off-diagonal the misalignments (relative)",
        "prior_sigma": prior,
        "m": (0..3).map(|i| (0..3).map(|j| m[(i, j)]).collect::<Vec<f64>>()).collect::<Vec<_>>(),
        "entries": entries,
    })
}

/// `scale x`, ..., `M12`, ...: an entry of M in words.
pub fn entry_name(i: usize, j: usize) -> String {
    if i == j {
        format!("scale {}", ["x", "y", "z"][i])
    } else {
        format!("M{}{}", i + 1, j + 1)
    }
}

/// The table's rows of a calibration: each entry with its sd, in percent.
pub fn calibration_rows(cal: &(CalibrationModel, [f64; 9], [f64; 9]), prior: f64) -> Vec<(String, String)> {
    let (model, s, sd) = cal;
    CalibrationModel::ENTRIES[..model.params()]
        .iter()
        .enumerate()
        .map(|(k, &(i, j))| {
            let note = if sd[k] < RESOLVED_SHARE * prior { "" } else { " (not resolved: the prior's spread remains)" };
            (format!("gyro calibration {}", entry_name(i, j)), format!("{:+.3} % +- {:.3} %{note}", s[k] * 100.0, sd[k] * 100.0))
        })
        .collect()
}
