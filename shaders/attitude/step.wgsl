// Attitude step kernel, level 1 of the log-sum-exp reduction.
//
// One invocation per hypothesis (Q_i, R_i) walks the block's K gyro samples in registers: at each sample
// the star-tracker update if the sample has a reading, then the propagation over dt, the multiplicative
// attitude EKF of bank::attitude::fast in f32, the same operations in the same order (its f32 mirror is
// bank/gpu/mirror/attitude_step.rs). Each reading adds its innovation's log-density (Gaussian or Student-t)
// to the hypothesis' log weight, in a plain loop-carried sum. The previous block's normalisation and floor
// are applied lazily at the start, as in step.wgsl; then each workgroup reduces its raw log weights to (max,
// argmax, sum exp(lw - max)) by the shared-memory tree, so reduce_lse, moments and reduce_moments serve
// both kinds unchanged.
//
// State columns: the bias kind's layout for the columns the shared kernels read (bx, by, bz at 0-2, lw at 4,
// Q at 5, R at 6; column 3 unused), then the quaternion w, x, y, z (ATT_QW..) and the 21 entries of the
// covariance's upper triangle, row by row (ATT_P0..).
// Samples: two vec4 per sample, (gx, gy, gz, dt) and the reading (w, x, y, z), w = 2 when there is none.
// Params.kind_f holds the star variance rs and Params._pad0 the bits of the likelihood's nu (0 = Gaussian);
// the other fields are those the shared kernels read.
// #import bank_layout

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> state: array<f32>;
@group(0) @binding(2) var<storage, read> samples: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> parts: array<Partial>;
@group(0) @binding(4) var<storage, read> tot: Totals;

const ATT_QW: u32 = 7u;
const ATT_P0: u32 = 11u;
const ATT_COLS: u32 = 32u;
const LN_2PI: f32 = 1.8378770664093453;

// Index of P[i][j], i <= j, in the upper triangle.
fn ut(i: u32, j: u32) -> u32 {
    return 6u * i - (i * max(i, 1u) - i) / 2u + (j - i);
}

fn qmul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    // (w, x, y, z) Hamilton product, in the order of bank::attitude::fast
    return vec4<f32>(
        a.x * b.x - (a.y * b.y + a.z * b.z + a.w * b.w),
        a.x * b.y + b.x * a.y + (a.z * b.w - a.w * b.z),
        a.x * b.z + b.x * a.z + (a.w * b.y - a.y * b.w),
        a.x * b.w + b.x * a.w + (a.y * b.z - a.z * b.y));
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>,
        @builtin(workgroup_id) wid: vec3<u32>) {
    let i = gid.x;
    var mine = empty_partial();
    if (i < params.n) {
        let s = params.stride;
        var b = vec3<f32>(state[COL_BX * s + i], state[COL_BY * s + i], state[COL_BZ * s + i]);
        var q = vec4<f32>(state[ATT_QW * s + i], state[(ATT_QW + 1u) * s + i], state[(ATT_QW + 2u) * s + i], state[(ATT_QW + 3u) * s + i]);
        var p: array<f32, 21>;
        for (var e = 0u; e < 21u; e = e + 1u) {
            p[e] = state[(ATT_P0 + e) * s + i];
        }
        let qn = state[COL_Q * s + i];
        let rn = state[COL_R * s + i];
        let rs = params.kind_f;
        let nu = bitcast<f32>(params._pad0);
        let lw0 = max(state[COL_LW * s + i] - tot.shift, params.floor_ln) - tot.post_shift;
        var acc = 0.0;
        for (var j = 0u; j < params.k; j = j + 1u) {
            let g = samples[2u * j];
            let m = samples[2u * j + 1u];
            if (m.x < 1.5) {
                // y = log(q* (x) m)
                var ew = q.x * m.x + (q.y * m.y + q.z * m.z + q.w * m.w);
                var ev = vec3<f32>(
                    q.x * m.y - m.x * q.y - (q.z * m.w - q.w * m.z),
                    q.x * m.z - m.x * q.z - (q.w * m.y - q.y * m.w),
                    q.x * m.w - m.x * q.w - (q.y * m.z - q.z * m.y));
                if (ew < 0.0) {
                    ew = -ew;
                    ev = -ev;
                }
                let nv = sqrt(dot(ev, ev));
                var f = 2.0 / ew;
                if (nv >= 1e-8) {
                    f = 2.0 * atan2(nv, ew) / nv;
                }
                let y = ev * f;
                let s00 = p[0] + rs;
                let s01 = p[1];
                let s02 = p[2];
                let s11 = p[6] + rs;
                let s12 = p[7];
                let s22 = p[11] + rs;
                let c00 = s11 * s22 - s12 * s12;
                let c01 = s02 * s12 - s01 * s22;
                let c02 = s01 * s12 - s02 * s11;
                let det = s00 * c00 + s01 * c01 + s02 * c02;
                if (!(det > 0.0 && s00 > 0.0 && s00 * s11 - s01 * s01 > 0.0)) {
                    acc = NEG_BIG;
                    continue;
                }
                let inv_det = 1.0 / det;
                let c11 = s00 * s22 - s02 * s02;
                let c12 = s01 * s02 - s00 * s12;
                let c22 = s00 * s11 - s01 * s01;
                let si0 = vec3<f32>(c00, c01, c02) * inv_det;
                let si1 = vec3<f32>(c01, c11, c12) * inv_det;
                let si2 = vec3<f32>(c02, c12, c22) * inv_det;
                let siy = vec3<f32>(dot(si0, y), dot(si1, y), dot(si2, y));
                let nis = dot(y, siy);
                // K rows and dx = P[:, 0..3] S^-1 y
                var kk: array<vec3<f32>, 6>;
                var dx: array<f32, 6>;
                for (var r = 0u; r < 6u; r = r + 1u) {
                    let pr = vec3<f32>(p[ut(min(r, 0u), max(r, 0u))], p[ut(min(r, 1u), max(r, 1u))], p[ut(min(r, 2u), max(r, 2u))]);
                    kk[r] = pr.x * si0 + pr.y * si1 + pr.z * si2;
                    dx[r] = dot(pr, siy);
                }
                // P <- P - K (H P), upper triangle
                var np: array<f32, 21>;
                for (var r = 0u; r < 6u; r = r + 1u) {
                    for (var c = r; c < 6u; c = c + 1u) {
                        let hp = vec3<f32>(p[ut(min(0u, c), max(0u, c))], p[ut(min(1u, c), max(1u, c))], p[ut(min(2u, c), max(2u, c))]);
                        np[ut(r, c)] = p[ut(r, c)] - dot(kk[r], hp);
                    }
                }
                p = np;
                let v = vec3<f32>(dx[0], dx[1], dx[2]);
                let th2 = dot(v, v);
                let th = sqrt(th2);
                var cq = 1.0 - th2 / 8.0 + th2 * th2 / 384.0;
                var sq = 0.5 - th2 / 48.0 + th2 * th2 / 3840.0;
                if (th >= 1e-4) {
                    cq = cos(0.5 * th);
                    sq = sin(0.5 * th) / th;
                }
                let o = qmul(q, vec4<f32>(cq, sq * v));
                q = o / sqrt(dot(o, o));
                b = b + vec3<f32>(dx[3], dx[4], dx[5]);
                let ln_det = ln_acc(det);
                var ld = -0.5 * (3.0 * LN_2PI + ln_det + nis);
                if (nu > 0.0) {
                    // Student-t; the constant ln G((nu+3)/2) - ln G(nu/2) - 3/2 ln(nu pi) is left out: it is the
                    // same for every hypothesis and cancels in the normalisation (the mirror leaves it out too)
                    ld = -0.5 * ln_det - 0.5 * (nu + 3.0) * ln_acc(1.0 + nis / nu);
                }
                acc = acc + ld;
            }
            let dt = g.w;
            if (dt > 0.0) {
                let w = g.xyz - b;
                let th2 = dot(w, w) * dt * dt;
                var s0: f32;
                var s1: f32;
                var s2: f32;
                var cq: f32;
                var sq: f32;
                if (th2 <= 0.01) {
                    let x = th2;
                    s0 = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)));
                    s1 = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))));
                    s2 = (1.0 / 6.0) * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0 * (1.0 - x / 110.0))));
                    let h = 0.25 * x;
                    cq = 1.0 - h / 2.0 * (1.0 - h / 12.0 * (1.0 - h / 30.0 * (1.0 - h / 56.0)));
                    sq = 0.5 * (1.0 - h / 6.0 * (1.0 - h / 20.0 * (1.0 - h / 42.0 * (1.0 - h / 72.0))));
                } else {
                    let th = sqrt(th2);
                    s0 = sin(th) / th;
                    s1 = (1.0 - cos(th)) / th2;
                    s2 = (th - sin(th)) / (th2 * th);
                    cq = cos(0.5 * th);
                    sq = sin(0.5 * th) / th;
                }
                let a = dt * s0;
                let bb = dt * dt * s1;
                let cc = dt * dt * dt * s2;
                let n2 = dot(w, w);
                var A: array<vec3<f32>, 3>;
                var B: array<vec3<f32>, 3>;
                var W = array<vec3<f32>, 3>(vec3<f32>(0.0, -w.z, w.y), vec3<f32>(w.z, 0.0, -w.x), vec3<f32>(-w.y, w.x, 0.0));
                for (var r = 0u; r < 3u; r = r + 1u) {
                    for (var c = 0u; c < 3u; c = c + 1u) {
                        var id = 0.0;
                        var d2 = 0.0;
                        if (r == c) {
                            id = 1.0;
                            d2 = n2;
                        }
                        let w2 = w[r] * w[c] - d2;
                        A[r][c] = id - a * W[r][c] + bb * w2;
                        B[r][c] = bb * W[r][c] - dt * id - cc * w2;
                    }
                }
                var M1: array<vec3<f32>, 3>;
                var M2: array<vec3<f32>, 3>;
                for (var r = 0u; r < 3u; r = r + 1u) {
                    for (var c = 0u; c < 3u; c = c + 1u) {
                        var m1 = 0.0;
                        var m2 = 0.0;
                        for (var k = 0u; k < 3u; k = k + 1u) {
                            m1 = m1 + A[r][k] * p[ut(min(k, c), max(k, c))] + B[r][k] * p[ut(min(3u + k, c), max(3u + k, c))];
                            m2 = m2 + A[r][k] * p[ut(k, 3u + c)] + B[r][k] * p[ut(min(3u + k, 3u + c), max(3u + k, 3u + c))];
                        }
                        M1[r][c] = m1;
                        M2[r][c] = m2;
                    }
                }
                let sv2 = rn * dt;
                let su2 = qn / dt;
                let qaa = sv2 * dt + su2 * dt * dt * dt / 3.0;
                let qab = -su2 * dt * dt / 2.0;
                let qbb = su2 * dt;
                for (var r = 0u; r < 3u; r = r + 1u) {
                    for (var c = r; c < 3u; c = c + 1u) {
                        var v = 0.0;
                        for (var k = 0u; k < 3u; k = k + 1u) {
                            v = v + M1[r][k] * A[c][k] + M2[r][k] * B[c][k];
                        }
                        var d = 0.0;
                        if (r == c) {
                            d = qaa;
                        }
                        p[ut(r, c)] = v + d;
                    }
                }
                for (var r = 0u; r < 3u; r = r + 1u) {
                    for (var c = 0u; c < 3u; c = c + 1u) {
                        var d = 0.0;
                        if (r == c) {
                            d = qab;
                        }
                        p[ut(r, 3u + c)] = M2[r][c] + d;
                    }
                    p[ut(3u + r, 3u + r)] = p[ut(3u + r, 3u + r)] + qbb;
                }
                let o = qmul(q, vec4<f32>(cq, sq * w * dt));
                q = o * (0.5 * (3.0 - dot(o, o)));
            }
        }
        let lw = max(lw0 + acc, NEG_BIG);
        state[COL_BX * s + i] = b.x;
        state[COL_BY * s + i] = b.y;
        state[COL_BZ * s + i] = b.z;
        state[ATT_QW * s + i] = q.x;
        state[(ATT_QW + 1u) * s + i] = q.y;
        state[(ATT_QW + 2u) * s + i] = q.z;
        state[(ATT_QW + 3u) * s + i] = q.w;
        for (var e = 0u; e < 21u; e = e + 1u) {
            state[(ATT_P0 + e) * s + i] = p[e];
        }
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
