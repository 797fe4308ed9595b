//! The backend factory: which [`Engine`] a [`Backend`] builds, and what each costs in memory.
use super::bias::{fast, reference};
#[cfg(feature = "gpu")]
use super::gpu;
use super::types::{BankConfig, BankError, Engine};
use super::Grid;

/// Where the bank's arithmetic runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// The f64 reference: simple loops, the oracle for every other engine.
    Reference,
    /// The fast f64 CPU engine: vectorised tiles, a steady-state shortcut, every core (`fast::FastEngine`).
    Cpu,
    /// The WGSL kernels through wgpu on the adapter it picks (`gpu::adapter::open`; f32; software adapters
    /// such as llvmpipe included).
    Gpu,
    /// A hardware GPU when there is one, else the CPU, with a note saying why (`Bank::note`). A
    /// software adapter (llvmpipe) is not chosen automatically: on this kind of machine the CPU engine is
    /// faster; `--backend gpu` still uses it.
    #[default]
    Auto,
}

impl Backend {
    /// Every backend, in the order the command line lists them.
    pub const ALL: [Backend; 4] = [Backend::Reference, Backend::Cpu, Backend::Gpu, Backend::Auto];

    /// One line on what this backend is (the command line's help for each value).
    pub fn help(self) -> &'static str {
        match self {
            Backend::Reference => "the f64 reference: simple loops, the oracle for every other engine",
            Backend::Cpu => "the fast f64 CPU engine: vectorised tiles, a steady-state shortcut, every core",
            Backend::Gpu => "the WGSL kernels through wgpu (f32; software adapters such as llvmpipe included)",
            Backend::Auto => "a hardware GPU when there is one, else the CPU, with a note saying why",
        }
    }

    /// The name the command line reads (`--backend NAME`).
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
            #[cfg(feature = "gpu")]
            Backend::Gpu => {
                let ctx = gpu::adapter::open()?;
                let note = software_note(&ctx);
                (Box::new(gpu::GpuEngine::with_context(ctx, grid, cfg, gpu::GpuOptions::default())?), note)
            }
            // the adapter opened once a process (`open_shared`): a command builds several banks (identify: the
            // pooled one and one per axis), and each opening enumerates the adapters and loads the driver
            // again (0.05-0.1 s each with llvmpipe installed)
            #[cfg(feature = "gpu")]
            Backend::Auto => match gpu::adapter::open_shared() {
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
            #[cfg(not(feature = "gpu"))]
            Backend::Gpu => return Err(super::GpuError::NotBuilt.into()),
            #[cfg(not(feature = "gpu"))]
            Backend::Auto => (Box::new(fast::FastEngine::new(grid, cfg)), None),
        })
    }
}

impl Backend {
    /// `Auto` decided once, for a run that builds many banks (the attitude search): the backend it picks
    /// (a hardware GPU, else the CPU) and the line saying which and why; other backends as they are.
    pub fn resolved(self) -> (Backend, Option<String>) {
        if self != Backend::Auto {
            return (self, None);
        }
        #[cfg(not(feature = "gpu"))]
        return (Backend::Cpu, None);
        #[cfg(feature = "gpu")]
        match gpu::adapter::open_shared() {
            Ok(ctx) if !ctx.is_software() || std::env::var_os("WGPU_ADAPTER_NAME").is_some() => {
                (Backend::Gpu, Some(format!("backend auto: using the GPU {}", ctx.describe())))
            }
            Ok(ctx) => (
                Backend::Cpu,
                Some(format!("backend auto: only a software adapter ({}) found; using the CPU (--backend gpu forces it)", ctx.describe())),
            ),
            Err(e) => (Backend::Cpu, Some(format!("backend auto: {e}; using the CPU"))),
        }
    }

    /// This backend's attitude-bank engine (`Reference` the oracle, `Cpu` the fast engine, `Gpu` the WGSL
    /// kernel, `Auto` a hardware GPU if there is one, else `Cpu`) of the 6-state filters or, where `start`
    /// has a calibration, of the calibrated ones, and for `Auto` and software adapters the line saying
    /// what was chosen.
    pub fn attitude_engine(
        self,
        grid: &Grid,
        cfg: &BankConfig,
        start: &super::attitude::AttitudeStart,
    ) -> Result<(super::attitude::AttitudeEngine, Option<String>), BankError> {
        use super::attitude::{fast::AttitudeFastEngine, reference::AttitudeReferenceEngine};
        let fast = || -> super::attitude::AttitudeEngine {
            match start.calibration {
                Some(cal) => super::attitude::fast_calibrated::engine(grid, cfg, start, cal),
                None => Box::new(AttitudeFastEngine::new(grid, cfg, start)),
            }
        };
        #[cfg(feature = "gpu")]
        let opts = gpu::GpuOptions::default();
        Ok(match self {
            Backend::Reference => match start.calibration {
                Some(cal) => (Box::new(AttitudeReferenceEngine::calibrated(grid, cfg, start, cal)), None),
                None => (Box::new(AttitudeReferenceEngine::new(grid, cfg, start)), None),
            },
            Backend::Cpu => (fast(), None),
            #[cfg(not(feature = "gpu"))]
            Backend::Gpu => return Err(super::GpuError::NotBuilt.into()),
            #[cfg(not(feature = "gpu"))]
            Backend::Auto => (fast(), None),
            #[cfg(feature = "gpu")]
            Backend::Gpu => {
                let ctx = gpu::adapter::open_shared()?;
                let note = software_note(&ctx);
                (Box::new(gpu::AttitudeGpuEngine::with_context(ctx, grid, cfg, start, opts)?), note)
            }
            // the adapter opened once a process (`open_shared`): a command builds several banks (identify: the
            // pooled one and one per axis), and each opening enumerates the adapters and loads the driver
            // again (0.05-0.1 s each with llvmpipe installed)
            #[cfg(feature = "gpu")]
            Backend::Auto => match gpu::adapter::open_shared() {
                Ok(ctx) if !ctx.is_software() || std::env::var_os("WGPU_ADAPTER_NAME").is_some() => {
                    let what = ctx.describe();
                    (
                        Box::new(gpu::AttitudeGpuEngine::with_context(ctx, grid, cfg, start, opts)?),
                        Some(format!("backend auto: using the GPU {what}")),
                    )
                }
                _ => (fast(), None),
            },
        })
    }

    /// Host memory per hypothesis of the attitude bank \[bytes\].
    pub fn attitude_bytes_per_hypothesis(self) -> u64 {
        use super::attitude::{fast, reference};
        16 + 8
            + match self {
                Backend::Reference => reference::BYTES_PER_HYPOTHESIS as u64,
                _ => fast::BYTES_PER_HYPOTHESIS as u64,
            }
    }
}

/// One line when `--backend gpu` got a software adapter, which runs the kernels on the CPU (much slower
/// than the `cpu` engine; through OpenGL, slower still than through Vulkan).
#[cfg(feature = "gpu")]
pub(crate) fn software_note(ctx: &gpu::GpuContext) -> Option<String> {
    let gl = ctx.info.backend == wgpu::Backend::Gl;
    (ctx.is_software() || gl).then(|| {
        format!(
            "backend gpu: {} is a {}adapter{}; the cpu backend is faster on this machine",
            ctx.describe(),
            if ctx.is_software() { "software (CPU) " } else { "" },
            if gl { " reached through OpenGL (no Vulkan driver found), much slower than through Vulkan" } else { "" }
        )
    })
}

impl Backend {
    /// Host memory per hypothesis \[bytes\] while the bank runs: the engine's state, the grid's (Q, R) in f64
    /// (16 B) and the posterior read out at the end (8 B). `Auto` counts the larger of its two choices.
    pub fn host_bytes_per_hypothesis(self) -> u64 {
        const GRID_AND_POSTERIOR: u64 = 16 + 8;
        GRID_AND_POSTERIOR
            + match self {
                Backend::Reference => reference::BYTES_PER_HYPOTHESIS as u64,
                Backend::Cpu | Backend::Auto => fast::BYTES_PER_HYPOTHESIS as u64,
                // one f32 column read back at a time
                Backend::Gpu => 4,
            }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Backend {
    type Err = String;
    /// A backend by its [`Backend::name`].
    fn from_str(s: &str) -> Result<Backend, String> {
        Backend::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .ok_or_else(|| format!("unknown backend '{s}' (one of {})", Backend::ALL.map(|b| b.name()).join(", ")))
    }
}
