//! # mmae — multiple-model adaptive estimation of MEMS-gyro noise
//!
//! Identifies the bias random-walk variance Q and the white-noise variance R of a gyro (Stearns & Tomizuka,
//! "Multiple Model Adaptive Estimation of Satellite Attitude using MEMS Gyros") with a bank of hypothesis
//! Kalman filters, and feeds the identified noise to a multiplicative quaternion attitude EKF.
//!
//! The application over the engine: the engine itself (models, banks, attitude filter, statistics) is the
//! `mmae-core` crate, files in and out (with the progress lines and a run's stop token and progress sink that
//! reading and writing share) the `mmae-io` crate, re-exported here as [`io`], [`progress`] and [`run`]; this
//! crate adds [`plot`] (figures), [`options`] (what each command takes), [`pipeline`] (the jobs behind the
//! command line: one function per command taking its options) and [`cli`] (the command line).
// Numerical kernels index several structure-of-arrays columns with one loop variable, and `!(a > b)` is
// used on purpose where a NaN must take the error branch.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]
pub mod cli;
pub mod error;
pub mod options;
pub mod pipeline;
pub mod plot;
pub use mmae_io::{self as io, progress, run};

pub use error::{Error, Result};
