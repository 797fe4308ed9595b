//! Criterion benches of each backend's two kernels at N = 4096 (and 65536 for the fast CPU):
//! - `step/*`: one 100-sample block (filter + normalisation + moments), reported per hypothesis-step;
//! - `reduce/*`: an empty block, which leaves only the normalisation and moment reduction;
//! - `ml_likelihood/<model>`: one exact composite-model log-likelihood (`filter::log_likelihood_fast`,
//!   the scalar f64 filter every ML-fit pass runs) over 1e5 readings with a missing one every 9,973;
//! - `attitude_propagate/<filter>`: one propagation of the 6-state attitude EKF and of the calibrated
//!   filters (9 and 15 states), the reference attitude bank's per-hypothesis step.
//!
//! The GPU engine runs when wgpu finds an adapter (llvmpipe here), and is skipped with a note otherwise.
//! Run: `cargo bench --bench kernels` (sweeps and peers: `mmae bench`).
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use mmae_core::bank::bias::{fast::FastEngine, reference::ReferenceEngine};
use mmae_core::bank::gpu::{mirror::MirrorEngine, GpuEngine, GpuOptions};
use mmae_core::bank::{BankConfig, Engine, Grid, Sample};

fn grid(n: usize) -> Grid {
    let k = (n as f64).sqrt() as usize;
    Grid::log_spaced(k, k, (1e-6 / 31.6, 1e-6 * 31.6), (1e-4 / 31.6, 1e-4 * 31.6)).unwrap()
}

fn engines(n: usize, cfg: &BankConfig) -> Vec<(&'static str, Box<dyn Engine>)> {
    let g = grid(n);
    let mut v: Vec<(&'static str, Box<dyn Engine>)> =
        vec![("reference", Box::new(ReferenceEngine::new(&g, cfg))), ("cpu", Box::new(FastEngine::new(&g, cfg)))];
    if n <= 4096 {
        v.push(("mirror", Box::new(MirrorEngine::new(&g, cfg, usize::MAX))));
        match GpuEngine::new(&g, cfg, GpuOptions::default()) {
            Ok(e) => v.push(("gpu", Box::new(e))),
            Err(e) => eprintln!("gpu bench skipped: {e}"),
        }
    }
    v
}

fn benches(c: &mut Criterion) {
    let data: Vec<Sample> = mmae_core::bank::bias::simulated(1, 20_000, 1e-6, 1e-4, 0);
    let k = 100;
    for n in [4096usize, 65536] {
        let cfg = BankConfig { p0: 1e-2, floor: 0.0, block_len: k, ..Default::default() };
        for (name, mut e) in engines(n, &cfg) {
            if n > 4096 && name != "cpu" {
                continue;
            }
            // past the covariance transient, as in a long run
            for b in data[..2000].chunks(k) {
                e.step_block(b).unwrap();
            }
            let mut g = c.benchmark_group("step");
            g.throughput(Throughput::Elements((n * k) as u64));
            let mut pos = 2000;
            g.bench_function(BenchmarkId::new(name, n), |bch| {
                bch.iter(|| {
                    pos = if pos + k > data.len() { 2000 } else { pos + k };
                    e.step_block(&data[pos - k..pos]).unwrap()
                })
            });
            g.finish();
            let mut g = c.benchmark_group("reduce");
            g.throughput(Throughput::Elements(n as u64));
            g.bench_function(BenchmarkId::new(name, n), |bch| bch.iter(|| e.step_block(&[]).unwrap()));
            g.finish();
        }
    }
}

fn ml_likelihood(c: &mut Criterion) {
    use mmae_core::bank::composite::filter::log_likelihood_fast;
    use mmae_core::model::composite::{simulate_axis, Model};
    let mut g = c.benchmark_group("ml_likelihood");
    g.throughput(Throughput::Elements(100_000));
    for (name, theta) in [
        ("wn+rw", vec![4e-5, 1e-11]),
        ("wn+rw+gm", vec![4e-5, 1e-11, 1e-7, 20.0]),
        ("wn+rw+gm+gm", vec![4e-5, 1e-11, 1e-7, 20.0, 1e-8, 300.0]),
        ("wn+gm+osc+ma", vec![2.2e-5, 1e-8, 3.0, 2.5e-5, 20.25, 0.244, 5e-6]),
        ("wn+rw+gm+osc+ma", vec![2.2e-5, 7e-12, 1e-8, 3.0, 2.5e-5, 20.25, 0.244, 5e-6]),
    ] {
        let m = Model::parse(name).unwrap();
        let mut z = simulate_axis(&m, &theta, 0.01, 100_000, 3, 0);
        for k in (0..z.len()).step_by(9_973) {
            z[k] = f64::NAN;
        }
        let ss = m.state_space(&theta, 0.01);
        g.bench_function(name, |b| b.iter(|| log_likelihood_fast(&ss, &z, 1e-2)));
    }
    g.finish();
}

fn attitude_propagate(c: &mut Criterion) {
    use mmae_core::attitude::calibrated::{FullEkf, ScaleEkf};
    use mmae_core::attitude::{AttitudeEkf, Calibration, CalibrationModel, GyroNoise, Quat};
    let noise = GyroNoise { q: 1e-12, r: 1e-6 };
    let cal = |model| Calibration { model, sigma0: 0.01, walk: 0.0 };
    let mut g = c.benchmark_group("attitude_propagate");
    g.throughput(Throughput::Elements(1));
    let mut six = AttitudeEkf::new(Quat::identity(), [0.0; 3], 1e-3, 1e-2, 1e-3);
    g.bench_function("6-state", |b| b.iter(|| six.propagate(&[0.4, 0.3, -0.2], 0.005, noise)));
    let mut nine = ScaleEkf::new(Quat::identity(), [0.0; 3], 1e-3, 1e-2, 1e-3, cal(CalibrationModel::Scale));
    g.bench_function("9-state", |b| b.iter(|| nine.propagate(&[0.4, 0.3, -0.2], 0.005, noise)));
    let mut fifteen = FullEkf::new(Quat::identity(), [0.0; 3], 1e-3, 1e-2, 1e-3, cal(CalibrationModel::Full));
    g.bench_function("15-state", |b| b.iter(|| fifteen.propagate(&[0.4, 0.3, -0.2], 0.005, noise)));
    g.finish();
}

criterion_group! {
    name = kernels;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = benches, ml_likelihood, attitude_propagate
}
criterion_main!(kernels);
