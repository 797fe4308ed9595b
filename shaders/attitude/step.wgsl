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
// #import attitude

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> state: array<f32>;
@group(0) @binding(2) var<storage, read> samples: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> parts: array<Partial>;
@group(0) @binding(4) var<storage, read> tot: Totals;

const ATT_QW: u32 = 7u;
const ATT_P0: u32 = 11u;
const ATT_COLS: u32 = 32u;

// Index of P[i][j], i <= j, in the upper triangle.
fn ut(i: u32, j: u32) -> u32 {
    return 6u * i - (i * max(i, 1u) - i) / 2u + (j - i);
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
                let y = star_error(q, m);
                let inv = sym3_inverse(p[0] + rs, p[1], p[2], p[6] + rs, p[7], p[11] + rs);
                if (!inv.ok) {
                    acc = NEG_BIG;
                    continue;
                }
                let si0 = inv.r0;
                let si1 = inv.r1;
                let si2 = inv.r2;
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
                q = correct(q, v);
                b = b + vec3<f32>(dx[3], dx[4], dx[5]);
                acc = acc + star_log_density(inv.det, nis, nu);
            }
            let dt = g.w;
            if (dt > 0.0) {
                let w = g.xyz - b;
                let th2 = dot(w, w) * dt * dt;
                let kc = step_coefficients(th2);
                let blocks = attitude_blocks(w, dt, kc);
                var A = blocks.a;
                var B = blocks.b;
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
                let o = qmul(q, vec4<f32>(kc.cq, kc.sq * w * dt));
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
