//! The batch rule: which units are unlike the others. Per axis and per coefficient (the banks' N and K),
//! each unit's ln value x_i is taken as the batch's centre plus a unit-to-unit spread plus the unit's own
//! estimation error, x_i = mu + u_i + e_i, u_i ~ N(0, tau^2), e_i ~ N(0, se_i^2) (a random-effects model;
//! se_i the posterior sd of ln x from the unit's bank: sd(ln N) = sd(R) / (2R), sd(ln K) = sd(Q) / (2Q)).
//! Robustly: mu the median, the batch's sd 1.4826 MAD (the median absolute deviation; 1.4826 = 1 /
//! Phi^-1(3/4) makes it a consistent estimate of a normal sd, Iglewicz & Hoaglin, *How to Detect and
//! Handle Outliers*, 1993), tau^2 = max((1.4826 MAD)^2 - median(se^2), 0), and the unit's score
//! z_i = (x_i - mu) / sqrt(tau^2 + se_i^2). A unit is outside the batch where |z| exceeds the threshold:
//! 3.5, Iglewicz & Hoaglin's rule for their modified z score (which this is where every se_i is equal),
//! raised where the batch is large so that a batch of units alike but for their estimation noise shows
//! any mark with a chance of at most [`FAMILY_ALPHA`]: Bonferroni over the m scores the batch holds,
//! P(|z| > c) = alpha / m for a standard normal z, c^2 the chi-square(1) quantile 1 - alpha / m (4.1 for
//! the 1200 scores of 200 units; a fixed 3.5 there marks half a unit per batch by chance).
//! A coefficient enters the rule only where the unit resolves it: se_i below [`RESOLVED_SE`] (a bias
//! random walk too small for the record's length leaves Q's posterior spread over decades, or against
//! its grid's lower end, and its "value" says nothing of the unit); there the row's z is empty.
//! Logs, because noise coefficients spread multiplicatively; median and MAD, because a mean and sd would be
//! pulled by the very units the rule is to find (the MAD's breakdown point is 50 %); the unit's own se,
//! so that a short recording whose K is barely resolved is not called unlike the batch for its
//! uncertainty alone, nor a long one excused by the short ones' spread.
use super::rows::Row;
use mmae_core::model::AXIS_NAMES;
use serde_json::{json, Value};

/// The fewest units with a result on an axis before the rule marks any: below it a median and MAD say
/// little of a batch.
pub const MIN_UNITS: usize = 5;

/// The largest posterior sd of ln x (x = N or K) at which a unit's coefficient enters the rule: the
/// coefficient known to about 25 % (Q's or R's relative sd 0.5). Beyond it the delta method's sd is no
/// longer an sd of a near-normal ln x either.
pub const RESOLVED_SE: f64 = 0.25;

/// Median of `v` (sorted in place; the mean of the middle two for an even count).
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The batch's centre and spread of one coefficient on one axis (ln units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Batch {
    pub median_ln: f64,
    pub mad_ln: f64,
    /// tau, the unit-to-unit sd beyond the estimation error (module docs).
    pub spread_ln: f64,
    pub units: usize,
}

impl Batch {
    /// The batch of `values`: (value, its posterior sd of ln value; 0 where unknown), positive finite
    /// values only; None below [`MIN_UNITS`].
    pub fn of(values: impl Iterator<Item = (f64, f64)>) -> Option<Batch> {
        let kept: Vec<(f64, f64)> =
            values.filter(|(v, se)| v.is_finite() && *v > 0.0 && *se < RESOLVED_SE).map(|(v, se)| (v.ln(), se)).collect();
        if kept.len() < MIN_UNITS {
            return None;
        }
        let mut ln: Vec<f64> = kept.iter().map(|p| p.0).collect();
        let m = median(&mut ln);
        let mut dev: Vec<f64> = ln.iter().map(|x| (x - m).abs()).collect();
        let mad = median(&mut dev);
        let mut se2: Vec<f64> = kept.iter().map(|p| p.1 * p.1).collect();
        let spread = ((1.4826 * mad).powi(2) - median(&mut se2)).max(0.0).sqrt();
        Some(Batch { median_ln: m, mad_ln: mad, spread_ln: spread, units: kept.len() })
    }

    /// The score of value `x` whose own sd of ln x is `se` (infinite where there is no spread at all and
    /// `x` differs from the median).
    pub fn z(&self, x: f64, se: f64) -> f64 {
        let d = x.ln() - self.median_ln;
        let s = (self.spread_ln.powi(2) + se * se).sqrt();
        if s > 0.0 {
            d / s
        } else if d == 0.0 {
            0.0
        } else {
            d.signum() * f64::INFINITY
        }
    }
}

/// sd of ln N = sd of ln sqrt(R dt) = sd(R) / (2R) (the delta method); 0 where unknown.
fn se_n(r: &Row) -> f64 {
    match (r.r, r.r_std) {
        (Some(v), Some(s)) if v > 0.0 && s.is_finite() => 0.5 * s / v,
        _ => 0.0,
    }
}

/// sd of ln K = sd(Q) / (2Q); 0 where unknown.
fn se_k(r: &Row) -> f64 {
    match (r.q, r.q_std) {
        (Some(v), Some(s)) if v > 0.0 && s.is_finite() => 0.5 * s / v,
        _ => 0.0,
    }
}

/// The family-wise chance of any mark in a batch of units alike but for estimation noise that the default
/// threshold keeps to.
pub const FAMILY_ALPHA: f64 = 0.05;

/// Iglewicz & Hoaglin's threshold for the modified z score, the least the default takes.
pub const IGLEWICZ_HOAGLIN: f64 = 3.5;

/// How the threshold is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// This value (`--outlier-z`).
    Fixed(f64),
    /// The larger of [`IGLEWICZ_HOAGLIN`] and the Bonferroni bound at this family-wise chance (module docs).
    FamilyWise(f64),
}

/// The z beyond which a standard normal score lies with probability `alpha / m`, two-sided.
pub fn bonferroni_z(alpha: f64, m: usize) -> f64 {
    mmae_core::stats::special::chi2_quantile(1.0 - alpha / m.max(1) as f64, 1.0).sqrt()
}

/// The rule's outcome: each axis' batches, and the files outside the batch with why.
#[derive(Debug, Clone, PartialEq)]
pub struct Marked {
    /// The threshold applied, and how it was set.
    pub threshold: f64,
    pub how: Threshold,
    /// The scores the batch holds (units x axes x coefficients with a resolved value and a batch).
    pub scores: usize,
    /// Per axis: (N's batch, K's batch).
    pub batches: [(Option<Batch>, Option<Batch>); 3],
    /// The units outside the batch: (file, what put it there, e.g. "N on x: z +12.4").
    pub outliers: Vec<(String, Vec<String>)>,
}

/// Scores every row against its axis' batch and marks the rows (and so the units) beyond the threshold.
pub fn mark(rows: &mut [Row], how: Threshold) -> Marked {
    let mut batches = [(None, None); 3];
    for (ax, name) in AXIS_NAMES.iter().enumerate() {
        let on = |r: &&Row| r.axis == *name && r.error.is_empty();
        batches[ax] = (
            Batch::of(rows.iter().filter(on).filter_map(|r| Some((r.n?, se_n(r))))),
            Batch::of(rows.iter().filter(on).filter_map(|r| Some((r.k?, se_k(r))))),
        );
    }
    for r in rows.iter_mut() {
        let Some(ax) = AXIS_NAMES.iter().position(|a| *a == r.axis) else { continue };
        let (bn, bk) = batches[ax];
        let (sn, sk) = (se_n(r), se_k(r));
        r.n_z = bn.zip(r.n).filter(|_| sn < RESOLVED_SE).map(|(b, x)| b.z(x, sn));
        r.k_z = bk.zip(r.k).filter(|_| sk < RESOLVED_SE).map(|(b, x)| b.z(x, sk));
    }
    let scores = rows.iter().map(|r| usize::from(r.n_z.is_some()) + usize::from(r.k_z.is_some())).sum();
    let threshold = match how {
        Threshold::Fixed(z) => z,
        Threshold::FamilyWise(alpha) => IGLEWICZ_HOAGLIN.max(bonferroni_z(alpha, scores)),
    };
    let mut outliers: Vec<(String, Vec<String>)> = Vec::new();
    for r in rows.iter_mut() {
        let mut why = Vec::new();
        for (what, z) in [("N", r.n_z), ("K", r.k_z)] {
            if let Some(z) = z.filter(|z| z.abs() > threshold) {
                why.push(format!("{what} on {}: z {z:+.1}", r.axis));
            }
        }
        r.outlier = !why.is_empty();
        if r.outlier {
            match outliers.iter_mut().find(|(f, _)| *f == r.file) {
                Some((_, w)) => w.extend(why),
                None => outliers.push((r.file.clone(), why)),
            }
        }
    }
    Marked { threshold, how, scores, batches, outliers }
}

impl Marked {
    /// The rule in words.
    pub fn rule(&self) -> String {
        format!(
            "robust z of ln N and ln K per axis (the banks' values): (ln x - median) / sqrt(tau^2 + se^2), se the unit's own posterior sd of ln x, tau^2 = (1.4826 MAD)^2 - median se^2 the batch's spread beyond it (Iglewicz & Hoaglin's modified z score where every se is equal); outside the batch where |z| > {:.2} on any axis ({}); a coefficient whose se exceeds {RESOLVED_SE} is not resolved and takes no part; no unit marked on an axis with fewer than {MIN_UNITS} resolved results",
            self.threshold,
            match self.how {
                Threshold::Fixed(_) => "--outlier-z".to_string(),
                Threshold::FamilyWise(a) => format!(
                    "the larger of {IGLEWICZ_HOAGLIN} and the Bonferroni bound keeping the chance of any mark among {} scores of units alike to {a}",
                    self.scores
                ),
            }
        )
    }

    /// summary.json's `batch`.
    pub fn json(&self) -> Value {
        let b = |b: &Option<Batch>| {
            b.map(|b| json!({"median": b.median_ln.exp(), "median_ln": b.median_ln, "mad_ln": b.mad_ln, "spread_ln": b.spread_ln, "units": b.units}))
        };
        json!({
            "rule": self.rule(),
            "threshold": self.threshold,
            "threshold_how": match self.how { Threshold::Fixed(_) => "fixed (--outlier-z)", Threshold::FamilyWise(_) => "family-wise (Bonferroni, at least 3.5)" },
            "family_alpha": match self.how { Threshold::Fixed(_) => None, Threshold::FamilyWise(a) => Some(a) },
            "scores": self.scores,
            "axes": AXIS_NAMES.iter().enumerate().map(|(ax, a)| json!({"axis": a, "n_rad_s_sqrt_hz": b(&self.batches[ax].0), "k_rad_s2_sqrt_hz": b(&self.batches[ax].1)})).collect::<Vec<_>>(),
            "outliers": self.outliers.iter().map(|(f, w)| json!({"file": f, "why": w})).collect::<Vec<_>>(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_and_mad_are_the_textbook_ones() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        // ln values 0, 1, 2, 3, 10: median 2, deviations 2, 1, 0, 1, 8 -> MAD 1
        let b = Batch::of([0.0f64, 1.0, 2.0, 3.0, 10.0].into_iter().map(|v| (v.exp(), 0.0))).unwrap();
        assert!((b.median_ln - 2.0).abs() < 1e-12 && (b.mad_ln - 1.0).abs() < 1e-12, "{b:?}");
        assert!((b.z(10f64.exp(), 0.0) - 8.0 / 1.4826).abs() < 1e-9, "no estimation error: the modified z score");
        // every unit's se 0.2 of a batch sd 1.4826: the spread beyond it sqrt(1.4826^2 - 0.04)
        let b = Batch::of([0.0f64, 1.0, 2.0, 3.0, 10.0].into_iter().map(|v| (v.exp(), 0.2))).unwrap();
        assert!((b.spread_ln - (1.4826f64.powi(2) - 0.04).sqrt()).abs() < 1e-12);
        assert!((b.z(10f64.exp(), 0.1) - 8.0 / (b.spread_ln.powi(2) + 0.01).sqrt()).abs() < 1e-12);
        assert!(Batch::of([1.0, 2.0, 3.0, 4.0].into_iter().map(|v| (v, 0.0))).is_none(), "four units are too few");
    }

    /// Monte Carlo: on batches of 40 units whose ln N differs only by estimation error (normal, each
    /// unit's se 0.05, between 0.025 and 0.1 across units), the rule marks about as many units as a normal tail beyond
    /// 3.5 sd predicts (0.047 %), and it marks a unit planted at three times the batch's N (ln 3, 11 to 44
    /// se away) every time.
    #[test]
    fn it_marks_the_planted_unit_and_seldom_another() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let g = Normal::new(0.0, 0.05).unwrap();
        let (mut false_marks, mut found, batches, units) = (0usize, 0usize, 200usize, 40usize);
        for _ in 0..batches {
            let mut rows: Vec<Row> = (0..units)
                .map(|i| {
                    // the unit's own se of ln N: 0.025 to 0.1, as R's posterior sd r_std = 2 se R
                    let se = 0.025 * 4f64.powf(i as f64 / (units - 1) as f64);
                    let n = 1e-3 * (se / 0.05 * g.sample(&mut rng)).exp();
                    let r = n * n / 0.01;
                    Row { file: format!("u{i}"), axis: "x".into(), n: Some(n), r: Some(r), r_std: Some(2.0 * se * r), ..Row::default() }
                })
                .collect();
            rows[0].n = rows[0].n.map(|n| 3.0 * n);
            let m = mark(&mut rows, Threshold::Fixed(3.5));
            found += usize::from(rows[0].outlier);
            false_marks += m.outliers.iter().filter(|(f, _)| f != "u0").count();
        }
        eprintln!(
            "batch rule: planted unit marked in {found} of {batches} batches; {false_marks} other units marked of {}",
            batches * (units - 1)
        );
        assert_eq!(found, batches);
        // expected 200 x 39 x 4.7e-4 = 3.6 under normality (the MAD's own noise widens the tails a little):
        // more than 25 would say the rule marks far more than its threshold claims
        assert!(false_marks <= 25, "{false_marks} false marks in {batches} batches");
    }

    /// The Bonferroni bound: two-sided normal tail alpha / m (0.05 / 1 = 1.96, the textbook value; 0.05 / 1200
    /// = 4.098, Phi^-1(1 - 0.05 / 2400)), and the default never below 3.5.
    #[test]
    fn the_default_threshold_grows_with_the_batch() {
        assert!((bonferroni_z(0.05, 1) - 1.959_964).abs() < 1e-5);
        assert!((bonferroni_z(0.05, 1200) - 4.098_038).abs() < 1e-5, "{}", bonferroni_z(0.05, 1200));
        let mut rows: Vec<Row> = (0..7)
            .map(|i| Row { file: format!("u{i}"), axis: "x".into(), n: Some(1e-3 * (1.0 + 1e-3 * i as f64)), ..Row::default() })
            .collect();
        assert_eq!(mark(&mut rows, Threshold::FamilyWise(0.05)).threshold, 3.5, "7 scores: Iglewicz & Hoaglin's 3.5");
    }

    /// A unit whose value is far off but barely resolved (se 0.2 in ln) is not outside a batch of well
    /// resolved ones; with the batch's se it would be; one not resolved at all (se 1) takes no part.
    #[test]
    fn an_unresolved_value_is_not_an_outlier() {
        let mut rows: Vec<Row> = (0..8)
            .map(|i| {
                let q = 1e-12 * (1.0 + 0.01 * i as f64);
                Row {
                    file: format!("u{i}"),
                    axis: "y".into(),
                    k: Some((q / 0.01f64).sqrt()),
                    q: Some(q),
                    q_std: Some(0.02 * q),
                    ..Row::default()
                }
            })
            .collect();
        let q = 3e-12;
        rows.push(Row {
            file: "short".into(),
            axis: "y".into(),
            k: Some((q / 0.01f64).sqrt()),
            q: Some(q),
            q_std: Some(0.4 * q),
            ..Row::default()
        });
        let m = mark(&mut rows, Threshold::Fixed(3.5));
        assert!(m.outliers.is_empty(), "{:?}", m.outliers);
        assert!(rows.last().unwrap().k_z.is_some_and(|z| z > 1.0 && z < 3.5), "{:?}", rows.last().unwrap().k_z);
        rows.last_mut().unwrap().q_std = Some(2.0 * q);
        mark(&mut rows, Threshold::Fixed(3.5));
        assert_eq!(rows.last().unwrap().k_z, None, "not resolved: no score");
        rows.last_mut().unwrap().q_std = Some(0.02 * q);
        let m = mark(&mut rows, Threshold::Fixed(3.5));
        assert_eq!(m.outliers.len(), 1);
        assert_eq!(m.outliers[0].0, "short");
    }
}
