// Step kernel, level 1 of the log-sum-exp reduction.
//
// One invocation per hypothesis walks the block's K samples in registers: the paper's scalar bias Kalman
// filter on three axes with F = H = G = 1 (Sec. II.B), mirroring bank::likelihood::kf_step in f32, and
// sums the block's log-likelihood in a plain loop-carried sum (no Kahan compensation: shader compilers
// may treat float arithmetic as reassociable and drop the compensation (on llvmpipe the GPU's result did
// not change when we removed it), so the CPU mirror could not follow; a loop-carried sum cannot be
// reordered). Each sample's term is Eq. 4 shifted by a
// constant common to every hypothesis, -1/2 (m ln(2 pi R_c) - m) (R_c = the last block's E[R], m = 3 =
// E[chi2_3], or m = 1 for a per-axis bank), which cancels in the normalisation (Eq. 3) but keeps the f32 sums of the hypotheses near the
// posterior's peak near zero: unshifted, a 100-sample block adds about 1.4e3 to every log weight, and an ulp
// there (1.2e-4) would dominate the GPU-CPU difference. The previous block's normalisation and floor are applied lazily at the start:
// lw = max(lw - shift, floor_ln) - post_shift (bank module docs, steps 2-3; shift = quant(sub), see
// bank_layout.wgsl). Biases are stored relative to a centre c, the last block's E[b] (the host uploads z - c),
// so the f32 state holds deviations of ~sqrt(P) rather than the bias itself; moving the centre to the new
// E[b] is the shift b -= (E[b] - c_old), read from Totals. Then each workgroup reduces its raw log
// weights to (max, argmax, sum exp(lw - max)) by a shared-memory tree.
// #import bank_layout

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> state: array<f32>;
@group(0) @binding(2) var<storage, read> samples: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> parts: array<Partial>;
@group(0) @binding(4) var<storage, read> tot: Totals;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>,
        @builtin(workgroup_id) wid: vec3<u32>) {
    let i = gid.x;
    var mine = empty_partial();
    if (i < params.n) {
        let s = params.stride;
        var b = vec3<f32>(state[COL_BX * s + i], state[COL_BY * s + i], state[COL_BZ * s + i]) - vec3<f32>(tot.bx, tot.by, tot.bz);
        var p = state[COL_P * s + i];
        let q = state[COL_Q * s + i];
        let r = state[COL_R * s + i];
        let inv_rc = params.inv_rref / tot.cr;
        let m = params.kind_f; // measurement dimension: 3, or 1 for a per-axis bank (z in x, zeros in y, z)
        let lw0 = max(state[COL_LW * s + i] - tot.shift, params.floor_ln) - tot.post_shift;
        var acc = 0.0;
        for (var j = 0u; j < params.k; j = j + 1u) {
            let smp = samples[j];
            if (smp.w == 0.0) {
                // missing sample: predict only
                p = p + q;
                continue;
            }
            let sv = p + r;
            let inv = 1.0 / sv;
            let kg = p * inv;
            let res = smp.xyz - b;
            b = b + kg * res;
            p = p * r * inv + q;
            let term = -0.5 * (m * ln_acc(sv * inv_rc) + dot(res, res) * inv - m);
            acc = acc + term;
        }
        let lw = lw0 + acc;
        state[COL_BX * s + i] = b.x;
        state[COL_BY * s + i] = b.y;
        state[COL_BZ * s + i] = b.z;
        state[COL_P * s + i] = p;
        state[COL_LW * s + i] = lw;
        mine.m = lw;
        mine.idx = params.base + i;
        mine.s = 1.0;
    }
    let total = tree_lse(lid.x, mine);
    if (lid.x == 0u) {
        parts[params.part_base + wid.x] = total;
    }
}
