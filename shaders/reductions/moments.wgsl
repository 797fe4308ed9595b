// Level 1 of the moments reduction: with ln Z from reduce_lse, each hypothesis' floored, normalised weight
// w = exp(max(lw - sub, floor_ln)) (bank module docs, step 3, before the second normalisation) and the
// weighted sums of Q/Q_ref - cq, its square, the same for R, and the bias (Eq. 5). Centring on the last
// block's means keeps the f32 variances free of cancellation. A shared-memory tree per workgroup.
// #import bank_layout

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> state: array<f32>;
@group(0) @binding(3) var<storage, read_write> parts: array<Partial>;
@group(0) @binding(4) var<storage, read> tot: Totals;

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>,
        @builtin(workgroup_id) wid: vec3<u32>) {
    let i = gid.x;
    var mine = empty_partial();
    if (i < params.n) {
        let s = params.stride;
        let w = exp(max(state[COL_LW * s + i] - tot.sub, params.floor_ln));
        let dq = state[COL_Q * s + i] * params.inv_qref - tot.cq;
        let dr = state[COL_R * s + i] * params.inv_rref - tot.cr;
        mine.s = w;
        mine.sq = w * dq;
        mine.sq2 = w * dq * dq;
        mine.sr = w * dr;
        mine.sr2 = w * dr * dr;
        mine.sbx = w * state[COL_BX * s + i];
        mine.sby = w * state[COL_BY * s + i];
        mine.sbz = w * state[COL_BZ * s + i];
    }
    let total = tree_sum(lid.x, mine);
    if (lid.x == 0u) {
        parts[params.part_base + wid.x] = total;
    }
}
