//! The fast CPU attitude bank (f64): the reference engine's EKF reorganised for the hardware.
//!
//! - **Tiles of [`LANES`] hypotheses in structure-of-arrays** (quaternion, bias, the 21 entries of the
//!   symmetric 6 x 6 covariance, log weight, Q, R), so every step is a loop over lanes of straight-line
//!   arithmetic that the compiler vectorises (AVX-512 or AVX2+FMA chosen at run time).
//! - **The covariance propagation in 3 x 3 blocks.** With `Phi = [[A, B], [0, I]]`, `A = I - a W + b W^2`,
//!   `B = b W - I dt - c W^2` (`W = [w x]`, [`crate::attitude::ekf::transition`]):
//!   `M1 = A Paa + B Pab'`, `M2 = A Pab + B Pbb`, `Paa' = M1 A' + M2 B' + Qaa`, `Pab' = M2 + Qab`,
//!   `Pbb' = Pbb + Qbb`: about 190 multiply-adds instead of two dense 6 x 6 products, only the upper
//!   triangle of the symmetric blocks computed.
//! - **No trigonometry in the common case.** The transition coefficients `a, b, c` and the quaternion
//!   increment `cos(th/2), sin(th/2)/th` are even series in `th = |w| dt`; for `th <= 0.1` (every lane of the
//!   tile) they are evaluated as polynomials to `th^8` (truncation below 3e-18 relative), else with
//!   `sin`/`cos` lane by lane.
//! - **Star update** with the innovation covariance inverted in closed form (adjugate of the symmetric 3 x 3
//!   S; ln det S from the same determinant) and `P <- P - K (H P)` (the Joseph form's value for the optimal
//!   gain, which the reference computes).
//! - **Both cores**: rayon over tiles.
//!
//! Same semantics as the reference ([`super::reference`]); agreement within 1e-9 relative on the moments and
//! the posterior is tested in tests/fast_cpu.rs (the differences are rounding: the closed-form inverse for
//! the Cholesky one, the simple covariance update for the Joseph form, the series for the trigonometry).
#![allow(non_snake_case)]
use rayon::prelude::*;

use super::{AttitudeSample, AttitudeStart, InnovationLikelihood};
use crate::bank::bias::reference::{moments_of, normalise};
use crate::bank::grid::Grid;
use crate::bank::likelihood::LN_2PI;
use crate::bank::types::{BankConfig, BankError, Engine, Moments};

/// Hypotheses per tile (one AVX-512 register of f64).
pub const LANES: usize = 8;

/// Memory per hypothesis \[bytes\]: 4 + 3 + 21 + 3 f64 tile columns.
pub const BYTES_PER_HYPOTHESIS: usize = 31 * 8;

/// Index of P\[i\]\[j\] (i <= j) in the upper triangle, row by row.
const fn ut(i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    6 * i - i * i.saturating_sub(1) / 2 + (j - i)
}

/// The 6 x 6 index table of [`ut`].
const IDX: [[usize; 6]; 6] = {
    let mut t = [[0; 6]; 6];
    let mut i = 0;
    while i < 6 {
        let mut j = 0;
        while j < 6 {
            t[i][j] = ut(i, j);
            j += 1;
        }
        i += 1;
    }
    t
};

#[derive(Clone)]
struct Tile {
    /// Attitude q_ref<-body: w, x, y, z.
    q: [[f64; LANES]; 4],
    /// Bias estimate [rad/s].
    b: [[f64; LANES]; 3],
    /// Covariance, upper triangle ([`IDX`]).
    p: [[f64; LANES]; 21],
    lw: [f64; LANES],
    qn: [f64; LANES],
    rn: [f64; LANES],
    /// Lanes in use (the last tile may be partial; its spare lanes copy lane 0 and are ignored).
    n: usize,
}

/// `sin th / th`, `(1 - cos th) / th^2`, `(th - sin th) / th^3`, `cos(th/2)`, `sin(th/2) / th` by their
/// series to th^8 (th2 = th^2 <= 0.01).
#[inline(always)]
pub(super) fn series(th2: f64) -> (f64, f64, f64, f64, f64) {
    let x = th2;
    let s0 = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)));
    let s1 = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))));
    let s2 = (1.0 / 6.0) * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0 * (1.0 - x / 110.0))));
    let h = 0.25 * x; // (th/2)^2
    let cq = 1.0 - h / 2.0 * (1.0 - h / 12.0 * (1.0 - h / 30.0 * (1.0 - h / 56.0)));
    let sq = 0.5 * (1.0 - h / 6.0 * (1.0 - h / 20.0 * (1.0 - h / 42.0 * (1.0 - h / 72.0))));
    (s0, s1, s2, cq, sq)
}

/// The same five coefficients in closed form (any th > 0).
#[inline(always)]
pub(super) fn closed(th2: f64) -> (f64, f64, f64, f64, f64) {
    let th = th2.sqrt();
    let (s, c) = th.sin_cos();
    let (sh, ch) = (0.5 * th).sin_cos();
    (s / th, (1.0 - c) / th2, (th - s) / (th2 * th), ch, sh / th)
}

/// Propagates lane `l` of `t` over `dt` with gyro `g` (coefficients `k` from [`series`] or [`closed`]).
#[inline(always)]
fn propagate_lane(t: &mut Tile, l: usize, g: &[f64; 3], dt: f64, k: (f64, f64, f64, f64, f64)) {
    let w = [g[0] - t.b[0][l], g[1] - t.b[1][l], g[2] - t.b[2][l]];
    let (s0, s1, s2, cq, sq) = k;
    let (a, b, c) = (dt * s0, dt * dt * s1, dt * dt * dt * s2);
    // W = [w x], W^2 = w w' - |w|^2 I
    let W = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
    let n2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    let mut A = [[0.0; 3]; 3];
    let mut B = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let w2 = w[i] * w[j] - if i == j { n2 } else { 0.0 };
            let id = if i == j { 1.0 } else { 0.0 };
            A[i][j] = id - a * W[i][j] + b * w2;
            B[i][j] = b * W[i][j] - dt * id - c * w2;
        }
    }
    let p = |i: usize, j: usize| t.p[IDX[i][j]][l];
    // M1 = A Paa + B Pba, M2 = A Pab + B Pbb
    let mut M1 = [[0.0; 3]; 3];
    let mut M2 = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (mut m1, mut m2) = (0.0, 0.0);
            for k in 0..3 {
                m1 += A[i][k] * p(k, j) + B[i][k] * p(3 + k, j);
                m2 += A[i][k] * p(k, 3 + j) + B[i][k] * p(3 + k, 3 + j);
            }
            M1[i][j] = m1;
            M2[i][j] = m2;
        }
    }
    let (qn, rn) = (t.qn[l], t.rn[l]);
    let sv2 = rn * dt;
    let su2 = qn / dt;
    let qaa = sv2 * dt + su2 * dt * dt * dt / 3.0;
    let qab = -su2 * dt * dt / 2.0;
    let qbb = su2 * dt;
    for i in 0..3 {
        for j in i..3 {
            let mut v = 0.0;
            for k in 0..3 {
                v += M1[i][k] * A[j][k] + M2[i][k] * B[j][k];
            }
            t.p[IDX[i][j]][l] = v + if i == j { qaa } else { 0.0 };
        }
    }
    for i in 0..3 {
        for j in 0..3 {
            t.p[IDX[i][3 + j]][l] = M2[i][j] + if i == j { qab } else { 0.0 };
        }
        t.p[IDX[3 + i][3 + i]][l] += qbb;
    }
    let o = rotate([t.q[0][l], t.q[1][l], t.q[2][l], t.q[3][l]], w, dt, cq, sq);
    for k in 0..4 {
        t.q[k][l] = o[k];
    }
}

/// `q (x) (cos(th/2), sin(th/2)/th * w dt)` with `cq`, `sq` from [`series`] or [`closed`], then the
/// first-order renormalisation (nalgebra's renormalize_fast, as [`crate::attitude::quat::propagate`]).
#[inline(always)]
pub(super) fn rotate(q: [f64; 4], w: [f64; 3], dt: f64, cq: f64, sq: f64) -> [f64; 4] {
    let mut o = mul(q, cq, [sq * w[0] * dt, sq * w[1] * dt, sq * w[2] * dt]);
    let f = 0.5 * (3.0 - (o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3]));
    for x in &mut o {
        *x *= f;
    }
    o
}

/// The Hamilton product `q (x) (dw, dv)`.
#[inline(always)]
fn mul(q: [f64; 4], dw: f64, dv: [f64; 3]) -> [f64; 4] {
    let (qw, qv) = (q[0], [q[1], q[2], q[3]]);
    [
        qw * dw - (qv[0] * dv[0] + qv[1] * dv[1] + qv[2] * dv[2]),
        qw * dv[0] + dw * qv[0] + (qv[1] * dv[2] - qv[2] * dv[1]),
        qw * dv[1] + dw * qv[1] + (qv[2] * dv[0] - qv[0] * dv[2]),
        qw * dv[2] + dw * qv[2] + (qv[0] * dv[1] - qv[1] * dv[0]),
    ]
}

/// The star innovation `y = log(q* (x) m)` \[rad\] (the shorter rotation), as
/// [`crate::attitude::quat::error_rotvec`].
#[inline(always)]
pub(super) fn star_error(q: [f64; 4], m: &[f64; 4]) -> [f64; 3] {
    let (qw, qv) = (q[0], [q[1], q[2], q[3]]);
    let (mw, mv) = (m[0], [m[1], m[2], m[3]]);
    let mut ew = qw * mw + (qv[0] * mv[0] + qv[1] * mv[1] + qv[2] * mv[2]);
    let mut ev = [
        qw * mv[0] - mw * qv[0] - (qv[1] * mv[2] - qv[2] * mv[1]),
        qw * mv[1] - mw * qv[1] - (qv[2] * mv[0] - qv[0] * mv[2]),
        qw * mv[2] - mw * qv[2] - (qv[0] * mv[1] - qv[1] * mv[0]),
    ];
    if ew < 0.0 {
        ew = -ew;
        ev = [-ev[0], -ev[1], -ev[2]];
    }
    let nv = (ev[0] * ev[0] + ev[1] * ev[1] + ev[2] * ev[2]).sqrt();
    let f = if nv < 1e-8 { 2.0 / ew * (1.0 - nv * nv / (3.0 * ew * ew)) } else { 2.0 * nv.atan2(ew) / nv };
    [ev[0] * f, ev[1] * f, ev[2] * f]
}

/// The inverse and determinant of the symmetric 3 x 3 `S` (upper triangle s00, s01, s02, s11, s12, s22)
/// by cofactors; `None` where S is not positive definite (its leading minors).
#[inline(always)]
pub(super) fn inverse_sym3(s00: f64, s01: f64, s02: f64, s11: f64, s12: f64, s22: f64) -> Option<([[f64; 3]; 3], f64)> {
    let c00 = s11 * s22 - s12 * s12;
    let c01 = s02 * s12 - s01 * s22;
    let c02 = s01 * s12 - s02 * s11;
    let det = s00 * c00 + s01 * c01 + s02 * c02;
    if !(det > 0.0 && s00 > 0.0 && s00 * s11 - s01 * s01 > 0.0) {
        return None;
    }
    let inv_det = 1.0 / det;
    let c11 = s00 * s22 - s02 * s02;
    let c12 = s01 * s02 - s00 * s12;
    let c22 = s00 * s11 - s01 * s01;
    Some((
        [
            [c00 * inv_det, c01 * inv_det, c02 * inv_det],
            [c01 * inv_det, c11 * inv_det, c12 * inv_det],
            [c02 * inv_det, c12 * inv_det, c22 * inv_det],
        ],
        det,
    ))
}

/// `q (x) exp(dtheta / 2)`, exactly renormalised (as [`crate::attitude::AttitudeEkf::update`]).
#[inline(always)]
pub(super) fn correct(q: [f64; 4], dtheta: [f64; 3]) -> [f64; 4] {
    let d = crate::attitude::quat::exp_rotvec(&dtheta);
    let o = mul(q, d.w, [d.i, d.j, d.k]);
    let inv_n = 1.0 / (o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3]).sqrt();
    o.map(|x| x * inv_n)
}

/// Star update of lane `l` with measurement `m` = (w, x, y, z) and star variance `rs`; returns the
/// innovation's log-density under `lik` (-inf when S is not positive definite).
#[inline(always)]
fn update_lane(t: &mut Tile, l: usize, m: &[f64; 4], rs: f64, lik: InnovationLikelihood) -> f64 {
    let q = [t.q[0][l], t.q[1][l], t.q[2][l], t.q[3][l]];
    let y = star_error(q, m);
    let p = |t: &Tile, i: usize, j: usize| t.p[IDX[i][j]][l];
    // S = Paa + rs I, its inverse by cofactors
    let Some((Si, det)) = inverse_sym3(p(t, 0, 0) + rs, p(t, 0, 1), p(t, 0, 2), p(t, 1, 1) + rs, p(t, 1, 2), p(t, 2, 2) + rs) else {
        return f64::NEG_INFINITY;
    };
    let siy = [
        Si[0][0] * y[0] + Si[0][1] * y[1] + Si[0][2] * y[2],
        Si[1][0] * y[0] + Si[1][1] * y[1] + Si[1][2] * y[2],
        Si[2][0] * y[0] + Si[2][1] * y[1] + Si[2][2] * y[2],
    ];
    let nis = y[0] * siy[0] + y[1] * siy[1] + y[2] * siy[2];
    // K = P H' S^-1 (6 x 3): row i = P[i][0..3] S^-1; dx = K y = P[i][0..3] . (S^-1 y)
    let mut K = [[0.0; 3]; 6];
    let mut dx = [0.0; 6];
    for i in 0..6 {
        for j in 0..3 {
            K[i][j] = p(t, i, 0) * Si[0][j] + p(t, i, 1) * Si[1][j] + p(t, i, 2) * Si[2][j];
        }
        dx[i] = p(t, i, 0) * siy[0] + p(t, i, 1) * siy[1] + p(t, i, 2) * siy[2];
    }
    // P <- P - K (H P), upper triangle (H P = the first three rows of P)
    let mut np = [0.0; 21];
    for i in 0..6 {
        for j in i..6 {
            np[IDX[i][j]] = p(t, i, j) - (K[i][0] * p(t, 0, j) + K[i][1] * p(t, 1, j) + K[i][2] * p(t, 2, j));
        }
    }
    for (e, v) in np.iter().enumerate() {
        t.p[e][l] = *v;
    }
    // q <- q (x) exp(dtheta / 2); b += db
    let o = correct(q, [dx[0], dx[1], dx[2]]);
    for k in 0..4 {
        t.q[k][l] = o[k];
    }
    for k in 0..3 {
        t.b[k][l] += dx[3 + k];
    }
    let ln_det_s = det.ln();
    lik.log_density(&crate::attitude::Innovation { nis, log_density: -0.5 * (3.0 * LN_2PI + ln_det_s + nis), ln_det_s })
}

/// Runs `block` over one tile (the body every ISA variant inlines).
#[inline(always)]
fn run_tile_body(t: &mut Tile, block: &[AttitudeSample], rs: f64, lik: InnovationLikelihood) {
    for s in block {
        if let Some(m) = &s.star {
            let m = [m.w, m.i, m.j, m.k];
            for l in 0..LANES {
                let ld = update_lane(t, l, &m, rs, lik);
                t.lw[l] += ld;
            }
        }
        if s.dt > 0.0 {
            let mut th2_max = 0.0f64;
            for l in 0..LANES {
                let w = [s.gyro[0] - t.b[0][l], s.gyro[1] - t.b[1][l], s.gyro[2] - t.b[2][l]];
                th2_max = th2_max.max((w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * s.dt * s.dt);
            }
            if th2_max <= 0.01 {
                for l in 0..LANES {
                    let w = [s.gyro[0] - t.b[0][l], s.gyro[1] - t.b[1][l], s.gyro[2] - t.b[2][l]];
                    let k = series((w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * s.dt * s.dt);
                    propagate_lane(t, l, &s.gyro, s.dt, k);
                }
            } else {
                for l in 0..LANES {
                    let w = [s.gyro[0] - t.b[0][l], s.gyro[1] - t.b[1][l], s.gyro[2] - t.b[2][l]];
                    let th2 = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * s.dt * s.dt;
                    let k = if th2 <= 0.01 { series(th2) } else { closed(th2) };
                    propagate_lane(t, l, &s.gyro, s.dt, k);
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,fma")]
unsafe fn run_tile_avx512(t: &mut Tile, block: &[AttitudeSample], rs: f64, lik: InnovationLikelihood) {
    run_tile_body(t, block, rs, lik)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_tile_avx2(t: &mut Tile, block: &[AttitudeSample], rs: f64, lik: InnovationLikelihood) {
    run_tile_body(t, block, rs, lik)
}

use crate::bank::isa::{detect_isa, Isa};

fn run_tile(isa: Isa, t: &mut Tile, block: &[AttitudeSample], rs: f64, lik: InnovationLikelihood) {
    match isa {
        // SAFETY: the engine holds these only where Isa::available() found every feature the copies enable
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { run_tile_avx512(t, block, rs, lik) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { run_tile_avx2(t, block, rs, lik) },
        _ => run_tile_body(t, block, rs, lik),
    }
}

/// The fast f64 attitude engine: the hypotheses' EKFs in structure-of-arrays tiles, vectorised.
pub struct AttitudeFastEngine {
    grid: Grid,
    floor: f64,
    likelihood: InnovationLikelihood,
    rs: f64,
    tiles: Vec<Tile>,
    isa: Isa,
    /// ln of the evidence so far: the grid-prior-weighted marginal likelihood of the star innovations.
    ln_evidence: f64,
    /// Normalised log posterior (gathered from the tiles after each block).
    lw: Vec<f64>,
}

impl AttitudeFastEngine {
    /// Runs the tiles with `isa` instead of the fastest this CPU has (the tests run every one the CPU can
    /// against the reference); an instruction set the CPU lacks is refused.
    pub fn with_isa(mut self, isa: Isa) -> Result<Self, String> {
        self.isa = isa.require()?;
        Ok(self)
    }

    /// Every hypothesis of `grid` started at `start`.
    pub fn new(grid: &Grid, cfg: &BankConfig, start: &AttitudeStart) -> Self {
        let n = grid.len();
        let lw0 = -(n as f64).ln();
        let (s2, b2) = (start.sigma_star * start.sigma_star, start.sigma_b0 * start.sigma_b0);
        let tiles = (0..n.div_ceil(LANES))
            .map(|ti| {
                let mut p = [[0.0; LANES]; 21];
                for i in 0..3 {
                    p[IDX[i][i]] = [s2; LANES];
                    p[IDX[3 + i][3 + i]] = [b2; LANES];
                }
                let lane = |l: usize| (ti * LANES + l).min(n - 1);
                Tile {
                    q: [[start.q0.w; LANES], [start.q0.i; LANES], [start.q0.j; LANES], [start.q0.k; LANES]],
                    b: [[0.0; LANES]; 3],
                    p,
                    lw: [lw0; LANES],
                    qn: std::array::from_fn(|l| grid.q[lane(l)]),
                    rn: std::array::from_fn(|l| grid.r[lane(l)]),
                    n: (n - ti * LANES).min(LANES),
                }
            })
            .collect();
        AttitudeFastEngine {
            grid: grid.clone(),
            floor: cfg.floor,
            likelihood: start.likelihood,
            rs: s2,
            tiles,
            isa: detect_isa(),
            ln_evidence: 0.0,
            lw: vec![lw0; n],
        }
    }

    fn gather<T>(&self, f: impl Fn(&Tile, usize) -> T) -> Vec<T> {
        self.tiles.iter().flat_map(|t| (0..t.n).map(move |l| (t, l))).map(|(t, l)| f(t, l)).collect()
    }
}

impl Engine<AttitudeSample> for AttitudeFastEngine {
    fn name(&self) -> String {
        format!("fast cpu attitude EKF bank (f64, {:?}, tiles of {LANES}, {} threads)", self.isa, rayon::current_num_threads())
    }

    fn step_block(&mut self, block: &[AttitudeSample]) -> Result<Moments, BankError> {
        let (isa, rs, lik) = (self.isa, self.rs, self.likelihood);
        // the previous block's normalisation into the tiles' log weights
        let mut i = 0;
        for t in &mut self.tiles {
            for l in 0..t.n {
                t.lw[l] = self.lw[i];
                i += 1;
            }
        }
        self.tiles.par_iter_mut().for_each(|t| run_tile(isa, t, block, rs, lik));
        self.lw = self.gather(|t, l| t.lw[l]);
        if self.lw.iter().all(|x| *x == f64::NEG_INFINITY) {
            return Err(BankError::InvalidSample { index: 0, what: "every hypothesis' innovation covariance failed".into() });
        }
        self.ln_evidence += normalise(&mut self.lw, self.floor);
        let b = self.gather(|t, l| [t.b[0][l], t.b[1][l], t.b[2][l]]);
        Ok(moments_of(&self.grid, &self.lw, &b))
    }

    fn ln_evidence(&self) -> Option<f64> {
        Some(self.ln_evidence)
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        Ok(self.lw.iter().map(|x| x.exp()).collect())
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        Ok(self.gather(|t, l| [t.b[0][l], t.b[1][l], t.b[2][l]]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upper_triangle_index_is_a_bijection() {
        let mut seen = [false; 21];
        for i in 0..6 {
            for j in i..6 {
                assert!(!seen[IDX[i][j]]);
                seen[IDX[i][j]] = true;
                assert_eq!(IDX[i][j], IDX[j][i]);
            }
        }
        assert!(seen.iter().all(|s| *s));
    }

    /// The series and the closed forms agree where both are valid (th^2 <= 0.01) to rounding.
    #[test]
    fn series_equal_closed_forms() {
        // the closed forms lose digits to cancellation at small th (their (1 - cos th) / th^2 is off by 1e-4
        // at th = 1e-6), so they are compared where they are accurate, and the series against the limits
        for th2 in [3e-3, 0.01] {
            let (a, b) = (series(th2), closed(th2));
            for (x, y) in [(a.0, b.0), (a.1, b.1), (a.2, b.2), (a.3, b.3), (a.4, b.4)] {
                assert!((x - y).abs() <= 1e-12 * y.abs(), "th2 {th2}: {x} vs {y}");
            }
        }
        let a = series(1e-12);
        for (x, y) in [(a.0, 1.0), (a.1, 0.5), (a.2, 1.0 / 6.0), (a.3, 1.0), (a.4, 0.5)] {
            assert!((x - y).abs() <= 1e-12, "{x} vs {y}");
        }
        let e = series(0.01);
        let c = closed(0.01);
        assert!((e.0 - c.0).abs() < 1e-15 && (e.3 - c.3).abs() < 1e-15 && (e.4 - c.4).abs() < 1e-15);
    }
}
