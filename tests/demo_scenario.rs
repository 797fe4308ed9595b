//! The demo scenario's claims: identification on a 7 x 7 grid and the attitude comparison.
mod support;
use mmae::pipeline::demo::run::{self as demo, Settings};
use mmae_core::bank::Backend;
use mmae_core::model::Scenario;

fn opts() -> Settings {
    Settings { backend: Backend::Cpu, grid_n: 7, progress: false, record_hypotheses: false }
}

/// The full 600 s default scenario: the true grid point wins, E\[R\] within 5% and E\[Q\] within 30% of the
/// truth, and the MMAE EKF beats the mis-set EKF while staying within 5% of the oracle.
#[test]
fn demo_identifies_the_truth_and_improves_attitude() {
    let s = Scenario::demo(1);
    let d = demo::run(&s, &opts()).unwrap();
    let m = d.id.moments;
    assert_eq!(m.map_index, d.truth_index, "MAP {} vs true {}", m.map_index, d.truth_index);
    assert!((m.r_mean / s.r[0] - 1.0).abs() < 0.05, "E[R] {}", m.r_mean);
    assert!((m.q_mean / s.q[0] - 1.0).abs() < 0.30, "E[Q] {}", m.q_mean);
    assert!(d.mmae.rms < d.fixed.rms, "mmae {} fixed {}", d.mmae.rms, d.fixed.rms);
    assert!(d.mmae.rms < 1.05 * d.oracle.rms, "mmae {} oracle {}", d.mmae.rms, d.oracle.rms);
}

/// With the truth halfway (in log) between grid points, E\[Q\] and E\[R\] fall between the two neighbours
/// (inclusive: with this much data the posterior is narrower than the 0.5-decade spacing and can collapse
/// onto the neighbour closest in Kullback-Leibler terms), and the MAP is one of the four surrounding points.
#[test]
fn off_grid_truth_lands_between_neighbours() {
    let s = Scenario { duration_s: 300.0, ..Scenario::demo(3) };
    let rec = mmae_core::model::simulate(&s);
    let samples = mmae::pipeline::identify::wref::bias_channel(&rec, mmae::pipeline::identify::wref::WRef::Truth).unwrap();
    // 7 points over 3 decades: spacing 0.5 decade; shift the centre by a quarter decade
    let h = 10f64.powf(0.25);
    let grid = mmae_core::bank::Grid::centred(7, s.q[0] * h, s.r[0] * h, 3.0).unwrap();
    let cfg = mmae_core::bank::BankConfig { p0: s.bias0_sigma.powi(2), floor: 0.0, block_len: 50, ..Default::default() };
    let mut bank = mmae_core::bank::Bank::new(grid.clone(), cfg, Backend::Cpu).unwrap();
    let m = bank.process(&samples, |_, _| {}).unwrap();
    let between = |axis: &[f64], v: f64, truth: f64| {
        let j = axis.iter().rposition(|&a| a < truth).unwrap();
        axis[j] * (1.0 - 1e-9) <= v && v <= axis[j + 1] * (1.0 + 1e-9)
    };
    let (iq, ir) = (m.map_index / 7, m.map_index % 7);
    let jq = grid.q_axis.iter().rposition(|&a| a < s.q[0]).unwrap();
    let jr = grid.r_axis.iter().rposition(|&a| a < s.r[0]).unwrap();
    assert!((iq == jq || iq == jq + 1) && (ir == jr || ir == jr + 1), "MAP ({iq}, {ir}) not next to the truth ({jq}.5, {jr}.5)");
    assert!(between(&grid.q_axis, m.q_mean, s.q[0]), "E[Q] {} axis {:?}", m.q_mean, grid.q_axis);
    assert!(between(&grid.r_axis, m.r_mean, s.r[0]), "E[R] {} axis {:?}", m.r_mean, grid.r_axis);
}

/// 50 Monte Carlo seeds (120 s each): the oracle EKF's time-averaged NEES lies inside the 95% chi-square
/// bounds, and the MMAE EKF beats the mis-set EKF and stays within 5% of the oracle.
///
/// Bounds: at one update time, the sum over N = 50 independent runs of NEES is chi2(6 N). Averaging over
/// the updates of a run as well cannot widen the spread (the variance of a mean of identically distributed,
/// correlated variables is at most their common variance), so chi2(6N)/N bounds are conservative for the
/// time average.
#[test]
fn monte_carlo_nees_and_rms() {
    let n_mc = 50;
    let (mut nees_sum, mut nees_cnt) = (0.0, 0usize);
    let (mut rms_m, mut rms_f, mut rms_o) = (0.0, 0.0, 0.0);
    for seed in 0..n_mc {
        let s = Scenario { duration_s: 120.0, ..Scenario::demo(1000 + seed) };
        let d = demo::run(&s, &opts()).unwrap();
        // skip the first 10 updates (linearisation transient of the initial error)
        let tail = &d.oracle.nees[10..];
        nees_sum += tail.iter().sum::<f64>() / tail.len() as f64;
        nees_cnt += 1;
        rms_m += d.mmae.rms;
        rms_f += d.fixed.rms;
        rms_o += d.oracle.rms;
    }
    let avg = nees_sum / nees_cnt as f64;
    let k = 6.0 * n_mc as f64;
    let (lo, hi) = (support::chi2_quantile(k, -1.959964) / n_mc as f64, support::chi2_quantile(k, 1.959964) / n_mc as f64);
    println!(
        "time-averaged oracle NEES {avg:.3}, 95% bounds [{lo:.3}, {hi:.3}]; mean RMS mmae {:.4e} fixed {:.4e} oracle {:.4e}",
        rms_m / 50.0,
        rms_f / 50.0,
        rms_o / 50.0
    );
    assert!(avg > lo && avg < hi, "NEES {avg} outside [{lo}, {hi}]");
    assert!(rms_m < rms_f);
    assert!(rms_m < 1.05 * rms_o);
}
