//! The fast CPU attitude bank of the calibrated filters (f64): [`crate::attitude::calibrated::CalibratedEkf`]'s
//! equations, 9 or 15 states, reorganised for the hardware as [`super::fast`] reorganises the 6-state one.
//!
//! - **Tiles of [`LANES`] hypotheses in structure-of-arrays**, every matrix entry a `[f64; LANES]`, and every
//!   product written with the lanes innermost, so each multiply-add is one vector instruction (AVX-512 or
//!   AVX2+FMA chosen at run time). The full N x N covariance is kept (N = 9 or 15), written symmetrically.
//! - **Only the attitude rows move in a propagation.** With the attitude rows `G = [Phi11, Phi12 D, Phi12 D U]`
//!   of the transition (the rest is I; [`crate::attitude::calibrated`]), `P' = [G P G', G P; P G', P] + Q`,
//!   and `G P = Phi11 P_t. + Phi12 D (P_b. + U P_s.)` with U one rate component per parameter: about 27 N
//!   multiply-adds for `G P` (not 3 N^2) and 6 N for `G P G'`, instead of two dense N x N products.
//! - **The trigonometry by series** where every `th = |w| dt <= 0.1`, as the 6-state engine
//!   ([`super::fast`]'s `series` and `closed`, its quaternion step and star innovation).
//! - **Star update** with the 3 x 3 innovation covariance inverted in closed form and `P <- P - K (H P)`
//!   (the Joseph form's value for the optimal gain, which the reference computes).
//! - **Both cores**: rayon over tiles.
//!
//! Same semantics as the reference engine of these filters ([`super::reference::AttitudeReferenceEngine::calibrated`]);
//! agreement within 1e-9 relative on the moments and the posterior is tested in tests/fast_cpu.rs.
#![allow(non_snake_case)]
use rayon::prelude::*;

use super::fast::{closed, correct, inverse_sym3, rotate, series, star_error, LANES};
use super::{AttitudeSample, AttitudeStart, InnovationLikelihood};
use crate::attitude::{Calibration, CalibrationModel};
use crate::bank::bias::reference::{moments_of, normalise};
use crate::bank::grid::Grid;
use crate::bank::isa::{detect_isa, Isa};
use crate::bank::likelihood::LN_2PI;
use crate::bank::types::{BankConfig, BankError, Engine, Moments};

/// One value per lane.
type L = [f64; LANES];
const Z: L = [0.0; LANES];

/// Memory per hypothesis \[bytes\] of the `N`-state filters: N^2 + 4 + 3 + 9 + 3 f64 tile columns.
pub const fn bytes_per_hypothesis(n: usize) -> usize {
    (n * n + 19) * 8
}

#[derive(Clone)]
struct Tile<const N: usize> {
    /// Attitude q_ref<-body: w, x, y, z.
    q: [L; 4],
    /// Bias estimate [rad/s].
    b: [L; 3],
    /// Calibration parameters' estimates (the first N - 6; [`CalibrationModel::ENTRIES`]).
    s: [L; 9],
    /// Error covariance, full and symmetric.
    p: [[L; N]; N],
    lw: L,
    qn: L,
    rn: L,
    /// Lanes in use (the last tile may be partial; its spare lanes copy lane 0 and are ignored).
    n: usize,
}

/// `(I + M)^-1` of one lane's parameters `s` (I where `I + M` is singular, as the reference), written
/// without an early return so that the lane loop vectorises.
#[inline(always)]
fn d_of<const N: usize>(s: &[f64; 9]) -> [[f64; 3]; 3] {
    let mut a = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for (k, &(i, j)) in CalibrationModel::ENTRIES[..N - 6].iter().enumerate() {
        a[i][j] += s[k];
    }
    let c = [
        [a[1][1] * a[2][2] - a[1][2] * a[2][1], a[0][2] * a[2][1] - a[0][1] * a[2][2], a[0][1] * a[1][2] - a[0][2] * a[1][1]],
        [a[1][2] * a[2][0] - a[1][0] * a[2][2], a[0][0] * a[2][2] - a[0][2] * a[2][0], a[0][2] * a[1][0] - a[0][0] * a[1][2]],
        [a[1][0] * a[2][1] - a[1][1] * a[2][0], a[0][1] * a[2][0] - a[0][0] * a[2][1], a[0][0] * a[1][1] - a[0][1] * a[1][0]],
    ];
    let det = a[0][0] * c[0][0] + a[0][1] * c[1][0] + a[0][2] * c[2][0];
    let singular = det == 0.0;
    let inv = 1.0 / if singular { 1.0 } else { det };
    std::array::from_fn(|i| std::array::from_fn(|j| if singular { (i == j) as u8 as f64 } else { c[i][j] * inv }))
}

/// Lane `l`'s transition rows `[Phi11, Phi12 D]` (module docs) and quaternion step, from its rate
/// estimate `w` and `D = (I + M)^-1` (coefficients `k` from `series` or `closed`).
#[inline(always)]
fn transition_lane<const N: usize>(
    t: &mut Tile<N>,
    G: &mut [[L; 6]; 3],
    l: usize,
    w: [f64; 3],
    D: [[f64; 3]; 3],
    dt: f64,
    k: (f64, f64, f64, f64, f64),
) {
    let (s0, s1, s2, cq, sq) = k;
    let n2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    let (a, b, c) = (dt * s0, dt * dt * s1, dt * dt * dt * s2);
    let W = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]];
    let mut B = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let w2 = w[i] * w[j] - if i == j { n2 } else { 0.0 };
            let id = if i == j { 1.0 } else { 0.0 };
            G[i][j][l] = id - a * W[i][j] + b * w2;
            B[i][j] = b * W[i][j] - dt * id - c * w2;
        }
    }
    // Phi12 D (the parameters' columns, Phi12 D U, are never formed: module docs)
    for i in 0..3 {
        for j in 0..3 {
            G[i][3 + j][l] = B[i][0] * D[0][j] + B[i][1] * D[1][j] + B[i][2] * D[2][j];
        }
    }
    let o = rotate([t.q[0][l], t.q[1][l], t.q[2][l], t.q[3][l]], w, dt, cq, sq);
    for k in 0..4 {
        t.q[k][l] = o[k];
    }
}

/// Propagates every lane of `t` over `dt` with gyro `g` (module docs; [`crate::attitude::calibrated::CalibratedEkf::propagate`]).
#[inline(always)]
fn propagate<const N: usize, const FMA: bool>(t: &mut Tile<N>, g: &[f64; 3], dt: f64, walk2: f64) {
    // per lane: D = (I + M)^-1 and the rate estimate w = D (g - b)
    let mut Ds = [[Z; 3]; 3];
    let mut ws = [Z; 3];
    let mut th2 = Z;
    for l in 0..LANES {
        let s: [f64; 9] = std::array::from_fn(|k| t.s[k][l]);
        let D = d_of::<N>(&s);
        let v = [g[0] - t.b[0][l], g[1] - t.b[1][l], g[2] - t.b[2][l]];
        for i in 0..3 {
            ws[i][l] = D[i][0] * v[0] + D[i][1] * v[1] + D[i][2] * v[2];
            for j in 0..3 {
                Ds[i][j][l] = D[i][j];
            }
        }
        th2[l] = (ws[0][l] * ws[0][l] + ws[1][l] * ws[1][l] + ws[2][l] * ws[2][l]) * dt * dt;
    }
    let th2_max = th2.iter().copied().fold(0.0, f64::max);
    // the transition's attitude rows G and the quaternion step: by series on every lane where all allow
    let mut G = [[Z; 6]; 3];
    let lane = |l: usize| -> ([f64; 3], [[f64; 3]; 3], f64) {
        ([ws[0][l], ws[1][l], ws[2][l]], std::array::from_fn(|i| std::array::from_fn(|j| Ds[i][j][l])), th2[l])
    };
    if th2_max <= 0.01 {
        for l in 0..LANES {
            let (w, D, th2) = lane(l);
            transition_lane(t, &mut G, l, w, D, dt, series(th2));
        }
    } else {
        for l in 0..LANES {
            let (w, D, th2) = lane(l);
            transition_lane(t, &mut G, l, w, D, dt, if th2 <= 0.01 { series(th2) } else { closed(th2) });
        }
    }
    // G P (3 x N) with G's structure: the parameters' columns are D's times the rate (dM w = U ds, U
    // one rate component per parameter), so G P = Phi11 P_t. + Phi12 D (P_b. + U P_s.): per column of P
    // the (N - 6) + 18 multiply-adds of Y = P_b. + U P_s. and the two 3 x 3 products, not 3 N
    let mut GP = [[Z; N]; 3];
    for c in 0..N {
        let mut y = [t.p[3][c], t.p[4][c], t.p[5][c]];
        for (k, &(i, j)) in CalibrationModel::ENTRIES[..N - 6].iter().enumerate() {
            let p = &t.p[6 + k][c];
            for l in 0..LANES {
                y[i][l] = madd::<FMA>(ws[j][l], p[l], y[i][l]);
            }
        }
        for r in 0..3 {
            let mut acc = Z;
            for m in 0..3 {
                let p = &t.p[m][c];
                for l in 0..LANES {
                    acc[l] = madd::<FMA>(G[r][m][l], p[l], acc[l]);
                    acc[l] = madd::<FMA>(G[r][3 + m][l], y[m][l], acc[l]);
                }
            }
            GP[r][c] = acc;
        }
    }
    // G P G' the same way: row r of G P times G' = (G P)_r,t Phi11' + ((G P)_r,b + U (G P)_r,s) (Phi12 D)'
    let mut Ptt = [[Z; 3]; 3];
    for r in 0..3 {
        let mut z = [GP[r][3], GP[r][4], GP[r][5]];
        for (k, &(i, j)) in CalibrationModel::ENTRIES[..N - 6].iter().enumerate() {
            for l in 0..LANES {
                z[i][l] = madd::<FMA>(ws[j][l], GP[r][6 + k][l], z[i][l]);
            }
        }
        for c in r..3 {
            let mut acc = Z;
            for m in 0..3 {
                for l in 0..LANES {
                    acc[l] = madd::<FMA>(GP[r][m][l], G[c][m][l], acc[l]);
                    acc[l] = madd::<FMA>(z[m][l], G[c][3 + m][l], acc[l]);
                }
            }
            Ptt[r][c] = acc;
        }
    }
    for r in 0..3 {
        for c in 3..N {
            t.p[r][c] = GP[r][c];
            t.p[c][r] = GP[r][c];
        }
        for c in r..3 {
            t.p[r][c] = Ptt[r][c];
            t.p[c][r] = Ptt[r][c];
        }
    }
    // the 6-state filter's process noise (crate::attitude::ekf::process_noise), the parameters' walk
    for l in 0..LANES {
        let su2 = t.qn[l] / dt;
        let qaa = t.rn[l] * dt * dt + su2 * dt * dt * dt / 3.0;
        let qab = -su2 * dt * dt / 2.0;
        let qbb = su2 * dt;
        for i in 0..3 {
            t.p[i][i][l] += qaa;
            t.p[i][3 + i][l] += qab;
            t.p[3 + i][i][l] += qab;
            t.p[3 + i][3 + i][l] += qbb;
        }
        for i in 6..N {
            t.p[i][i][l] += walk2 * dt;
        }
    }
}

/// Star update of every lane of `t` with measurement `m` = (w, x, y, z) and star variance `rs`: each
/// lane's innovation log-density under `lik` added to its log weight (-inf, the lane left as it was, where
/// S is not positive definite).
#[inline(always)]
fn update<const N: usize, const FMA: bool>(t: &mut Tile<N>, m: &[f64; 4], rs: f64, lik: InnovationLikelihood) {
    // per lane: the innovation, S^-1 (zero where S failed, so the gain is zero there), its density
    let mut Si = [[Z; 3]; 3];
    let mut siy = [Z; 3];
    let mut ok = [false; LANES];
    for l in 0..LANES {
        let y = star_error([t.q[0][l], t.q[1][l], t.q[2][l], t.q[3][l]], m);
        let p = |i: usize, j: usize| t.p[i][j][l];
        let Some((si, det)) = inverse_sym3(p(0, 0) + rs, p(0, 1), p(0, 2), p(1, 1) + rs, p(1, 2), p(2, 2) + rs) else {
            t.lw[l] = f64::NEG_INFINITY;
            continue;
        };
        ok[l] = true;
        let sy: [f64; 3] = std::array::from_fn(|i| si[i][0] * y[0] + si[i][1] * y[1] + si[i][2] * y[2]);
        let nis = y[0] * sy[0] + y[1] * sy[1] + y[2] * sy[2];
        let ln_det_s = det.ln();
        let inn = crate::attitude::Innovation { nis, log_density: -0.5 * (3.0 * LN_2PI + ln_det_s + nis), ln_det_s };
        t.lw[l] += lik.log_density(&inn);
        for i in 0..3 {
            siy[i][l] = sy[i];
            for j in 0..3 {
                Si[i][j][l] = si[i][j];
            }
        }
    }
    // K = P H' S^-1 (N x 3), dx = K y = P H' (S^-1 y)
    let mut K = [[Z; 3]; N];
    let mut dx = [Z; N];
    for i in 0..N {
        for m in 0..3 {
            let pim = t.p[i][m];
            for j in 0..3 {
                for l in 0..LANES {
                    K[i][j][l] = madd::<FMA>(pim[l], Si[m][j][l], K[i][j][l]);
                }
            }
            for l in 0..LANES {
                dx[i][l] = madd::<FMA>(pim[l], siy[m][l], dx[i][l]);
            }
        }
    }
    // P <- P - K (H P), H P the first three rows of P (read before any is written)
    let HP: [[L; N]; 3] = [t.p[0], t.p[1], t.p[2]];
    for i in 0..N {
        for j in i..N {
            let mut v = t.p[i][j];
            for m in 0..3 {
                for l in 0..LANES {
                    v[l] = madd::<FMA>(-K[i][m][l], HP[m][j][l], v[l]);
                }
            }
            t.p[i][j] = v;
            t.p[j][i] = v;
        }
    }
    for l in 0..LANES {
        if !ok[l] {
            continue;
        }
        let o = correct([t.q[0][l], t.q[1][l], t.q[2][l], t.q[3][l]], [dx[0][l], dx[1][l], dx[2][l]]);
        for k in 0..4 {
            t.q[k][l] = o[k];
        }
        for k in 0..3 {
            t.b[k][l] += dx[3 + k][l];
        }
        for k in 0..N - 6 {
            t.s[k][l] += dx[6 + k][l];
        }
    }
}

/// `a b + c`: fused where the instruction set has FMA (`FMA`; in the portable copy `mul_add` would be a
/// library call), else rounded twice.
#[inline(always)]
fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// Runs `block` over one tile (the body every ISA variant inlines; `FMA`: the products fused).
#[inline(always)]
fn run_tile_body<const N: usize, const FMA: bool>(
    t: &mut Tile<N>,
    block: &[AttitudeSample],
    rs: f64,
    walk2: f64,
    lik: InnovationLikelihood,
) {
    for s in block {
        if let Some(m) = &s.star {
            update::<N, FMA>(t, &[m.w, m.i, m.j, m.k], rs, lik);
        }
        if s.dt > 0.0 {
            propagate::<N, FMA>(t, &s.gyro, s.dt, walk2);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,fma")]
unsafe fn run_tile_avx512<const N: usize>(t: &mut Tile<N>, block: &[AttitudeSample], rs: f64, walk2: f64, lik: InnovationLikelihood) {
    run_tile_body::<N, true>(t, block, rs, walk2, lik)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_tile_avx2<const N: usize>(t: &mut Tile<N>, block: &[AttitudeSample], rs: f64, walk2: f64, lik: InnovationLikelihood) {
    run_tile_body::<N, true>(t, block, rs, walk2, lik)
}

fn run_tile<const N: usize>(isa: Isa, t: &mut Tile<N>, block: &[AttitudeSample], rs: f64, walk2: f64, lik: InnovationLikelihood) {
    match isa {
        // SAFETY: the engine holds these only where Isa::available() found every feature the copies enable
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { run_tile_avx512(t, block, rs, walk2, lik) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { run_tile_avx2(t, block, rs, walk2, lik) },
        _ => run_tile_body::<N, false>(t, block, rs, walk2, lik),
    }
}

/// The fast f64 attitude engine of the `N`-state calibrated filters (9: scale factors, 15: scale factors
/// and misalignments): the hypotheses' filters in structure-of-arrays tiles, vectorised.
pub struct CalibratedFastEngine<const N: usize> {
    grid: Grid,
    floor: f64,
    likelihood: InnovationLikelihood,
    rs: f64,
    walk2: f64,
    tiles: Vec<Tile<N>>,
    isa: Isa,
    /// ln of the evidence so far: the grid-prior-weighted marginal likelihood of the star innovations.
    ln_evidence: f64,
    /// Normalised log posterior (gathered from the tiles after each block).
    lw: Vec<f64>,
}

/// The fast engine of `cal`'s filters (9 or 15 states), boxed.
pub fn engine(grid: &Grid, cfg: &BankConfig, start: &AttitudeStart, cal: Calibration) -> super::AttitudeEngine {
    match cal.model {
        CalibrationModel::Scale => Box::new(CalibratedFastEngine::<9>::new(grid, cfg, start, cal)),
        CalibrationModel::Full => Box::new(CalibratedFastEngine::<15>::new(grid, cfg, start, cal)),
    }
}

impl<const N: usize> CalibratedFastEngine<N> {
    /// Every hypothesis of `grid` a filter of `cal`'s calibration started at `start`.
    ///
    /// # Panics
    /// When `N` is not 6 + `cal.model`'s parameters (a programming error; [`engine`] picks `N`).
    pub fn new(grid: &Grid, cfg: &BankConfig, start: &AttitudeStart, cal: Calibration) -> Self {
        assert_eq!(N, 6 + cal.model.params(), "states for {:?}", cal.model);
        let n = grid.len();
        let lw0 = -(n as f64).ln();
        let (s2, b2) = (start.sigma_star * start.sigma_star, start.sigma_b0 * start.sigma_b0);
        let tiles = (0..n.div_ceil(LANES))
            .map(|ti| {
                let mut p = [[Z; N]; N];
                for i in 0..3 {
                    p[i][i] = [s2; LANES];
                    p[3 + i][3 + i] = [b2; LANES];
                }
                for (i, row) in p.iter_mut().enumerate().skip(6) {
                    row[i] = [cal.sigma0 * cal.sigma0; LANES];
                }
                let lane = |l: usize| (ti * LANES + l).min(n - 1);
                Tile {
                    q: [[start.q0.w; LANES], [start.q0.i; LANES], [start.q0.j; LANES], [start.q0.k; LANES]],
                    b: [Z; 3],
                    s: [Z; 9],
                    p,
                    lw: [lw0; LANES],
                    qn: std::array::from_fn(|l| grid.q[lane(l)]),
                    rn: std::array::from_fn(|l| grid.r[lane(l)]),
                    n: (n - ti * LANES).min(LANES),
                }
            })
            .collect();
        CalibratedFastEngine {
            grid: grid.clone(),
            floor: cfg.floor,
            likelihood: start.likelihood,
            rs: s2,
            walk2: cal.walk * cal.walk,
            tiles,
            isa: detect_isa(),
            ln_evidence: 0.0,
            lw: vec![lw0; n],
        }
    }

    /// Runs the tiles with `isa` instead of the fastest this CPU has (the tests run every one the CPU can
    /// against the reference); an instruction set the CPU lacks is refused.
    pub fn with_isa(mut self, isa: Isa) -> Result<Self, String> {
        self.isa = isa.require()?;
        Ok(self)
    }

    fn gather<T>(&self, f: impl Fn(&Tile<N>, usize) -> T) -> Vec<T> {
        self.tiles.iter().flat_map(|t| (0..t.n).map(move |l| (t, l))).map(|(t, l)| f(t, l)).collect()
    }
}

impl<const N: usize> Engine<AttitudeSample> for CalibratedFastEngine<N> {
    fn name(&self) -> String {
        format!(
            "fast cpu calibrated attitude EKF bank ({N} states, f64, {:?}, tiles of {LANES}, {} threads)",
            self.isa,
            rayon::current_num_threads()
        )
    }

    fn step_block(&mut self, block: &[AttitudeSample]) -> Result<Moments, BankError> {
        let (isa, rs, walk2, lik) = (self.isa, self.rs, self.walk2, self.likelihood);
        // the previous block's normalisation into the tiles' log weights
        let mut i = 0;
        for t in &mut self.tiles {
            for l in 0..t.n {
                t.lw[l] = self.lw[i];
                i += 1;
            }
        }
        self.tiles.par_iter_mut().for_each(|t| run_tile(isa, t, block, rs, walk2, lik));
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
