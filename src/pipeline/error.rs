//! The jobs' own errors: an option's value, the data as a whole, a result that is not a number.
/// What went wrong in a job (the layers below have their own errors; [`crate::Error`] joins them).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PipelineError {
    /// An option's value is invalid or options contradict each other (exit 2).
    #[error("{option}: {message}")]
    Usage { option: String, message: String },
    /// The file parses, but its data cannot be used as a whole (exit 2): too few samples, a stuck
    /// channel, no truth where one is needed.
    #[error("{file}: {message}")]
    Data { file: String, message: String },
    /// A result is NaN or infinite (exit 1): never printed or written; names the stage that made it.
    #[error("{stage}: {what} is not finite ({value}); nothing was written")]
    NonFinite { stage: String, what: String, value: f64 },
    /// The peer scripts of `mmae bench --peers` failed (exit 1).
    #[error("--peers: {0}")]
    Peers(String),
}

impl PipelineError {
    pub fn is_input(&self) -> bool {
        matches!(self, PipelineError::Usage { .. } | PipelineError::Data { .. })
    }
}

/// An option error.
pub fn usage(option: &str, message: impl Into<String>) -> PipelineError {
    PipelineError::Usage { option: option.to_string(), message: message.into() }
}

/// Checks that every named result is finite (`stage` says which computation made them).
pub fn ensure_finite(stage: &str, values: &[(&str, f64)]) -> Result<(), PipelineError> {
    match values.iter().find(|(_, v)| !v.is_finite()) {
        Some((what, v)) => Err(PipelineError::NonFinite { stage: stage.to_string(), what: what.to_string(), value: *v }),
        None => Ok(()),
    }
}
