//! The paper's two-stage scheme, one sample at a time, as a flight loop would run it: a bias bank of
//! 32 x 64 hypothesis filters steps on each gyro sample's bias channel (z = w~ - w_ref [rad/s]; here the
//! simulator's true rate is w_ref) and hands its posterior-weighted (Q, R) (Eq. 5) to an attitude EKF that
//! propagates with the gyro and takes 1 Hz star readings. Beside it the same EKF with noise set 100x too
//! high, as a datasheet-tuned filter might be. Prints the bank's estimate as it converges and both
//! filters' RMS attitude error.
//!
//! Run: `cargo run --release -p mmae-core --example stream_bias_bank`
use mmae_core::attitude::steps::steps;
use mmae_core::attitude::{quat, AttitudeEkf, GyroNoise};
use mmae_core::bank::{Backend, Bank, BankConfig, Grid, Sample};
use mmae_core::model::simulate::star_readings;
use mmae_core::model::{simulate, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // the demo's 100 Hz gyro (R = 1e-4 (rad/s)^2, Q = 1e-8 (rad/s)^2 per step) slewing for 5 minutes
    let scenario = Scenario { duration_s: 300.0, ..Scenario::demo(3) };
    let rec = simulate(&scenario);
    let stars = star_readings(&rec, &scenario.star_tracker, scenario.seed);
    let (w_true, truth) = (rec.truth_rate.as_ref().ok_or("no true rate")?, rec.truth_q.as_ref().ok_or("no truth")?);
    let (q_true, r_true) = (scenario.q[0], scenario.r[0]);

    // around a datasheet's values, here the truth's, in steps finer than the answer must be: Q over two
    // decades either side, R over a factor of three (steps of 3.5 %). A coarse grid (the paper's 7 x 7)
    // can only return one of its points; `mmae identify` chooses the grid from an ML fit instead.
    let grid = Grid::log_spaced(32, 64, (q_true * 1e-2, q_true * 1e2), (r_true / 3.0, r_true * 3.0))?;
    let mut bank = Bank::new(grid, BankConfig::default(), Backend::Cpu)?;
    let sigma_star = scenario.star_tracker.sigma_rad;
    let start = |s: &mmae_core::model::simulate::StarReading| AttitudeEkf::new(s.q, [0.0; 3], sigma_star, scenario.bias0_sigma, sigma_star);
    let first = stars.first().ok_or("no star reading")?;
    let (mut adaptive, mut mis_set) = (start(first), start(first));
    let wrong = GyroNoise { q: q_true * 100.0, r: r_true * 100.0 };
    let (mut sum2_adaptive, mut sum2_mis_set, mut n) = (0.0, 0.0, 0usize);
    let mut last_k = usize::MAX;

    println!("{:>8} {:>12} {:>12} {:>10}", "t [s]", "E[Q]", "E[R]", "MAP p");
    for st in steps(&rec.t, &stars) {
        let k = st.k;
        if k != last_k {
            // one bank step per gyro sample: its weighted (Q, R) is what the EKF propagates with
            last_k = k;
            let z = std::array::from_fn(|a| rec.gyro[k][a] - w_true[k][a]);
            let m = bank.process(&[Sample::new(z)], |_, _| {})?;
            if k % 6000 == 0 {
                println!("{:8.1} {:12.3e} {:12.3e} {:10.3}", rec.t[k], m.q_mean, m.r_mean, m.map_p);
            }
        }
        if let Some(q) = &st.star {
            adaptive.update(q)?;
            mis_set.update(q)?;
        }
        if let (true, Some(qt)) = (st.starts_sample, truth[k]) {
            sum2_adaptive += quat::error_angle(&adaptive.q, &qt).powi(2);
            sum2_mis_set += quat::error_angle(&mis_set.q, &qt).powi(2);
            n += 1;
        }
        if st.dt > 0.0 {
            let m = bank.moments();
            adaptive.propagate(&rec.gyro[k], st.dt, GyroNoise { q: m.q_mean, r: m.r_mean });
            mis_set.propagate(&rec.gyro[k], st.dt, wrong);
        }
    }
    let m = bank.moments();
    println!(
        "identified Q {:.3e} +- {:.1e} (true {q_true:.1e}), R {:.4e} +- {:.1e} (true {r_true:.1e})",
        m.q_mean,
        m.q_std(),
        m.r_mean,
        m.r_std()
    );
    let (rms_a, rms_m) = ((sum2_adaptive / n as f64).sqrt(), (sum2_mis_set / n as f64).sqrt());
    println!("RMS attitude error: {rms_a:.3e} rad with the bank's (Q, R), {rms_m:.3e} rad with 100x the noise");
    if !(m.r_mean / r_true - 1.0).abs().lt(&0.05) || rms_a >= rms_m {
        return Err("the bank did not find R within 5 %, or its EKF did not beat the mis-set one".into());
    }
    Ok(())
}
