//! Where the data contradict the model: warnings printed on stderr (`warning: ...`) and kept in
//! summary.json's `warnings`, so a number that should not be trusted never goes out unremarked.
use mmae_core::model::{units, Recording};

/// The range of angle random walk across MEMS gyros [deg/sqrt(h)]: from navigation grade (~0.01) to
/// consumer parts (~10), with margin. Outside it the "white noise" is something else.
pub const ARW_RANGE_DEG_SQRT_H: (f64, f64) = (3e-3, 30.0);
/// The range of rate random walk across MEMS gyros [deg/h/sqrt(h)], with margin.
pub const RRW_RANGE_DEG_H_SQRT_H: (f64, f64) = (1e-4, 1e3);

/// The ARW [deg/sqrt(h)] and RRW [deg/h/sqrt(h)] of a per-step (Q, R) at dt, each with whether it lies
/// in the MEMS ranges ([`ARW_RANGE_DEG_SQRT_H`]; RRW: at most [`RRW_RANGE_DEG_H_SQRT_H`]'s top).
fn mems_ranges(q: f64, r: f64, dt: f64) -> ((f64, bool), (f64, bool)) {
    let arw = units::arw_to_deg_per_sqrt_h(units::arw_from_r(r, dt));
    let rrw = units::rrw_to_deg_per_h_sqrt_h(units::rrw_from_q(q, dt));
    ((arw, (ARW_RANGE_DEG_SQRT_H.0..=ARW_RANGE_DEG_SQRT_H.1).contains(&arw)), (rrw, !(rrw > RRW_RANGE_DEG_H_SQRT_H.1)))
}

/// A noise estimate far outside any MEMS gyro's range.
pub fn implausible_noise(what: &str, q: f64, r: f64, dt: f64) -> Vec<String> {
    let mut w = Vec::new();
    let ((arw, arw_ok), (rrw, rrw_ok)) = mems_ranges(q, r, dt);
    if !arw_ok {
        w.push(format!(
            "{what}: ARW {arw:.3e} deg/sqrt(h) (R {r:.3e}) is outside the range of MEMS gyros ({:e}-{:e}); it is not the sensor's white noise",
            ARW_RANGE_DEG_SQRT_H.0, ARW_RANGE_DEG_SQRT_H.1
        ));
    }
    if !rrw_ok {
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

/// A grid end point's marginal above this share of the largest: the posterior runs into that end.
pub const GRID_EDGE_SHARE: f64 = 0.01;

/// Where a bank's (Q, R) posterior is not resolved by its grid: mass running into an end of the Q or R
/// range (the estimate is then the range's end, not the data's), or nearly all of it in one cell (the grid
/// is coarser than the posterior, whose spread it then cannot show). `what` names the bank.
pub fn grid_resolution(what: &str, id: &crate::pipeline::identify::bank::Identification) -> Vec<String> {
    let g = &id.grid;
    let Some((mq, mr)) = marginals(id) else { return Vec::new() };
    let mut out = Vec::new();
    for (name, m, axis, opt) in [("Q", &mq, &g.q_axis, "--q-range"), ("R", &mr, &g.r_axis, "--r-range")] {
        let n = m.len();
        let peak = m.iter().copied().fold(0.0, f64::max);
        if n < 2 || !(peak > 0.0) {
            continue;
        }
        let (lo, hi) = (m[0] > GRID_EDGE_SHARE * peak, m[n - 1] > GRID_EDGE_SHARE * peak);
        if lo && hi {
            out.push(format!(
                "{what}: the posterior of {name} runs into both ends of its grid ({:.4e} and {:.4e}): the record does not identify {name} in this range; widen {opt}",
                axis[0],
                axis[n - 1]
            ));
        }
        for (end, k, at) in [("bottom", 0, lo && !hi), ("top", n - 1, hi && !lo)] {
            if at {
                out.push(format!(
                    "{what}: the posterior of {name} runs into the {end} of its grid ({:.4e}, {:.0} % of the peak there): the estimate is the grid's end, not the data's; widen {opt}",
                    axis[k],
                    100.0 * m[k] / peak
                ));
            }
        }
        if peak > 0.99 && !(lo || hi) {
            out.push(format!(
                "{what}: {:.1} % of the posterior of {name} is in one grid cell: the grid ({} points over {:.3e}..{:.3e}) is coarser than the posterior, whose spread it cannot show; use a finer grid or a narrower {opt}",
                100.0 * peak,
                n,
                axis[0],
                axis[n - 1]
            ));
        }
    }
    out
}

/// A bank's marginal posteriors of Q and of R on its grid's axes (`None` for a grid that is no product).
fn marginals(id: &crate::pipeline::identify::bank::Identification) -> Option<(Vec<f64>, Vec<f64>)> {
    let (nq, nr) = id.grid.shape?;
    let (mut mq, mut mr) = (vec![0.0; nq], vec![0.0; nr]);
    for (i, p) in id.posterior.iter().enumerate() {
        mq[i / nr] += p;
        mr[i % nr] += p;
    }
    Some((mq, mr))
}

/// Whether a bank's posterior of Q and of R runs into an end of its grid (the rule of
/// [`grid_resolution`]: an end's marginal above [`GRID_EDGE_SHARE`] of the peak): then the estimate is
/// the grid's end, not the data's.
pub fn at_grid_edge(id: &crate::pipeline::identify::bank::Identification) -> (bool, bool) {
    let edge = |m: &[f64]| {
        let peak = m.iter().copied().fold(0.0, f64::max);
        m.len() >= 2 && peak > 0.0 && (m[0] > GRID_EDGE_SHARE * peak || m[m.len() - 1] > GRID_EDGE_SHARE * peak)
    };
    marginals(id).map_or((false, false), |(mq, mr)| (edge(&mq), edge(&mr)))
}

/// How far outside the Allan deviation's interval of N a bank's N may lie before it is not exported: the
/// two estimate the same white noise (Allan's at its -1/2 slope, the bank's from the innovations); on the
/// ADIS16405 static record, whose noise the paper's model does not fully hold, they differ by 15 % at most,
/// so a factor of 2 beyond the interval is a bank absorbing other noise (a collapsed R), not a sensor.
pub const N_AGREEMENT: f64 = 2.0;

/// Why the sensor's N (from R) and K (from Q) of one bank are not to be exported: each `None` where the
/// value stands. A value is withheld where the tool flags it: outside any MEMS gyro's range
/// ([`implausible_noise`]), at its grid's end ([`at_grid_edge`]), for N more than [`N_AGREEMENT`]x outside
/// the Allan deviation's interval of N, or, for K, where the data reject the
/// paper's model (the innovations' Ljung-Box test) and the Allan deviation shows no +1/2 slope: Q then
/// stands for noise the model lacks, not a bias random walk.
pub fn export_withheld(
    id: &crate::pipeline::identify::bank::Identification,
    report: Option<&crate::pipeline::identify::noise_report::AxisReport>,
    dt: f64,
) -> [Option<String>; 2] {
    let (q, r) = (id.moments.q_mean, id.moments.r_mean);
    let ((arw, arw_ok), (rrw, rrw_ok)) = mems_ranges(q, r, dt);
    let (q_edge, r_edge) = at_grid_edge(id);
    let bank_n = (r * dt).sqrt();
    let allan_n = report.and_then(|r| r.coef.n.as_ref());
    let n = if !arw_ok {
        Some(format!("ARW {arw:.3e} deg/sqrt(h) is outside the range of MEMS gyros"))
    } else if r_edge {
        Some("R's posterior runs into its grid's end".to_string())
    } else {
        allan_n.filter(|c| !(bank_n >= c.lo / N_AGREEMENT && bank_n <= c.hi * N_AGREEMENT)).map(|c| {
            format!(
                "the bank's N {bank_n:.3e} is more than {N_AGREEMENT}x outside the Allan deviation's interval [{:.3e}, {:.3e}] rad/s/sqrt(Hz)",
                c.lo, c.hi
            )
        })
    };
    let rejected = report.and_then(|r| r.fit.as_ref()).is_some_and(|f| f.rejected());
    let no_slope = report.is_some_and(|r| r.coef.k.is_none());
    let k = if !rrw_ok {
        Some(format!("RRW {rrw:.3e} deg/h/sqrt(h) is above the range of MEMS gyros"))
    } else if q_edge {
        Some("Q's posterior runs into its grid's end".to_string())
    } else if rejected && no_slope {
        Some("the data reject the bias random walk model and the Allan deviation shows no rate random walk".to_string())
    } else {
        None
    };
    [n, k]
}

/// The spread of the sample intervals, as a share of their median, above which a record is called
/// irregular: the banks and the Allan deviation take every interval as the median one.
pub const IRREGULAR_SHARE: f64 = 0.01;

/// Sampling that is not regular (timestamps jittered by a logger, a clock that drifts): the intervals'
/// robust spread (1.4826 MAD) over their median above [`IRREGULAR_SHARE`], said with what the tool assumes.
pub fn irregular_sampling(t: &[f64]) -> Option<String> {
    if t.len() < 10 {
        return None;
    }
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let med = mmae_core::stats::median(&mut d.clone());
    let mut dev: Vec<f64> = d.iter_mut().map(|x| (*x - med).abs()).collect();
    let spread = 1.4826 * mmae_core::stats::median(&mut dev);
    (med > 0.0 && spread > IRREGULAR_SHARE * med).then(|| {
        format!(
            "the sampling is irregular: the intervals vary by {:.1} % (robust sigma {:.3e} s around the median {:.4e} s); the banks and the Allan deviation take every interval as {:.4e} s",
            100.0 * spread / med,
            spread,
            med,
            med
        )
    })
}

use crate::io::csv_in::DEFAULT_MAX_GAP as DEFAULT_GAP_FACTOR;

/// Gaps a record holds because `--max-gap` accepted them (a flight log's logging dropouts, a bag's lost
/// messages): intervals over the reader's default limit (2.5 median intervals), listed (the first five, with their
/// times) with their count and total, and what the tool does across them.
pub fn gaps_accepted(t: &[f64]) -> Option<String> {
    if t.len() < 3 {
        return None;
    }
    let med = mmae_core::stats::median(&mut t.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>());
    let gaps: Vec<(f64, f64)> = t.windows(2).filter(|w| w[1] - w[0] > DEFAULT_GAP_FACTOR * med).map(|w| (w[0], w[1] - w[0])).collect();
    if gaps.is_empty() {
        return None;
    }
    let total: f64 = gaps.iter().map(|g| g.1).sum();
    let longest = gaps.iter().map(|g| g.1).fold(0.0, f64::max);
    let listed: Vec<String> = gaps.iter().take(5).map(|(at, len)| format!("{len:.4} s after t = {at:.3} s")).collect();
    Some(format!(
        "the record has {} gap(s) over {DEFAULT_GAP_FACTOR} median intervals ({:.4} s), accepted by --max-gap: {:.3} s in all, the longest {longest:.4} s ({}{}); the readings across each are taken as consecutive",
        gaps.len(),
        med,
        total,
        listed.join(", "),
        if gaps.len() > 5 { ", ..." } else { "" }
    ))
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

/// Robust sigmas of the first differences beyond which an isolated reading is called a spike ([`spikes`]).
pub const SPIKE_SIGMAS: f64 = 10.0;

/// Quantization steps a spike's jumps must exceed besides [`SPIKE_SIGMAS`].
pub const SPIKE_STEPS: f64 = 3.0;

/// Isolated spikes per axis of the bias channel `samples` (at times `t` \[s\]): readings that jump away
/// from both neighbours by more than [`SPIKE_SIGMAS`] robust sigmas of the first differences, in
/// opposite directions (a glitch, not a step). The sigma is the first differences' median absolute
/// deviation times 1.4826 (their standard deviation where they are Gaussian), or where more than half
/// of them are equal (a record quantized coarser than its noise), their standard deviation; and the
/// jumps must exceed [`SPIKE_STEPS`] quantization steps (the smallest nonzero difference). For Gaussian noise
/// each of the two jumps exceeds 10 sigmas with probability 1.5e-23, so a clean record of any length is
/// not flagged. A spike is kept (the banks see it); the warning says how much it adds to R: its distance
/// e from its neighbours' mean enters the white-noise variance as about e^2 / n, against the white
/// noise's var(difference) / 2.
pub fn spikes(samples: &[mmae_core::bank::Sample], t: &[f64]) -> Vec<String> {
    let mut out = Vec::new();
    for (a, name) in mmae_core::model::AXIS_NAMES.iter().enumerate() {
        let z: Vec<Option<f64>> = samples.iter().map(|s| s.valid.then_some(s.z[a])).collect();
        let mut d: Vec<f64> = z.windows(2).filter_map(|w| Some(w[1]? - w[0]?)).collect();
        if d.len() < 3 {
            continue;
        }
        let n = d.len();
        let mean = d.iter().sum::<f64>() / n as f64;
        let sd = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let med = mmae_core::stats::median(&mut d);
        let mad = mmae_core::stats::median(&mut d.iter().map(|v| (v - med).abs()).collect::<Vec<_>>());
        let sigma = if mad > 0.0 { 1.4826 * mad } else { sd };
        if !(sigma > 0.0) {
            continue;
        }
        // and at least SPIKE_STEPS quantization steps (the smallest nonzero difference): where the step
        // is above the noise, a lone reading one or two steps off is the quantizer, not a glitch
        let step = d.iter().map(|v| v.abs()).filter(|v| *v > 0.0).fold(f64::INFINITY, f64::min);
        let lim = (SPIKE_SIGMAS * sigma).max(SPIKE_STEPS * step);
        let found: Vec<(usize, f64)> = (1..z.len().saturating_sub(1))
            .filter_map(|i| {
                let (p, c, q) = (z[i - 1]?, z[i]?, z[i + 1]?);
                let (d1, d2) = (c - p, q - c);
                (d1.abs() > lim && d2.abs() > lim && d1 * d2 < 0.0).then_some((i, c - 0.5 * (p + q)))
            })
            .collect();
        if let Some(&(first, e)) = found.first() {
            // the white noise's var(difference) / 2 from the differences within the limit (the MAD's
            // sigma is biased on quantized readings)
            let (sum, count) = d.iter().filter(|v| (*v - med).abs() <= lim).fold((0.0, 0usize), |(s, c), v| (s + v * v, c + 1));
            let var_d = sum / count as f64;
            let share = found.iter().map(|(_, e)| e * e).sum::<f64>() / z.iter().flatten().count() as f64 / (0.5 * var_d);
            out.push(format!(
                "axis {name}: {} isolated spike(s), readings more than {SPIKE_SIGMAS} robust sigmas ({lim:.3e} rad/s) away from both neighbours (the first at t = {:.3} s, {e:+.3e} rad/s from its neighbours' mean): together they add about {:.1} % to the white-noise variance R; if they are glitches, delete their rows (a gap of one reading is accepted)",
                found.len(),
                t[first],
                100.0 * share
            ));
        }
    }
    out
}

/// Prints each warning on stderr.
pub fn print(w: &[String]) {
    if !crate::run::prints_warnings() {
        return;
    }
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

    /// Spikes: none on 2e5 clean Gaussian readings, nor on the same quantized to a step 6x their noise
    /// (most differences 0, so the MAD is 0 and the standard deviation stands in, and lone readings one
    /// step off, 13 of those sigmas, are under three steps); two glitches of
    /// 0.2 rad/s on x (40 sigmas) are found with the first one's time, and their share of R agrees with
    /// 2 e^2 / n over R; a step (a jump that stays) and a missing neighbour are not spikes.
    #[test]
    fn spikes_are_found_and_clean_records_are_not_flagged() {
        use mmae_core::bank::Sample;
        use rand_distr::{Distribution, StandardNormal};
        let mut g = mmae_core::model::simulate::rng(5, 0);
        let n = 200_000;
        let sd = 5e-3;
        let mut s: Vec<Sample> = (0..n)
            .map(|_| Sample {
                z: std::array::from_fn(|_| {
                    let x: f64 = StandardNormal.sample(&mut g);
                    sd * x
                }),
                valid: true,
            })
            .collect();
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
        assert!(spikes(&s, &t).is_empty());
        let q: Vec<Sample> = s.iter().map(|v| Sample { z: v.z.map(|x| (x / 0.03).round() * 0.03), valid: true }).collect();
        assert!(spikes(&q, &t).is_empty(), "{:?}", spikes(&q, &t));
        s[1000].z[0] += 0.2;
        s[150_000].z[0] -= 0.2;
        // a step on y, a spike beside a missing reading on z
        for v in &mut s[5000..] {
            v.z[1] += 0.2;
        }
        s[7000].z[2] += 0.2;
        s[7001].valid = false;
        let w = spikes(&s, &t);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].starts_with("axis x: 2 isolated spike(s)") && w[0].contains("t = 10.000 s"), "{}", w[0]);
        let pct: f64 = w[0].split("about ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
        let want = 100.0 * 2.0 * 0.2f64.powi(2) / n as f64 / (sd * sd);
        assert!((pct / want - 1.0).abs() < 0.1, "{pct} % against {want} %");
    }

    /// Intervals jittered by +-4 ms on 10 ms are called irregular (a robust spread of about 30 %); a clean
    /// 10 ms clock and one with 0.1 % jitter are not.
    #[test]
    fn accepted_gaps_are_listed() {
        let mut t: Vec<f64> = (0..100).map(|k| k as f64 * 0.01).collect();
        assert!(gaps_accepted(&t).is_none());
        for x in t.iter_mut().skip(40) {
            *x += 0.05;
        }
        for x in t.iter_mut().skip(70) {
            *x += 0.02;
        }
        let w = gaps_accepted(&t).expect("two gaps");
        assert!(w.contains("2 gap(s)") && w.contains("0.090 s in all") && w.contains("0.0600 s after t = 0.390 s"), "{w}");
        assert!(w.contains("0.0300 s after t = 0.740 s"), "{w}");
    }

    #[test]
    fn irregular_sampling_is_said() {
        let mut g = mmae_core::model::simulate::rng(1, 5);
        let jitter = |a: f64, g: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
            (0..2000).map(|k| 0.01 * k as f64 + a * (rand::Rng::gen::<f64>(g) - 0.5) * 2.0).collect()
        };
        let w = irregular_sampling(&jitter(0.004, &mut g)).expect("jittered");
        let pct: f64 = w.split("vary by ").nth(1).and_then(|r| r.split(' ').next()).and_then(|v| v.parse().ok()).unwrap();
        assert!(w.contains("irregular") && (20.0..50.0).contains(&pct), "{w}");
        assert!(irregular_sampling(&jitter(0.0, &mut g)).is_none());
        assert!(irregular_sampling(&jitter(1e-6, &mut g)).is_none());
    }
}
