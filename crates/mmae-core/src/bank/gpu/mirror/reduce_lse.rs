//! Mirror of shaders/reductions/reduce_lse.wgsl: the same arithmetic in the same order.
use super::shared::*;
use crate::bank::gpu::layout::*;

/// shaders/reductions/reduce_lse.wgsl.
pub fn reduce_lse(p: &Params, parts: &[Partial], tot: &mut Totals) {
    let t = level2(p, parts, lse_merge);
    tot.m = t.m;
    tot.map_idx = t.idx;
    tot.sub = t.m + ln_acc(t.s);
    tot.shift = quant(tot.sub);
}
