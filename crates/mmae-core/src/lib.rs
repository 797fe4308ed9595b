//! # mmae-core: multiple-model adaptive estimation of MEMS-gyro noise, as a library
//!
//! The engine of the `mmae` command line without its command line: no file formats, no plotting, no
//! argument parsing; wgpu only with the `gpu` feature. It identifies the bias random-walk variance Q and
//! the white-noise variance R of a gyro (H. Stearns and M. Tomizuka, *Multiple Model Adaptive Estimation
//! of Satellite Attitude using MEMS Gyros*) with a bank of hypothesis Kalman filters, and feeds the
//! identified noise to a multiplicative quaternion attitude EKF.
//!
//! Layers, each using only those listed before it:
//! - [`stats`]: Allan deviation, Whittle's periodogram, whiteness tests, special functions, optimisers.
//! - [`model`]: the paper's gyro model (Eq. 1), composite noise models, units and datasheet presets, the
//!   seeded simulator and the [`model::Recording`] it produces.
//! - [`attitude`]: quaternions (Hamilton, scalar first) and the multiplicative attitude EKF.
//! - [`bank`]: the MMAE bank ([`bank::Bank`]) over the paper's bias filter, the attitude EKF and the
//!   composite models, on the f64 reference, the SIMD CPU and (feature `gpu`) the WGSL engines.
//! - [`Stop`]: a per-run stop token the banks read between blocks.
//!
//! ## A bias bank, one sample at a time
//! The paper's two-stage scheme on board: each gyro sample minus the reference rate (z = w~ - w_ref,
//! rad/s) steps every hypothesis filter; the posterior-weighted (Q, R) (Eq. 5) is read after each step.
//!
//! ```
//! use mmae_core::bank::{Backend, Bank, BankConfig, Grid, Sample};
//! use mmae_core::model::{simulate, Scenario};
//!
//! // 60 s of the demo's 100 Hz gyro (R = 1e-4 (rad/s)^2, Q = 1e-8 (rad/s)^2 per step), seed 7
//! let scenario = Scenario { duration_s: 60.0, ..Scenario::demo(7) };
//! let rec = simulate(&scenario);
//! let w_true = rec.truth_rate.as_ref().expect("simulated records carry their true rate");
//! // 16 x 64 hypotheses: Q over two decades either side of the truth, R over a factor of two (steps of 2.2 %)
//! let (q, r) = (scenario.q[0], scenario.r[0]);
//! let grid = Grid::log_spaced(16, 64, (q * 1e-2, q * 1e2), (r / 2.0, r * 2.0)).unwrap();
//! let mut bank = Bank::new(grid, BankConfig::default(), Backend::Cpu).unwrap();
//! for k in 0..rec.len() {
//!     let z = std::array::from_fn(|a| rec.gyro[k][a] - w_true[k][a]);
//!     let m = bank.process(&[Sample::new(z)], |_, _| {}).unwrap();
//!     let _weighted = (m.q_mean, m.r_mean); // what the attitude filter takes at this step
//! }
//! let m = bank.moments();
//! // 18,000 readings: E[R] within 4 % of the truth (3 standard errors of a variance from that many, 1 %
//! // each, and half a grid step)
//! assert!((m.r_mean / r - 1.0).abs() < 0.04, "R {:e} against {r:e}", m.r_mean);
//! ```
//!
//! More in `examples/` of the repository: the same bank beside an attitude EKF, an attitude bank fed
//! with star readings, and the GPU engine.
#![deny(missing_docs)]
// Numerical kernels index several structure-of-arrays columns with one loop variable, and `!(a > b)` is
// used on purpose where a NaN must take the error branch.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]
pub mod attitude;
pub mod bank;
pub mod model;
pub mod stats;
mod stop;

pub use stop::Stop;
