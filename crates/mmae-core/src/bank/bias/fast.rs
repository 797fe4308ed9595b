//! The fast CPU engine (f64): the reference engine's arithmetic reorganised for the hardware.
//!
//! - **Tiles** of [`TILE`] hypotheses in structure-of-arrays, so the inner loop over hypotheses is
//!   vectorised (AVX-512 or AVX2+FMA chosen at run time; a portable build otherwise), and a whole block of
//!   samples runs over one tile while its state sits in L1.
//! - **No data-independent work per step.** The covariance sequence P_k of a hypothesis does not depend
//!   on the data (Riccati recursion), so once a tile's P has converged to its fixed point (|dP| <= 1e-14 P in
//!   f64 for every lane) its gain, 1/S and ln S are constants and a step is 9 flops per hypothesis (3
//!   residuals, 3 bias updates, 3 squares): `steady_block`. Until then, and after any missing sample, the
//!   full recursion runs with a vectorisable ln: `transient_block`.
//! - **One exp per hypothesis per block.** Each tile reduces its new log weights to (max, sum exp(lw -
//!   max)) and the moment sums weighted by the same exponentials; tiles merge by log-sum-exp. Tiles more
//!   than 46 + ln N nats below the bank's max (together < 1e-20 of the posterior) are left out. Normalisation
//!   is applied lazily (the next block subtracts ln Z) so it costs no extra pass. A probability floor needs
//!   ln Z first and takes a second pass (`floor_tile`, then the same sums).
//! - **Both cores** through rayon when a block has enough work to pay for the fork (>= 32768 hyp-steps).
//!
//! Same semantics as the reference (bank module docs); agreement within 1e-9 relative is tested in
//! tests/fast_cpu.rs (the differences are the order of additions and the 1-2 ulp ln/exp below).
use rayon::prelude::*;

use crate::bank::grid::Grid;
use crate::bank::likelihood::LN_2PI;
use crate::bank::types::{BankConfig, BankError, Engine, Moments, Sample};

/// Hypotheses per tile (8 AVX-512 vectors of f64).
pub const TILE: usize = 64;
/// Interleaved accumulators of the tile reductions (one AVX-512 register of f64).
const LANES: usize = 8;
/// Relative change of P below which a lane counts as converged.
const CONVERGED: f64 = 1e-14;

/// Memory per hypothesis \[bytes\]: 10 f64 tile columns.
pub const BYTES_PER_HYPOTHESIS: usize = 10 * 8;

#[derive(Clone)]
struct Tile {
    bx: [f64; TILE],
    by: [f64; TILE],
    bz: [f64; TILE],
    p: [f64; TILE],
    lw: [f64; TILE],
    q: [f64; TILE],
    r: [f64; TILE],
    // steady-state constants (valid when `steady`): gain P/S, -m/2 (ln 2pi + ln S), -1/(2 S)
    kg: [f64; TILE],
    c_ln: [f64; TILE],
    c_e2: [f64; TILE],
    /// Valid lanes (the last tile may be partial; padding lanes copy lane 0 and are ignored).
    n: usize,
    steady: bool,
    /// Measurement dimension m (BankConfig::axes): the ln S terms count m times.
    m: f64,
}

/// One tile's reduction after a block, relative to its max log weight.
#[derive(Debug, Clone, Copy)]
struct TileSum {
    m: f64,
    arg: usize,
    s: f64,
    sq: f64,
    sq2: f64,
    sr: f64,
    sr2: f64,
    sb: [f64; 3],
}

/// ln x for positive normal x to about 1 ulp, branch-free so it vectorises: x = m 2^e with m in
/// [sqrt(1/2), sqrt(2)), ln m = 2 atanh(s), s = (m - 1)/(m + 1), |s| < 0.172, series to s^19
/// (truncation < 1e-17), e ln 2 in Cody-Waite halves.
#[inline(always)]
#[allow(clippy::excessive_precision)] // Cody-Waite halves, digit for digit
pub fn ln_fast(x: f64) -> f64 {
    const LN2_HI: f64 = 6.931_471_803_691_238_2e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let bits = x.to_bits();
    let mut e = ((bits >> 52) as i64 - 1023) as f64;
    let mut m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    let big = m > std::f64::consts::SQRT_2;
    m = if big { m * 0.5 } else { m };
    e = if big { e + 1.0 } else { e };
    let s = (m - 1.0) / (m + 1.0);
    let z = s * s;
    let mut p: f64 = 1.0 / 19.0;
    for c in [1.0 / 17.0, 1.0 / 15.0, 1.0 / 13.0, 1.0 / 11.0, 1.0 / 9.0, 1.0 / 7.0, 1.0 / 5.0, 1.0 / 3.0] {
        p = p.mul_add(z, c);
    }
    let lnm = 2.0 * s + 2.0 * s * z * p;
    e.mul_add(LN2_HI, e.mul_add(LN2_LO, lnm))
}

/// exp x for x <= 0 to about 1 ulp (0 below -708), branch-free: x = k ln 2 + r, |r| <= ln2 / 2, Taylor to
/// r^13 (truncation < 1e-17), 2^k from the exponent bits.
#[inline(always)]
#[allow(clippy::excessive_precision)]
pub fn exp_nonpos(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.931_471_803_691_238_2e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer
    let xc = x.max(-708.0);
    let k = (xc * LOG2E + ROUND) - ROUND;
    let r = k.mul_add(-LN2_LO, k.mul_add(-LN2_HI, xc));
    let mut p: f64 = 1.0 / 6_227_020_800.0; // 1/13!
    for c in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p.mul_add(r, c);
    }
    let scale = f64::from_bits(((k as i64 + 1023) as u64) << 52);
    if x < -708.0 {
        0.0
    } else {
        p * scale
    }
}

/// The block on a converged tile: constant gain, 1/S and ln S per lane.
#[inline(always)]
fn steady_block(t: &mut Tile, sub: f64, z: &[[f64; 3]]) {
    let mut e2 = [0.0; TILE];
    for s in z {
        for h in 0..TILE {
            let rx = s[0] - t.bx[h];
            let ry = s[1] - t.by[h];
            let rz = s[2] - t.bz[h];
            t.bx[h] = t.kg[h].mul_add(rx, t.bx[h]);
            t.by[h] = t.kg[h].mul_add(ry, t.by[h]);
            t.bz[h] = t.kg[h].mul_add(rz, t.bz[h]);
            e2[h] = rz.mul_add(rz, ry.mul_add(ry, rx.mul_add(rx, e2[h])));
        }
    }
    let k = z.len() as f64;
    for h in 0..TILE {
        t.lw[h] = (t.lw[h] - sub) + k.mul_add(t.c_ln[h], e2[h] * t.c_e2[h]);
    }
}

/// The block with the full covariance recursion (bank::likelihood::kf_step per lane); `valid[j]` false
/// only predicts.
#[inline(always)]
fn transient_block(t: &mut Tile, sub: f64, z: &[[f64; 3]], valid: &[bool]) {
    let mut lsum = [0.0; TILE];
    let mut nvalid = 0.0;
    for (s, &ok) in z.iter().zip(valid) {
        if !ok {
            for h in 0..TILE {
                t.p[h] += t.q[h];
            }
            continue;
        }
        nvalid += 1.0;
        for h in 0..TILE {
            let sv = t.p[h] + t.r[h];
            let inv = 1.0 / sv;
            let kg = t.p[h] * inv;
            let rx = s[0] - t.bx[h];
            let ry = s[1] - t.by[h];
            let rz = s[2] - t.bz[h];
            t.bx[h] = kg.mul_add(rx, t.bx[h]);
            t.by[h] = kg.mul_add(ry, t.by[h]);
            t.bz[h] = kg.mul_add(rz, t.bz[h]);
            let e2 = rz.mul_add(rz, ry.mul_add(ry, rx * rx));
            t.p[h] = (t.p[h] * t.r[h]).mul_add(inv, t.q[h]);
            lsum[h] += t.m * ln_fast(sv) + e2 * inv;
        }
    }
    for h in 0..TILE {
        t.lw[h] = (t.lw[h] - sub) - 0.5 * (t.m * nvalid * LN_2PI + lsum[h]);
    }
}

/// After a transient block: if every lane's P is at its fixed point, freeze the constants.
fn check_converged(t: &mut Tile) {
    let mut all = true;
    for h in 0..TILE {
        let sv = t.p[h] + t.r[h];
        let next = t.p[h] * t.r[h] / sv + t.q[h];
        all &= (next - t.p[h]).abs() <= CONVERGED * t.p[h];
    }
    if all {
        for h in 0..TILE {
            let sv = t.p[h] + t.r[h];
            t.kg[h] = t.p[h] / sv;
            t.c_ln[h] = -0.5 * t.m * (LN_2PI + sv.ln());
            t.c_e2[h] = -0.5 / sv;
        }
        t.steady = true;
    }
}

/// A tile's max log weight (its argmax is found in [`tile_sums`], only for tiles that matter).
#[inline(always)]
fn tile_max(t: &Tile) -> f64 {
    let mut m = [f64::NEG_INFINITY; LANES];
    for c in 0..TILE / LANES {
        for l in 0..LANES {
            m[l] = m[l].max(t.lw[c * LANES + l]); // padding lanes copy lane 0: they never raise the max
        }
    }
    m.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

/// Moment sums of a tile weighted by exp(lw - m), m its max: one exp per lane; the sums run in [`LANES`]
/// interleaved accumulators (vector registers), padding lanes weighted 0.
#[inline(always)]
fn tile_sums(t: &Tile, base: usize, m: f64) -> TileSum {
    let arg = base + (0..t.n).find(|&h| t.lw[h] == m).unwrap_or(0);
    let mut w = [0.0; TILE];
    for h in 0..TILE {
        let e = exp_nonpos(t.lw[h] - m);
        w[h] = if h < t.n { e } else { 0.0 };
    }
    let mut acc = [[0.0f64; LANES]; 8];
    for c in 0..TILE / LANES {
        for l in 0..LANES {
            let h = c * LANES + l;
            let (wh, q, r) = (w[h], t.q[h], t.r[h]);
            acc[0][l] += wh;
            acc[1][l] += wh * q;
            acc[2][l] += wh * q * q;
            acc[3][l] += wh * r;
            acc[4][l] += wh * r * r;
            acc[5][l] += wh * t.bx[h];
            acc[6][l] += wh * t.by[h];
            acc[7][l] += wh * t.bz[h];
        }
    }
    let f = |k: usize| acc[k].iter().sum::<f64>();
    TileSum { m, arg, s: f(0), sq: f(1), sq2: f(2), sr: f(3), sr2: f(4), sb: [f(5), f(6), f(7)] }
}

/// One block on one tile: lazy normalisation (`sub`), the filter, the tile's max log weight.
#[inline(always)]
fn run_tile(t: &mut Tile, sub: f64, z: &[[f64; 3]], valid: &[bool], any_missing: bool) -> f64 {
    if any_missing {
        t.steady = false;
    }
    if t.steady {
        steady_block(t, sub, z);
    } else {
        transient_block(t, sub, z, valid);
        check_converged(t);
    }
    tile_max(t)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,fma")]
unsafe fn run_tile_avx512(t: &mut Tile, sub: f64, z: &[[f64; 3]], valid: &[bool], any_missing: bool) -> f64 {
    run_tile(t, sub, z, valid, any_missing)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,fma")]
unsafe fn tile_sums_avx512(t: &Tile, base: usize, m: f64) -> TileSum {
    tile_sums(t, base, m)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_sums_avx2(t: &Tile, base: usize, m: f64) -> TileSum {
    tile_sums(t, base, m)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_tile_avx2(t: &mut Tile, sub: f64, z: &[[f64; 3]], valid: &[bool], any_missing: bool) -> f64 {
    run_tile(t, sub, z, valid, any_missing)
}

pub use crate::bank::isa::{detect_isa, Isa};

fn dispatch(isa: Isa, t: &mut Tile, sub: f64, z: &[[f64; 3]], valid: &[bool], any_missing: bool) -> f64 {
    match isa {
        // SAFETY: the engine holds these only where Isa::available() found every feature the copies enable.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { run_tile_avx512(t, sub, z, valid, any_missing) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { run_tile_avx2(t, sub, z, valid, any_missing) },
        _ => run_tile(t, sub, z, valid, any_missing),
    }
}

fn dispatch_sums(isa: Isa, t: &Tile, base: usize, m: f64) -> TileSum {
    match isa {
        // SAFETY: as in `dispatch`.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { tile_sums_avx512(t, base, m) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { tile_sums_avx2(t, base, m) },
        _ => tile_sums(t, base, m),
    }
}

/// Tiles whose max log weight is more than `46 + ln N` nats below the bank's max are left out of the
/// moment sums: each of their hypotheses has p < e^-(46 + ln N) p_max, so together they hold less than
/// e^-46 = 1e-20 of the posterior, far below f64 resolution (2.2e-16). A concentrated posterior then
/// costs exponentials only near its peak.
fn negligible(n: usize) -> f64 {
    46.0 + (n as f64).ln()
}

/// The floor (bank module docs, step 3) on one tile: lw = max(lw - ln Z, ln floor); returns the tile's
/// new max, so the floored weights go through the same live-tile sums as the first normalisation.
fn floor_tile(t: &mut Tile, ln_z: f64, ln_floor: f64) -> f64 {
    for h in 0..TILE {
        t.lw[h] = (t.lw[h] - ln_z).max(ln_floor);
    }
    tile_max(t)
}

/// Merges tile sums by log-sum-exp: returns (ln Z, moments).
fn merge(sums: &[TileSum]) -> (f64, Moments) {
    let big = sums.iter().map(|s| s.m).fold(f64::NEG_INFINITY, f64::max);
    let mut tot = TileSum { m: big, arg: 0, s: 0.0, sq: 0.0, sq2: 0.0, sr: 0.0, sr2: 0.0, sb: [0.0; 3] };
    let mut best = f64::NEG_INFINITY;
    for s in sums {
        let f = (s.m - big).exp();
        tot.s += f * s.s;
        tot.sq += f * s.sq;
        tot.sq2 += f * s.sq2;
        tot.sr += f * s.sr;
        tot.sr2 += f * s.sr2;
        for a in 0..3 {
            tot.sb[a] += f * s.sb[a];
        }
        if s.m > best {
            best = s.m;
            tot.arg = s.arg;
        }
    }
    let ln_z = big + tot.s.ln();
    let inv = 1.0 / tot.s;
    let m = Moments {
        q_mean: tot.sq * inv,
        q2_mean: tot.sq2 * inv,
        r_mean: tot.sr * inv,
        r2_mean: tot.sr2 * inv,
        b_mean: tot.sb.map(|x| x * inv),
        map_index: tot.arg,
        map_p: (best - ln_z).exp(),
    };
    (ln_z, m)
}

/// The fast f64 bias engine: vectorised tiles, the steady-state shortcut, every core.
pub struct FastEngine {
    tiles: Vec<Tile>,
    n: usize,
    floor: f64,
    /// Pending normalisation: the next block subtracts it from every log weight.
    sub: f64,
    isa: Isa,
    z: Vec<[f64; 3]>,
    valid: Vec<bool>,
}

impl FastEngine {
    /// Every hypothesis of `grid`, biases at their prior N(0, `cfg.p0`).
    pub fn new(grid: &Grid, cfg: &BankConfig) -> FastEngine {
        let n = grid.len();
        let lw0 = -(n as f64).ln();
        let tiles = (0..n.div_ceil(TILE))
            .map(|ti| {
                let base = ti * TILE;
                let len = TILE.min(n - base);
                // padding lanes repeat the tile's first hypothesis (finite arithmetic, never read back)
                let col = |v: &[f64]| std::array::from_fn(|h| v[base + if h < len { h } else { 0 }]);
                Tile {
                    bx: [0.0; TILE],
                    by: [0.0; TILE],
                    bz: [0.0; TILE],
                    p: [cfg.p0; TILE],
                    lw: [lw0; TILE],
                    q: col(&grid.q),
                    r: col(&grid.r),
                    kg: [0.0; TILE],
                    c_ln: [0.0; TILE],
                    c_e2: [0.0; TILE],
                    n: len,
                    steady: false,
                    m: cfg.axes as f64,
                }
            })
            .collect();
        FastEngine { tiles, n, floor: cfg.floor, sub: 0.0, isa: detect_isa(), z: vec![], valid: vec![] }
    }

    /// Runs the tiles with `isa` instead of the fastest this CPU has (the tests run every one the CPU can
    /// against the reference); an instruction set the CPU lacks is refused.
    pub fn with_isa(mut self, isa: Isa) -> Result<Self, String> {
        self.isa = isa.require()?;
        Ok(self)
    }

    /// Moment sums of the tiles whose max (`maxes[ti]`) is within [`negligible`] of the bank's max.
    fn live_sums(&self, maxes: &[f64], par: bool) -> Vec<TileSum> {
        let big = maxes.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let cut = big - negligible(self.n);
        let live: Vec<usize> = (0..self.tiles.len()).filter(|&ti| maxes[ti] >= cut).collect();
        let sum = |&ti: &usize| dispatch_sums(self.isa, &self.tiles[ti], ti * TILE, maxes[ti]);
        if par && live.len() > 64 {
            let per = live.len().div_ceil(4 * rayon::current_num_threads()).max(1);
            live.par_iter().with_min_len(per).map(sum).collect()
        } else {
            live.iter().map(sum).collect()
        }
    }
}

impl Engine for FastEngine {
    fn name(&self) -> String {
        format!("cpu (f64 fast, {:?}, {} threads)", self.isa, rayon::current_num_threads())
    }

    fn step_block(&mut self, block: &[Sample]) -> Result<Moments, BankError> {
        self.z.clear();
        self.valid.clear();
        self.z.extend(block.iter().map(|s| if s.valid { s.z } else { [0.0; 3] }));
        self.valid.extend(block.iter().map(|s| s.valid));
        let any_missing = self.valid.iter().any(|v| !v);
        let (isa, sub, z, valid) = (self.isa, self.sub, &self.z[..], &self.valid[..]);
        let work = self.tiles.len() * TILE * block.len().max(1);
        let par = work >= 32_768 && self.tiles.len() > 1;
        // a few tasks per thread: enough to balance, few enough that forking stays cheap when streaming
        let per_task = self.tiles.len().div_ceil(4 * rayon::current_num_threads()).max(1);
        // pass 1: the filter on every tile, and each tile's max log weight
        let step = |t: &mut Tile| dispatch(isa, t, sub, z, valid, any_missing);
        let maxes: Vec<f64> = if par {
            self.tiles.par_iter_mut().with_min_len(per_task).map(step).collect()
        } else {
            self.tiles.iter_mut().map(step).collect()
        };
        // pass 2: exponentials and moment sums of the tiles that can contribute
        let (ln_z, mut m) = merge(&self.live_sums(&maxes, par));
        self.sub = ln_z;
        if self.floor > 0.0 {
            let lf = self.floor.ln();
            let maxes: Vec<f64> = self.tiles.iter_mut().map(|t| floor_tile(t, ln_z, lf)).collect();
            let (ln_s2, m2) = merge(&self.live_sums(&maxes, par));
            self.sub = ln_s2;
            m = m2;
        }
        Ok(m)
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        let mut out = Vec::with_capacity(self.n);
        for t in &self.tiles {
            out.extend(t.lw[..t.n].iter().map(|lw| (lw - self.sub).exp()));
        }
        Ok(out)
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        let mut out = Vec::with_capacity(self.n);
        for t in &self.tiles {
            out.extend((0..t.n).map(|h| [t.bx[h], t.by[h], t.bz[h]]));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::approx_constant)] // values either side of sqrt(2) and 1/sqrt(2), where ln_fast branches
    fn ln_and_exp_match_libm() {
        let mut worst_ln = 0f64;
        let mut x = 1e-300;
        while x < 1e300 {
            for f in [1.0, 1.000000001, 1.23456789, std::f64::consts::SQRT_2, 1.41421357, 0.70710678, 1.99999999] {
                let v = x * f;
                let e = v.ln();
                worst_ln = worst_ln.max((ln_fast(v) - e).abs() / (e.abs().max(1e-300) * f64::EPSILON));
            }
            x *= 1.7;
        }
        assert!(worst_ln <= 4.0, "ln worst {worst_ln} ulp");
        assert_eq!(ln_fast(1.0), 0.0);
        let mut worst_exp = 0f64;
        let mut x = 0.0;
        while x > -700.0 {
            let e = f64::exp(x);
            worst_exp = worst_exp.max((exp_nonpos(x) - e).abs() / (e * f64::EPSILON));
            x -= 0.0137;
        }
        assert!(worst_exp <= 4.0, "exp worst {worst_exp} ulp");
        assert_eq!(exp_nonpos(-800.0), 0.0);
        assert_eq!(exp_nonpos(0.0), 1.0);
    }
}
