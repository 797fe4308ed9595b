//! # mmae-io — files in and out for the mmae engine
//!
//! Gyro CSVs ([`csv_in`]), ROS 1 and ROS 2 bags and PX4 ULogs ([`logs`]) read into checked
//! [`mmae_core::model::Recording`]s (s, rad/s, quaternions), every bad value an error naming the file,
//! line or message and field ([`InputError`]); output folders that never overwrite without `--force`, CSV
//! histories and summary.json ([`out`]); noise exports for other estimators ([`export`]). Beside them the
//! two things every long read and write shares with the commands: progress lines ([`progress`]) and one
//! run's stop token, progress sink and quietness ([`run`]).
//!
//! Depends on `mmae-core` (without its GPU feature) and on the formats' own crates (flate2, bzip2, lz4,
//! mcap, rusqlite) and indicatif; not on clap, wgpu, plotters or pyo3.
#![deny(missing_docs)]
// The readers fill several columns (x, y, z; the truth's quaternion) with one index.
#![allow(clippy::needless_range_loop)]
pub mod csv_in;
pub mod error;
pub mod export;
pub mod logs;
pub mod out;
pub mod progress;
pub mod run;

pub use csv_in::{read_recording, RateUnits, ReadOptions, TimeUnit};
pub use error::InputError;
pub use out::OutputError;
