//! The types every engine shares: the bank's input ([`Sample`]), settings ([`BankConfig`]), output
//! ([`Moments`]), the [`Engine`] trait, its timing and the bank's error. Engines import from here (and
//! [`super::grid`], [`super::likelihood`]) only, never from the factory in [`super::backend`].
use super::gpu_error::GpuError;

/// One bias-channel sample z = w~ - w_ref [rad/s]; `valid = false` only predicts (no update, no likelihood).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The bias-channel reading per axis [rad/s].
    pub z: [f64; 3],
    /// False: a missing reading (predict only).
    pub valid: bool,
}

/// One input sample of a hypothesis-filter kind.
pub trait BankSample: Copy + Send + Sync {
    /// Why the sample cannot be used (a non-finite value), if it cannot.
    fn invalid(&self) -> Option<String>;
}

impl BankSample for Sample {
    fn invalid(&self) -> Option<String> {
        (self.valid && !self.z.iter().all(|v| v.is_finite())).then(|| format!("non-finite value {:?}", self.z))
    }
}

impl Sample {
    /// A reading.
    pub fn new(z: [f64; 3]) -> Self {
        Sample { z, valid: true }
    }
    /// A missing reading: every filter predicts, none updates.
    pub fn missing() -> Self {
        Sample { z: [0.0; 3], valid: false }
    }
}

/// Suggested probability floor when the noise is expected to *change* (temperature, voltage): 1e-30.
/// A hypothesis at the floor needs about 69 nats of likelihood advantage to regain half the weight, a few
/// hundred samples after the noise changes; the value is representable in f32 (min normal 1.2e-38).
///
/// The default is **no floor** (`floor = 0`): the exact Bayesian posterior of Eq. 3. A floor forgets how
/// badly a hypothesis did before it hit the floor, so for constant noise it biases the estimate: on the BROAD
/// trial's two rest phases (`mmae identify shared/data/broad/...`) a 1e-30 floor moved E\[Q\] from the ML value
/// 1.654e-7 to 1.280e-7 (7 CRB sigmas) and E\[R\] from 2.820e-6 to 2.667e-6, while without it the posterior
/// mean and spread equal the ML value and its Cramer-Rao bound.
pub const TRACKING_FLOOR: f64 = 1e-30;

/// Bank settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BankConfig {
    /// Prior variance of each axis' bias at the first sample [(rad/s)^2]; the prior mean is 0.
    pub p0: f64,
    /// Probability floor applied at each normalisation (0 = off, the default). See [`TRACKING_FLOOR`].
    pub floor: f64,
    /// Samples per block: normalisation, floor and moments happen once per block (1 = every sample).
    pub block_len: usize,
    /// The bias kind's measurement dimension m in Eq. 4: 3 (the paper: the three axes share (Q, R) and
    /// their likelihoods add) or 1 (a per-axis bank: the axis' readings in `Sample::z[0]`, the other two
    /// zero). With zeros there, those axes' residuals stay exactly 0, so m scales only the ln S term:
    /// each sample adds -m/2 ln(2 pi S) - |r|^2 / (2 S). The attitude kind ignores it.
    pub axes: usize,
}

impl Default for BankConfig {
    fn default() -> Self {
        BankConfig { p0: 1e-2, floor: 0.0, block_len: 1, axes: 3 }
    }
}

/// Posterior moments after a block (Eq. 5 and the spread).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Moments {
    /// E\[Q\] [(rad/s)^2] (Eq. 5).
    pub q_mean: f64,
    /// E[Q^2] [(rad/s)^4].
    pub q2_mean: f64,
    /// E\[R\] [(rad/s)^2] (Eq. 5).
    pub r_mean: f64,
    /// E[R^2] [(rad/s)^4].
    pub r2_mean: f64,
    /// E\[b\] per axis [rad/s].
    pub b_mean: [f64; 3],
    /// Index of the hypothesis with the largest posterior.
    pub map_index: usize,
    /// Its posterior probability.
    pub map_p: f64,
}

impl Moments {
    /// Posterior standard deviation of Q [(rad/s)^2].
    pub fn q_std(&self) -> f64 {
        (self.q2_mean - self.q_mean * self.q_mean).max(0.0).sqrt()
    }
    /// Posterior standard deviation of R [(rad/s)^2].
    pub fn r_std(&self) -> f64 {
        (self.r2_mean - self.r_mean * self.r_mean).max(0.0).sqrt()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
/// Why a bank could not be built or run.
pub enum BankError {
    #[error("invalid hypothesis grid: {0}")]
    /// The grid is empty or holds a non-positive or non-finite (Q, R).
    InvalidGrid(String),
    #[error("invalid bank setting: {0}")]
    /// A setting is out of range (prior variance, floor, block length).
    InvalidConfig(String),
    #[error("sample {index}: {what}")]
    /// Sample `index` (counted from the bank's first) cannot be used: `what` says why (a non-finite value).
    #[allow(missing_docs)]
    InvalidSample { index: usize, what: String },
    /// The bank does not fit this machine's memory (checked before anything is allocated).
    #[error("{0}")]
    TooLarge(String),
    #[error(transparent)]
    /// The GPU engine failed.
    Gpu(#[from] GpuError),
    /// The caller asked the work to stop ([`crate::Stop`], [`crate::bank::Bank::set_stop`]).
    #[error("stopped on request (interrupted)")]
    Stopped,
}

impl BankError {
    /// Grids, settings, samples and sizes are the caller's input (exit 2); GPU failures are not (exit 1).
    pub fn is_input(&self) -> bool {
        !matches!(self, BankError::Gpu(_) | BankError::Stopped)
    }
}

/// Host-side time split of an engine's last block (filled by engines that have one: the GPU's).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EngineTiming {
    /// Writing samples and params to the device \[s\].
    pub upload_s: f64,
    /// From submit until the results are available (device work + synchronisation) \[s\].
    pub gpu_s: f64,
    /// Copying the results out \[s\].
    pub readback_s: f64,
}

/// The arithmetic behind a [`Bank`](crate::bank::Bank). Every engine implements the semantics in the module docs.
///
/// Generic over the hypothesis filter's input `S` (one kind per sample type): the bias filter's
/// [`Sample`] (the default) or the attitude EKF's [`super::attitude::AttitudeSample`].
pub trait Engine<S: BankSample = Sample>: Send {
    /// Human-readable name (backend and device).
    fn name(&self) -> String;
    /// Advances every hypothesis over `block`, normalises once, returns the moments.
    fn step_block(&mut self, block: &[S]) -> Result<Moments, BankError>;
    /// Normalised posterior p_i.
    fn posterior(&mut self) -> Result<Vec<f64>, BankError>;
    /// Each hypothesis' bias estimate [rad/s].
    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError>;
    /// ln of the evidence so far, ln sum_i p_i(prior) p(data | i), where the engine tracks it (the
    /// attitude engines; the bias engines normalise lazily and do not).
    fn ln_evidence(&self) -> Option<f64> {
        None
    }
    /// Host-side time split of the last block (GPU engines only).
    fn timing(&self) -> Option<EngineTiming> {
        None
    }
}
