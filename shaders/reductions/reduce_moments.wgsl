// Level 2 of the moments reduction: one workgroup sums every chunk's moment partials (each invocation
// walks records lid, lid + WG, ... in order, then a shared-memory tree) and finishes the block: the second
// normalisation post = ln S2, the normalised moments, the MAP probability, and the centres for the next
// block's moments.
// #import bank_layout

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(3) var<storage, read> parts: array<Partial>;
@group(0) @binding(4) var<storage, read_write> tot: Totals;

@compute @workgroup_size(WG)
fn main(@builtin(local_invocation_id) lid: vec3<u32>) {
    var mine = empty_partial();
    for (var j = lid.x; j < params.n_parts; j = j + WG) {
        mine = sum_merge(mine, parts[j]);
    }
    let t = tree_sum(lid.x, mine);
    if (lid.x == 0u) {
        let inv = 1.0 / t.s;
        let eq = t.sq * inv;
        let er = t.sr * inv;
        tot.s = t.s;
        tot.post = ln_acc(t.s);
        tot.post_shift = quant(tot.post);
        tot.q_mean = tot.cq + eq;
        tot.q_var = max(t.sq2 * inv - eq * eq, 0.0);
        tot.r_mean = tot.cr + er;
        tot.r_var = max(t.sr2 * inv - er * er, 0.0);
        tot.bx = t.sbx * inv;
        tot.by = t.sby * inv;
        tot.bz = t.sbz * inv;
        tot.map_p = exp(max(tot.m - tot.sub, params.floor_ln)) * inv;
        tot.cq = tot.q_mean;
        tot.cr = tot.r_mean;
    }
}
