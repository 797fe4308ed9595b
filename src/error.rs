//! The crate's one error type and its one exit-code rule.
//!
//! Each layer has its own typed error, holding what went wrong in that layer's terms:
//! [`crate::io::InputError`] (a file's content: file, line, field), [`crate::io::OutputError`] (writing
//! results), [`mmae_core::model::ModelError`] (a scenario), [`mmae_core::bank::BankError`] (the hypothesis bank
//! and its engines, GPU errors included), [`crate::pipeline::PipelineError`] (a job: its options, its
//! data as a whole, its results) and [`crate::plot::PlotError`]. [`Error`] composes them, and
//! [`Error::exit_code`] is the only place that decides the process's exit status; `main` is the only
//! place that maps it:
//!
//! | status | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | a failure that is not the input's fault: GPU, file system, a non-finite result, a peer script |
//! | 2 | bad input or usage: a file's content, an option's value, a grid too large for this machine, an output that exists |
//! | 130 | interrupted (Ctrl-C); partial outputs removed ([`crate::io::out`]) |
use crate::io::{InputError, OutputError};
use crate::pipeline::PipelineError;
use crate::plot::PlotError;
use mmae_core::bank::BankError;
use mmae_core::model::ModelError;

/// Exit status for bad input or usage.
pub const EXIT_INPUT: u8 = 2;
/// Exit status for every other failure.
pub const EXIT_FAILURE: u8 = 1;
/// Exit status after Ctrl-C (128 + SIGINT, the shell convention).
pub const EXIT_INTERRUPTED: u8 = 130;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Bank(#[from] BankError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error(transparent)]
    Plot(#[from] PlotError),
}

impl From<mmae_core::bank::gpu::GpuError> for Error {
    fn from(e: mmae_core::bank::gpu::GpuError) -> Self {
        Error::Bank(BankError::Gpu(e))
    }
}

impl Error {
    /// 2 for bad input or usage, 1 for everything else (module docs).
    pub fn exit_code(&self) -> u8 {
        let input = match self {
            Error::Input(_) | Error::Model(_) => true,
            Error::Output(e) => e.is_input(),
            Error::Bank(e) => e.is_input(),
            Error::Pipeline(e) => e.is_input(),
            Error::Plot(_) => false,
        };
        if input {
            EXIT_INPUT
        } else {
            EXIT_FAILURE
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
