//! The jobs behind the command line: demo, identify, attitude; each returns its results and writes its
//! table, figures, CSVs and summary.json.
pub mod attitude_bank;
pub mod attitude_search;
pub mod axes;
pub mod bench;
pub mod commands;
pub mod composite;
pub mod demo;
pub mod ekf_run;
pub mod error;
pub mod html;
pub mod identify;
pub mod noise_report;
pub mod offset;
pub mod peers;
pub mod report;
pub mod rest;
pub mod warnings;
pub mod wref;

pub use error::PipelineError;
