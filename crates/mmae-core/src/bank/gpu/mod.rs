//! The GPU engine: the bank's hypotheses in structure-of-arrays storage buffers, stepped and reduced by
//! the WGSL kernels in shaders/ through wgpu. Per block (bank module docs), one submission runs
//! `step` (every chunk) -> `reduce_lse` -> `moments` (every chunk) -> `reduce_moments`, and only the
//! 80-byte [`layout::Totals`] comes back. The full posterior and the biases are read only when asked.
//!
//! Buffers: per chunk a state buffer (7 f32 columns) and a uniform [`layout::Params`]; shared by all
//! chunks the block's samples, the partial records and the totals: at most 4 storage buffers per stage
//! (the downlevel limit). A bank larger than `max_storage_buffer_binding_size` / `max_buffer_size` is
//! split into chunks whose partials meet in the level-2 kernels.
pub mod adapter;
pub mod composite;

#[doc(hidden)]
pub mod layout;
#[doc(hidden)]
pub mod mirror;
#[doc(hidden)]
pub mod shaders;

use std::time::{Duration, Instant};

use layout::*;

use super::grid::Grid;
use super::types::{BankConfig, BankError, Engine, EngineTiming, Moments, Sample};
pub use super::GpuError;
pub use adapter::GpuContext;

/// GPU engine settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuOptions {
    /// At most this many hypotheses per chunk (None: as many as the adapter's limits allow). Tests set it
    /// small to exercise the split path.
    pub max_chunk: Option<usize>,
    /// How long one block may take before [`GpuError::Timeout`].
    pub poll_timeout: Duration,
}

impl Default for GpuOptions {
    /// Poll timeout 300 s, or MMAE_GPU_TIMEOUT_S seconds.
    fn default() -> Self {
        let s = std::env::var("MMAE_GPU_TIMEOUT_S").ok().and_then(|v| v.parse::<f64>().ok()).filter(|v| *v > 0.0).unwrap_or(300.0);
        GpuOptions { max_chunk: None, poll_timeout: Duration::from_secs_f64(s) }
    }
}

struct ChunkBufs {
    chunk: Chunk,
    state: wgpu::Buffer,
    params: wgpu::Buffer,
    step: wgpu::BindGroup,
    moments: wgpu::BindGroup,
}

/// The most samples one dispatch of the calibrated kernel (shaders/attitude/calibrated.wgsl) walks; a
/// longer block is run as several dispatches (each its own step, reductions and totals read back).
/// Why: llvmpipe, the software adapter the tests run on, ends an invocation's loops after 65,535 loop
/// iterations in all (gallivm's `LP_MAX_TGSI_LOOP_ITERATIONS`, one counter for every loop of the
/// invocation). The 6-state kernel's loops have constant bounds and are unrolled, leaving only the loop
/// over samples; the calibrated kernel's have the run-time state count N as bound, and at N = 15 with a
/// star reading at every sample take at most 437 iterations a sample (276 in the propagation, 160 in
/// the update, the sample loop's own), so 128 samples and the 129 columns loaded and stored stay below
/// 65,535 (56,200). Measured on llvmpipe: one dispatch of 517 samples of the 9-state filters (about 124
/// iterations each) went wrong, 516 did not. Hardware drivers have no such limit; there the cost is a
/// readback of the 80-byte totals per 128 samples.
pub const CALIBRATED_SAMPLES_PER_DISPATCH: usize = 128;

/// Which hypothesis filter the GPU bank runs.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// The paper's scalar bias filter (shaders/bias/step.wgsl).
    Bias,
    /// The attitude EKF (shaders/attitude/step.wgsl), or with a calibration the calibrated filters
    /// (shaders/attitude/calibrated.wgsl).
    Attitude(crate::bank::attitude::AttitudeStart),
}

impl Kind {
    fn step_kernel(&self) -> &'static str {
        match self {
            Kind::Bias => "bias/step",
            Kind::Attitude(start) if start.calibration.is_some() => "attitude/calibrated",
            Kind::Attitude(_) => "attitude/step",
        }
    }
    fn columns(&self) -> usize {
        match self {
            Kind::Bias => N_COLS,
            Kind::Attitude(start) => attitude_cols(start),
        }
    }
    /// The most samples one dispatch of the step kernel walks ([`CALIBRATED_SAMPLES_PER_DISPATCH`]).
    fn max_samples_per_dispatch(&self) -> usize {
        match self {
            Kind::Attitude(start) if start.calibration.is_some() => CALIBRATED_SAMPLES_PER_DISPATCH,
            _ => usize::MAX,
        }
    }
    fn vec4_per_sample(&self) -> usize {
        match self {
            Kind::Bias => 1,
            Kind::Attitude(_) => 2,
        }
    }
    fn initial_state(&self, grid: &Grid, cfg: &BankConfig, c: &Chunk) -> Vec<f32> {
        match self {
            Kind::Bias => initial_state(grid, cfg, c),
            Kind::Attitude(start) => initial_attitude_state(grid, c, start),
        }
    }
    fn params(&self, scales: &Scales, c: &Chunk, n_parts: usize, k: usize) -> Params {
        let mut p = scales.params(c, n_parts, k);
        if let Kind::Attitude(start) = self {
            attitude_params(&mut p, start);
        }
        p
    }
}

/// The bias bank on the GPU: the WGSL kernels of `shaders/bias` and `shaders/reductions` (f32).
pub struct GpuEngine {
    kind: Kind,
    ctx: GpuContext,
    scales: Scales,
    chunks: Vec<ChunkBufs>,
    n_parts: usize,
    samples: wgpu::Buffer,
    sample_cap: usize,
    totals: wgpu::Buffer,
    staging: wgpu::Buffer,
    pipelines: [wgpu::ComputePipeline; 4],
    reduce_lse: wgpu::BindGroup,
    reduce_moments: wgpu::BindGroup,
    last_k: usize,
    tot: Totals,
    /// Bias centre c of the stored state [rad/s] (see step.wgsl).
    centre: [f64; 3],
    packed: Vec<[f32; 4]>,
    opts: GpuOptions,
    timing: EngineTiming,
}

/// The bind-group layout of kernel `k`, from its binding table ([`shaders::KERNELS`]).
fn bind_group_layout(dev: &wgpu::Device, k: &shaders::Kernel) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = k
        .bindings
        .iter()
        .map(|b| wgpu::BindGroupLayoutEntry {
            binding: b.slot,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: match b.access {
                    shaders::Access::Uniform => wgpu::BufferBindingType::Uniform,
                    shaders::Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                    shaders::Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(k.name), entries: &entries })
}

/// Kernel `k`'s bind group: each binding of its table gets the buffer of the same name from `named`.
fn bind_group(dev: &wgpu::Device, k: &shaders::Kernel, layout: &wgpu::BindGroupLayout, named: &[(&str, &wgpu::Buffer)]) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = k
        .bindings
        .iter()
        .map(|b| {
            let (_, buf) =
                named.iter().find(|(n, _)| *n == b.name).unwrap_or_else(|| panic!("kernel {}: no buffer named {}", k.name, b.name));
            wgpu::BindGroupEntry { binding: b.slot, resource: buf.as_entire_binding() }
        })
        .collect();
    dev.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(k.name), layout, entries: &entries })
}

impl GpuEngine {
    /// Opens the adapter chosen by [`adapter::open`] and uploads the bank.
    pub fn new(grid: &Grid, cfg: &BankConfig, opts: GpuOptions) -> Result<GpuEngine, GpuError> {
        GpuEngine::with_context(adapter::open()?, grid, cfg, opts)
    }

    /// The bank of `grid` on an opened device; fails where the bank does not fit its buffers.
    pub fn with_context(ctx: GpuContext, grid: &Grid, cfg: &BankConfig, opts: GpuOptions) -> Result<GpuEngine, GpuError> {
        GpuEngine::build(ctx, grid, cfg, opts, Kind::Bias)
    }

    /// The bank for either hypothesis-filter kind: the kind picks the step kernel, the state columns, the
    /// initial state and the sample packing; chunking, buffers, the reductions and the readback are shared.
    fn build(ctx: GpuContext, grid: &Grid, cfg: &BankConfig, opts: GpuOptions, kind: Kind) -> Result<GpuEngine, GpuError> {
        use wgpu::BufferUsages as U;
        let dev = &ctx.device;
        let lim = &ctx.limits;
        let ncols = kind.columns();
        let max_bytes = lim.max_storage_buffer_binding_size.min(lim.max_buffer_size);
        let mut max_chunk = max_chunk_for_cols(max_bytes, lim.max_compute_workgroups_per_dimension, ncols);
        if let Some(m) = opts.max_chunk {
            max_chunk = max_chunk.min(m.max(WG));
        }
        let chunks = plan_chunks(grid.len(), max_chunk);
        let n_parts: usize = chunks.iter().map(|c| c.workgroups()).sum();
        let parts_bytes = (n_parts * std::mem::size_of::<Partial>()) as u64;
        if parts_bytes > max_bytes {
            return Err(GpuError::TooLarge { needed: parts_bytes, limit: max_bytes });
        }
        let scales = Scales::new(grid, cfg);
        let sample_cap = cfg.block_len.clamp(1, kind.max_samples_per_dispatch());
        let sample_bytes = (sample_cap * 16 * kind.vec4_per_sample()) as u64;
        if sample_bytes > max_bytes {
            return Err(GpuError::TooLarge { needed: sample_bytes, limit: max_bytes });
        }
        let mk = |label: &str, size: u64, usage: U| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let samples = mk("samples", sample_bytes, U::STORAGE | U::COPY_DST);
        let parts = mk("partials", parts_bytes, U::STORAGE);
        let totals = mk("totals", std::mem::size_of::<Totals>() as u64, U::STORAGE | U::COPY_DST | U::COPY_SRC);
        let staging = mk("totals readback", std::mem::size_of::<Totals>() as u64, U::MAP_READ | U::COPY_DST);

        let kernels = [kind.step_kernel(), "reductions/reduce_lse", "reductions/moments", "reductions/reduce_moments"]
            .map(|n| shaders::find(n).expect("embedded shaders are registered"));
        let layouts = kernels.map(|k| bind_group_layout(dev, k));
        let pipelines = [0, 1, 2, 3].map(|i| {
            let k = kernels[i];
            let src = shaders::join(k.source).expect("embedded shaders are registered");
            let module = dev
                .create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(k.name), source: wgpu::ShaderSource::Wgsl(src.into()) });
            let layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(k.name),
                bind_group_layouts: &[Some(&layouts[i])],
                immediate_size: 0,
            });
            dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(k.name),
                layout: Some(&layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            })
        });

        let mut bufs = Vec::with_capacity(chunks.len());
        for c in &chunks {
            let st = kind.initial_state(grid, cfg, c);
            let state = mk("state", (ncols * c.stride * 4) as u64, U::STORAGE | U::COPY_DST | U::COPY_SRC);
            ctx.queue.write_buffer(&state, 0, bytemuck::cast_slice(&st));
            let params = mk("params", std::mem::size_of::<Params>() as u64, U::UNIFORM | U::COPY_DST);
            ctx.queue.write_buffer(&params, 0, bytemuck::bytes_of(&kind.params(&scales, c, n_parts, sample_cap)));
            let named = [("params", &params), ("state", &state), ("samples", &samples), ("parts", &parts), ("tot", &totals)];
            let step = bind_group(dev, kernels[0], &layouts[0], &named);
            let moments = bind_group(dev, kernels[2], &layouts[2], &named);
            bufs.push(ChunkBufs { chunk: *c, state, params, step, moments });
        }
        let level2 = |i: usize| {
            let named = [("params", &bufs[0].params), ("parts", &parts), ("tot", &totals)];
            bind_group(dev, kernels[i], &layouts[i], &named)
        };
        let reduce_lse = level2(1);
        let reduce_moments = level2(3);
        let tot = scales.initial_totals();
        ctx.queue.write_buffer(&totals, 0, bytemuck::bytes_of(&tot));
        let eng = GpuEngine {
            kind,
            scales,
            chunks: bufs,
            n_parts,
            samples,
            sample_cap,
            totals,
            staging,
            pipelines,
            reduce_lse,
            reduce_moments,
            last_k: sample_cap,
            tot,
            centre: [0.0; 3],
            packed: Vec::with_capacity(sample_cap),
            opts,
            timing: EngineTiming::default(),
            ctx,
        };
        eng.wait(None)?;
        Ok(eng)
    }

    fn wait(&self, index: Option<wgpu::SubmissionIndex>) -> Result<(), GpuError> {
        self.ctx.wait(index, self.opts.poll_timeout)
    }

    fn read_back(&self, src: &wgpu::Buffer, offset: u64, bytes: u64) -> Result<Vec<f32>, GpuError> {
        self.ctx.read_back(src, offset, bytes, self.opts.poll_timeout)
    }

    /// One column (`col`) of every chunk's state, in global hypothesis order.
    fn column(&self, col: usize) -> Result<Vec<f32>, GpuError> {
        let mut out = Vec::new();
        for c in &self.chunks {
            let off = (col * c.chunk.stride * 4) as u64;
            let bytes = (c.chunk.n * 4) as u64;
            out.extend_from_slice(&self.read_back(&c.state, off, bytes)?[..c.chunk.n]);
        }
        Ok(out)
    }

    fn run_block(&mut self, block: &[Sample]) -> Result<Moments, GpuError> {
        let t0 = Instant::now();
        self.centre = next_centre(self.centre, &self.tot);
        pack_samples(block, self.centre, &mut self.packed);
        self.dispatch(block.len(), t0)
    }

    fn run_attitude_block(&mut self, block: &[crate::bank::attitude::AttitudeSample]) -> Result<Moments, GpuError> {
        let t0 = Instant::now();
        pack_attitude_samples(block, &mut self.packed);
        self.dispatch(block.len(), t0)
    }

    /// One block of `k` packed samples: upload, the four kernels, the totals back.
    fn dispatch(&mut self, k: usize, t0: Instant) -> Result<Moments, GpuError> {
        let q = &self.ctx.queue;
        if !self.packed.is_empty() {
            q.write_buffer(&self.samples, 0, bytemuck::cast_slice(&self.packed));
        }
        if k != self.last_k {
            for c in &self.chunks {
                q.write_buffer(&c.params, 0, bytemuck::bytes_of(&self.kind.params(&self.scales, &c.chunk, self.n_parts, k)));
            }
            self.last_k = k;
        }
        let mut enc = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("block") });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("block"), timestamp_writes: None });
            pass.set_pipeline(&self.pipelines[0]);
            for c in &self.chunks {
                pass.set_bind_group(0, &c.step, &[]);
                pass.dispatch_workgroups(c.chunk.workgroups() as u32, 1, 1);
            }
            pass.set_pipeline(&self.pipelines[1]);
            pass.set_bind_group(0, &self.reduce_lse, &[]);
            pass.dispatch_workgroups(1, 1, 1);
            pass.set_pipeline(&self.pipelines[2]);
            for c in &self.chunks {
                pass.set_bind_group(0, &c.moments, &[]);
                pass.dispatch_workgroups(c.chunk.workgroups() as u32, 1, 1);
            }
            pass.set_pipeline(&self.pipelines[3]);
            pass.set_bind_group(0, &self.reduce_moments, &[]);
            pass.dispatch_workgroups(1, 1, 1);
        }
        let bytes = std::mem::size_of::<Totals>() as u64;
        enc.copy_buffer_to_buffer(&self.totals, 0, &self.staging, 0, bytes);
        let t1 = Instant::now();
        let idx = q.submit([enc.finish()]);
        let (raw, t2) = self.ctx.map_and_copy(&self.staging, bytes, idx, self.opts.poll_timeout)?;
        self.timing =
            EngineTiming { upload_s: (t1 - t0).as_secs_f64(), gpu_s: (t2 - t1).as_secs_f64(), readback_s: t2.elapsed().as_secs_f64() };
        // read, not cast in place: a Vec<u8> carries no alignment for Totals
        self.tot = bytemuck::pod_read_unaligned::<Totals>(&raw);
        // the attitude kind stores biases absolute: its centre stays 0
        let m = self.scales.moments(&self.tot, self.centre);
        if !(m.q_mean.is_finite() && m.r_mean.is_finite() && self.tot.s.is_finite() && self.tot.s > 0.0) {
            return Err(GpuError::Validation(format!("non-finite totals after the block: {:?}", self.tot)));
        }
        Ok(m)
    }
}

impl Engine for GpuEngine {
    fn name(&self) -> String {
        let split = if self.chunks.len() > 1 { format!(", {} chunks", self.chunks.len()) } else { String::new() };
        format!("gpu: {}{split}", self.ctx.describe())
    }

    fn step_block(&mut self, block: &[Sample]) -> Result<Moments, BankError> {
        // Bank never passes more than block_len samples; a longer slice is split, an empty one still
        // normalises (the reduction-only case the benches time)
        if block.is_empty() {
            return self.run_block(block).map_err(BankError::Gpu);
        }
        let mut last = Moments::default();
        for piece in block.chunks(self.sample_cap) {
            last = self.run_block(piece).map_err(BankError::Gpu)?;
        }
        Ok(last)
    }

    fn timing(&self) -> Option<EngineTiming> {
        Some(self.timing)
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        let lw = self.column(COL_LW).map_err(BankError::Gpu)?;
        Ok(lw.iter().map(|&x| self.scales.posterior_of(x, &self.tot)).collect())
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        let cols: Vec<Vec<f32>> =
            [COL_BX, COL_BY, COL_BZ].iter().map(|&c| self.column(c)).collect::<Result<_, _>>().map_err(BankError::Gpu)?;
        Ok((0..cols[0].len()).map(|i| std::array::from_fn(|a| cols[a][i] as f64 + self.centre[a])).collect())
    }
}

/// The attitude bank on the GPU: the shared host engine with the attitude kind's step kernel
/// (shaders/attitude/step.wgsl, or shaders/attitude/calibrated.wgsl where the start has a calibration;
/// f32, tolerances in tests/gpu.rs).
pub struct AttitudeGpuEngine {
    engine: GpuEngine,
    /// ln of the evidence so far (see [`Engine::ln_evidence`]), from the totals of each block.
    ln_evidence: f64,
}

impl AttitudeGpuEngine {
    /// Opens the adapter chosen by [`adapter::open`] and uploads the bank.
    pub fn new(grid: &Grid, cfg: &BankConfig, start: &crate::bank::attitude::AttitudeStart, opts: GpuOptions) -> Result<Self, GpuError> {
        AttitudeGpuEngine::with_context(adapter::open()?, grid, cfg, start, opts)
    }
    /// The attitude bank of `grid` on an opened device, every filter started at `start`.
    pub fn with_context(
        ctx: GpuContext,
        grid: &Grid,
        cfg: &BankConfig,
        start: &crate::bank::attitude::AttitudeStart,
        opts: GpuOptions,
    ) -> Result<Self, GpuError> {
        Ok(AttitudeGpuEngine { engine: GpuEngine::build(ctx, grid, cfg, opts, Kind::Attitude(*start))?, ln_evidence: 0.0 })
    }

    /// One block, and its evidence increment. The kernel's raw log weights are lw0 + ll with
    /// lw0 = normalised + (sub' - quant(sub')) + (post' - quant(post')) (the previous block's totals, no
    /// floor), so ln p(block | earlier) = sub - (sub' - shift') - (post' - post_shift'); the Student-t's
    /// constant, left out by the kernel, is added per star update.
    fn block(&mut self, piece: &[crate::bank::attitude::AttitudeSample]) -> Result<Moments, GpuError> {
        let prev = self.engine.tot;
        let m = self.engine.run_attitude_block(piece)?;
        let t = &self.engine.tot;
        let mut inc = t.sub as f64 - (prev.sub as f64 - prev.shift as f64) - (prev.post as f64 - prev.post_shift as f64);
        if let Kind::Attitude(start) = &self.engine.kind {
            if let crate::bank::attitude::InnovationLikelihood::StudentT { nu } = start.likelihood {
                use crate::bank::attitude::ln_gamma;
                let c = ln_gamma(0.5 * (nu + 3.0)) - ln_gamma(0.5 * nu) - 1.5 * (nu * std::f64::consts::PI).ln();
                inc += c * piece.iter().filter(|s| s.star.is_some()).count() as f64;
            }
        }
        self.ln_evidence += inc;
        Ok(m)
    }
}

impl Engine<crate::bank::attitude::AttitudeSample> for AttitudeGpuEngine {
    fn name(&self) -> String {
        format!("{} (attitude EKF)", self.engine.name())
    }
    fn step_block(&mut self, block: &[crate::bank::attitude::AttitudeSample]) -> Result<Moments, BankError> {
        let cap = self.engine.sample_cap;
        if block.is_empty() {
            return self.block(block).map_err(BankError::Gpu);
        }
        let mut last = Moments::default();
        for piece in block.chunks(cap) {
            last = self.block(piece).map_err(BankError::Gpu)?;
        }
        Ok(last)
    }
    fn ln_evidence(&self) -> Option<f64> {
        Some(self.ln_evidence)
    }
    fn timing(&self) -> Option<EngineTiming> {
        Some(self.engine.timing)
    }
    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        self.engine.posterior()
    }
    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        self.engine.biases()
    }
}
