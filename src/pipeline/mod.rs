//! The jobs behind the command line, one module per command: each checks its arguments before any work,
//! runs the engine, and returns its [`report::Report`] (the table rows and summary.json) with its files
//! written. `allan`, `attitude`, `bench`, `convert`, `demo`, `fleet`, `identify`, `simulate`; beside them what
//! several share: [`input`] (the record and its checks), [`report`] (tables, summary.json, report.html),
//! [`composite`] (the composite models' selection, which `identify --model` runs), [`error`].
pub mod allan;
pub mod attitude;
pub mod bench;
pub mod composite;
pub mod convert;
pub mod demo;
pub mod error;
pub mod fleet;
pub mod identify;
pub mod input;
pub mod report;
pub mod simulate;

pub use error::PipelineError;
