//! What can go wrong on the GPU path (a leaf module: the bank's shared types refer to it).
use std::time::Duration;

/// What can go wrong on the GPU path, each with the adapter's or driver's own words.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    #[error("WGPU_ADAPTER_NAME='{wanted}' matches no adapter; available: {}", available.join(", "))]
    AdapterNotFound { wanted: String, available: Vec<String> },
    #[error("no suitable GPU adapter (limits or features): {0}")]
    Unsuitable(String),
    #[error("could not open the GPU device: {0}")]
    RequestDevice(String),
    #[error("GPU device lost: {0}")]
    DeviceLost(String),
    #[error("GPU validation error: {0}")]
    Validation(String),
    #[error("reading GPU results back failed: {0}")]
    Map(String),
    #[error("GPU did not finish within {0:?} (poll timeout; raise it with MMAE_GPU_TIMEOUT_S)")]
    Timeout(Duration),
    #[error("the bank needs {needed} bytes of GPU memory; the adapter's largest buffer is {limit} bytes")]
    TooLarge { needed: u64, limit: u64 },
}
