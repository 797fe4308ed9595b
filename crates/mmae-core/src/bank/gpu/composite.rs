//! The GPU engine of the composite-model bank ([`crate::bank::composite`]): `shaders/composite/step.wgsl`
//! over the hypotheses in f32 SoA columns, chunked to the adapter's buffer limits, one submission per
//! block of readings; the four sum columns are read back once at the end and combined in f64. A bank
//! of five-state hypotheses gets the fifth state's columns and the kernel's `FIVE` branch; any other
//! runs the four-state kernel as before.
//!
//! Decision: unlike the streaming bias bank, whose log-sum-exp runs on the GPU every block, this batch
//! bank's log-sum-exp is taken on the host after the one readback (16 bytes per hypothesis). Each
//! hypothesis' ln L needs terms of 1e6-1e7 nats on long records (n ln rm, the bias' Sherman-Morrison
//! term) that f32 cannot add to the O(1) precision the normalisation needs; the f64 combination is O(N)
//! and negligible beside the O(N x n) filter work.
use super::adapter::{self, GpuContext};
use super::shaders;
use crate::bank::composite::filter::Sums;
use crate::bank::GpuError;
use crate::model::composite::StateSpace;

/// f32 columns per hypothesis of up to four states (see the kernel: a, c, P (10), sums, h, f, w, m, rm,
/// lref, rot).
pub const COLUMNS: usize = 41;
/// With a fifth state (the kernel's override `FIVE`): its a4, c4, u (4), p44, h4, f4, w4, m4 after those.
pub const COLUMNS_FIVE: usize = 52;
/// Covariance steps the host runs to get each hypothesis' centring reference lref = ln(S / rm).
const LREF_STEPS: usize = 64;
const COL_SUMS: usize = 18;
const COL_P: usize = 8;
const COL_H: usize = 22;
const COL_F: usize = 26;
const COL_W: usize = 30;
const COL_M: usize = 34;
const COL_RM: usize = 38;
const COL_LREF: usize = 39;
const COL_ROT: usize = 40;
const COL_P44: usize = 47;
const COL_H4: usize = 48;
const COL_F4: usize = 49;
const COL_W4: usize = 50;
const COL_M4: usize = 51;
const WG: usize = 256;
/// Device bytes per hypothesis (at the most states).
pub const BYTES_PER_HYPOTHESIS: usize = COLUMNS_FIVE * 4;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct CompositeParams {
    n: u32,
    stride: u32,
    k: u32,
    _pad: u32,
}

struct Chunk {
    start: usize,
    n: usize,
    stride: usize,
    state: wgpu::Buffer,
    params: wgpu::Buffer,
    group: wgpu::BindGroup,
}

/// Log-likelihood of each hypothesis over one axis' readings `z` (NaN = missing) on the adapter
/// [`adapter::open`] picks; `on_progress(done)` counts hypotheses (scaled by the readings done). Returns
/// the values, the engine's name and the software-adapter note.
pub fn log_likelihoods(
    hyps: &[StateSpace],
    z: &[f64],
    p0: f64,
    on_progress: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<f64>, String, Option<String>), GpuError> {
    let ctx = adapter::open()?;
    let note = crate::bank::backend::software_note(&ctx);
    let ll = run(&ctx, hyps, z, p0, None, on_progress)?;
    Ok((ll, format!("gpu {}", ctx.describe()), note))
}

/// The initial state of one chunk's hypotheses `hyps` (with their `lref`), `columns` f32 columns of `stride`
/// lanes each, as shaders/composite/step.wgsl reads them: the model's h, F, w, m and P's diagonal, rm, lref
/// and the rotation; the fifth state's where a hypothesis has five. Everything else starts at zero.
fn state_columns(hyps: &[StateSpace], lref: &[f64], columns: usize, stride: usize) -> Vec<f32> {
    let mut cols = vec![0f32; columns * stride];
    for (l, ss) in hyps.iter().enumerate() {
        let mut put = |c: usize, v: f64| cols[c * stride + l] = v as f32;
        for j in 0..ss.n.min(4) {
            put(COL_H + j, ss.h[j]);
            put(COL_F + j, ss.f[j]);
            put(COL_W + j, ss.w[j]);
            put(COL_M + j, ss.m[j]);
        }
        // P's diagonal in the upper triangle's row-major order (p00, p11, p22, p33)
        for (j, c) in [0usize, 4, 7, 9].iter().enumerate().take(ss.n) {
            put(COL_P + *c, ss.p0[j]);
        }
        put(COL_RM, ss.rm);
        put(COL_LREF, lref[l]);
        put(COL_ROT, ss.rot);
        if ss.n == 5 {
            put(COL_H4, ss.h[4]);
            put(COL_F4, ss.f[4]);
            put(COL_W4, ss.w[4]);
            put(COL_M4, ss.m[4]);
            put(COL_P44, ss.p0[4]);
            // a4, c4 and the cross-covariance u (columns 41-46) start at zero
        }
    }
    cols
}

/// [`log_likelihoods`] on an opened context; `max_chunk` caps the hypotheses per chunk (tests use it to
/// exercise the split).
pub fn run(
    ctx: &GpuContext,
    hyps: &[StateSpace],
    z: &[f64],
    p0: f64,
    max_chunk: Option<usize>,
    on_progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<f64>, GpuError> {
    use wgpu::BufferUsages as U;
    let dev = &ctx.device;
    let lim = &ctx.limits;
    let max_bytes = lim.max_storage_buffer_binding_size.min(lim.max_buffer_size);
    // the fifth state's columns and kernel branch only where a hypothesis has five states
    let five = hyps.iter().any(|ss| ss.n == 5);
    let columns = if five { COLUMNS_FIVE } else { COLUMNS };
    let mut cap = ((max_bytes as usize / (columns * 4)) / WG * WG).min(lim.max_compute_workgroups_per_dimension as usize * WG);
    if let Some(m) = max_chunk {
        cap = cap.min(m.max(WG));
    }
    if cap == 0 {
        return Err(GpuError::TooLarge { needed: (columns * 4 * WG) as u64, limit: max_bytes });
    }
    // readings centred by their mean (undone in f64 below), so f32 holds the innovations' digits
    let finite: Vec<f64> = z.iter().copied().filter(|v| v.is_finite()).collect();
    let centre = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
    let n_valid = finite.len() as f64;
    // readings per submission: about 2^26 hypothesis-steps, so one dispatch stays short on any device
    let per_block = (((1usize << 26) / hyps.len().max(1)).clamp(64, 16_384)).min(z.len().max(1));
    let sample_bytes = (per_block * 8) as u64;
    if sample_bytes > max_bytes {
        return Err(GpuError::TooLarge { needed: sample_bytes, limit: max_bytes });
    }
    let kernel = shaders::find("composite/step").expect("registered");
    let src = shaders::join(kernel.source).expect("embedded shaders are registered");
    let module =
        dev.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(kernel.name), source: wgpu::ShaderSource::Wgsl(src.into()) });
    let layout = super::bind_group_layout(dev, kernel);
    let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(kernel.name),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(kernel.name),
        layout: Some(&pl),
        module: &module,
        entry_point: Some("main"),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants: &[("FIVE", if five { 1.0 } else { 0.0 })],
            ..Default::default()
        },
        cache: None,
    });
    let samples = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("composite samples"),
        size: sample_bytes,
        usage: U::STORAGE | U::COPY_DST,
        mapped_at_creation: false,
    });
    // lref per hypothesis: ln(S / rm) after LREF_STEPS covariance steps (the data do not enter S)
    let lref: Vec<f64> = {
        use rayon::prelude::*;
        hyps.par_iter()
            .map(|ss| {
                let s = crate::bank::composite::filter::innovation_variance_after(ss, LREF_STEPS);
                ((s / ss.rm) as f32 as f64).ln() as f32 as f64
            })
            .collect()
    };
    let mut chunks = Vec::new();
    let mut start = 0;
    while start < hyps.len() {
        let n = cap.min(hyps.len() - start);
        let stride = n.div_ceil(WG) * WG;
        let cols = state_columns(&hyps[start..start + n], &lref[start..start + n], columns, stride);
        let state = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("composite state"),
            size: (cols.len() * 4) as u64,
            usage: U::STORAGE | U::COPY_DST | U::COPY_SRC,
            mapped_at_creation: false,
        });
        ctx.queue.write_buffer(&state, 0, bytemuck::cast_slice(&cols));
        let params = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("composite params"),
            size: std::mem::size_of::<CompositeParams>() as u64,
            usage: U::UNIFORM | U::COPY_DST,
            mapped_at_creation: false,
        });
        let group = super::bind_group(dev, kernel, &layout, &[("params", &params), ("state", &state), ("samples", &samples)]);
        chunks.push(Chunk { start, n, stride, state, params, group });
        start += n;
    }
    let timeout = super::GpuOptions::default().poll_timeout;
    let mut packed: Vec<[f32; 2]> = Vec::with_capacity(per_block);
    for (b, block) in z.chunks(per_block).enumerate() {
        packed.clear();
        packed.extend(block.iter().map(|v| if v.is_finite() { [(v - centre) as f32, 1.0] } else { [0.0, 0.0] }));
        ctx.queue.write_buffer(&samples, 0, bytemuck::cast_slice(&packed));
        // each chunk has its own params buffer, so all their writes land before the one submission
        let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("composite block") });
        for c in &chunks {
            let p = CompositeParams { n: c.n as u32, stride: c.stride as u32, k: block.len() as u32, _pad: 0 };
            ctx.queue.write_buffer(&c.params, 0, bytemuck::bytes_of(&p));
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("composite/step"), timestamp_writes: None });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &c.group, &[]);
            pass.dispatch_workgroups(c.stride.div_ceil(WG) as u32, 1, 1);
        }
        let idx = ctx.queue.submit(Some(enc.finish()));
        ctx.wait(Some(idx), timeout)?;
        on_progress(((b + 1) * per_block).min(z.len()) * hyps.len() / z.len().max(1));
    }
    // read the four sum columns of each chunk and combine in f64
    let mut out = vec![0f64; hyps.len()];
    for c in &chunks {
        let data = ctx.read_back(&c.state, (COL_SUMS * c.stride * 4) as u64, (4 * c.stride * 4) as u64, timeout)?;
        for l in 0..c.n {
            let ss = &hyps[c.start + l];
            let (sln, see, sex, sxx) =
                (data[l] as f64, data[c.stride + l] as f64, data[2 * c.stride + l] as f64, data[3 * c.stride + l] as f64);
            let rm = ss.rm as f32 as f64;
            let ee0 = see + n_valid; // sum e'^2 / S of the centred readings
            let sums = Sums {
                n: n_valid,
                ln_s: n_valid * (rm.ln() + lref[c.start + l]) + sln,
                ee: ee0 + 2.0 * centre * sex + centre * centre * sxx,
                ex: sex + centre * sxx,
                xx: sxx,
            };
            out[c.start + l] = sums.log_likelihood(p0);
        }
    }
    Ok(out)
}
