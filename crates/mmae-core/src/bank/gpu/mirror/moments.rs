//! Mirror of shaders/reductions/moments.wgsl: the same arithmetic in the same order.
use super::shared::*;
use crate::bank::gpu::layout::*;

/// shaders/reductions/moments.wgsl over one chunk.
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
