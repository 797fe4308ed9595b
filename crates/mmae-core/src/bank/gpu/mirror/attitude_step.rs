//! Mirror of shaders/attitude/step.wgsl (with the functions it imports from shaders/shared/attitude.wgsl): the same arithmetic in the same order (WGSL's `dot(a, b)` is
//! `a.x b.x + a.y b.y + a.z b.z`, left to right; `atan2`, `sin`, `cos`, `sqrt` are the platform's).
#![allow(non_snake_case)]
use super::shared::*;
use crate::bank::gpu::layout::*;

const LN_2PI: f32 = 1.837_877;

fn dot3(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn dot4(a: [f32; 4], b: [f32; 4]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

fn qmul(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    [
        a[0] * b[0] - (a[1] * b[1] + a[2] * b[2] + a[3] * b[3]),
        a[0] * b[1] + b[0] * a[1] + (a[2] * b[3] - a[3] * b[2]),
        a[0] * b[2] + b[0] * a[2] + (a[3] * b[1] - a[1] * b[3]),
        a[0] * b[3] + b[0] * a[3] + (a[1] * b[2] - a[2] * b[1]),
    ]
}

fn utw(i: usize, j: usize) -> usize {
    ut(i, j)
}

/// shaders/attitude/step.wgsl over one chunk; `samples` holds two vec4 per sample.
pub fn attitude_step(p: &Params, state: &mut [f32], samples: &[[f32; 4]], parts: &mut [Partial], tot: &Totals) {
    let s = p.stride as usize;
    let rs = p.kind_f;
    let nu = f32::from_bits(p._pad0);
    level1(p, parts, lse_merge, |i| {
        let mut b = [state[COL_BX * s + i], state[COL_BY * s + i], state[COL_BZ * s + i]];
        let mut q = [state[ATT_QW * s + i], state[(ATT_QW + 1) * s + i], state[(ATT_QW + 2) * s + i], state[(ATT_QW + 3) * s + i]];
        let mut pp = [0f32; 21];
        for (e, v) in pp.iter_mut().enumerate() {
            *v = state[(ATT_P0 + e) * s + i];
        }
        let qn = state[COL_Q * s + i];
        let rn = state[COL_R * s + i];
        let lw0 = (state[COL_LW * s + i] - tot.shift).max(p.floor_ln) - tot.post_shift;
        let mut acc = 0f32;
        'samples: for j in 0..p.k as usize {
            let g = samples[2 * j];
            let m = samples[2 * j + 1];
            if m[0] < 1.5 {
                let mut ew = q[0] * m[0] + (q[1] * m[1] + q[2] * m[2] + q[3] * m[3]);
                let mut ev = [
                    q[0] * m[1] - m[0] * q[1] - (q[2] * m[3] - q[3] * m[2]),
                    q[0] * m[2] - m[0] * q[2] - (q[3] * m[1] - q[1] * m[3]),
                    q[0] * m[3] - m[0] * q[3] - (q[1] * m[2] - q[2] * m[1]),
                ];
                if ew < 0.0 {
                    ew = -ew;
                    ev = [-ev[0], -ev[1], -ev[2]];
                }
                let nv = dot3(ev, ev).sqrt();
                let mut f = 2.0 / ew;
                if nv >= 1e-8 {
                    f = 2.0 * nv.atan2(ew) / nv;
                }
                let y = [ev[0] * f, ev[1] * f, ev[2] * f];
                let (s00, s01, s02, s11, s12, s22) = (pp[0] + rs, pp[1], pp[2], pp[6] + rs, pp[7], pp[11] + rs);
                let c00 = s11 * s22 - s12 * s12;
                let c01 = s02 * s12 - s01 * s22;
                let c02 = s01 * s12 - s02 * s11;
                let det = s00 * c00 + s01 * c01 + s02 * c02;
                if !(det > 0.0 && s00 > 0.0 && s00 * s11 - s01 * s01 > 0.0) {
                    acc = NEG_BIG;
                    continue 'samples;
                }
                let inv_det = 1.0 / det;
                let c11 = s00 * s22 - s02 * s02;
                let c12 = s01 * s02 - s00 * s12;
                let c22 = s00 * s11 - s01 * s01;
                let si0 = [c00 * inv_det, c01 * inv_det, c02 * inv_det];
                let si1 = [c01 * inv_det, c11 * inv_det, c12 * inv_det];
                let si2 = [c02 * inv_det, c12 * inv_det, c22 * inv_det];
                let siy = [dot3(si0, y), dot3(si1, y), dot3(si2, y)];
                let nis = dot3(y, siy);
                let mut kk = [[0f32; 3]; 6];
                let mut dx = [0f32; 6];
                for r in 0..6 {
                    let pr = [pp[utw(r, 0)], pp[utw(r, 1)], pp[utw(r, 2)]];
                    kk[r] = std::array::from_fn(|c| pr[0] * si0[c] + pr[1] * si1[c] + pr[2] * si2[c]);
                    dx[r] = dot3(pr, siy);
                }
                let mut np = [0f32; 21];
                for r in 0..6 {
                    for c in r..6 {
                        let hp = [pp[utw(0, c)], pp[utw(1, c)], pp[utw(2, c)]];
                        np[utw(r, c)] = pp[utw(r, c)] - dot3(kk[r], hp);
                    }
                }
                pp = np;
                let v = [dx[0], dx[1], dx[2]];
                let th2 = dot3(v, v);
                let th = th2.sqrt();
                let mut cq = 1.0 - th2 / 8.0 + th2 * th2 / 384.0;
                let mut sq = 0.5 - th2 / 48.0 + th2 * th2 / 3840.0;
                if th >= 1e-4 {
                    cq = (0.5 * th).cos();
                    sq = (0.5 * th).sin() / th;
                }
                let o = qmul(q, [cq, sq * v[0], sq * v[1], sq * v[2]]);
                let n = dot4(o, o).sqrt();
                q = [o[0] / n, o[1] / n, o[2] / n, o[3] / n];
                b = [b[0] + dx[3], b[1] + dx[4], b[2] + dx[5]];
                let ln_det = ln_acc(det);
                let mut ld = -0.5 * (3.0 * LN_2PI + ln_det + nis);
                if nu > 0.0 {
                    ld = -0.5 * ln_det - 0.5 * (nu + 3.0) * ln_acc(1.0 + nis / nu);
                }
                acc += ld;
            }
            let dt = g[3];
            if dt > 0.0 {
                let w = [g[0] - b[0], g[1] - b[1], g[2] - b[2]];
                let th2 = dot3(w, w) * dt * dt;
                let (s0, s1, s2, cq, sq);
                if th2 <= 0.01 {
                    let x = th2;
                    s0 = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)));
                    s1 = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))));
                    s2 = (1.0 / 6.0) * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0 * (1.0 - x / 110.0))));
                    let h = 0.25 * x;
                    cq = 1.0 - h / 2.0 * (1.0 - h / 12.0 * (1.0 - h / 30.0 * (1.0 - h / 56.0)));
                    sq = 0.5 * (1.0 - h / 6.0 * (1.0 - h / 20.0 * (1.0 - h / 42.0 * (1.0 - h / 72.0))));
                } else {
                    let th = th2.sqrt();
                    s0 = th.sin() / th;
                    s1 = (1.0 - th.cos()) / th2;
                    s2 = (th - th.sin()) / (th2 * th);
                    cq = (0.5 * th).cos();
                    sq = (0.5 * th).sin() / th;
                }
                let a = dt * s0;
                let bb = dt * dt * s1;
                let cc = dt * dt * dt * s2;
                let n2 = dot3(w, w);
                let W = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
                let mut A = [[0f32; 3]; 3];
                let mut B = [[0f32; 3]; 3];
                for r in 0..3 {
                    for c in 0..3 {
                        let (id, d2) = if r == c { (1.0, n2) } else { (0.0, 0.0) };
                        let w2 = w[r] * w[c] - d2;
                        A[r][c] = id - a * W[r][c] + bb * w2;
                        B[r][c] = bb * W[r][c] - dt * id - cc * w2;
                    }
                }
                let mut M1 = [[0f32; 3]; 3];
                let mut M2 = [[0f32; 3]; 3];
                for r in 0..3 {
                    for c in 0..3 {
                        let (mut m1, mut m2) = (0f32, 0f32);
                        for k in 0..3 {
                            m1 = m1 + A[r][k] * pp[utw(k, c)] + B[r][k] * pp[utw(3 + k, c)];
                            m2 = m2 + A[r][k] * pp[utw(k, 3 + c)] + B[r][k] * pp[utw(3 + k, 3 + c)];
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
                for r in 0..3 {
                    for c in r..3 {
                        let mut v = 0f32;
                        for k in 0..3 {
                            v = v + M1[r][k] * A[c][k] + M2[r][k] * B[c][k];
                        }
                        pp[utw(r, c)] = v + if r == c { qaa } else { 0.0 };
                    }
                }
                for r in 0..3 {
                    for c in 0..3 {
                        pp[utw(r, 3 + c)] = M2[r][c] + if r == c { qab } else { 0.0 };
                    }
                    pp[utw(3 + r, 3 + r)] += qbb;
                }
                let o = qmul(q, [cq, sq * w[0] * dt, sq * w[1] * dt, sq * w[2] * dt]);
                let f = 0.5 * (3.0 - dot4(o, o));
                q = [o[0] * f, o[1] * f, o[2] * f, o[3] * f];
            }
        }
        let lw = (lw0 + acc).max(NEG_BIG);
        state[COL_BX * s + i] = b[0];
        state[COL_BY * s + i] = b[1];
        state[COL_BZ * s + i] = b[2];
        for k in 0..4 {
            state[(ATT_QW + k) * s + i] = q[k];
        }
        for (e, v) in pp.iter().enumerate() {
            state[(ATT_P0 + e) * s + i] = *v;
        }
        state[COL_LW * s + i] = lw;
        Partial { m: lw, idx: p.base + i as u32, s: 1.0, ..Partial::EMPTY }
    });
}
