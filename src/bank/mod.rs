//! The MMAE hypothesis bank (paper Sec. II.B): one scalar bias Kalman filter per hypothesis (Q_i, R_i) and
//! axis, posterior probabilities from the Gaussian likelihood of the residuals (Eqs. 3-4), probability-
//! weighted estimates (Eq. 5).
//!
//! One bank type, [`Bank`]; the arithmetic lives in an [`Engine`] chosen at construction by [`Backend`].
//!
//! ## Semantics shared by every engine (so they can be compared number for number)
//! Samples are processed in blocks of `block_len` (1 = streaming). Within a block each hypothesis runs its
//! filter and accumulates its log-likelihood; at the end of the block, once:
//! 1. `lw_i += sum of the block's log-likelihoods` (Eq. 3 in the log domain, the denominators dropped)
//! 2. normalise by log-sum-exp: `lw_i -= max + ln sum exp(lw - max)`
//! 3. probability floor (if `floor > 0`): `lw_i = max(lw_i, ln floor)`, then normalise again
//! 4. moments with `p_i = exp(lw_i)`: E[Q], E[Q^2], E[R], E[R^2], E[b] (Eq. 5), and the MAP index.
//!
//! Without a floor the posterior does not depend on `block_len` (normalisation is a common factor).
pub mod fast;
pub mod gpu;
pub mod grid;
pub mod likelihood;
pub mod reference;

pub use grid::Grid;

/// One bias-channel sample z = w~ - w_ref [rad/s]; `valid = false` only predicts (no update, no likelihood).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub z: [f64; 3],
    pub valid: bool,
}

impl Sample {
    pub fn new(z: [f64; 3]) -> Self {
        Sample { z, valid: true }
    }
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
/// trial's two rest phases (`mmae identify shared/data/broad/...`) a 1e-30 floor moved E[Q] from the ML value
/// 1.654e-7 to 1.280e-7 (7 CRB sigmas) and E[R] from 2.820e-6 to 2.667e-6, while without it the posterior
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
}

impl Default for BankConfig {
    fn default() -> Self {
        BankConfig { p0: 1e-2, floor: 0.0, block_len: 1 }
    }
}

/// Where the bank's arithmetic runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The f64 reference: simple loops, the oracle for every other engine.
    Reference,
    /// The fast f64 CPU engine ([`fast::FastEngine`]: vectorised tiles, steady-state shortcut, rayon).
    Cpu,
    /// The WGSL kernels through wgpu on the adapter [`gpu::adapter::open`] picks (f32; software adapters
    /// such as llvmpipe included).
    Gpu,
    /// A hardware GPU when there is one, else the CPU, with a note saying why ([`Bank::note`]). A
    /// software adapter (llvmpipe) is not chosen automatically: on this kind of machine the CPU engine is
    /// faster; `--backend gpu` still uses it.
    #[default]
    Auto,
}

impl Backend {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "reference" => Ok(Backend::Reference),
            "cpu" => Ok(Backend::Cpu),
            "gpu" => Ok(Backend::Gpu),
            "auto" => Ok(Backend::Auto),
            _ => Err(format!("unknown backend '{s}' (expected auto, cpu, gpu or reference)")),
        }
    }

    /// The name [`Backend::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Reference => "reference",
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
            Backend::Auto => "auto",
        }
    }

    /// This backend's engine for `grid`, and for `Auto` the line saying what it chose and why.
    pub fn engine(self, grid: &Grid, cfg: &BankConfig) -> Result<(Box<dyn Engine>, Option<String>), BankError> {
        Ok(match self {
            Backend::Reference => (Box::new(reference::ReferenceEngine::new(grid, cfg)), None),
            Backend::Cpu => (Box::new(fast::FastEngine::new(grid, cfg)), None),
            Backend::Gpu => (Box::new(gpu::GpuEngine::new(grid, cfg, gpu::GpuOptions::default())?), None),
            Backend::Auto => match gpu::adapter::open() {
                Ok(ctx) if !ctx.is_software() || std::env::var_os("WGPU_ADAPTER_NAME").is_some() => {
                    let what = ctx.describe();
                    let e = gpu::GpuEngine::with_context(ctx, grid, cfg, gpu::GpuOptions::default())?;
                    (Box::new(e), Some(format!("backend auto: using the GPU {what}")))
                }
                Ok(ctx) => (
                    Box::new(fast::FastEngine::new(grid, cfg)),
                    Some(format!(
                        "backend auto: only a software adapter ({}) found; using the CPU (--backend gpu forces it)",
                        ctx.describe()
                    )),
                ),
                Err(e) => (Box::new(fast::FastEngine::new(grid, cfg)), Some(format!("backend auto: {e}; using the CPU"))),
            },
        })
    }
}

/// Posterior moments after a block (Eq. 5 and the spread).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Moments {
    /// E[Q], E[Q^2], E[R], E[R^2] [(rad/s)^2, (rad/s)^4].
    pub q_mean: f64,
    pub q2_mean: f64,
    pub r_mean: f64,
    pub r2_mean: f64,
    /// E[b] per axis [rad/s].
    pub b_mean: [f64; 3],
    /// Index of the hypothesis with the largest posterior.
    pub map_index: usize,
    /// Its posterior probability.
    pub map_p: f64,
}

impl Moments {
    pub fn q_std(&self) -> f64 {
        (self.q2_mean - self.q_mean * self.q_mean).max(0.0).sqrt()
    }
    pub fn r_std(&self) -> f64 {
        (self.r2_mean - self.r_mean * self.r_mean).max(0.0).sqrt()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BankError {
    #[error("invalid hypothesis grid: {0}")]
    InvalidGrid(String),
    #[error("invalid bank setting: {0}")]
    InvalidConfig(String),
    #[error("sample {index}: {what}")]
    InvalidSample { index: usize, what: String },
    #[error(transparent)]
    Gpu(#[from] gpu::GpuError),
}

/// The arithmetic behind a [`Bank`]. Every engine implements the semantics in the module docs.
pub trait Engine: Send {
    /// Human-readable name (backend and device).
    fn name(&self) -> String;
    /// Advances every hypothesis over `block`, normalises once, returns the moments.
    fn step_block(&mut self, block: &[Sample]) -> Result<Moments, BankError>;
    /// Normalised posterior p_i.
    fn posterior(&mut self) -> Result<Vec<f64>, BankError>;
    /// Each hypothesis' bias estimate [rad/s].
    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError>;
    /// Host-side time split of the last block (GPU engines only).
    fn timing(&self) -> Option<gpu::BlockTiming> {
        None
    }
}

/// The MMAE bank.
pub struct Bank {
    grid: Grid,
    cfg: BankConfig,
    engine: Box<dyn Engine>,
    last: Moments,
    samples_done: usize,
    note: Option<String>,
}

impl Bank {
    /// A bank on `backend`. `Backend::Gpu` fails with [`BankError::Gpu`] when no adapter opens;
    /// `Backend::Auto` never does (it falls back to the CPU and says why in [`Bank::note`]).
    pub fn new(grid: Grid, cfg: BankConfig, backend: Backend) -> Result<Bank, BankError> {
        Bank::check(&grid, &cfg)?;
        let (engine, note) = backend.engine(&grid, &cfg)?;
        Ok(Bank::assemble(grid, cfg, engine, note))
    }

    /// A bank on a given engine (tests use it for the f32 mirror and GPU options such as small chunks).
    pub fn with_engine(grid: Grid, cfg: BankConfig, engine: Box<dyn Engine>) -> Result<Bank, BankError> {
        Bank::check(&grid, &cfg)?;
        Ok(Bank::assemble(grid, cfg, engine, None))
    }

    fn assemble(grid: Grid, cfg: BankConfig, engine: Box<dyn Engine>, note: Option<String>) -> Bank {
        let last = reference::moments_of(&grid, &vec![-(grid.len() as f64).ln(); grid.len()], &vec![[0.0; 3]; grid.len()]);
        Bank { grid, cfg, engine, last, samples_done: 0, note }
    }

    fn check(grid: &Grid, cfg: &BankConfig) -> Result<(), BankError> {
        if grid.is_empty() {
            return Err(BankError::InvalidGrid("no hypotheses".into()));
        }
        if !(cfg.p0.is_finite() && cfg.p0 > 0.0) {
            return Err(BankError::InvalidConfig(format!("bias prior variance p0 must be positive, got {}", cfg.p0)));
        }
        if !(cfg.floor.is_finite() && (0.0..1.0 / grid.len() as f64).contains(&cfg.floor)) {
            return Err(BankError::InvalidConfig(format!(
                "probability floor must be in [0, 1/N) = [0, {:e}), got {}",
                1.0 / grid.len() as f64,
                cfg.floor
            )));
        }
        if cfg.block_len == 0 {
            return Err(BankError::InvalidConfig("block_len must be at least 1".into()));
        }
        Ok(())
    }

    /// Why `Backend::Auto` chose what it did (one line for the user), if it was asked to choose.
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    pub fn config(&self) -> &BankConfig {
        &self.cfg
    }
    pub fn engine_name(&self) -> String {
        self.engine.name()
    }
    /// Moments after the last block (the uniform prior before any data).
    pub fn moments(&self) -> Moments {
        self.last
    }
    /// The GPU engine's time split of the last block (upload, wait, readback); None on the CPU.
    pub fn engine_timing(&self) -> Option<gpu::BlockTiming> {
        self.engine.timing()
    }
    pub fn samples_done(&self) -> usize {
        self.samples_done
    }

    /// Processes `samples` in blocks of `block_len`; `on_block(samples_done, moments)` after each block.
    pub fn process(&mut self, samples: &[Sample], mut on_block: impl FnMut(usize, &Moments)) -> Result<Moments, BankError> {
        for (j, s) in samples.iter().enumerate() {
            if s.valid && !s.z.iter().all(|v| v.is_finite()) {
                return Err(BankError::InvalidSample { index: self.samples_done + j, what: format!("non-finite value {:?}", s.z) });
            }
        }
        for block in samples.chunks(self.cfg.block_len) {
            self.last = self.engine.step_block(block)?;
            self.samples_done += block.len();
            on_block(self.samples_done, &self.last);
        }
        Ok(self.last)
    }

    pub fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        self.engine.posterior()
    }
    pub fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        self.engine.biases()
    }
}
