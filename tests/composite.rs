//! Composite noise models (issue 11): the GPU engine against the f64 engines, the identification's
//! posterior against the truth, and model selection by evidence on simulated records.
//!
//! GPU tolerance, and why it holds: the kernel runs the filter in f32 (relative rounding 6e-8 per
//! operation) with the readings centred and the sums centred (ln(S/rm), e^2/S - 1) and summed in two
//! levels (per block in registers, then into the column), then the host combines in f64. After n
//! readings a hypothesis' ln L is off by about sqrt(n) x 6e-8 x (the size of one centred term, ~1)
//! from the sums plus the f32 filter's suboptimal gain (second order, negligible): about 1e-5 nats at
//! n = 3e4 from the sums, but the covariance recursion's rounding is systematic per hypothesis (its
//! sequence repeats) and moves ln S by ~6e-8 relative every reading: n x 6e-8 ~ 2e-3 nats at 3e4.
//! Bound used: 0.02 nats per hypothesis, and the posterior means of every parameter within 1 % of
//! their posterior spread (what a user reads). Measured values are printed.
mod support;
use mmae::bank::composite::{run, NdGrid};
use mmae::bank::Backend;
use mmae::model::composite::{simulate_axis, Model};

#[test]
fn gpu_engine_matches_the_f64_engines() {
    let Some(ctx) = support::gpu_or_skip("composite gpu engine") else { return };
    let m = Model::parse("wn+rw+gm+gm").unwrap();
    let theta = [4e-5, 1e-12, 2e-8, 100.0, 1e-5, 0.05];
    let mut z = simulate_axis(&m, &theta, 0.01, 30_000, 3, 0);
    for k in (0..z.len()).filter(|k| k % 7919 == 11) {
        z[k] = f64::NAN;
    }
    // the readings with a turn-on bias, as a gyro gives them
    let z: Vec<f64> = z.iter().map(|v| v + 0.004).collect();
    let ranges = [(3.8e-5, 4.2e-5), (1e-13, 1e-11), (1e-8, 4e-8), (30.0, 300.0), (5e-6, 2e-5), (0.02, 0.1)];
    let g = NdGrid::log_spaced(&ranges, &[3, 3, 3, 3, 3, 3]).unwrap();
    let hyps = g.state_spaces(&m, 0.01);
    let cpu = run(Backend::Cpu, &m, &g, &z, 0.01, 1e-2, &|_| {}).unwrap().log_likelihood;
    // 729 hypotheses in chunks of 256: the split path
    let gpu = mmae::bank::gpu::composite::run(&ctx, &hyps, &z, 1e-2, Some(256), &|_| {}).unwrap();
    let worst = cpu.iter().zip(&gpu).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!("composite gpu vs cpu: max |d ln L| = {worst:.3e} nats over {} hypotheses", g.len());
    assert!(worst < 0.02, "max |d ln L| {worst}");
    // the posterior means per parameter
    let post = |ll: &[f64]| {
        let mx = ll.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = ll.iter().map(|v| (v - mx).exp()).collect();
        let t: f64 = w.iter().sum();
        (0..6)
            .map(|d| {
                let mean: f64 = (0..g.len()).map(|i| w[i] / t * g.point(i)[d]).sum();
                let var: f64 = (0..g.len()).map(|i| w[i] / t * (g.point(i)[d] - mean).powi(2)).sum();
                (mean, var.sqrt())
            })
            .collect::<Vec<_>>()
    };
    for (d, ((a, sa), (b, _))) in post(&cpu).into_iter().zip(post(&gpu)).enumerate() {
        eprintln!("  parameter {d}: cpu {a:.6e} gpu {b:.6e} ({:.2e} spreads)", (a - b).abs() / sa);
        assert!((a - b).abs() <= 0.01 * sa + 1e-12 * a.abs(), "parameter {d}: {a} vs {b} (spread {sa})");
    }
}
