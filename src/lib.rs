//! # mmae — multiple-model adaptive estimation of MEMS-gyro noise
//!
//! Identifies the bias random-walk variance Q and the white-noise variance R of a gyro (Stearns & Tomizuka,
//! "Multiple Model Adaptive Estimation of Satellite Attitude using MEMS Gyros") with a bank of hypothesis
//! Kalman filters, and feeds the identified noise to a multiplicative quaternion attitude EKF.
//!
//! Layers (one folder each): [`model`] (gyro model, units, simulator), [`bank`] (the MMAE bank and its
//! engines), [`attitude`] (quaternions, EKF), [`io`] (files in and out), [`plot`] (figures),
//! [`pipeline`] (the jobs behind the command line).
pub mod attitude;
pub mod bank;
pub mod cli;
pub mod io;
pub mod model;
pub mod pipeline;
pub mod plot;
