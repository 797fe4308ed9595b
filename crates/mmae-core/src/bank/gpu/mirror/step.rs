//! Mirror of shaders/bias/step.wgsl: the same arithmetic in the same order.
use super::shared::*;
use crate::bank::gpu::layout::*;

/// shaders/bias/step.wgsl over one chunk.
pub fn step(p: &Params, state: &mut [f32], samples: &[[f32; 4]], parts: &mut [Partial], tot: &Totals) {
    let s = p.stride as usize;
    level1(p, parts, lse_merge, |i| {
        let mut b = [state[COL_BX * s + i] - tot.bx, state[COL_BY * s + i] - tot.by, state[COL_BZ * s + i] - tot.bz];
        let mut pv = state[COL_P * s + i];
        let q = state[COL_Q * s + i];
        let r = state[COL_R * s + i];
        let inv_rc = p.inv_rref / tot.cr;
        let m = p.kind_f;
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
            let term = -0.5 * (m * ln_acc(sv * inv_rc) + d * inv - m);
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
