//! Where the data contradict the model: warnings printed on stderr (`warning: ...`) and kept in
//! summary.json's `warnings`, so a number that should not be trusted never goes out unremarked.
use crate::model::{units, Recording};

/// The range of angle random walk across MEMS gyros [deg/sqrt(h)]: from navigation grade (~0.01) to
/// consumer parts (~10), with margin. Outside it the "white noise" is something else.
pub const ARW_RANGE_DEG_SQRT_H: (f64, f64) = (3e-3, 30.0);
/// The range of rate random walk across MEMS gyros [deg/h/sqrt(h)], with margin.
pub const RRW_RANGE_DEG_H_SQRT_H: (f64, f64) = (1e-4, 1e3);

/// A noise estimate far outside any MEMS gyro's range.
pub fn implausible_noise(what: &str, q: f64, r: f64, dt: f64) -> Vec<String> {
    let mut w = Vec::new();
    let arw = units::arw_to_deg_per_sqrt_h(units::arw_from_r(r, dt));
    let rrw = units::rrw_to_deg_per_h_sqrt_h(units::rrw_from_q(q, dt));
    if !(ARW_RANGE_DEG_SQRT_H.0..=ARW_RANGE_DEG_SQRT_H.1).contains(&arw) {
        w.push(format!(
            "{what}: ARW {arw:.3e} deg/sqrt(h) (R {r:.3e}) is outside the range of MEMS gyros ({:e}-{:e}); it is not the sensor's white noise",
            ARW_RANGE_DEG_SQRT_H.0, ARW_RANGE_DEG_SQRT_H.1
        ));
    }
    if rrw > RRW_RANGE_DEG_H_SQRT_H.1 {
        w.push(format!(
            "{what}: RRW {rrw:.3e} deg/h/sqrt(h) (Q {q:.3e}) is above the range of MEMS gyros (up to {:e}); it is not the sensor's bias random walk",
            RRW_RANGE_DEG_H_SQRT_H.1
        ));
    }
    w
}

/// Rest phases (the `moving` mask's zeros) joined across motion: the bias channel then sees the bias
/// change over each motion phase as one step.
pub fn rest_phases_joined(rec: &Recording) -> Option<String> {
    let m = rec.moving.as_ref()?;
    let mut gaps = Vec::new();
    let mut k = 0;
    while k < m.len() {
        if m[k] {
            let s = k;
            while k < m.len() && m[k] {
                k += 1;
            }
            // a motion phase between two rest phases
            if s > 0 && k < m.len() {
                gaps.push(rec.t[k] - rec.t[s]);
            }
        } else {
            k += 1;
        }
    }
    (!gaps.is_empty()).then(|| {
        let longest = gaps.iter().copied().fold(0.0, f64::max);
        format!(
            "the bias channel joins rest phases across {} motion phase(s) (longest {longest:.1} s): its Q measures the bias change across motion, not the random walk",
            gaps.len()
        )
    })
}

/// Mean NIS of `n` updates outside the 95 % band of chi-square(3 n) / n: the filter's innovations are not
/// consistent with its covariance.
pub fn nis_inconsistent(what: &str, mean_nis: f64, n: usize) -> Option<String> {
    if n < 10 {
        return None;
    }
    let half = 1.96 * (6.0 / n as f64).sqrt();
    let (lo, hi) = (3.0 - half, 3.0 + half);
    (!(lo..=hi).contains(&mean_nis)).then(|| {
        format!(
            "{what}: mean NIS {mean_nis:.2} over {n} updates is outside the 95 % band [{lo:.2}, {hi:.2}] of a consistent filter: {}",
            if mean_nis > hi {
                "the filter is overconfident (its covariance understates its errors)"
            } else {
                "the filter is underconfident"
            }
        )
    })
}

/// Prints each warning on stderr.
pub fn print(w: &[String]) {
    for s in w {
        eprintln!("warning: {s}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_what_it_should_and_nothing_else() {
        // the ADIS16405 record's values at 100 Hz: plausible
        assert!(implausible_noise("x", 7.7e-12, 4.5e-5, 0.01).is_empty());
        // BROAD trial 09's joined rest phases: Q 1.5e-6 at 285.7 Hz -> RRW 2.6e5 deg/h/sqrt(h)
        let w = implausible_noise("x", 1.5e-6, 3e-6, 0.0035);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("RRW"));
        assert!(nis_inconsistent("x", 3.05, 900).is_none());
        assert!(nis_inconsistent("x", 6.8, 900).unwrap().contains("overconfident"));
        let rec = Recording {
            t: (0..6).map(|k| k as f64).collect(),
            moving: Some(vec![false, true, true, false, true, false]),
            ..Default::default()
        };
        assert!(rest_phases_joined(&rec).unwrap().contains("across 2 motion phase(s) (longest 2.0 s)"));
        let rec = Recording { t: (0..4).map(|k| k as f64).collect(), moving: Some(vec![false, false, true, true]), ..Default::default() };
        assert!(rest_phases_joined(&rec).is_none());
    }
}
