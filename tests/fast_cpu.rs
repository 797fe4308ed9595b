//! The fast CPU engine against the f64 reference: same semantics, 1e-9 relative on the moments.
//! Both are f64; they differ only in the order of additions (per block instead of per sample in the
//! steady state), the 1-2 ulp ln/exp of bank::fast, and P frozen once it moves by < 1e-14 relative, so the
//! log weights agree to ~1e-12 nats per 1e4 samples and the moments far inside 1e-9.
mod support;
use mmae::bank::{fast::FastEngine, reference::ReferenceEngine, Bank, BankConfig, Grid, Moments};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn fast_matches_reference() {
    // (grid, samples, block, floor, missing every, true Q, R)
    let cases = [
        (Grid::log_spaced(7, 7, (3e-9, 3e-8), (9e-5, 1.1e-4)).unwrap(), 5000, 1, 0.0, 0, 1e-8, 1e-4),
        (Grid::log_spaced(40, 30, (1e-10, 1e-6), (1e-5, 1e-3)).unwrap(), 20_000, 100, 0.0, 97, 1e-8, 1e-4),
        (Grid::log_spaced(33, 17, (1e-8, 1e-4), (1e-5, 1e-3)).unwrap(), 20_000, 7, 1e-30, 0, 1e-6, 1e-4),
        (Grid::log_spaced(64, 64, (1e-14, 1e-9), (1e-6, 1e-4)).unwrap(), 30_000, 250, 0.0, 0, 7.7e-12, 4.5e-5),
    ];
    for (c, (grid, t, block_len, floor, missing, q, r)) in cases.into_iter().enumerate() {
        let seed = 400 + c as u64;
        let s = support::bias_channel(seed, t, q, r, missing);
        let cfg = BankConfig { p0: 1e-2, floor, block_len };
        let mut fast = Bank::with_engine(grid.clone(), cfg, Box::new(FastEngine::new(&grid, &cfg))).unwrap();
        let mut refe = Bank::with_engine(grid.clone(), cfg, Box::new(ReferenceEngine::new(&grid, &cfg))).unwrap();
        let mut worst = 0f64;
        let check = |a: &Moments, b: &Moments, worst: &mut f64| {
            for (x, y) in [(a.q_mean, b.q_mean), (a.r_mean, b.r_mean), (a.q2_mean, b.q2_mean), (a.r2_mean, b.r2_mean)] {
                *worst = worst.max(rel(x, y));
            }
            assert_eq!(a.map_index, b.map_index);
        };
        // compare after every processed chunk, not only at the end
        for part in s.chunks(block_len * 20) {
            let a = fast.process(part, |_, _| {}).unwrap();
            let b = refe.process(part, |_, _| {}).unwrap();
            check(&a, &b, &mut worst);
        }
        let (pa, pb) = (fast.posterior().unwrap(), refe.posterior().unwrap());
        let dp = pa.iter().zip(&pb).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let (ba, bb) = (fast.biases().unwrap(), refe.biases().unwrap());
        let db = ba.iter().zip(&bb).flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs())).fold(0.0, f64::max);
        println!(
            "case {c} ({}, seed {seed}): worst moment difference {worst:.1e}, posterior {dp:.1e}, bias {db:.1e} rad/s",
            fast.engine_name()
        );
        assert!(worst < 1e-9, "case {c}: moments differ by {worst:e}");
        assert!(dp < 1e-9, "case {c}: posterior differs by {dp:e}");
        assert!(db < 1e-12, "case {c}: biases differ by {db:e}");
    }
}
