// Composite-model step kernel: one invocation per hypothesis runs the innovations filter of
// bank::composite::filter on the block's readings in f32, with up to five states (a model with fewer
// has the spare states' h, f, w, m, p0 zero, so they stay zero and add nothing) and F diagonal but for
// an oscillation's rotation block on the first two states. States 0-3 are vec4s (P as four vec4 rows);
// a fifth is a scalar beside them, read and stepped only when the pipeline sets the override FIVE (its
// columns exist only then), so four-state models run the four-state kernel unchanged. With
// P = [[P4, u], [u', p44]] and F = diag(F4, f4): P H' = (P4 h + u h4, u.h + p44 h4), F P F' =
// [[F4 P4 F4', f4 F4 u], [., f4^2 p44]].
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

const COMP_A: u32 = 0u;     // a0..a3
const COMP_C: u32 = 4u;     // c0..c3
const COMP_P: u32 = 8u;     // p00, p01, p02, p03, p11, p12, p13, p22, p23, p33
const COMP_SUMS: u32 = 18u; // sum ln(S/rm), sum (e^2/S - 1), sum e x / S, sum x^2 / S
const COMP_H: u32 = 22u;
const COMP_F: u32 = 26u;
const COMP_W: u32 = 30u;
const COMP_M: u32 = 34u;
const COMP_RM: u32 = 38u;
const COMP_LREF: u32 = 39u;
const COMP_ROT: u32 = 40u;  // F[0][1] = rot, F[1][0] = -rot (an oscillation's states; 0 without one)
// the fifth state's columns (only with FIVE): a4, c4, u = (p04, p14, p24, p34), p44, h4, f4, w4, m4
const COMP_A4: u32 = 41u;
const COMP_C4: u32 = 42u;
const COMP_U: u32 = 43u;
const COMP_P44: u32 = 47u;
const COMP_H4: u32 = 48u;
const COMP_F4: u32 = 49u;
const COMP_W4: u32 = 50u;
const COMP_M4: u32 = 51u;
override FIVE: bool = false;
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

fn col4(base: u32, s: u32, i: u32) -> vec4<f32> {
    return vec4<f32>(state[base * s + i], state[(base + 1u) * s + i], state[(base + 2u) * s + i], state[(base + 3u) * s + i]);
}

// F v: diagonal f plus the rotation block on the first two states
fn apply_f(f: vec4<f32>, rot: f32, v: vec4<f32>) -> vec4<f32> {
    return f * v + vec4<f32>(rot * v.y, -rot * v.x, 0.0, 0.0);
}

// F P F' with P given by its rows (symmetric): F applied to P's columns (the rows' combination), then
// to each row of the product
fn fpf(f: vec4<f32>, rot: f32, p: array<vec4<f32>, 4>) -> array<vec4<f32>, 4> {
    let q0 = f.x * p[0] + rot * p[1];
    let q1 = f.y * p[1] - rot * p[0];
    let q2 = f.z * p[2];
    let q3 = f.w * p[3];
    return array<vec4<f32>, 4>(apply_f(f, rot, q0), apply_f(f, rot, q1), apply_f(f, rot, q2), apply_f(f, rot, q3));
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.n) {
        return;
    }
    let s = params.stride;
    var a = col4(COMP_A, s, i);
    var c = col4(COMP_C, s, i);
    let pa = col4(COMP_P, s, i);      // p00 p01 p02 p03
    let pb = col4(COMP_P + 4u, s, i); // p11 p12 p13 p22
    let p23 = state[(COMP_P + 8u) * s + i];
    let p33 = state[(COMP_P + 9u) * s + i];
    var p = array<vec4<f32>, 4>(
        pa,
        vec4<f32>(pa.y, pb.x, pb.y, pb.z),
        vec4<f32>(pa.z, pb.y, pb.w, p23),
        vec4<f32>(pa.w, pb.z, p23, p33),
    );
    let h = col4(COMP_H, s, i);
    let f = col4(COMP_F, s, i);
    let w = col4(COMP_W, s, i);
    let m = col4(COMP_M, s, i);
    let rm = state[COMP_RM * s + i];
    let inv_rm = 1.0 / rm;
    let lref = state[COMP_LREF * s + i];
    let rot = state[COMP_ROT * s + i];
    var a4 = 0.0;
    var c4 = 0.0;
    var u = vec4<f32>(0.0);
    var p44 = 0.0;
    var h4 = 0.0;
    var f4 = 0.0;
    var w4 = 0.0;
    var m4 = 0.0;
    if (FIVE) {
        a4 = state[COMP_A4 * s + i];
        c4 = state[COMP_C4 * s + i];
        u = col4(COMP_U, s, i);
        p44 = state[COMP_P44 * s + i];
        h4 = state[COMP_H4 * s + i];
        f4 = state[COMP_F4 * s + i];
        w4 = state[COMP_W4 * s + i];
        m4 = state[COMP_M4 * s + i];
    }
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
            a = apply_f(f, rot, a);
            c = apply_f(f, rot, c);
            p = fpf(f, rot, p);
            p[0].x = p[0].x + w.x;
            p[1].y = p[1].y + w.y;
            p[2].z = p[2].z + w.z;
            p[3].w = p[3].w + w.w;
            if (FIVE) {
                a4 = f4 * a4;
                c4 = f4 * c4;
                u = f4 * apply_f(f, rot, u);
                p44 = f4 * f4 * p44 + w4;
            }
            continue;
        }
        var ph = vec4<f32>(dot(p[0], h), dot(p[1], h), dot(p[2], h), dot(p[3], h));
        var sv = rm + dot(h, ph);
        var e = smp.x - dot(h, a);
        var x = 1.0 - dot(h, c);
        var ph4 = 0.0;
        if (FIVE) {
            ph = ph + u * h4;
            ph4 = dot(u, h) + p44 * h4;
            sv = rm + dot(h, ph) + h4 * ph4;
            e = e - h4 * a4;
            x = x - h4 * c4;
        }
        let inv = 1.0 / sv;
        let g = (apply_f(f, rot, ph) + m) * inv;
        a = apply_f(f, rot, a) + g * e;
        c = apply_f(f, rot, c) + g * x;
        if (FIVE) {
            // from the old P: u and p44 before P4 (which does not involve them)
            let g4 = (f4 * ph4 + m4) * inv;
            a4 = f4 * a4 + g4 * e;
            c4 = f4 * c4 + g4 * x;
            u = f4 * apply_f(f, rot, u) - g * (g4 * sv);
            p44 = f4 * f4 * p44 - g4 * g4 * sv + w4;
        }
        let fp = fpf(f, rot, p);
        let gs = g * sv;
        p[0] = fp[0] - g.x * gs;
        p[1] = fp[1] - g.y * gs;
        p[2] = fp[2] - g.z * gs;
        p[3] = fp[3] - g.w * gs;
        p[0].x = p[0].x + w.x;
        p[1].y = p[1].y + w.y;
        p[2].z = p[2].z + w.z;
        p[3].w = p[3].w + w.w;
        g_ln = g_ln + (ln_acc(sv * inv_rm) - lref);
        g_ee = g_ee + (e * e * inv - 1.0);
        g_ex = g_ex + e * x * inv;
        g_xx = g_xx + x * x * inv;
    }
    l_ln = l_ln + g_ln;
    l_ee = l_ee + g_ee;
    l_ex = l_ex + g_ex;
    l_xx = l_xx + g_xx;
    for (var r = 0u; r < 4u; r = r + 1u) {
        state[(COMP_A + r) * s + i] = a[r];
        state[(COMP_C + r) * s + i] = c[r];
    }
    // the upper triangle, symmetrised (rounding makes F P F' very slightly asymmetric in f32)
    state[COMP_P * s + i] = p[0].x;
    state[(COMP_P + 1u) * s + i] = 0.5 * (p[0].y + p[1].x);
    state[(COMP_P + 2u) * s + i] = 0.5 * (p[0].z + p[2].x);
    state[(COMP_P + 3u) * s + i] = 0.5 * (p[0].w + p[3].x);
    state[(COMP_P + 4u) * s + i] = p[1].y;
    state[(COMP_P + 5u) * s + i] = 0.5 * (p[1].z + p[2].y);
    state[(COMP_P + 6u) * s + i] = 0.5 * (p[1].w + p[3].y);
    state[(COMP_P + 7u) * s + i] = p[2].z;
    state[(COMP_P + 8u) * s + i] = 0.5 * (p[2].w + p[3].z);
    state[(COMP_P + 9u) * s + i] = p[3].w;
    if (FIVE) {
        state[COMP_A4 * s + i] = a4;
        state[COMP_C4 * s + i] = c4;
        for (var r = 0u; r < 4u; r = r + 1u) {
            state[(COMP_U + r) * s + i] = u[r];
        }
        state[COMP_P44 * s + i] = p44;
    }
    state[COMP_SUMS * s + i] = state[COMP_SUMS * s + i] + l_ln;
    state[(COMP_SUMS + 1u) * s + i] = state[(COMP_SUMS + 1u) * s + i] + l_ee;
    state[(COMP_SUMS + 2u) * s + i] = state[(COMP_SUMS + 2u) * s + i] + l_ex;
    state[(COMP_SUMS + 3u) * s + i] = state[(COMP_SUMS + 3u) * s + i] + l_xx;
}
