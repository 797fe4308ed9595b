// Calibrated attitude step kernel, level 1 of the log-sum-exp reduction.
//
// The attitude EKF with the gyro's calibration as states (mmae_core::attitude::calibrated: attitude error,
// bias and the calibration parameters, N = 9 for the scale factors, 15 with the misalignments), in f32, the
// operations of bank::attitude::fast_calibrated in its order: one invocation per hypothesis (Q_i, R_i) walks
// the block's K gyro samples, at each the star-tracker update if the sample has a reading, then the
// propagation over dt. Its attitude rows of the transition are G = [Phi11, Phi12 D, Phi12 D U] with
// D = (I + M)^-1 and U one rate component per parameter, so G P = Phi11 P_t. + Phi12 D (P_b. + U P_s.) and
// only the attitude rows of P change in a propagation (fast_calibrated's module docs). The rest is the
// 6-state kernel's (attitude/step.wgsl): the lazy normalisation at the start, each reading's log-density
// (Gaussian or Student-t) added to the log weight, the workgroup's (max, argmax, sum exp) by the shared tree.
//
// N is a run-time constant (Params.kind_u), the private arrays sized for 15: one kernel serves both models.
// State columns: the bias kind's for the columns the shared kernels read (bx, by, bz at 0-2, lw at 4, Q at 5,
// R at 6; column 3 unused), the quaternion w, x, y, z at CAL_QW, the N - 6 calibration parameters at CAL_S0
// (the order of CalibrationModel::ENTRIES), then the N (N + 1) / 2 entries of the covariance's upper triangle,
// row by row. Samples: two vec4 per sample, (gx, gy, gz, dt) and the reading (w, x, y, z), w = 2 when none.
// Params.kind_f holds the star variance, _pad0 the bits of the likelihood's nu (0 = Gaussian), kind_u the
// states N and kind_f2 the calibration's random-walk variance per second.
// #import bank_layout
// #import attitude

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> state: array<f32>;
@group(0) @binding(2) var<storage, read> samples: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> parts: array<Partial>;
@group(0) @binding(4) var<storage, read> tot: Totals;

const CAL_QW: u32 = 7u;
const CAL_S0: u32 = 11u;

// Parameter e's row and column in M (CalibrationModel::ENTRIES): the diagonal, then M12, M13, M21, M23, M31,
// M32 (computed, not a constant array: a constant array indexed at run time is not portable).
fn ei(e: u32) -> u32 {
    return select((e - 3u) / 2u, e, e < 3u);
}
fn ej(e: u32) -> u32 {
    let k = (e - 3u) % 2u;
    return select(k + select(0u, 1u, k >= (e - 3u) / 2u), e, e < 3u);
}

// Index of P[i][j] (either order) in the upper triangle of an n x n matrix.
fn ut(i: u32, j: u32, n: u32) -> u32 {
    let r = min(i, j);
    return r * (2u * n - r + 1u) / 2u + (max(i, j) - r);
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>,
        @builtin(workgroup_id) wid: vec3<u32>) {
    let i = gid.x;
    var mine = empty_partial();
    if (i < params.n) {
        let s = params.stride;
        let ns = params.kind_u;
        let np = ns - 6u;
        let p0 = CAL_S0 + np;
        let nt = ns * (ns + 1u) / 2u;
        var b = vec3<f32>(state[COL_BX * s + i], state[COL_BY * s + i], state[COL_BZ * s + i]);
        var q = vec4<f32>(state[CAL_QW * s + i], state[(CAL_QW + 1u) * s + i], state[(CAL_QW + 2u) * s + i], state[(CAL_QW + 3u) * s + i]);
        var cs: array<f32, 9>;
        for (var e = 0u; e < np; e = e + 1u) {
            cs[e] = state[(CAL_S0 + e) * s + i];
        }
        var p: array<f32, 120>;
        for (var e = 0u; e < nt; e = e + 1u) {
            p[e] = state[(p0 + e) * s + i];
        }
        let qn = state[COL_Q * s + i];
        let rn = state[COL_R * s + i];
        let rs = params.kind_f;
        let nu = bitcast<f32>(params._pad0);
        let walk2 = params.kind_f2;
        let lw0 = max(state[COL_LW * s + i] - tot.shift, params.floor_ln) - tot.post_shift;
        var acc = 0.0;
        for (var j = 0u; j < params.k; j = j + 1u) {
            let g = samples[2u * j];
            let m = samples[2u * j + 1u];
            if (m.x < 1.5) {
                let y = star_error(q, m);
                let inv = sym3_inverse(p[ut(0u, 0u, ns)] + rs, p[ut(0u, 1u, ns)], p[ut(0u, 2u, ns)], p[ut(1u, 1u, ns)] + rs, p[ut(1u, 2u, ns)], p[ut(2u, 2u, ns)] + rs);
                if (!inv.ok) {
                    acc = NEG_BIG;
                    continue;
                }
                let si0 = inv.r0;
                let si1 = inv.r1;
                let si2 = inv.r2;
                let siy = vec3<f32>(dot(si0, y), dot(si1, y), dot(si2, y));
                let nis = dot(y, siy);
                // H P's columns (P's first three entries of each row, read before any is written), the gain's
                // rows K = P H' S^-1 and dx = K y = P H' (S^-1 y)
                var hp: array<vec3<f32>, 15>;
                var kk: array<vec3<f32>, 15>;
                var dx: array<f32, 15>;
                for (var r = 0u; r < ns; r = r + 1u) {
                    let pr = vec3<f32>(p[ut(r, 0u, ns)], p[ut(r, 1u, ns)], p[ut(r, 2u, ns)]);
                    hp[r] = pr;
                    kk[r] = pr.x * si0 + pr.y * si1 + pr.z * si2;
                    dx[r] = dot(pr, siy);
                }
                // P <- P - K (H P), upper triangle
                for (var r = 0u; r < ns; r = r + 1u) {
                    for (var c = r; c < ns; c = c + 1u) {
                        let e = ut(r, c, ns);
                        p[e] = p[e] - dot(kk[r], hp[c]);
                    }
                }
                let v = vec3<f32>(dx[0], dx[1], dx[2]);
                q = correct(q, v);
                b = b + vec3<f32>(dx[3], dx[4], dx[5]);
                for (var e = 0u; e < np; e = e + 1u) {
                    cs[e] = cs[e] + dx[6u + e];
                }
                acc = acc + star_log_density(inv.det, nis, nu);
            }
            let dt = g.w;
            if (dt > 0.0) {
                // D = (I + M)^-1 by cofactors (I where I + M is singular) and the rate estimate w = D (g - b)
                var a = array<vec3<f32>, 3>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
                for (var e = 0u; e < np; e = e + 1u) {
                    a[ei(e)][ej(e)] = a[ei(e)][ej(e)] + cs[e];
                }
                var cf = array<vec3<f32>, 3>(
                    vec3<f32>(a[1][1] * a[2][2] - a[1][2] * a[2][1], a[0][2] * a[2][1] - a[0][1] * a[2][2], a[0][1] * a[1][2] - a[0][2] * a[1][1]),
                    vec3<f32>(a[1][2] * a[2][0] - a[1][0] * a[2][2], a[0][0] * a[2][2] - a[0][2] * a[2][0], a[0][2] * a[1][0] - a[0][0] * a[1][2]),
                    vec3<f32>(a[1][0] * a[2][1] - a[1][1] * a[2][0], a[0][1] * a[2][0] - a[0][0] * a[2][1], a[0][0] * a[1][1] - a[0][1] * a[1][0]));
                let ddet = a[0][0] * cf[0][0] + a[0][1] * cf[1][0] + a[0][2] * cf[2][0];
                var D = array<vec3<f32>, 3>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
                if (ddet != 0.0) {
                    let inv = 1.0 / ddet;
                    D = array<vec3<f32>, 3>(cf[0] * inv, cf[1] * inv, cf[2] * inv);
                }
                let gv = g.xyz - b;
                let w = vec3<f32>(dot(D[0], gv), dot(D[1], gv), dot(D[2], gv));
                let th2 = dot(w, w) * dt * dt;
                let kc = step_coefficients(th2);
                let blocks = attitude_blocks(w, dt, kc);
                var A = blocks.a;
                var B = blocks.b;
                var BD: array<vec3<f32>, 3>;
                for (var r = 0u; r < 3u; r = r + 1u) {
                    for (var c = 0u; c < 3u; c = c + 1u) {
                        BD[r][c] = B[r][0] * D[0][c] + B[r][1] * D[1][c] + B[r][2] * D[2][c];
                    }
                }
                // G P (3 x N): per column c, y = P_b.c + U P_s.c, then A P_t.c + BD y
                var gp: array<vec3<f32>, 15>;
                for (var c = 0u; c < ns; c = c + 1u) {
                    var yv = vec3<f32>(p[ut(3u, c, ns)], p[ut(4u, c, ns)], p[ut(5u, c, ns)]);
                    for (var e = 0u; e < np; e = e + 1u) {
                        yv[ei(e)] = yv[ei(e)] + w[ej(e)] * p[ut(6u + e, c, ns)];
                    }
                    let pt = vec3<f32>(p[ut(0u, c, ns)], p[ut(1u, c, ns)], p[ut(2u, c, ns)]);
                    gp[c] = vec3<f32>(dot(A[0], pt) + dot(BD[0], yv), dot(A[1], pt) + dot(BD[1], yv), dot(A[2], pt) + dot(BD[2], yv));
                }
                // G P G': row r of G P times G' the same way
                var ptt: array<vec3<f32>, 3>;
                for (var r = 0u; r < 3u; r = r + 1u) {
                    var z = vec3<f32>(gp[3][r], gp[4][r], gp[5][r]);
                    for (var e = 0u; e < np; e = e + 1u) {
                        z[ei(e)] = z[ei(e)] + w[ej(e)] * gp[6u + e][r];
                    }
                    let gr = vec3<f32>(gp[0][r], gp[1][r], gp[2][r]);
                    for (var c = r; c < 3u; c = c + 1u) {
                        ptt[r][c] = dot(gr, A[c]) + dot(z, BD[c]);
                    }
                }
                for (var r = 0u; r < 3u; r = r + 1u) {
                    for (var c = 3u; c < ns; c = c + 1u) {
                        p[ut(r, c, ns)] = gp[c][r];
                    }
                    for (var c = r; c < 3u; c = c + 1u) {
                        p[ut(r, c, ns)] = ptt[r][c];
                    }
                }
                // the 6-state filter's process noise, the parameters' walk
                let su2 = qn / dt;
                let qaa = rn * dt * dt + su2 * dt * dt * dt / 3.0;
                let qab = -su2 * dt * dt / 2.0;
                let qbb = su2 * dt;
                for (var r = 0u; r < 3u; r = r + 1u) {
                    p[ut(r, r, ns)] = p[ut(r, r, ns)] + qaa;
                    p[ut(r, 3u + r, ns)] = p[ut(r, 3u + r, ns)] + qab;
                    p[ut(3u + r, 3u + r, ns)] = p[ut(3u + r, 3u + r, ns)] + qbb;
                }
                for (var e = 6u; e < ns; e = e + 1u) {
                    p[ut(e, e, ns)] = p[ut(e, e, ns)] + walk2 * dt;
                }
                let o = qmul(q, vec4<f32>(kc.cq, kc.sq * w * dt));
                q = o * (0.5 * (3.0 - dot(o, o)));
            }
        }
        let lw = max(lw0 + acc, NEG_BIG);
        state[COL_BX * s + i] = b.x;
        state[COL_BY * s + i] = b.y;
        state[COL_BZ * s + i] = b.z;
        state[CAL_QW * s + i] = q.x;
        state[(CAL_QW + 1u) * s + i] = q.y;
        state[(CAL_QW + 2u) * s + i] = q.z;
        state[(CAL_QW + 3u) * s + i] = q.w;
        for (var e = 0u; e < np; e = e + 1u) {
            state[(CAL_S0 + e) * s + i] = cs[e];
        }
        for (var e = 0u; e < nt; e = e + 1u) {
            state[(p0 + e) * s + i] = p[e];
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
