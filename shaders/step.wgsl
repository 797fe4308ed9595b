// Step kernel: one invocation per hypothesis walks a block of K samples (paper's scalar bias KF on three
// axes, Eqs. 3-4), mirroring bank::likelihood::kf_step in f32. The block's log-likelihood (without the
// common -3/2 ln(2 pi) term) is summed with Kahan compensation and added to the lazily normalised log weight.
// #import bank_layout

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> state: array<f32>;
@group(0) @binding(2) var<storage, read> samples: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.n) {
        return;
    }
    let s = params.stride;
    var b = vec3<f32>(state[COL_BX * s + i], state[COL_BY * s + i], state[COL_BZ * s + i]);
    var p = state[COL_P * s + i];
    let q = state[COL_Q * s + i];
    let r = state[COL_R * s + i];
    // the previous block's normalisation and floor, applied lazily
    let lw0 = max(state[COL_LW * s + i] - params.sub, params.floor_ln) - params.post;
    var acc = 0.0;
    var comp = 0.0;
    for (var j = 0u; j < params.k; j = j + 1u) {
        let smp = samples[j];
        if (smp.w == 0.0) {
            p = p + q;
            continue;
        }
        let sv = p + r;
        let inv = 1.0 / sv;
        let kg = p * inv;
        let res = smp.xyz - b;
        b = b + kg * res;
        p = p * r * inv + q;
        let term = -0.5 * (3.0 * log(sv) + dot(res, res) * inv);
        // Kahan summation
        let y = term - comp;
        let t = acc + y;
        comp = (t - acc) - y;
        acc = t;
    }
    state[COL_BX * s + i] = b.x;
    state[COL_BY * s + i] = b.y;
    state[COL_BZ * s + i] = b.z;
    state[COL_P * s + i] = p;
    state[COL_LW * s + i] = lw0 + acc;
}
