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
//! 4. moments with `p_i = exp(lw_i)`: E\[Q\], E[Q^2], E\[R\], E[R^2], E\[b\] (Eq. 5), and the MAP index.
//!
//! Without a floor the posterior does not depend on `block_len` (normalisation is a common factor).
//!
//! Layout: [`types`] (what every engine shares) at the bottom; the filter kinds [`bias`] (the paper's),
//! [`attitude`] and [`composite`], each with its engines, and [`gpu`] on it; [`backend`] (the factory that builds them) and [`memory`] (the size check) above; and
//! [`Bank`] here on top.
pub mod attitude;
pub mod backend;
pub mod bias;
pub mod composite;
#[cfg(feature = "gpu")]
pub mod gpu;
mod gpu_error;
pub mod grid;
pub mod isa;
pub mod likelihood;
pub mod memory;
pub mod types;

use crate::Stop;
pub use backend::Backend;
pub use gpu_error::GpuError;
pub use grid::Grid;
pub use types::{BankConfig, BankError, BankSample, Engine, EngineTiming, Moments, Sample, TRACKING_FLOOR};

/// The MMAE bank, over the hypothesis filters of one kind (its sample type `S`: the paper's bias filter by
/// default, or the attitude EKF of [`attitude`]).
pub struct Bank<S: BankSample = Sample> {
    grid: Grid,
    cfg: BankConfig,
    engine: Box<dyn Engine<S>>,
    last: Moments,
    samples_done: usize,
    note: Option<String>,
    stop: Stop,
}

impl Bank<Sample> {
    /// A bank on `backend`. `Backend::Gpu` fails with [`BankError::Gpu`] when no adapter opens;
    /// `Backend::Auto` never does (it falls back to the CPU and says why in [`Bank::note`]).
    pub fn new(grid: Grid, cfg: BankConfig, backend: Backend) -> Result<Bank, BankError> {
        Self::check(&grid, &cfg)?;
        memory::check(grid.len() as u64, backend, 0)?;
        let (engine, note) = backend.engine(&grid, &cfg)?;
        Ok(Bank::assemble(grid, cfg, engine, note))
    }
}

impl<S: BankSample> Bank<S> {
    /// A bank on a given engine (tests use it for the f32 mirror and GPU options such as small chunks).
    pub fn with_engine(grid: Grid, cfg: BankConfig, engine: Box<dyn Engine<S>>) -> Result<Bank<S>, BankError> {
        Bank::<S>::check(&grid, &cfg)?;
        Ok(Bank::assemble(grid, cfg, engine, None))
    }

    fn assemble(grid: Grid, cfg: BankConfig, engine: Box<dyn Engine<S>>, note: Option<String>) -> Bank<S> {
        let last = bias::reference::moments_of(&grid, &vec![-(grid.len() as f64).ln(); grid.len()], &vec![[0.0; 3]; grid.len()]);
        Bank { grid, cfg, engine, last, samples_done: 0, note, stop: Stop::new() }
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

    /// Makes [`Bank::process`] end with [`BankError::Stopped`] at its next block once `stop` is requested
    /// (from another thread: a user's Ctrl-C, a deadline). A bank built without one never stops early.
    pub fn set_stop(&mut self, stop: Stop) {
        self.stop = stop;
    }

    /// Why `Backend::Auto` chose what it did (one line for the user), if it was asked to choose.
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    /// The hypotheses.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// The bank's settings.
    pub fn config(&self) -> &BankConfig {
        &self.cfg
    }
    /// The engine's name (backend and device).
    pub fn engine_name(&self) -> String {
        self.engine.name()
    }
    /// Moments after the last block (the uniform prior before any data).
    pub fn moments(&self) -> Moments {
        self.last
    }
    /// The GPU engine's time split of the last block (upload, wait, readback); None on the CPU.
    pub fn engine_timing(&self) -> Option<EngineTiming> {
        self.engine.timing()
    }
    /// ln of the evidence of the data so far, where the engine tracks it ([`Engine::ln_evidence`]).
    pub fn ln_evidence(&self) -> Option<f64> {
        self.engine.ln_evidence()
    }
    /// Samples processed so far.
    pub fn samples_done(&self) -> usize {
        self.samples_done
    }

    /// Processes `samples` in blocks of `block_len`; `on_block(samples_done, moments)` after each block.
    pub fn process(&mut self, samples: &[S], mut on_block: impl FnMut(usize, &Moments)) -> Result<Moments, BankError> {
        for (j, s) in samples.iter().enumerate() {
            if let Some(what) = s.invalid() {
                return Err(BankError::InvalidSample { index: self.samples_done + j, what });
            }
        }
        for block in samples.chunks(self.cfg.block_len) {
            if self.stop.is_requested() {
                return Err(BankError::Stopped);
            }
            self.last = self.engine.step_block(block)?;
            self.samples_done += block.len();
            on_block(self.samples_done, &self.last);
        }
        Ok(self.last)
    }

    /// The normalised posterior p_i over the grid (read back from the device on the GPU).
    pub fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        self.engine.posterior()
    }
    /// Each hypothesis' bias estimate [rad/s].
    pub fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        self.engine.biases()
    }
}
