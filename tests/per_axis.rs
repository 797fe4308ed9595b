//! The per-axis bank (measurement dimension 1, `BankConfig::axes`) on every engine against an independent
//! computation: the exact posterior over the grid from each hypothesis' direct likelihood sum of that axis
//! alone (bank::likelihood::log_likelihood_axes, the steady-state shortcut of the prediction-error
//! decomposition), normalised. The axes differ here (R differs 4x between them), so a bank that still
//! counted three axes (ln S three times) would put its posterior at the wrong R.
mod support;
use mmae::pipeline::identify::bank::axis_samples;
use mmae_core::bank::bias::{fast::FastEngine, reference::ReferenceEngine};
use mmae_core::bank::likelihood::log_likelihood_axes;
use mmae_core::bank::{Bank, BankConfig, Engine, Grid, Sample};

fn samples() -> Vec<Sample> {
    // three axes with different R, the same Q
    let q = 1e-9;
    let rs = [5e-5, 1e-4, 2e-4];
    let per: Vec<Vec<Sample>> = rs.iter().enumerate().map(|(a, &r)| support::bias_channel(900 + a as u64, 20_000, q, r, 0)).collect();
    (0..20_000).map(|k| Sample::new([per[0][k].z[0], per[1][k].z[0], per[2][k].z[0]])).collect()
}

fn exact_posterior(s: &[Sample], grid: &Grid, p0: f64) -> Vec<f64> {
    let ll: Vec<f64> = (0..grid.len()).map(|i| log_likelihood_axes(s, &[0], grid.q[i], grid.r[i], p0)).collect();
    let m = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let z: f64 = ll.iter().map(|x| (x - m).exp()).sum();
    ll.iter().map(|x| (x - m).exp() / z).collect()
}

fn run(grid: &Grid, cfg: BankConfig, engine: Box<dyn Engine>, s: &[Sample]) -> Vec<f64> {
    let mut bank = Bank::with_engine(grid.clone(), cfg, engine).unwrap();
    bank.process(s, |_, _| {}).unwrap();
    bank.posterior().unwrap()
}

#[test]
fn per_axis_bank_equals_the_exact_posterior_on_every_engine() {
    let all = samples();
    let grid = Grid::log_spaced(9, 41, (2e-10, 5e-9), (3e-5, 3e-4)).unwrap();
    let cfg = BankConfig { p0: 1e-4, block_len: 200, axes: 1, ..Default::default() };
    for a in 0..3 {
        let s = axis_samples(&all, a);
        let exact = exact_posterior(&s, &grid, cfg.p0);
        let mut engines: Vec<(Box<dyn Engine>, f64)> =
            vec![(Box::new(ReferenceEngine::new(&grid, &cfg)), 1e-9), (Box::new(FastEngine::new(&grid, &cfg)), 1e-9)];
        // f32 GPU: the bias bank's tolerance on posterior probabilities (docs/backends.md, "Tolerances")
        if let Some(ctx) = support::gpu_or_skip("per-axis bank on the GPU") {
            let gpu = mmae_core::bank::gpu::GpuEngine::with_context(ctx, &grid, &cfg, Default::default()).unwrap();
            engines.push((Box::new(gpu), 2e-3));
        }
        for (e, tol) in engines {
            let name = e.name();
            let p = run(&grid, cfg, e, &s);
            let d = p.iter().zip(&exact).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            let r_exact: f64 = exact.iter().zip(&grid.r).map(|(p, r)| p * r).sum();
            let r_bank: f64 = p.iter().zip(&grid.r).map(|(p, r)| p * r).sum();
            println!("axis {a}, {name}: max |posterior difference| {d:.1e}; E[R] {r_bank:.5e} vs exact {r_exact:.5e}");
            assert!(d < tol, "axis {a}, {name}: posterior differs from the exact one by {d:e}");
        }
    }
}
