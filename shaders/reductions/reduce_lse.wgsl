// Level 2 of the log-sum-exp reduction: one workgroup merges every chunk's partial records (each
// invocation walks records lid, lid + WG, ... in order, then a shared-memory tree) and writes
// sub = ln Z = m + ln s and the MAP index into Totals.
// #import bank_layout

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(3) var<storage, read> parts: array<Partial>;
@group(0) @binding(4) var<storage, read_write> tot: Totals;

@compute @workgroup_size(WG)
fn main(@builtin(local_invocation_id) lid: vec3<u32>) {
    var mine = empty_partial();
    for (var j = lid.x; j < params.n_parts; j = j + WG) {
        let o = parts[j];
        mine = lse_merge(mine, o.m, o.idx, o.s);
    }
    let t = tree_lse(lid.x, mine);
    if (lid.x == 0u) {
        tot.m = t.m;
        tot.map_idx = t.idx;
        tot.sub = t.m + ln_acc(t.s);
        tot.shift = quant(tot.sub);
    }
}
