//! The GPU engine against its f32 CPU mirror and the f64 reference, on whatever adapter wgpu finds
//! (Debian's mesa-vulkan-drivers gives llvmpipe). Without an adapter these tests print why and skip,
//! unless MMAE_REQUIRE_GPU=1 (set by .ci/run), which makes a missing adapter a failure.
//!
//! Tolerances, and why they hold:
//! - GPU vs the f32 mirror, 1e-5 relative on the moments: the two run the same f32 operations in the same
//!   order (same loop-carried sums, same 256-wide trees, the same arithmetic `ln_acc` instead of the
//!   driver's log), so they differ only where the shader compiler fuses a multiply-add (Vulkan allows it,
//!   WGSL cannot forbid it). Each fusion changes a result by at most an ulp; the per-sample terms are
//!   centred on the last block's E\[R\] and the log weights are shifted by exactly representable amounts, so
//!   near the posterior's peak the values are O(1-10) and those ulps are ~1e-7 nats; a moment is a weighted
//!   average over many hypotheses, so its relative change is ~1e-6 (measured: 4e-7 to 6e-6 below).
//!   Single weights differ more (up to ~1e-4 relative), hence 1e-3 x the MAP weight for the posterior.
//! - GPU vs the f64 reference, 1e-3 relative on E\[Q\] and E\[R\] and the same MAP hypothesis over 1e5
//!   samples: the f32 filter and log weights carry relative rounding of ~6e-8 per operation, partly
//!   systematic per hypothesis (its covariance sequence repeats), so after 1e5 samples a log weight is off
//!   by up to ~1e-2 nats; that moves a posterior mean by ~1e-2 x its relative spread (a few percent for Q
//!   here), i.e. ~1e-4 (measured 2e-4 to 3e-4 for E\[Q\], 3e-6 for E\[R\]).
mod support;
use mmae_core::bank::bias::fast::FastEngine;
use mmae_core::bank::bias::reference::ReferenceEngine;
use mmae_core::bank::gpu::{mirror::MirrorEngine, GpuContext, GpuEngine, GpuOptions};
use mmae_core::bank::{Bank, BankConfig, Engine, Grid, Moments, Sample};

fn run(grid: &Grid, cfg: BankConfig, engine: Box<dyn Engine>, s: &[Sample]) -> (Moments, Bank) {
    let mut bank = Bank::with_engine(grid.clone(), cfg, engine).unwrap();
    let m = bank.process(s, |_, _| {}).unwrap();
    (m, bank)
}

fn gpu(ctx: GpuContext, grid: &Grid, cfg: &BankConfig, max_chunk: Option<usize>) -> Box<GpuEngine> {
    Box::new(GpuEngine::with_context(ctx, grid, cfg, GpuOptions { max_chunk, ..Default::default() }).unwrap())
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Asserts moments agree to `tol` relative (the bias relative to the largest bias component).
fn assert_moments(what: &str, a: &Moments, b: &Moments, tol: f64) {
    let bscale = b.b_mean.iter().fold(0f64, |m, x| m.max(x.abs()));
    let errs = [
        ("E[Q]", rel(a.q_mean, b.q_mean)),
        ("E[R]", rel(a.r_mean, b.r_mean)),
        ("E[Q^2]", rel(a.q2_mean, b.q2_mean)),
        ("E[R^2]", rel(a.r2_mean, b.r2_mean)),
        ("E[b]", (0..3).map(|k| (a.b_mean[k] - b.b_mean[k]).abs() / bscale).fold(0.0, f64::max)),
    ];
    println!("{what}: relative differences {:?}", errs.map(|(n, e)| format!("{n} {e:.1e}")));
    for (n, e) in errs {
        assert!(e < tol, "{what}: {n} differs by {e:e} (tolerance {tol:e})\n  a {a:?}\n  b {b:?}");
    }
}

#[test]
fn gpu_matches_f32_mirror() {
    // (grid, samples, block, floor, chunk size, missing every)
    let cases = [
        (Grid::log_spaced(7, 7, (3e-9, 3e-8), (9e-5, 1.1e-4)).unwrap(), 20_000, 1, 0.0, None, 0),
        (Grid::log_spaced(64, 64, (1e-10, 1e-6), (1e-5, 1e-3)).unwrap(), 20_000, 100, 0.0, Some(1500), 97),
        (Grid::log_spaced(64, 64, (1e-10, 1e-6), (1e-5, 1e-3)).unwrap(), 20_000, 250, 1e-30, None, 0),
    ];
    for (c, (grid, t, block_len, floor, chunk, missing)) in cases.into_iter().enumerate() {
        let Some(ctx) = support::gpu_or_skip("gpu_matches_f32_mirror") else { return };
        let seed = 100 + c as u64;
        println!("case {c}: {} hypotheses, {t} samples, block {block_len}, floor {floor:e}, chunk {chunk:?}, seed {seed}", grid.len());
        let s = support::bias_channel(seed, t, 1e-8, 1e-4, missing);
        let cfg = BankConfig { p0: 1e-2, floor, block_len, ..Default::default() };
        let (g, mut gb) = run(&grid, cfg, gpu(ctx, &grid, &cfg, chunk), &s);
        let (m, mut mb) = run(&grid, cfg, Box::new(MirrorEngine::new(&grid, &cfg, chunk.unwrap_or(usize::MAX))), &s);
        println!("  engine {}", gb.engine_name());
        assert_moments(&format!("case {c} gpu vs mirror"), &g, &m, 1e-5);
        assert_eq!(g.map_index, m.map_index);
        println!("  MAP p {:.4}", g.map_p);
        assert!(rel(g.map_p, m.map_p) < 1e-3, "MAP p {} vs {}", g.map_p, m.map_p);
        let (pg, pm) = (gb.posterior().unwrap(), mb.posterior().unwrap());
        let sum: f64 = pg.iter().sum();
        assert!((sum - 1.0).abs() < 1e-5, "posterior sums to {sum}");
        let dp = pg.iter().zip(&pm).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(dp < 1e-3 * g.map_p, "posterior differs by {dp:e}");
        let (bg, bm) = (gb.biases().unwrap(), mb.biases().unwrap());
        let db = bg.iter().zip(&bm).flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs())).fold(0.0, f64::max);
        assert!(db < 1e-6, "biases differ by {db:e} rad/s");
        if floor > 0.0 {
            let pmin = pg.iter().copied().fold(1.0, f64::min);
            assert!(pmin >= 0.99 * floor, "floor not applied: min p {pmin:e}");
        }
    }
}

/// Banks of 49, 4096 and 65536 hypotheses over 1e5 samples: the GPU (f32) against the f64 reference.
#[test]
fn gpu_matches_f64_reference() {
    for (c, n) in [7usize, 64, 256].into_iter().enumerate() {
        let Some(ctx) = support::gpu_or_skip("gpu_matches_f64_reference") else { return };
        let seed = 200 + c as u64;
        let (q, r) = (1e-8, 1e-4);
        let grid = Grid::log_spaced(n, n, (1e-10, 1e-6), (3e-5, 3e-4)).unwrap();
        let s = support::bias_channel(seed, 100_000, q, r, 0);
        let cfg = BankConfig { p0: 1e-2, floor: 0.0, block_len: 100, ..Default::default() };
        let t0 = std::time::Instant::now();
        let (g, _) = run(&grid, cfg, gpu(ctx, &grid, &cfg, None), &s);
        let t1 = std::time::Instant::now();
        let (f, _) = run(&grid, cfg, Box::new(ReferenceEngine::new(&grid, &cfg)), &s);
        println!(
            "{} hypotheses x 1e5 samples, seed {seed}: gpu {:.1} s, f64 {:.1} s; E[Q] {:e} vs {:e}, E[R] {:e} vs {:e}, MAP {} vs {} (p {:.3} vs {:.3})",
            grid.len(),
            (t1 - t0).as_secs_f64(),
            t1.elapsed().as_secs_f64(),
            g.q_mean,
            f.q_mean,
            g.r_mean,
            f.r_mean,
            g.map_index,
            f.map_index,
            g.map_p,
            f.map_p
        );
        assert!(rel(g.q_mean, f.q_mean) < 1e-3, "E[Q]");
        assert!(rel(g.r_mean, f.r_mean) < 1e-3, "E[R]");
        assert_eq!(g.map_index, f.map_index, "MAP hypothesis");
    }
}

/// A 1000 x 1000 bank (1e6 hypotheses) over 2000 samples on the adapter, against the CPU path (the fast
/// f64 engine, itself held to the reference within 1e-9 by tests/fast_cpu.rs). The adapter's binding limit
/// is lowered to 300,000 hypotheses' columns, so the engine splits the bank into 4 chunks by itself, as it
/// would at a real adapter's limit. Tolerance: f32 rounding adds ~1e-2 nats per hypothesis over 1e5
/// samples (docs/backends.md), so ~2e-4 over 2000, which moves a posterior mean by ~2e-4 of its relative
/// spread (0.4 for Q here): 1e-4 relative on E\[Q\] and E\[R\], 1e-3 on the spread.
#[test]
fn million_hypotheses() {
    let Some(mut ctx) = support::gpu_or_skip("million_hypotheses") else { return };
    ctx.limits.max_storage_buffer_binding_size = ctx.limits.max_storage_buffer_binding_size.min(300_000 * 7 * 4);
    let seed = 300;
    let grid = Grid::log_spaced(1000, 1000, (1e-10, 1e-6), (3e-5, 3e-4)).unwrap();
    let s = support::bias_channel(seed, 2_000, 1e-8, 1e-4, 0);
    let cfg = BankConfig { p0: 1e-2, floor: 0.0, block_len: 1000, ..Default::default() };
    let t0 = std::time::Instant::now();
    let (g, gb) = run(&grid, cfg, gpu(ctx, &grid, &cfg, None), &s);
    let t1 = std::time::Instant::now();
    let (f, fb) = run(&grid, cfg, Box::new(FastEngine::new(&grid, &cfg)), &s);
    println!(
        "1e6 hypotheses x 2000 samples, seed {seed}: {} {:.1} s, {} {:.1} s; E[Q] {:e} vs {:e}, E[R] {:e} vs {:e}, std Q {:e} vs {:e}",
        gb.engine_name(),
        (t1 - t0).as_secs_f64(),
        fb.engine_name(),
        t1.elapsed().as_secs_f64(),
        g.q_mean,
        f.q_mean,
        g.r_mean,
        f.r_mean,
        g.q_std(),
        f.q_std()
    );
    assert!(gb.engine_name().contains("4 chunks"), "{}", gb.engine_name());
    assert!(rel(g.q_mean, f.q_mean) < 1e-4, "E[Q]");
    assert!(rel(g.r_mean, f.r_mean) < 1e-4, "E[R]");
    assert!(rel(g.q_std(), f.q_std()) < 1e-3, "std Q");
}

/// A simulated attitude record for the attitude-kind GPU tests: hand-held motion at 100 Hz, stars at 5 Hz.
fn attitude_record(seed: u64, seconds: f64) -> (Vec<mmae_core::bank::attitude::AttitudeSample>, mmae_core::bank::attitude::AttitudeStart) {
    use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
    let s = Scenario { duration_s: seconds, q: [1e-10; 3], r: [1e-5; 3], profile: RateProfile::hand_held(), ..Scenario::demo(seed) };
    let rec = mmae_core::model::simulate(&s);
    let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, seed);
    let (smp, _, start) =
        mmae_core::bank::attitude::samples(&rec, &stars, 1e-3, 0.01, mmae_core::bank::attitude::InnovationLikelihood::DEFAULT);
    (smp, start)
}

/// The attitude kind on the GPU (f32) against the f64 reference attitude bank: a 13 x 25 grid (the
/// default's ranges) over 60 s (6000 samples, 300 star updates), both likelihoods: the same MAP and the
/// moments within 2e-3 relative (measured 5e-4 to 8.5e-4 on E\[R\] and E[R^2], 1e-7 on E\[Q\]; the reasons in
/// attitude_gpu_matches_f32_mirror).
#[test]
fn attitude_gpu_matches_f64_reference() {
    use mmae_core::bank::attitude::{reference::AttitudeReferenceEngine, InnovationLikelihood};
    use mmae_core::bank::gpu::AttitudeGpuEngine;
    for (c, lik) in [InnovationLikelihood::DEFAULT, InnovationLikelihood::Gaussian].into_iter().enumerate() {
        let Some(ctx) = support::gpu_or_skip("attitude_gpu_matches_f64_reference") else { return };
        let (smp, mut start) = attitude_record(300 + c as u64, 60.0);
        start.likelihood = lik;
        let grid = Grid::log_spaced(13, 25, (1e-18, 1e-6), (1e-7, 1e-1)).unwrap();
        let cfg = BankConfig { p0: 1e-4, floor: 0.0, block_len: 1000, ..Default::default() };
        let g = AttitudeGpuEngine::with_context(ctx, &grid, &cfg, &start, GpuOptions::default()).unwrap();
        let mut gb = Bank::with_engine(grid.clone(), cfg, Box::new(g)).unwrap();
        let mut fb = Bank::with_engine(grid.clone(), cfg, Box::new(AttitudeReferenceEngine::new(&grid, &cfg, &start))).unwrap();
        let (gm, fm) = (gb.process(&smp, |_, _| {}).unwrap(), fb.process(&smp, |_, _| {}).unwrap());
        println!(
            "attitude {lik:?}: MAP {} vs {} (p {:.4} vs {:.4}); E[R] {:e} vs {:e}",
            gm.map_index, fm.map_index, gm.map_p, fm.map_p, gm.r_mean, fm.r_mean
        );
        assert_eq!(gm.map_index, fm.map_index);
        assert_moments(&format!("attitude gpu vs f64 ({lik:?})"), &gm, &fm, 2e-3);
        // the evidence (what the star-sigma search compares): within 0.05 nats
        let (gz, fz) = (gb.ln_evidence().unwrap(), fb.ln_evidence().unwrap());
        println!("attitude {lik:?}: ln Z gpu {gz:.4} f64 {fz:.4}");
        assert!((gz - fz).abs() < 0.05, "ln Z {gz} vs {fz}");
    }
}

/// The calibrated attitude filters on the GPU (shaders/attitude/calibrated.wgsl, f32) against the fast f64
/// engine of the same filters (itself checked against the reference in tests/fast_cpu.rs): hand-held motion
/// with a known gyro calibration M (scale factors 0.4-0.6 %, non-orthogonality 0.1-0.3 %), 60 s at 100 Hz,
/// stars at 5 Hz; both models, a constant and a walking calibration, both likelihoods, one chunk and chunks
/// of 256 with blocks of 97. The same MAP and the moments within 2e-3 relative, the evidence within 0.05 nats:
/// the 6-state kind's tolerances (attitude_gpu_matches_f64_reference), whose reasons hold here unchanged:
/// the innovation is still the 1e-3 rad difference of two f32 unit quaternions, and the calibration's states
/// add products of O(1e-2) parameters with the rate, whose f32 rounding is below the attitude's.
#[test]
fn calibrated_attitude_gpu_matches_f64_fast_engine() {
    use mmae_core::attitude::{Calibration, CalibrationModel};
    use mmae_core::bank::attitude::{fast_calibrated, AttitudeStart, InnovationLikelihood};
    use mmae_core::bank::gpu::AttitudeGpuEngine;
    use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
    let cases = [
        (CalibrationModel::Full, 0.0, InnovationLikelihood::DEFAULT, None, 1000),
        (CalibrationModel::Scale, 1e-4, InnovationLikelihood::Gaussian, Some(256), 97),
        (CalibrationModel::Full, 1e-4, InnovationLikelihood::Gaussian, Some(256), 1000),
    ];
    for (c, (model, walk, lik, chunk, block_len)) in cases.into_iter().enumerate() {
        let Some(ctx) = support::gpu_or_skip("calibrated_attitude_gpu_matches_f64_fast_engine") else { return };
        let s = Scenario {
            duration_s: 60.0,
            q: [1e-10; 3],
            r: [1e-5; 3],
            profile: RateProfile::hand_held(),
            scale_factor: [5e-3, -4e-3, 6e-3],
            nonorthogonality: [2e-3, -3e-3, 1e-3],
            ..Scenario::demo(320 + c as u64)
        };
        let rec = mmae_core::model::simulate(&s);
        let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, 320 + c as u64);
        let (smp, _, start) = mmae_core::bank::attitude::samples(&rec, &stars, 1e-3, 0.01, lik);
        let cal = Calibration { model, sigma0: 0.01, walk };
        let start = AttitudeStart { calibration: Some(cal), ..start };
        // 300 hypotheses: with chunks of 256 the second chunk is partial
        let grid = Grid::log_spaced(12, 25, (1e-18, 1e-6), (1e-7, 1e-1)).unwrap();
        let cfg = BankConfig { p0: 1e-4, floor: 0.0, block_len, ..Default::default() };
        let g = AttitudeGpuEngine::with_context(ctx, &grid, &cfg, &start, GpuOptions { max_chunk: chunk, ..Default::default() }).unwrap();
        let mut gb = Bank::with_engine(grid.clone(), cfg, Box::new(g)).unwrap();
        let mut fb = Bank::with_engine(grid.clone(), cfg, fast_calibrated::engine(&grid, &cfg, &start, cal)).unwrap();
        let (gm, fm) = (gb.process(&smp, |_, _| {}).unwrap(), fb.process(&smp, |_, _| {}).unwrap());
        println!(
            "calibrated case {c} ({model:?}, walk {walk}, {lik:?}, chunk {chunk:?}): MAP {} vs {} (p {:.4} vs {:.4}); E[R] {:e} vs {:e}",
            gm.map_index, fm.map_index, gm.map_p, fm.map_p, gm.r_mean, fm.r_mean
        );
        assert_eq!(gm.map_index, fm.map_index, "case {c}");
        assert_moments(&format!("calibrated case {c} gpu vs f64"), &gm, &fm, 2e-3);
        let (gz, fz) = (gb.ln_evidence().unwrap(), fb.ln_evidence().unwrap());
        println!("calibrated case {c}: ln Z gpu {gz:.4} f64 {fz:.4}");
        assert!((gz - fz).abs() < 0.05, "case {c}: ln Z {gz} vs {fz}");
        // the biases each filter ends with: within 1e-3 of their spread's scale (the bias of 1e-2 rad/s)
        let (gbias, fbias) = (gb.biases().unwrap(), fb.biases().unwrap());
        let worst = gbias.iter().zip(&fbias).flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs())).fold(0.0, f64::max);
        println!("calibrated case {c}: biases differ by at most {worst:.2e} rad/s");
        assert!(worst < 1e-5, "case {c}: biases differ by {worst}");
    }
}

/// The attitude kind on the GPU against its f32 CPU mirror (the same operations in the same order):
/// the same MAP and moments within 2e-3 relative. Far looser than the bias kind's 1e-5, and measured no
/// tighter than the GPU against the f64 reference (5e-4 on E\[Q\], 1.2e-4 on E\[R\]), because the attitude
/// step is sensitive to rounding where the bias step is not: the innovation is the 1e-3 rad difference of
/// two unit quaternions, so an ulp of a quaternion component (6e-8) is 6e-5 of it; the compiler's fused
/// multiply-adds (Vulkan allows them) and the driver's atan2/sin/cos (a few ulp) change those ulps, which
/// moves each update's log-density by ~1e-3 nats and, over 150 updates, the weights of a posterior that is
/// flat in Q by ~1 %. The mirror replays the kernel line by line for debugging; the bound that matters is
/// the f64 one below. Cases: Student-t, one chunk, blocks of 1000; Gaussian, chunks of 256, blocks of 97.
#[test]
fn attitude_gpu_matches_f32_mirror() {
    use mmae_core::bank::attitude::InnovationLikelihood;
    use mmae_core::bank::gpu::AttitudeGpuEngine;
    let cases = [(InnovationLikelihood::DEFAULT, None, 1000), (InnovationLikelihood::Gaussian, Some(256), 97)];
    for (c, (lik, chunk, block_len)) in cases.into_iter().enumerate() {
        let Some(ctx) = support::gpu_or_skip("attitude_gpu_matches_f32_mirror") else { return };
        let (smp, mut start) = attitude_record(310 + c as u64, 30.0);
        start.likelihood = lik;
        let grid = Grid::log_spaced(13, 25, (1e-18, 1e-6), (1e-7, 1e-1)).unwrap();
        let cfg = BankConfig { p0: 1e-4, floor: 0.0, block_len, ..Default::default() };
        let g = AttitudeGpuEngine::with_context(ctx, &grid, &cfg, &start, GpuOptions { max_chunk: chunk, ..Default::default() }).unwrap();
        let m = MirrorEngine::attitude(&grid, &cfg, &start, chunk.unwrap_or(usize::MAX));
        let mut gb = Bank::with_engine(grid.clone(), cfg, Box::new(g)).unwrap();
        let mut mb: Bank<mmae_core::bank::attitude::AttitudeSample> = Bank::with_engine(grid.clone(), cfg, Box::new(m)).unwrap();
        let (gm, mm) = (gb.process(&smp, |_, _| {}).unwrap(), mb.process(&smp, |_, _| {}).unwrap());
        println!("attitude case {c} ({lik:?}, chunk {chunk:?}, block {block_len}): MAP {} vs {}", gm.map_index, mm.map_index);
        assert_eq!(gm.map_index, mm.map_index);
        assert_moments(&format!("attitude case {c} gpu vs mirror"), &gm, &mm, 2e-3);
    }
}

/// The attitude bank's search over (offset, star sigma, Q, R) on the GPU engine against the fast CPU
/// engine: 30 s of hand-held motion with the gyro 4 ms behind the star readings, round 0 and one
/// refinement. The starting grid is the same, so the MAP after round 0 agrees; every searched marginal's
/// mean agrees within a tenth of its posterior sd (the attitude kind's f32 tolerance is 2e-3 relative on
/// the moments, far inside that), and the offset within 0.5 ms of the truth on both.
#[test]
fn attitude_search_on_the_gpu_matches_the_cpu() {
    use mmae::pipeline::attitude::search::{search, Limits, OffsetStart, Scale, Start};
    use mmae_core::bank::attitude::InnovationLikelihood;
    use mmae_core::bank::Backend;
    use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
    let Some(_ctx) = support::gpu_or_skip("attitude_search_on_the_gpu_matches_the_cpu") else { return };
    let s = Scenario {
        duration_s: 30.0,
        gyro_offset_s: 0.004,
        q: [1e-10; 3],
        r: [1e-5; 3],
        profile: RateProfile::hand_held(),
        ..Scenario::demo(5)
    };
    let rec = mmae_core::model::simulate(&s);
    let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, 5);
    let blind = mmae_core::model::Recording { truth_q: None, truth_rate: None, truth_bias: None, ..rec.clone() };
    let est = mmae::pipeline::attitude::offset::from_stars(&blind, &stars).unwrap();
    let run = |backend: Backend, rounds: usize| {
        let start = Start {
            offset: OffsetStart::Refine(est),
            sigmas: vec![7.07e-4, 1e-3, 1.41e-3],
            sigma_searched: true,
            grid_q: mmae_core::bank::grid::log_space(1e-14, 1e-6, 5),
            grid_r: mmae_core::bank::grid::log_space(1e-7, 1e-3, 9),
            limits: Limits::DEFAULT,
            max_rounds: rounds,
            refine: None,
        };
        search(&blind, &stars, start, &mmae::pipeline::attitude::bank::BankRun::new(0.01, InnovationLikelihood::DEFAULT, backend), false)
            .unwrap()
    };
    let (c0, g0) = (run(Backend::Cpu, 0), run(Backend::Gpu, 0));
    assert_eq!(c0.map, g0.map, "round 0's MAP");
    let (c, g) = (run(Backend::Cpu, 1), run(Backend::Gpu, 1));
    for (mc, mg) in c.marginals.iter().zip(&g.marginals) {
        let d = match mc.scale {
            Scale::Log => (mg.mean / mc.mean).ln(),
            Scale::Linear => mg.mean - mc.mean,
        };
        println!("{}: cpu {:.6e} (sd {:.3e}), gpu {:.6e}", mc.name, mc.mean, mc.sd, mg.mean);
        assert!(mc.bounded.is_some() || d.abs() <= 0.1 * mc.sd.max(1e-300), "{}: cpu {} gpu {} (sd {})", mc.name, mc.mean, mg.mean, mc.sd);
    }
    assert!((c.map[0] - 0.004).abs() < 5e-4 && (g.map[0] - 0.004).abs() < 5e-4, "offsets {} {}", c.map[0], g.map[0]);
}

/// `--backend auto` never picks a software adapter: with only llvmpipe (or another CPU adapter) present,
/// every bank kind runs on the CPU and says so once (docs/backends.md, "auto").
#[test]
fn auto_never_picks_a_software_adapter() {
    let Some(ctx) = support::gpu_or_skip("auto_never_picks_a_software_adapter") else { return };
    if !ctx.is_software() {
        return support::skipped("auto_never_picks_a_software_adapter", &format!("{} is a hardware adapter", ctx.describe()));
    }
    let d = support::tmpdir("auto-software");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_mmae")).args(["demo", "--out", d.join("a").to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("backend auto:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("only a software adapter") && lines[0].contains("using the CPU"), "{err}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("a/summary.json")).unwrap()).unwrap();
    assert!(s["identification"]["engine"].as_str().unwrap().starts_with("cpu"), "{}", s["identification"]["engine"]);
}

/// A block the GPU does not finish within the poll timeout, and a device lost under the engine, are errors
/// that say so (exit 1 through the CLI), never a hang or a panic.
#[test]
fn poll_timeout_and_device_loss_are_errors() {
    let Some(ctx) = support::gpu_or_skip("poll_timeout_and_device_loss_are_errors") else { return };
    let grid = Grid::log_spaced(64, 64, (1e-10, 1e-6), (3e-5, 3e-4)).unwrap();
    let s = support::bias_channel(11, 20_000, 1e-8, 1e-4, 0);
    let cfg = BankConfig { p0: 1e-2, floor: 0.0, block_len: 10_000, ..Default::default() };
    let opts = GpuOptions { poll_timeout: std::time::Duration::from_nanos(1), ..Default::default() };
    let mut bank = Bank::with_engine(grid.clone(), cfg, Box::new(GpuEngine::with_context(ctx, &grid, &cfg, opts).unwrap())).unwrap();
    let e = bank.process(&s, |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("poll timeout"), "{e}");
    let Some(ctx) = support::gpu_or_skip("poll_timeout_and_device_loss_are_errors") else { return };
    let engine = GpuEngine::with_context(ctx.clone(), &grid, &cfg, GpuOptions::default()).unwrap();
    let mut bank = Bank::with_engine(grid.clone(), cfg, Box::new(engine)).unwrap();
    ctx.device.destroy();
    let e = bank.process(&s, |_, _| {}).unwrap_err().to_string();
    assert!(e.contains("lost") || e.contains("invalid") || e.contains("destroyed"), "{e}");
}
