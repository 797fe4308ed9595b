//! The fast CPU engine against the f64 reference: same semantics, 1e-9 relative on the moments.
//! Both are f64; they differ only in the order of additions (per block instead of per sample in the
//! steady state), the 1-2 ulp ln/exp of bank::bias::fast, and P frozen once it moves by < 1e-14 relative, so the
//! log weights agree to ~1e-12 nats per 1e4 samples and the moments far inside 1e-9. Every instruction
//! set this CPU runs (`Isa::all_available`: AVX-512, AVX2, portable) is run, forced, against the reference,
//! so the copies the machine would not pick are checked too.
mod support;
use mmae_core::bank::bias::{fast::FastEngine, reference::ReferenceEngine};
use mmae_core::bank::isa::Isa;
use mmae_core::bank::{Bank, BankConfig, Grid, Moments};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Two attitude banks' worst relative differences: of the (Q, R) moments and the mean bias (relative to
/// the largest bias component), and of the posteriors (relative to the largest probability).
fn attitude_differences(a: &Moments, b: &Moments, pa: &[f64], pb: &[f64]) -> (f64, f64) {
    let mut worst = 0f64;
    for (x, y) in [(a.q_mean, b.q_mean), (a.r_mean, b.r_mean), (a.q2_mean, b.q2_mean), (a.r2_mean, b.r2_mean)] {
        worst = worst.max(rel(x, y));
    }
    let bmax = b.b_mean.iter().fold(0f64, |m, v| m.max(v.abs()));
    for k in 0..3 {
        worst = worst.max((a.b_mean[k] - b.b_mean[k]).abs() / bmax);
    }
    let pmax = pb.iter().copied().fold(0.0, f64::max);
    (worst, pa.iter().zip(pb).map(|(x, y)| (x - y).abs() / pmax).fold(0.0, f64::max))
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
        for isa in Isa::all_available() {
            let seed = 400 + c as u64;
            let s = support::bias_channel(seed, t, q, r, missing);
            let cfg = BankConfig { p0: 1e-2, floor, block_len, ..Default::default() };
            let mut fast = Bank::with_engine(grid.clone(), cfg, Box::new(FastEngine::new(&grid, &cfg).with_isa(isa).unwrap())).unwrap();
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
            println!("case {c} ({isa:?}, seed {seed}): worst moment difference {worst:.1e}, posterior {dp:.1e}, bias {db:.1e} rad/s",);
            assert!(worst < 1e-9, "case {c} {isa:?}: moments differ by {worst:e}");
            assert!(dp < 1e-9, "case {c} {isa:?}: posterior differs by {dp:e}");
            assert!(db < 1e-12, "case {c} {isa:?}: biases differ by {db:e}");
        }
    }
}

/// The fast attitude bank against the reference attitude bank (the pipeline's own EKF per hypothesis):
/// moments and posterior within 1e-9 relative, on hand-held-like motion (the polynomial path), on fast
/// rotation with a long sample interval (the trigonometric path: |w| dt up to 0.4), with a partial last tile,
/// both likelihoods, and a floor. Both are f64; they differ in rounding only (closed-form 3 x 3 inverse vs
/// Cholesky, P - K H P vs the Joseph form, series vs sin/cos).
#[test]
fn fast_attitude_matches_reference() {
    use mmae_core::bank::attitude::{fast::AttitudeFastEngine, reference::AttitudeReferenceEngine, InnovationLikelihood};
    use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
    let fast_spin = RateProfile::Constant { rate: [2.0, -1.5, 3.0] };
    let cases = [
        (RateProfile::hand_held(), 0.01, 5, 7, InnovationLikelihood::DEFAULT, 0.0, 250),
        (fast_spin, 0.1, 3, 5, InnovationLikelihood::Gaussian, 0.0, 37),
        (RateProfile::hand_held(), 0.0035, 9, 11, InnovationLikelihood::Gaussian, 1e-30, 1000),
    ];
    for (c, (profile, dt, nq, nr, lik, floor, block_len)) in cases.into_iter().enumerate() {
        let s = Scenario { dt, duration_s: 60.0, q: [1e-10; 3], r: [1e-5; 3], profile, ..Scenario::demo(500 + c as u64) };
        let rec = mmae_core::model::simulate(&s);
        let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, 7);
        let (samples, _, start) = mmae_core::bank::attitude::samples(&rec, &stars, 1e-3, 0.01, lik);
        let grid = Grid::log_spaced(nq, nr, (1e-14, 1e-6), (1e-7, 1e-2)).unwrap();
        let cfg = BankConfig { p0: 1e-4, floor, block_len, ..Default::default() };
        for isa in Isa::all_available() {
            let mut fast =
                Bank::with_engine(grid.clone(), cfg, Box::new(AttitudeFastEngine::new(&grid, &cfg, &start).with_isa(isa).unwrap()))
                    .unwrap();
            let mut refe = Bank::with_engine(grid.clone(), cfg, Box::new(AttitudeReferenceEngine::new(&grid, &cfg, &start))).unwrap();
            let (a, b) = (fast.process(&samples, |_, _| {}).unwrap(), refe.process(&samples, |_, _| {}).unwrap());
            let (worst, pworst) = attitude_differences(&a, &b, &fast.posterior().unwrap(), &refe.posterior().unwrap());
            println!(
                "attitude case {c} ({isa:?}): {} hypotheses x {} samples, MAP {} vs {}: moments {worst:.1e}, posterior {pworst:.1e}",
                grid.len(),
                samples.len(),
                a.map_index,
                b.map_index
            );
            assert_eq!(a.map_index, b.map_index, "case {c}");
            assert!(worst < 1e-9 && pworst < 1e-9, "case {c} {isa:?}: moments {worst:e}, posterior {pworst:e}");
        }
    }
}

/// The fast calibrated attitude banks (9 and 15 states) against the reference engine of the same filters:
/// moments, posterior, evidence and biases within 1e-9 relative, on hand-held motion with a known gyro
/// calibration M (the polynomial path), on fast rotation with a long sample interval (the trigonometric
/// path), with partial last tiles, both likelihoods, a constant and a walking calibration. Both are f64;
/// they differ in rounding only (closed-form 3 x 3 inverses vs LU and Cholesky, P - K H P vs the Joseph
/// form, series vs sin/cos).
#[test]
fn fast_calibrated_attitude_matches_reference() {
    use mmae_core::attitude::{Calibration, CalibrationModel};
    use mmae_core::bank::attitude::{
        fast_calibrated::CalibratedFastEngine, reference::AttitudeReferenceEngine, AttitudeStart, InnovationLikelihood,
    };
    use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
    let fast_spin = RateProfile::Constant { rate: [2.0, -1.5, 3.0] };
    let cases = [
        (RateProfile::hand_held(), 0.01, 3, 5, InnovationLikelihood::DEFAULT, CalibrationModel::Full, 0.0, 250),
        (fast_spin, 0.1, 3, 3, InnovationLikelihood::Gaussian, CalibrationModel::Scale, 1e-4, 37),
        (RateProfile::hand_held(), 0.0035, 5, 3, InnovationLikelihood::Gaussian, CalibrationModel::Scale, 0.0, 1000),
        (RateProfile::hand_held(), 0.0035, 2, 7, InnovationLikelihood::DEFAULT, CalibrationModel::Full, 1e-4, 400),
    ];
    for (c, (profile, dt, nq, nr, lik, model, walk, block_len)) in cases.into_iter().enumerate() {
        let s = Scenario {
            dt,
            duration_s: 40.0,
            q: [1e-10; 3],
            r: [1e-5; 3],
            profile,
            scale_factor: [5e-3, -4e-3, 6e-3],
            nonorthogonality: [2e-3, -3e-3, 1e-3],
            ..Scenario::demo(600 + c as u64)
        };
        let rec = mmae_core::model::simulate(&s);
        let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, 9);
        let (samples, _, start) = mmae_core::bank::attitude::samples(&rec, &stars, 1e-3, 0.01, lik);
        let cal = Calibration { model, sigma0: 0.01, walk };
        let start = AttitudeStart { calibration: Some(cal), ..start };
        let grid = Grid::log_spaced(nq, nr, (1e-14, 1e-6), (1e-7, 1e-2)).unwrap();
        let cfg = BankConfig { p0: 1e-4, floor: 0.0, block_len, ..Default::default() };
        for isa in Isa::all_available() {
            let fast: Box<dyn mmae_core::bank::Engine<_>> = match model {
                CalibrationModel::Scale => Box::new(CalibratedFastEngine::<9>::new(&grid, &cfg, &start, cal).with_isa(isa).unwrap()),
                CalibrationModel::Full => Box::new(CalibratedFastEngine::<15>::new(&grid, &cfg, &start, cal).with_isa(isa).unwrap()),
            };
            let mut fast = Bank::with_engine(grid.clone(), cfg, fast).unwrap();
            let mut refe =
                Bank::with_engine(grid.clone(), cfg, Box::new(AttitudeReferenceEngine::calibrated(&grid, &cfg, &start, cal))).unwrap();
            let (a, b) = (fast.process(&samples, |_, _| {}).unwrap(), refe.process(&samples, |_, _| {}).unwrap());
            let (worst, pworst) = attitude_differences(&a, &b, &fast.posterior().unwrap(), &refe.posterior().unwrap());
            let (za, zb) = (fast.ln_evidence().unwrap(), refe.ln_evidence().unwrap());
            println!(
                "calibrated case {c} ({model:?}, {isa:?}): {} hypotheses x {} samples, MAP {} vs {}: moments {worst:.1e}, posterior {pworst:.1e}, ln Z {za:.6} vs {zb:.6}",
                grid.len(),
                samples.len(),
                a.map_index,
                b.map_index
            );
            assert_eq!(a.map_index, b.map_index, "case {c}");
            assert!(worst < 1e-9 && pworst < 1e-9, "case {c} {isa:?}: moments {worst:e}, posterior {pworst:e}");
            assert!((za - zb).abs() < 1e-9 * zb.abs(), "case {c} {isa:?}: ln Z {za} vs {zb}");
        }
    }
}
