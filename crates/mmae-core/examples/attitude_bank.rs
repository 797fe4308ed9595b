//! An attitude bank fed with star readings: every hypothesis (Q, R) is a full attitude EKF (attitude error
//! and gyro bias), all fed the same gyro samples and star-tracker readings, weighted by the likelihood of
//! their star innovations. No true rate is needed: what a spacecraft has (the gyro, the star tracker) is
//! enough. Prints the posterior's most probable (Q, R) against the simulator's truth.
//!
//! Run: `cargo run --release -p mmae-core --example attitude_bank`
use mmae_core::bank::attitude::{samples, InnovationLikelihood};
use mmae_core::bank::{Backend, Bank, BankConfig, Grid};
use mmae_core::model::simulate::star_readings;
use mmae_core::model::{simulate, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // the demo's gyro with a 10 Hz star tracker (1 mrad), 3 minutes
    let mut scenario = Scenario { duration_s: 180.0, ..Scenario::demo(5) };
    scenario.star_tracker.rate_hz = 10.0;
    let rec = simulate(&scenario);
    let stars = star_readings(&rec, &scenario.star_tracker, scenario.seed);
    let (q_true, r_true) = (scenario.q[0], scenario.r[0]);

    // the bank's input: one sample per gyro sample from the first reading on, the readings placed on them
    let sigma_star = scenario.star_tracker.sigma_rad;
    let (smp, _, start) = samples(&rec, &stars, sigma_star, scenario.bias0_sigma, InnovationLikelihood::Gaussian);
    let grid = Grid::log_spaced(9, 17, (q_true * 1e-4, q_true * 1e4), (r_true / 10.0, r_true * 10.0))?;
    let cfg = BankConfig { p0: scenario.bias0_sigma.powi(2), block_len: 1000, ..Default::default() };
    let (engine, note) = Backend::Cpu.attitude_engine(&grid, &cfg, &start)?;
    if let Some(note) = note {
        println!("{note}");
    }
    let mut bank = Bank::with_engine(grid, cfg, engine)?;
    let m = bank.process(&smp, |done, m| {
        if done % 6000 == 0 {
            println!("after {done:6} samples: E[Q] {:.3e}, E[R] {:.3e}", m.q_mean, m.r_mean);
        }
    })?;
    let g = bank.grid();
    let (q_map, r_map) = (g.q[m.map_index], g.r[m.map_index]);
    println!("most probable: Q {q_map:.2e} (true {q_true:.1e}), R {r_map:.3e} (true {r_true:.1e}), p = {:.3}", m.map_p);
    println!("posterior mean: Q {:.2e}, R {:.3e}; ln evidence {:.1}", m.q_mean, m.r_mean, bank.ln_evidence().unwrap_or(f64::NAN));
    // R's grid steps by 10^(1/8) = 1.33x: the truth's point or a neighbour
    if !(r_map / r_true).ln().abs().lt(&(1.5 * 10f64.ln() / 8.0)) {
        return Err("the attitude bank's most probable R is not the truth's grid point or a neighbour".into());
    }
    Ok(())
}
