//! Mirror of shaders/reductions/reduce_moments.wgsl: the same arithmetic in the same order.
use super::shared::*;
use crate::bank::gpu::layout::*;

/// shaders/reductions/reduce_moments.wgsl.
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
