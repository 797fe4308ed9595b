// Composite-model step kernel (issue 11): one invocation per hypothesis runs the innovations filter of
// bank::composite::filter on the block's readings in f32, with up to three states (a model with fewer
// has the spare states' h, f, w, m, p0 zero, so they stay zero and add nothing).
//
// State in f32 SoA columns (COMP_* below, each `stride` long): the y-filter mean a, the regressor filter c
// (the all-ones input that integrates the turn-on bias out exactly), the covariance P (upper triangle),
// the running sums, and the hypothesis' state space. The sums are kept centred so f32 holds their digits:
// sum (ln(S / rm) - lref) (lref: the host's ln(S/rm) after 64 steps, near the converged value, so the
// terms are ~0 rather than a constant whose f32 sum would round the same way every step: a fast
// Gauss-Markov term with P ~ rm made that bias 0.5-1 nat over 3e4 readings), sum (e^2 / S - 1) (a
// zero-mean walk, not ~n), sum e x / S, sum x^2 / S. The host adds back n (ln rm + lref) and n, undoes
// the readings' centre (it uploads z - c), and forms ln L in f64 (the Sherman-Morrison terms are
// 1e6-1e7 nats on long records, beyond f32). Sums are nested: groups of GROUP readings in registers,
// the groups into the block's sum, the block's sum into the column once.
// #import bank_layout

const COMP_A: u32 = 0u;    // a0, a1, a2
const COMP_C: u32 = 3u;    // c0, c1, c2
const COMP_P: u32 = 6u;    // p00, p01, p02, p11, p12, p22
const COMP_SUMS: u32 = 12u; // sum ln(S/rm), sum (e^2/S - 1), sum e x / S, sum x^2 / S
const COMP_H: u32 = 16u;
const COMP_F: u32 = 19u;
const COMP_W: u32 = 22u;
const COMP_M: u32 = 25u;
const COMP_RM: u32 = 28u;
const COMP_LREF: u32 = 29u;
const GROUP: u32 = 32u;

struct CompositeParams {
    n: u32,      // hypotheses in this chunk
    stride: u32, // column stride of this chunk's `state`
    k: u32,      // readings in the block
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: CompositeParams;
@group(0) @binding(1) var<storage, read_write> state: array<f32>;
@group(0) @binding(2) var<storage, read> samples: array<vec2<f32>>;

fn col3(base: u32, s: u32, i: u32) -> vec3<f32> {
    return vec3<f32>(state[base * s + i], state[(base + 1u) * s + i], state[(base + 2u) * s + i]);
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.n) {
        return;
    }
    let s = params.stride;
    var a = col3(COMP_A, s, i);
    var c = col3(COMP_C, s, i);
    var p00 = state[COMP_P * s + i];
    var p01 = state[(COMP_P + 1u) * s + i];
    var p02 = state[(COMP_P + 2u) * s + i];
    var p11 = state[(COMP_P + 3u) * s + i];
    var p12 = state[(COMP_P + 4u) * s + i];
    var p22 = state[(COMP_P + 5u) * s + i];
    let h = col3(COMP_H, s, i);
    let f = col3(COMP_F, s, i);
    let w = col3(COMP_W, s, i);
    let m = col3(COMP_M, s, i);
    let rm = state[COMP_RM * s + i];
    let inv_rm = 1.0 / rm;
    let lref = state[COMP_LREF * s + i];
    var l_ln = 0.0;
    var l_ee = 0.0;
    var l_ex = 0.0;
    var l_xx = 0.0;
    var g_ln = 0.0;
    var g_ee = 0.0;
    var g_ex = 0.0;
    var g_xx = 0.0;
    for (var j = 0u; j < params.k; j = j + 1u) {
        if (j % GROUP == 0u) {
            l_ln = l_ln + g_ln;
            l_ee = l_ee + g_ee;
            l_ex = l_ex + g_ex;
            l_xx = l_xx + g_xx;
            g_ln = 0.0;
            g_ee = 0.0;
            g_ex = 0.0;
            g_xx = 0.0;
        }
        let smp = samples[j];
        if (smp.y == 0.0) {
            // missing reading: predict only
            a = f * a;
            c = f * c;
            p00 = f.x * f.x * p00 + w.x;
            p01 = f.x * f.y * p01;
            p02 = f.x * f.z * p02;
            p11 = f.y * f.y * p11 + w.y;
            p12 = f.y * f.z * p12;
            p22 = f.z * f.z * p22 + w.z;
            continue;
        }
        let ph = vec3<f32>(p00 * h.x + p01 * h.y + p02 * h.z, p01 * h.x + p11 * h.y + p12 * h.z, p02 * h.x + p12 * h.y + p22 * h.z);
        let sv = rm + dot(h, ph);
        let inv = 1.0 / sv;
        let e = smp.x - dot(h, a);
        let x = 1.0 - dot(h, c);
        let g = (f * ph + m) * inv;
        a = f * a + g * e;
        c = f * c + g * x;
        p00 = f.x * f.x * p00 - g.x * g.x * sv + w.x;
        p01 = f.x * f.y * p01 - g.x * g.y * sv;
        p02 = f.x * f.z * p02 - g.x * g.z * sv;
        p11 = f.y * f.y * p11 - g.y * g.y * sv + w.y;
        p12 = f.y * f.z * p12 - g.y * g.z * sv;
        p22 = f.z * f.z * p22 - g.z * g.z * sv + w.z;
        g_ln = g_ln + (ln_acc(sv * inv_rm) - lref);
        g_ee = g_ee + (e * e * inv - 1.0);
        g_ex = g_ex + e * x * inv;
        g_xx = g_xx + x * x * inv;
    }
    l_ln = l_ln + g_ln;
    l_ee = l_ee + g_ee;
    l_ex = l_ex + g_ex;
    l_xx = l_xx + g_xx;
    state[COMP_A * s + i] = a.x;
    state[(COMP_A + 1u) * s + i] = a.y;
    state[(COMP_A + 2u) * s + i] = a.z;
    state[COMP_C * s + i] = c.x;
    state[(COMP_C + 1u) * s + i] = c.y;
    state[(COMP_C + 2u) * s + i] = c.z;
    state[COMP_P * s + i] = p00;
    state[(COMP_P + 1u) * s + i] = p01;
    state[(COMP_P + 2u) * s + i] = p02;
    state[(COMP_P + 3u) * s + i] = p11;
    state[(COMP_P + 4u) * s + i] = p12;
    state[(COMP_P + 5u) * s + i] = p22;
    state[COMP_SUMS * s + i] = state[COMP_SUMS * s + i] + l_ln;
    state[(COMP_SUMS + 1u) * s + i] = state[(COMP_SUMS + 1u) * s + i] + l_ee;
    state[(COMP_SUMS + 2u) * s + i] = state[(COMP_SUMS + 2u) * s + i] + l_ex;
    state[(COMP_SUMS + 3u) * s + i] = state[(COMP_SUMS + 3u) * s + i] + l_xx;
}
