//! Banks of composite-model hypothesis filters: one filter per point of a dense N-D grid over a
//! model's parameters ([`crate::model::composite`]), run over one axis' record in a batch; each
//! hypothesis' exact log-likelihood is the bank's output, from which the pipeline takes the posterior
//! (grid prior x likelihood, normalised by log-sum-exp), its marginals and the evidence ln Z.
//!
//! Engines, one per [`Backend`] and each checked against the one below it: [`reference`] (the plain f64
//! recursion per hypothesis, rayon), [`fast`] (f64 SoA tiles with the steady-state shortcut) and the GPU
//! engine [`crate::bank::gpu::composite`] (f32 WGSL, `shaders/composite/step.wgsl`, chunked).
pub mod fast;
pub mod filter;

use super::{Backend, BankError};
use crate::model::composite::{Model, StateSpace};

/// A log-spaced grid over a model's parameters; hypothesis index = row-major over `axes` (the first
/// parameter varies slowest).
#[derive(Debug, Clone, PartialEq)]
pub struct NdGrid {
    /// Per parameter, the grid values in natural units, ascending and log-spaced.
    pub axes: Vec<Vec<f64>>,
}

impl NdGrid {
    /// `points[d]` log-spaced values over `ranges[d]` per parameter.
    pub fn log_spaced(ranges: &[(f64, f64)], points: &[usize]) -> Result<NdGrid, BankError> {
        let mut axes = Vec::new();
        for (d, (&(lo, hi), &n)) in ranges.iter().zip(points).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) || n == 0 || (n > 1 && hi <= lo) {
                return Err(BankError::InvalidGrid(format!(
                    "parameter {d}: range {lo:e}:{hi:e} with {n} points is not a positive log grid"
                )));
            }
            axes.push(super::grid::log_space(lo, hi, n));
        }
        let g = NdGrid { axes };
        g.checked_len()?;
        Ok(g)
    }

    fn checked_len(&self) -> Result<usize, BankError> {
        self.axes
            .iter()
            .try_fold(1usize, |acc, a| acc.checked_mul(a.len()))
            .ok_or_else(|| BankError::TooLarge("the grid's hypothesis count overflows".into()))
    }

    /// Hypotheses: the product of the axes' lengths.
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.len()).product()
    }

    /// No hypothesis.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Parameters (axes) per hypothesis.
    pub fn dim(&self) -> usize {
        self.axes.len()
    }

    /// The grid coordinates (index per parameter) of hypothesis `i`.
    pub fn coords(&self, mut i: usize) -> Vec<usize> {
        let mut c = vec![0; self.dim()];
        for d in (0..self.dim()).rev() {
            let n = self.axes[d].len();
            c[d] = i % n;
            i /= n;
        }
        c
    }

    /// The parameter vector of hypothesis `i`.
    pub fn point(&self, i: usize) -> Vec<f64> {
        self.coords(i).iter().enumerate().map(|(d, &k)| self.axes[d][k]).collect()
    }

    /// The log-spacing of axis `d` (0 for a single point).
    pub fn ln_step(&self, d: usize) -> f64 {
        let a = &self.axes[d];
        if a.len() < 2 {
            0.0
        } else {
            (a[a.len() - 1] / a[0]).ln() / (a.len() - 1) as f64
        }
    }

    /// Every hypothesis' state space at interval `dt` \[s\].
    pub fn state_spaces(&self, model: &Model, dt: f64) -> Vec<StateSpace> {
        (0..self.len()).map(|i| model.state_space(&self.point(i), dt)).collect()
    }
}

/// Whether wgpu finds a hardware (not software) adapter; probed once per process.
#[cfg(feature = "gpu")]
fn hardware_gpu() -> bool {
    static FOUND: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *FOUND.get_or_init(|| super::gpu::adapter::open().is_ok_and(|c| !c.is_software()))
}

/// Without the `gpu` feature there is none to find.
#[cfg(not(feature = "gpu"))]
fn hardware_gpu() -> bool {
    false
}

/// The GPU engine's log-likelihoods: the WGSL kernel ([`super::gpu::composite`]).
#[cfg(feature = "gpu")]
fn gpu_log_likelihoods(
    hyps: &[StateSpace],
    z: &[f64],
    p0: f64,
    on_progress: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<f64>, String, Option<String>), BankError> {
    Ok(super::gpu::composite::log_likelihoods(hyps, z, p0, on_progress)?)
}

/// Without the `gpu` feature: the error saying so.
#[cfg(not(feature = "gpu"))]
fn gpu_log_likelihoods(
    _: &[StateSpace],
    _: &[f64],
    _: f64,
    _: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<f64>, String, Option<String>), BankError> {
    Err(super::GpuError::NotBuilt.into())
}

/// One bank run's output.
pub struct Run {
    /// Per hypothesis, the exact log-likelihood of the record.
    pub log_likelihood: Vec<f64>,
    /// The engine that ran (name and device).
    pub engine: String,
    /// The line a software adapter prints, if any.
    pub note: Option<String>,
    /// Wall time of the run \[s\].
    pub seconds: f64,
}

/// Runs every hypothesis of `grid` under `model` over one axis' readings `z` (NaN = missing, interval
/// `dt` \[s\], turn-on bias prior N(0, `p0`)) on `backend`; `on_progress(done)` counts hypotheses.
pub fn run(
    backend: Backend,
    model: &Model,
    grid: &NdGrid,
    z: &[f64],
    dt: f64,
    p0: f64,
    on_progress: &(dyn Fn(usize) + Sync),
) -> Result<Run, BankError> {
    run_hyps(backend, &grid.state_spaces(model, dt), z, p0, on_progress)
}

/// [`run`] over given hypotheses (any layout; the state spaces of one model).
pub fn run_hyps(backend: Backend, hyps: &[StateSpace], z: &[f64], p0: f64, on_progress: &(dyn Fn(usize) + Sync)) -> Result<Run, BankError> {
    use rayon::prelude::*;
    let t0 = std::time::Instant::now();
    let (ll, engine, note) = match backend {
        Backend::Reference => {
            let done = std::sync::atomic::AtomicUsize::new(0);
            let ll = hyps
                .par_iter()
                .map(|ss| {
                    let v = filter::log_likelihood(ss, z, p0);
                    on_progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                    v
                })
                .collect();
            (ll, "reference (f64)".to_string(), None)
        }
        // auto: a hardware GPU when wgpu finds one (as the other banks), else the fast CPU engine
        Backend::Auto if hardware_gpu() => gpu_log_likelihoods(hyps, z, p0, on_progress)?,
        Backend::Cpu | Backend::Auto => {
            (fast::log_likelihoods(hyps, z, p0, on_progress), format!("cpu ({:?} f64 tiles)", crate::bank::isa::detect_isa()), None)
        }
        Backend::Gpu => gpu_log_likelihoods(hyps, z, p0, on_progress)?,
    };
    Ok(Run { log_likelihood: ll, engine, note, seconds: t0.elapsed().as_secs_f64() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::composite::simulate_axis;

    /// The fast engine equals the reference engine hypothesis by hypothesis (1e-10 relative), for every
    /// state count (one to five) with and without an oscillation's rotation block, with missing readings and a last
    /// tile that is not full.
    #[test]
    fn fast_engine_equals_reference() {
        for (name, ranges) in [
            ("wn+rw", vec![(5e-5, 2e-4), (1e-12, 1e-8)]),
            ("wn+gm", vec![(5e-5, 2e-4), (1e-9, 1e-7), (1.0, 300.0)]),
            ("wn+rw+gm", vec![(5e-5, 2e-4), (1e-13, 1e-10), (1e-9, 1e-7), (1.0, 300.0)]),
            ("wn+rw+gm+gm", vec![(5e-5, 2e-4), (1e-13, 1e-10), (1e-9, 1e-7), (1.0, 300.0), (1e-6, 1e-5), (0.01, 0.1)]),
            ("wn+osc", vec![(5e-5, 2e-4), (1e-6, 1e-5), (2.0, 20.0), (0.1, 3.0)]),
            ("wn+rw+osc", vec![(5e-5, 2e-4), (1e-13, 1e-10), (1e-6, 1e-5), (2.0, 20.0), (0.1, 3.0)]),
            ("wn+rw+gm+gm+ma", vec![(5e-5, 2e-4), (1e-13, 1e-10), (1e-9, 1e-7), (1.0, 300.0), (1e-6, 1e-5), (0.01, 0.1), (1e-6, 1e-5)]),
            ("wn+gm+osc+ma", vec![(5e-5, 2e-4), (1e-9, 1e-7), (1.0, 300.0), (1e-6, 1e-5), (2.0, 20.0), (0.1, 3.0), (1e-6, 1e-5)]),
            (
                "wn+rw+gm+osc+ma",
                vec![(5e-5, 2e-4), (1e-13, 1e-10), (1e-9, 1e-7), (1.0, 300.0), (1e-6, 1e-5), (2.0, 20.0), (0.1, 3.0), (1e-6, 1e-5)],
            ),
            (
                "wn+rw+gm+gm+gm+ma",
                vec![
                    (5e-5, 2e-4),
                    (1e-13, 1e-10),
                    (1e-9, 1e-7),
                    (1.0, 300.0),
                    (1e-7, 1e-6),
                    (0.5, 5.0),
                    (1e-6, 1e-5),
                    (0.01, 0.1),
                    (1e-6, 1e-5),
                ],
            ),
        ] {
            let m = Model::parse(name).unwrap();
            let pts: Vec<usize> = (0..ranges.len()).map(|d| if d % 2 == 0 { 3 } else { 2 }).collect();
            let g = NdGrid::log_spaced(&ranges, &pts).unwrap();
            let theta: Vec<f64> = ranges.iter().map(|(a, b)| (a * b).sqrt()).collect();
            let mut z = simulate_axis(&m, &theta, 0.01, 30_000, 2, 0);
            for k in (0..z.len()).filter(|k| k % 4999 == 7) {
                z[k] = f64::NAN;
            }
            let a = run(Backend::Reference, &m, &g, &z, 0.01, 1e-2, &|_| {}).unwrap().log_likelihood;
            assert_eq!(a.len(), g.len());
            // every instruction set this CPU runs, forced, not only the one it would pick
            let hyps = g.state_spaces(&m, 0.01);
            for isa in crate::bank::isa::Isa::all_available() {
                let b = fast::log_likelihoods_with(isa, &hyps, &z, 1e-2, fast::FIRST_STOP, &|_| {}).unwrap().0;
                for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                    assert!((x - y).abs() < 1e-10 * x.abs(), "{name} {isa:?} hypothesis {i}: {x} vs {y}");
                }
            }
        }
    }

    #[test]
    fn grid_index_order() {
        let g = NdGrid::log_spaced(&[(1.0, 4.0), (1.0, 100.0), (2.0, 2.0)], &[3, 3, 1]).unwrap();
        assert_eq!(g.len(), 9);
        assert_eq!(g.coords(5), vec![1, 2, 0]);
        let p = g.point(5);
        assert!([2.0, 100.0, 2.0].iter().zip(&p).all(|(a, b)| (a - b).abs() < 1e-12 * a), "{p:?}");
        assert!((g.ln_step(1) - 10f64.ln()).abs() < 1e-12);
    }
}
