//! What can go wrong on the GPU path (a leaf module, built with or without the `gpu` feature: the bank's
//! shared types refer to it).
use std::time::Duration;

/// What can go wrong on the GPU path, each with the adapter's or driver's own words.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    /// `mmae-core` was built without its `gpu` feature: no GPU engine exists in this build.
    #[error("this build has no GPU engine (mmae-core without its `gpu` feature)")]
    NotBuilt,
    #[error("no GPU adapter: {0}")]
    /// wgpu found no adapter.
    NoAdapter(String),
    #[error("WGPU_ADAPTER_NAME='{wanted}' matches no adapter; available: {}", available.join(", "))]
    /// `WGPU_ADAPTER_NAME` (`wanted`) names none of the adapters found (`available`).
    #[allow(missing_docs)]
    AdapterNotFound { wanted: String, available: Vec<String> },
    #[error("no suitable GPU adapter (limits or features): {0}")]
    /// The adapter lacks a limit or feature the kernels need.
    Unsuitable(String),
    #[error("could not open the GPU device: {0}")]
    /// The device could not be opened.
    RequestDevice(String),
    #[error("GPU device lost: {0}")]
    /// The device was lost during the run.
    DeviceLost(String),
    #[error("GPU validation error: {0}")]
    /// wgpu reported a validation error.
    Validation(String),
    #[error("reading GPU results back failed: {0}")]
    /// Mapping a results buffer failed.
    Map(String),
    #[error("GPU did not finish within {0:?} (poll timeout; raise it with MMAE_GPU_TIMEOUT_S)")]
    /// A poll did not complete in time.
    Timeout(Duration),
    #[error("the bank needs {needed} bytes of GPU memory; the adapter's largest buffer is {limit} bytes")]
    /// The bank needs a larger buffer (`needed` bytes) than the adapter allows (`limit` bytes).
    #[allow(missing_docs)]
    TooLarge { needed: u64, limit: u64 },
}
