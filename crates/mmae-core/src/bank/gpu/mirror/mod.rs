//! The f32 CPU mirror of each shader: the same arithmetic in the same order (per-hypothesis loops, the
//! loop-carried sum, the WG-wide shared-memory trees, the level-2 strided walk), so the GPU can be checked number
//! for number without the f64 reference's different rounding. Only exp/ln implementations and the GPU
//! compiler's fused multiply-adds differ; tests/gpu.rs bounds the effect (1e-5 relative on the moments).
//!
//! One file per shader, with the shader's name (vello's layout): `step`, `reduce_lse`, `moments`,
//! `reduce_moments`, and [`shared`] for shaders/shared/bank_layout.wgsl. This file runs them in the
//! GPU engine's block order as an [`Engine`].
pub mod attitude_step;
pub mod moments;
pub mod reduce_lse;
pub mod reduce_moments;
pub mod shared;
pub mod step;

pub use attitude_step::attitude_step;
pub use moments::moments;
pub use reduce_lse::reduce_lse;
pub use reduce_moments::reduce_moments;
pub use shared::{ln_acc, quant};
pub use step::step;

use super::layout::*;
use crate::bank::grid::Grid;
use crate::bank::types::{BankConfig, BankError, Engine, Moments, Sample};

/// The GPU engine's block sequence run on the CPU with the mirrored kernels (an [`Engine`], used by tests).
pub struct MirrorEngine {
    scales: Scales,
    chunks: Vec<Chunk>,
    n_parts: usize,
    states: Vec<Vec<f32>>,
    parts: Vec<Partial>,
    tot: Totals,
    /// Bias centre c of the stored state [rad/s] (see step.wgsl).
    centre: [f64; 3],
    packed: Vec<[f32; 4]>,
    /// The attitude kind's start (None: the bias kind).
    attitude: Option<crate::bank::attitude::AttitudeStart>,
}

impl MirrorEngine {
    /// The attitude kind's mirror (shaders/attitude/step.wgsl and the shared reductions).
    pub fn attitude(grid: &Grid, cfg: &BankConfig, start: &crate::bank::attitude::AttitudeStart, max_chunk: usize) -> MirrorEngine {
        let mut e = MirrorEngine::new(grid, cfg, max_chunk);
        e.states = e.chunks.iter().map(|c| initial_attitude_state(grid, c, start)).collect();
        e.attitude = Some(*start);
        e
    }

    /// The block sequence on the packed samples (`k` of them).
    fn run(&mut self, k: usize) -> Moments {
        let ps: Vec<Params> = self
            .chunks
            .iter()
            .map(|c| {
                let mut p = self.scales.params(c, self.n_parts, k);
                if let Some(st) = &self.attitude {
                    attitude_params(&mut p, st);
                }
                p
            })
            .collect();
        for (c, st) in self.states.iter_mut().enumerate() {
            if self.attitude.is_some() {
                attitude_step(&ps[c], st, &self.packed, &mut self.parts, &self.tot);
            } else {
                step(&ps[c], st, &self.packed, &mut self.parts, &self.tot);
            }
        }
        reduce_lse(&ps[0], &self.parts, &mut self.tot);
        for (c, st) in self.states.iter().enumerate() {
            moments(&ps[c], st, &mut self.parts, &self.tot);
        }
        reduce_moments(&ps[0], &self.parts, &mut self.tot);
        self.scales.moments(&self.tot, self.centre)
    }

    fn posterior_all(&self) -> Vec<f64> {
        let mut out = Vec::new();
        for (c, st) in self.chunks.iter().zip(&self.states) {
            out.extend(st[COL_LW * c.stride..][..c.n].iter().map(|&lw| self.scales.posterior_of(lw, &self.tot)));
        }
        out
    }

    fn biases_all(&self) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for (c, st) in self.chunks.iter().zip(&self.states) {
            out.extend((0..c.n).map(|j| std::array::from_fn(|a| st[(COL_BX + a) * c.stride + j] as f64 + self.centre[a])));
        }
        out
    }

    /// `max_chunk` hypotheses per chunk (the GPU engine's chunking, to mirror a split bank).
    pub fn new(grid: &Grid, cfg: &BankConfig, max_chunk: usize) -> MirrorEngine {
        let scales = Scales::new(grid, cfg);
        let chunks = plan_chunks(grid.len(), max_chunk);
        let n_parts = chunks.iter().map(|c| c.workgroups()).sum();
        let states = chunks.iter().map(|c| initial_state(grid, cfg, c)).collect();
        MirrorEngine {
            scales,
            chunks,
            n_parts,
            states,
            parts: vec![Partial::EMPTY; n_parts],
            tot: scales.initial_totals(),
            centre: [0.0; 3],
            packed: vec![],
            attitude: None,
        }
    }
}

impl Engine for MirrorEngine {
    fn name(&self) -> String {
        format!("cpu f32 mirror of the GPU kernels ({} chunk(s))", self.chunks.len())
    }

    fn step_block(&mut self, block: &[Sample]) -> Result<Moments, BankError> {
        self.centre = next_centre(self.centre, &self.tot);
        pack_samples(block, self.centre, &mut self.packed);
        Ok(self.run(block.len()))
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        Ok(self.posterior_all())
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        Ok(self.biases_all())
    }
}

impl Engine<crate::bank::attitude::AttitudeSample> for MirrorEngine {
    fn name(&self) -> String {
        format!("cpu f32 mirror of the GPU attitude kernels ({} chunk(s))", self.chunks.len())
    }

    fn step_block(&mut self, block: &[crate::bank::attitude::AttitudeSample]) -> Result<Moments, BankError> {
        pack_attitude_samples(block, &mut self.packed);
        Ok(self.run(block.len()))
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        Ok(self.posterior_all())
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        Ok(self.biases_all())
    }
}
