//! The f32 CPU mirror of each shader: the same arithmetic in the same order (per-hypothesis loops, the
//! loop-carried sum, the WG-wide shared-memory trees, the level-2 strided walk), so the GPU can be checked number
//! for number without the f64 reference's different rounding. Only exp/ln implementations and the GPU
//! compiler's fused multiply-adds differ; tests/gpu.rs bounds the effect (1e-5 relative on the moments).
use super::layout::*;
use crate::bank::grid::Grid;
use crate::bank::types::{BankConfig, BankError, Engine, Moments, Sample};

/// WGSL `frexp` for positive normal x: (fract in [0.5, 1), exp) with x = fract 2^exp.
fn frexp(x: f32) -> (f32, i32) {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 126;
    (f32::from_bits((bits & 0x807f_ffff) | (126 << 23)), e)
}

/// WGSL `ln_acc` (bank_layout.wgsl): the same operations in the same order.
#[allow(clippy::excessive_precision)] // the constants are the WGSL literals, digit for digit
pub fn ln_acc(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693359375;
    const LN2_LO: f32 = -2.12194440e-4;
    let (mut m, e) = frexp(x);
    let mut e = e as f32;
    if m < 0.70710677 {
        m *= 2.0;
        e -= 1.0;
    }
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let poly = s2 * (0.33333334 + s2 * (0.2 + s2 * (0.14285715 + s2 * 0.11111111)));
    e * LN2_HI + (e * LN2_LO + (2.0 * s + 2.0 * s * poly))
}

/// WGSL `quant` (round half to even, like WGSL's `round`).
pub fn quant(x: f32) -> f32 {
    (x * 1024.0).round_ties_even() / 1024.0
}

/// WGSL `lse_merge(a, b.m, b.idx, b.s)`.
fn lse_merge(a: Partial, b: &Partial) -> Partial {
    let mut o = a;
    let mx = a.m.max(b.m);
    o.s = a.s * (a.m - mx).exp() + b.s * (b.m - mx).exp();
    o.m = mx;
    if b.m > a.m || (b.m == a.m && b.idx < a.idx) {
        o.idx = b.idx;
    }
    o
}

fn sum_merge(a: Partial, b: &Partial) -> Partial {
    let mut o = a;
    o.s = a.s + b.s;
    o.sq = a.sq + b.sq;
    o.sq2 = a.sq2 + b.sq2;
    o.sr = a.sr + b.sr;
    o.sr2 = a.sr2 + b.sr2;
    o.sbx = a.sbx + b.sbx;
    o.sby = a.sby + b.sby;
    o.sbz = a.sbz + b.sbz;
    o
}

/// The shared-memory tree of a workgroup: slot l merges slot l + h for h = WG/2, ..., 1.
fn tree(slots: &mut [Partial; WG], merge: impl Fn(Partial, &Partial) -> Partial) -> Partial {
    let mut h = WG / 2;
    while h > 0 {
        for l in 0..h {
            slots[l] = merge(slots[l], &slots[l + h]);
        }
        h >>= 1;
    }
    slots[0]
}

/// Level 1 as every per-hypothesis kernel runs it: invocation i of workgroup g computes `f(i)` for
/// hypothesis i = g WG + l < n (an empty partial beyond), then the workgroup's tree goes to its record.
fn level1(p: &Params, parts: &mut [Partial], merge: impl Fn(Partial, &Partial) -> Partial + Copy, mut f: impl FnMut(usize) -> Partial) {
    let n = p.n as usize;
    let mut slots = [Partial::EMPTY; WG];
    for wg in 0..n.div_ceil(WG) {
        for (l, slot) in slots.iter_mut().enumerate() {
            let i = wg * WG + l;
            *slot = if i < n { f(i) } else { Partial::EMPTY };
        }
        parts[p.part_base as usize + wg] = tree(&mut slots, merge);
    }
}

/// Level 2 as the reduce kernels run it: invocation l merges records l, l + WG, ... in order, then the tree.
fn level2(p: &Params, parts: &[Partial], merge: impl Fn(Partial, &Partial) -> Partial + Copy) -> Partial {
    let mut slots = [Partial::EMPTY; WG];
    for (l, slot) in slots.iter_mut().enumerate() {
        *slot = parts[..p.n_parts as usize].iter().skip(l).step_by(WG).fold(Partial::EMPTY, merge);
    }
    tree(&mut slots, merge)
}

/// shaders/step.wgsl over one chunk.
pub fn step(p: &Params, state: &mut [f32], samples: &[[f32; 4]], parts: &mut [Partial], tot: &Totals) {
    let s = p.stride as usize;
    level1(p, parts, lse_merge, |i| {
        let mut b = [state[COL_BX * s + i] - tot.bx, state[COL_BY * s + i] - tot.by, state[COL_BZ * s + i] - tot.bz];
        let mut pv = state[COL_P * s + i];
        let q = state[COL_Q * s + i];
        let r = state[COL_R * s + i];
        let inv_rc = p.inv_rref / tot.cr;
        let lw0 = (state[COL_LW * s + i] - tot.shift).max(p.floor_ln) - tot.post_shift;
        let mut acc = 0f32;
        for smp in &samples[..p.k as usize] {
            if smp[3] == 0.0 {
                pv += q;
                continue;
            }
            let sv = pv + r;
            let inv = 1.0 / sv;
            let kg = pv * inv;
            let res = [smp[0] - b[0], smp[1] - b[1], smp[2] - b[2]];
            for a in 0..3 {
                b[a] += kg * res[a];
            }
            pv = pv * r * inv + q;
            let d = res[0] * res[0] + res[1] * res[1] + res[2] * res[2];
            let term = -0.5 * (3.0 * ln_acc(sv * inv_rc) + d * inv - 3.0);
            acc += term;
        }
        let lw = lw0 + acc;
        state[COL_BX * s + i] = b[0];
        state[COL_BY * s + i] = b[1];
        state[COL_BZ * s + i] = b[2];
        state[COL_P * s + i] = pv;
        state[COL_LW * s + i] = lw;
        Partial { m: lw, idx: p.base + i as u32, s: 1.0, ..Partial::EMPTY }
    });
}

/// shaders/reduce_lse.wgsl.
pub fn reduce_lse(p: &Params, parts: &[Partial], tot: &mut Totals) {
    let t = level2(p, parts, lse_merge);
    tot.m = t.m;
    tot.map_idx = t.idx;
    tot.sub = t.m + ln_acc(t.s);
    tot.shift = quant(tot.sub);
}

/// shaders/moments.wgsl over one chunk.
pub fn moments(p: &Params, state: &[f32], parts: &mut [Partial], tot: &Totals) {
    let s = p.stride as usize;
    level1(p, parts, sum_merge, |i| {
        let w = (state[COL_LW * s + i] - tot.sub).max(p.floor_ln).exp();
        let dq = state[COL_Q * s + i] * p.inv_qref - tot.cq;
        let dr = state[COL_R * s + i] * p.inv_rref - tot.cr;
        Partial {
            s: w,
            sq: w * dq,
            sq2: w * dq * dq,
            sr: w * dr,
            sr2: w * dr * dr,
            sbx: w * state[COL_BX * s + i],
            sby: w * state[COL_BY * s + i],
            sbz: w * state[COL_BZ * s + i],
            ..Partial::EMPTY
        }
    });
}

/// shaders/reduce_moments.wgsl.
pub fn reduce_moments(p: &Params, parts: &[Partial], tot: &mut Totals) {
    let t = level2(p, parts, sum_merge);
    let inv = 1.0 / t.s;
    let eq = t.sq * inv;
    let er = t.sr * inv;
    tot.s = t.s;
    tot.post = ln_acc(t.s);
    tot.post_shift = quant(tot.post);
    tot.q_mean = tot.cq + eq;
    tot.q_var = (t.sq2 * inv - eq * eq).max(0.0);
    tot.r_mean = tot.cr + er;
    tot.r_var = (t.sr2 * inv - er * er).max(0.0);
    tot.bx = t.sbx * inv;
    tot.by = t.sby * inv;
    tot.bz = t.sbz * inv;
    tot.map_p = (tot.m - tot.sub).max(p.floor_ln).exp() * inv;
    tot.cq = tot.q_mean;
    tot.cr = tot.r_mean;
}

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
}

impl MirrorEngine {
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
        let ps: Vec<Params> = self.chunks.iter().map(|c| self.scales.params(c, self.n_parts, block.len())).collect();
        for (c, st) in self.states.iter_mut().enumerate() {
            step(&ps[c], st, &self.packed, &mut self.parts, &self.tot);
        }
        reduce_lse(&ps[0], &self.parts, &mut self.tot);
        for (c, st) in self.states.iter().enumerate() {
            moments(&ps[c], st, &mut self.parts, &self.tot);
        }
        reduce_moments(&ps[0], &self.parts, &mut self.tot);
        Ok(self.scales.moments(&self.tot, self.centre))
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        let mut out = Vec::new();
        for (c, st) in self.chunks.iter().zip(&self.states) {
            out.extend(st[COL_LW * c.stride..][..c.n].iter().map(|&lw| self.scales.posterior_of(lw, &self.tot)));
        }
        Ok(out)
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        let mut out = Vec::new();
        for (c, st) in self.chunks.iter().zip(&self.states) {
            out.extend((0..c.n).map(|j| std::array::from_fn(|a| st[(COL_BX + a) * c.stride + j] as f64 + self.centre[a])));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ln_acc against the f64 log over positive normal f32 values, including subnormal-adjacent and huge.
    #[test]
    #[allow(clippy::approx_constant)] // values either side of sqrt(2) and 1/sqrt(2), where ln_acc branches
    fn ln_acc_is_within_two_ulp() {
        let mut worst = 0f64;
        let mut x = 1.5e-38f32;
        while x < 3e38 {
            for f in [1.0f32, 1.0000001, 1.2345, 1.4142135, 1.4142137, 0.70710677, 0.9999999, 1.9999999] {
                let v = x * f;
                if !v.is_normal() {
                    continue;
                }
                let exact = (v as f64).ln();
                let ulp = (exact as f32).abs().max(f32::MIN_POSITIVE) as f64 * f32::EPSILON as f64;
                let err = (ln_acc(v) as f64 - exact).abs() / ulp.max(1e-45);
                worst = worst.max(if exact == 0.0 { (ln_acc(v) as f64).abs() / 1e-7 } else { err });
            }
            x *= 1.37;
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        assert_eq!(ln_acc(1.0), 0.0);
    }
}
