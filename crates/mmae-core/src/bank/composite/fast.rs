//! The fast CPU engine for composite models: tiles of [`TILE`] hypotheses in structure-of-arrays, the
//! filter of [`super::filter`] vectorised across the tile's lanes (AVX-512 or AVX2 chosen at run time,
//! the same loops compiled for each), monomorphised over the state count and over whether F has an
//! oscillation's rotation block (`ROT`: models without one run the diagonal loops unchanged), rayon
//! over tiles.
//!
//! Steady-state shortcut (as the bias engine's, [`crate::bank::bias::fast`]): the covariance and the regressor
//! filter do not depend on the data, so once every lane of a tile is at its fixed point
//! ([`super::filter::converged`]) the tile switches to the frozen loop, which per reading and lane is the
//! mean update (n multiply-adds for the innovation, n for the states) and two sums.
//!
//! **Re-packing the lanes that have not settled**. A tile freezes only when all 32 lanes
//! have, and a lane's settling time runs from a few thousand readings to more than the record (a walk's
//! sqrt(R / Q), a Gauss-Markov pole's tau / dt), so one slow lane kept 31 settled ones in the full
//! recursion. The bank now runs in rounds: every tile still in the full recursion at reading
//! [`FIRST_STOP`] (then 2x, 4x, ... that) pauses there; the paused tiles' lanes are re-packed, those
//! at their fixed point at the last test (and not predicted since) in tiles of their own, the others in
//! theirs, each group in hypothesis order; and the new tiles go on from that reading. Every paused lane is at the
//! same reading with its own state and sums, so re-packing changes no lane's recursion. What it changes is
//! where a settled lane freezes: at most `CHECK_EVERY` readings after the round's stop instead of when its
//! old tile's last lane settled, which moves its value at rounding level (P is unchanged to
//! [`CONVERGED`] either way). A tile that settles before the first stop runs exactly as before. The
//! rounds are fixed by the record, not by threads, so the values do not depend on the thread count.
use super::filter::{Sums, CONVERGED, X_CONVERGED};
use crate::bank::bias::fast::ln_fast;
use crate::bank::isa::{detect_isa, Isa};
use crate::model::composite::{StateSpace, MAX_STATES as S};

/// Lanes per tile.
pub const TILE: usize = 32;
/// Readings between two fixed-point tests of a tile in the full recursion.
const CHECK_EVERY: usize = 16;
/// The first reading at which the tiles still in the full recursion pause and are re-packed (then at
/// twice, four times, ... this, while readings last; [module docs](self)). Most tiles of a grid whose
/// parameters are identified settle within a few thousand readings, so the first round re-packs only
/// the slow ones.
pub const FIRST_STOP: usize = 4096;

/// Host bytes per hypothesis at the most states: a paused lane twice (one round's lanes and the next
/// round's, while they are re-packed; a running tile's columns are per thread) and the materialised
/// state space.
pub const BYTES_PER_HYPOTHESIS: usize = 2 * std::mem::size_of::<Lane<S>>() + std::mem::size_of::<StateSpace>();

type Col<const N: usize> = [[f64; TILE]; N];

struct Tile<const N: usize, const ROT: bool> {
    /// Per lane, the hypothesis' index in the bank; lanes `live..` are padding (copies of lane 0).
    idx: [usize; TILE],
    live: usize,
    /// Per lane, whether its covariance was at its fixed point at the last test, with no prediction
    /// since (the re-packing's grouping; [module docs](self)).
    settled: [bool; TILE],
    h: [[f64; TILE]; N],
    f: [[f64; TILE]; N],
    rot: [f64; TILE],
    w: [[f64; TILE]; N],
    m: [[f64; TILE]; N],
    rm: [f64; TILE],
    a: [[f64; TILE]; N],
    c: [[f64; TILE]; N],
    p: [[[f64; TILE]; N]; N],
    // the running sums of filter::Sums, per lane (structure of arrays, so the loops vectorise)
    n: f64,
    ln_s: [f64; TILE],
    ee: [f64; TILE],
    ex: [f64; TILE],
    xx: [f64; TILE],
}

/// One hypothesis' lane of a tile, array-of-structures, for re-packing ([module docs](self)).
#[derive(Clone, Copy)]
struct Lane<const N: usize> {
    idx: usize,
    settled: bool,
    h: [f64; N],
    f: [f64; N],
    rot: f64,
    w: [f64; N],
    m: [f64; N],
    rm: f64,
    a: [f64; N],
    c: [f64; N],
    p: [[f64; N]; N],
    n: f64,
    ln_s: f64,
    ee: f64,
    ex: f64,
    xx: f64,
}

impl<const N: usize> Lane<N> {
    /// Hypothesis `idx` at the first reading.
    fn new(ss: &StateSpace, idx: usize) -> Lane<N> {
        let mut p = [[0.0; N]; N];
        for (j, row) in p.iter_mut().enumerate() {
            row[j] = ss.p0[j];
        }
        Lane {
            idx,
            settled: false,
            h: std::array::from_fn(|j| ss.h[j]),
            f: std::array::from_fn(|j| ss.f[j]),
            rot: ss.rot,
            w: std::array::from_fn(|j| ss.w[j]),
            m: std::array::from_fn(|j| ss.m[j]),
            rm: ss.rm,
            a: [0.0; N],
            c: [0.0; N],
            p,
            n: 0.0,
            ln_s: 0.0,
            ee: 0.0,
            ex: 0.0,
            xx: 0.0,
        }
    }
}

impl<const N: usize, const ROT: bool> Tile<N, ROT> {
    /// The tile of up to [`TILE`] lanes, all at the same reading; a short tile is padded with copies of
    /// its first lane.
    fn from_lanes(lanes: &[Lane<N>]) -> Tile<N, ROT> {
        debug_assert!(!lanes.is_empty() && lanes.len() <= TILE && lanes.iter().all(|q| q.n == lanes[0].n));
        let at = |l: usize| &lanes[if l < lanes.len() { l } else { 0 }];
        let col = |g: &dyn Fn(&Lane<N>) -> [f64; N]| -> Col<N> {
            let mut out = [[0.0; TILE]; N];
            for l in 0..TILE {
                let v = g(at(l));
                for j in 0..N {
                    out[j][l] = v[j];
                }
            }
            out
        };
        let lane = |g: &dyn Fn(&Lane<N>) -> f64| -> [f64; TILE] { std::array::from_fn(|l| g(at(l))) };
        let mut p = [[[0.0; TILE]; N]; N];
        for l in 0..TILE {
            for i in 0..N {
                for j in 0..N {
                    p[i][j][l] = at(l).p[i][j];
                }
            }
        }
        Tile {
            idx: std::array::from_fn(|l| at(l).idx),
            live: lanes.len(),
            settled: std::array::from_fn(|l| at(l).settled),
            h: col(&|q| q.h),
            f: col(&|q| q.f),
            rot: lane(&|q| q.rot),
            w: col(&|q| q.w),
            m: col(&|q| q.m),
            rm: lane(&|q| q.rm),
            a: col(&|q| q.a),
            c: col(&|q| q.c),
            p,
            n: lanes[0].n,
            ln_s: lane(&|q| q.ln_s),
            ee: lane(&|q| q.ee),
            ex: lane(&|q| q.ex),
            xx: lane(&|q| q.xx),
        }
    }

    /// The live lanes, for re-packing.
    fn lanes(&self) -> impl Iterator<Item = Lane<N>> + '_ {
        let col = |v: &Col<N>, l: usize| -> [f64; N] { std::array::from_fn(|j| v[j][l]) };
        (0..self.live).map(move |l| Lane {
            idx: self.idx[l],
            settled: self.settled[l],
            h: col(&self.h, l),
            f: col(&self.f, l),
            rot: self.rot[l],
            w: col(&self.w, l),
            m: col(&self.m, l),
            rm: self.rm[l],
            a: col(&self.a, l),
            c: col(&self.c, l),
            p: std::array::from_fn(|i| std::array::from_fn(|j| self.p[i][j][l])),
            n: self.n,
            ln_s: self.ln_s[l],
            ee: self.ee[l],
            ex: self.ex[l],
            xx: self.xx[l],
        })
    }

    /// F v per lane ([`StateSpace::apply_f`]).
    #[inline(always)]
    fn apply_f(f: &Col<N>, rot: &[f64; TILE], v: &Col<N>) -> Col<N> {
        let mut out = [[0.0; TILE]; N];
        for i in 0..N {
            for l in 0..TILE {
                out[i][l] = f[i][l] * v[i][l];
            }
        }
        if ROT && N >= 2 {
            for l in 0..TILE {
                out[0][l] += rot[l] * v[1][l];
                out[1][l] -= rot[l] * v[0][l];
            }
        }
        out
    }

    /// Lane `l` of v <- F v + g e ([`StateSpace::apply_f`], then the gain term: the same operations in the
    /// same order as [`Self::apply_f`] followed by the addition). The frozen loops call it with the lane
    /// loop outermost and the states inner, so LLVM vectorises across lanes. With the states outermost
    /// (the full recursion's form), a tile with the rotation block was vectorised across states, with
    /// gathers: 2.3e7 hypothesis-steps/s for wn+gm+osc+ma against 8e8 for the diagonal wn+gm+gm+ma
    /// (2-core Xeon).
    #[inline(always)]
    fn advance_lane(f: &Col<N>, rot: &[f64; TILE], g: &Col<N>, v: &mut Col<N>, e: f64, l: usize) {
        let mut fv = [0.0; N];
        for i in 0..N {
            fv[i] = f[i][l] * v[i][l];
        }
        if ROT && N >= 2 {
            fv[0] += rot[l] * v[1][l];
            fv[1] -= rot[l] * v[0][l];
        }
        for i in 0..N {
            v[i][l] = fv[i] + g[i][l] * e;
        }
    }

    /// F P F' per lane (with `ROT`; without, the diagonal form f_i f_j P_ij is written in place).
    #[inline(always)]
    fn fpf(&self) -> [Col<N>; N] {
        let mut out = [[[0.0; TILE]; N]; N];
        for l in 0..TILE {
            let v = self.fpf_lane(l);
            for i in 0..N {
                for j in 0..N {
                    out[i][j][l] = v[i][j];
                }
            }
        }
        out
    }

    /// Lane `l` of F P F'. Lane outermost, as in [`Self::advance_lane`]: with the states outermost, LLVM
    /// vectorised the rotation block's terms across states (the same operations, in the same order).
    #[inline(always)]
    fn fpf_lane(&self, l: usize) -> [[f64; N]; N] {
        let mut fp = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                fp[i][j] = self.f[i][l] * self.p[i][j][l];
            }
        }
        if ROT && N >= 2 {
            for j in 0..N {
                fp[0][j] += self.rot[l] * self.p[1][j][l];
                fp[1][j] -= self.rot[l] * self.p[0][j][l];
            }
        }
        let mut out = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                out[i][j] = self.f[j][l] * fp[i][j];
            }
            if ROT && N >= 2 {
                out[i][0] += self.rot[l] * fp[i][1];
                out[i][1] -= self.rot[l] * fp[i][0];
            }
        }
        out
    }

    fn predict(&mut self) {
        self.settled = [false; TILE];
        self.a = Self::apply_f(&self.f, &self.rot, &self.a);
        self.c = Self::apply_f(&self.f, &self.rot, &self.c);
        let fpf = self.fpf();
        for i in 0..N {
            for j in 0..N {
                for l in 0..TILE {
                    self.p[i][j][l] = fpf[i][j][l];
                }
            }
            for l in 0..TILE {
                self.p[i][i][l] += self.w[i][l];
            }
        }
    }

    /// One full step on reading `z`. With `CHECK`, also whether every lane's covariance is now at its
    /// fixed point ([`super::filter::converged`]'s test on P; each lane's answer goes to `settled`);
    /// (gain, 1/S, ln S) per lane either way.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn step<const CHECK: bool>(&mut self, z: f64) -> (bool, [[f64; TILE]; N], [f64; TILE], [f64; TILE]) {
        let mut ph = [[0.0; TILE]; N];
        let mut s = self.rm;
        let mut e = [z; TILE];
        let mut x = [1.0; TILE];
        for i in 0..N {
            for j in 0..N {
                for l in 0..TILE {
                    ph[i][l] += self.p[i][j][l] * self.h[j][l];
                }
            }
            for l in 0..TILE {
                s[l] += self.h[i][l] * ph[i][l];
                e[l] -= self.h[i][l] * self.a[i][l];
                x[l] -= self.h[i][l] * self.c[i][l];
            }
        }
        let mut inv = [0.0; TILE];
        let mut lns = [0.0; TILE];
        for l in 0..TILE {
            inv[l] = 1.0 / s[l];
            lns[l] = ln_fast(s[l]);
        }
        let mut g = [[0.0; TILE]; N];
        if ROT {
            let (fph, fa, fc) = (
                Self::apply_f(&self.f, &self.rot, &ph),
                Self::apply_f(&self.f, &self.rot, &self.a),
                Self::apply_f(&self.f, &self.rot, &self.c),
            );
            for i in 0..N {
                for l in 0..TILE {
                    g[i][l] = (fph[i][l] + self.m[i][l]) * inv[l];
                    self.a[i][l] = fa[i][l] + g[i][l] * e[l];
                    self.c[i][l] = fc[i][l] + g[i][l] * x[l];
                }
            }
        } else {
            for i in 0..N {
                for l in 0..TILE {
                    g[i][l] = (self.f[i][l] * ph[i][l] + self.m[i][l]) * inv[l];
                    self.a[i][l] = self.f[i][l] * self.a[i][l] + g[i][l] * e[l];
                    self.c[i][l] = self.f[i][l] * self.c[i][l] + g[i][l] * x[l];
                }
            }
        }
        let mut moved = [0.0f64; TILE];
        let mut scale = [0.0f64; TILE];
        // P is symmetric: the lower triangle, mirrored; with the rotation block lane by lane (F P F' of
        // the lane first, from the old P), without it state pair by state pair (vectorised across lanes
        // either way)
        let mut update = |p: &mut [Col<N>; N], i: usize, j: usize, l: usize, fpf_ij: f64| {
            let mut v = fpf_ij - g[i][l] * g[j][l] * s[l];
            if i == j {
                v += self.w[i][l];
            }
            if CHECK {
                if i == j {
                    scale[l] = scale[l].max(v);
                }
                moved[l] = moved[l].max((v - p[i][j][l]).abs());
            }
            p[i][j][l] = v;
            p[j][i][l] = v;
        };
        if ROT {
            for l in 0..TILE {
                let fpf = self.fpf_lane(l);
                for i in 0..N {
                    for j in 0..=i {
                        update(&mut self.p, i, j, l, fpf[i][j]);
                    }
                }
            }
        } else {
            for i in 0..N {
                for j in 0..=i {
                    for l in 0..TILE {
                        let fpf_ij = self.f[i][l] * self.f[j][l] * self.p[i][j][l];
                        update(&mut self.p, i, j, l, fpf_ij);
                    }
                }
            }
        }
        self.n += 1.0;
        for l in 0..TILE {
            self.ln_s[l] += lns[l];
            self.ee[l] += e[l] * e[l] * inv[l];
            self.ex[l] += e[l] * x[l] * inv[l];
            self.xx[l] += x[l] * x[l] * inv[l];
        }
        let mut all = CHECK;
        if CHECK {
            for l in 0..TILE {
                self.settled[l] = moved[l] <= CONVERGED * scale[l];
                all &= self.settled[l];
            }
        }
        (all, g, inv, lns)
    }

    /// The loop with the covariance frozen (gain, 1/S, ln S constant) and the regressor filter still
    /// moving: the mean and regressor updates and four sums per reading. Runs over `z` (all present)
    /// until every lane's regressor innovation x is at its fixed point (tested every [`CHECK_EVERY`]
    /// readings); returns the readings used and, if it stopped there, the frozen x.
    #[inline(always)]
    fn p_frozen(&mut self, z: &[f64], g: &[[f64; TILE]; N], inv: &[f64; TILE], lns: &[f64; TILE]) -> (usize, Option<[f64; TILE]>) {
        let (mut a, mut c) = (self.a, self.c);
        let (h, f, rot) = (&self.h, &self.f, &self.rot);
        let (mut see, mut sex, mut sxx) = ([0.0; TILE], [0.0; TILE], [0.0; TILE]);
        let mut x_prev = [f64::NAN; TILE];
        let mut used = 0;
        let mut frozen = None;
        for (k, &zk) in z.iter().enumerate() {
            let mut x = [1.0; TILE];
            for l in 0..TILE {
                let (mut el, mut xl) = (zk, 1.0);
                for i in 0..N {
                    el -= h[i][l] * a[i][l];
                    xl -= h[i][l] * c[i][l];
                }
                Self::advance_lane(f, rot, g, &mut a, el, l);
                Self::advance_lane(f, rot, g, &mut c, xl, l);
                see[l] += el * el;
                sex[l] += el * xl;
                sxx[l] += xl * xl;
                x[l] = xl;
            }
            used = k + 1;
            if k % CHECK_EVERY == CHECK_EVERY - 1 {
                if (0..TILE).all(|l| (x[l] - x_prev[l]).abs() <= X_CONVERGED) {
                    frozen = Some(x);
                    break;
                }
            } else if k % CHECK_EVERY == CHECK_EVERY - 2 {
                x_prev = x;
            }
        }
        self.a = a;
        self.c = c;
        let cnt = used as f64;
        self.n += cnt;
        for l in 0..TILE {
            self.ln_s[l] += cnt * lns[l];
            self.ee[l] += see[l] * inv[l];
            self.ex[l] += sex[l] * inv[l];
            self.xx[l] += sxx[l] * inv[l];
        }
        (used, frozen)
    }

    /// The frozen loop over `z` (all present); returns how many readings it used.
    #[inline(always)]
    fn steady(&mut self, z: &[f64], g: &[[f64; TILE]; N], inv: &[f64; TILE], lns: &[f64; TILE], x: &[f64; TILE]) {
        let mut a = self.a;
        let (h, f, rot) = (&self.h, &self.f, &self.rot);
        let mut se = [0.0; TILE];
        let mut see = [0.0; TILE];
        for &zk in z {
            for l in 0..TILE {
                let mut e = zk;
                for i in 0..N {
                    e -= h[i][l] * a[i][l];
                }
                Self::advance_lane(f, rot, g, &mut a, e, l);
                se[l] += e;
                see[l] += e * e;
            }
        }
        self.a = a;
        let cnt = z.len() as f64;
        self.n += cnt;
        for l in 0..TILE {
            self.ln_s[l] += cnt * lns[l];
            self.ee[l] += see[l] * inv[l];
            self.ex[l] += se[l] * x[l] * inv[l];
            self.xx[l] += cnt * x[l] * x[l] * inv[l];
        }
    }

    /// (hypothesis index, log-likelihood) of the live lanes.
    fn log_likelihoods(&self, p0: f64) -> impl Iterator<Item = (usize, f64)> + '_ {
        (0..self.live).map(move |l| {
            (self.idx[l], Sums { n: self.n, ln_s: self.ln_s[l], ee: self.ee[l], ex: self.ex[l], xx: self.xx[l] }.log_likelihood(p0))
        })
    }
}

/// Runs tile `t` from reading `start` (NaN = missing) to the end of `z`, or pauses it at reading `stop`
/// if it is in the full recursion there; returns whether it reached the end, and its steps of the full
/// recursion (predictions included).
#[inline(always)]
fn run_tile<const N: usize, const ROT: bool>(t: &mut Tile<N, ROT>, z: &[f64], start: usize, stop: usize) -> (bool, usize) {
    let (mut k, mut checks, mut full) = (start, 0usize, 0usize);
    while k < z.len() {
        if k == stop {
            return (false, full);
        }
        full += 1;
        let zk = z[k];
        k += 1;
        if !zk.is_finite() {
            t.predict();
            continue;
        }
        // the covariance's fixed-point test every CHECK_EVERY readings (it costs about a fifth of a step)
        checks += 1;
        let (done, g, inv, lns) = if checks % CHECK_EVERY == 0 { t.step::<true>(zk) } else { t.step::<false>(zk) };
        if done {
            // P frozen: the regressor until it settles, then the fully frozen loop, while readings last
            let end = z[k..].iter().position(|v| !v.is_finite()).map_or(z.len(), |p| k + p);
            let (used, x) = t.p_frozen(&z[k..end], &g, &inv, &lns);
            k += used;
            if let Some(x) = x {
                t.steady(&z[k..end], &g, &inv, &lns, &x);
                k = end;
            }
        }
    }
    (true, full)
}

/// [`run_tile`] compiled for the instruction set `isa` ([`detect_isa`]).
fn run_tile_isa<const N: usize, const ROT: bool>(isa: Isa, t: &mut Tile<N, ROT>, z: &[f64], start: usize, stop: usize) -> (bool, usize) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx512f,avx512dq,avx512vl,fma")]
        unsafe fn avx512<const N: usize, const ROT: bool>(t: &mut Tile<N, ROT>, z: &[f64], start: usize, stop: usize) -> (bool, usize) {
            run_tile(t, z, start, stop)
        }
        #[target_feature(enable = "avx2,fma")]
        unsafe fn avx2<const N: usize, const ROT: bool>(t: &mut Tile<N, ROT>, z: &[f64], start: usize, stop: usize) -> (bool, usize) {
            run_tile(t, z, start, stop)
        }
        match isa {
            // SAFETY: callers pass these only where Isa::available() found every feature the copies enable
            Isa::Avx512 => return unsafe { avx512(t, z, start, stop) },
            Isa::Avx2 => return unsafe { avx2(t, z, start, stop) },
            _ => {}
        }
    }
    let _ = isa;
    run_tile(t, z, start, stop)
}

/// What one bank run did (for the tests and the benchmark's accounting).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rounds {
    /// Rounds run (1: every tile settled before the first stop or the record ended).
    pub rounds: usize,
    /// Lanes re-packed, summed over the rounds.
    pub repacked: usize,
    /// Tiles run, summed over the rounds.
    pub tiles: usize,
    /// Tile-steps of the full recursion (each [`TILE`] lanes wide), summed over the tiles: the work
    /// that re-packing saves.
    pub full_tile_steps: u64,
}

/// The bank in rounds ([module docs](self)): `first_stop` the first round's pause.
fn bank<const N: usize, const ROT: bool>(
    isa: Isa,
    hyps: &[StateSpace],
    z: &[f64],
    p0: f64,
    first_stop: usize,
    on_tile: &(dyn Fn(usize) + Sync),
) -> (Vec<f64>, Rounds) {
    use rayon::prelude::*;
    let mut out = vec![f64::NAN; hyps.len()];
    let mut stats = Rounds::default();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let full = std::sync::atomic::AtomicU64::new(0);
    // a finished tile's values, or a paused tile's lanes
    let run = |mut t: Tile<N, ROT>, start: usize, stop: usize| -> Result<Vec<(usize, f64)>, Vec<Lane<N>>> {
        let (finished, steps) = run_tile_isa(isa, &mut t, z, start, stop);
        full.fetch_add(steps as u64, std::sync::atomic::Ordering::Relaxed);
        if finished {
            on_tile(done.fetch_add(t.live, std::sync::atomic::Ordering::Relaxed) + t.live);
            Ok(t.log_likelihoods(p0).collect())
        } else {
            Err(t.lanes().collect())
        }
    };
    let mut stop = first_stop.max(1);
    let mut results: Vec<_> = hyps
        .par_chunks(TILE)
        .enumerate()
        .map(|(c, chunk)| {
            let lanes: Vec<Lane<N>> = chunk.iter().enumerate().map(|(j, s)| Lane::new(s, c * TILE + j)).collect();
            run(Tile::from_lanes(&lanes), 0, stop)
        })
        .collect();
    let mut start;
    loop {
        stats.rounds += 1;
        stats.tiles += results.len();
        let mut paused: Vec<Lane<N>> = Vec::new();
        for r in results {
            match r {
                Ok(v) => v.into_iter().for_each(|(i, ll)| out[i] = ll),
                Err(lanes) => paused.extend(lanes),
            }
        }
        if paused.is_empty() {
            break;
        }
        // the settled lanes in tiles of their own, then the others, each group in hypothesis order (a
        // group's short last tile is padded, not filled from the other group: one unsettled lane would
        // keep a tile of settled ones in the full recursion)
        paused.sort_by_key(|q| (!q.settled, q.idx));
        let settled = paused.partition_point(|q| q.settled);
        stats.repacked += paused.len();
        start = stop;
        stop = if stop >= z.len() / 2 { usize::MAX } else { 2 * stop };
        let (a, b) = paused.split_at(settled);
        results = a.par_chunks(TILE).chain(b.par_chunks(TILE)).map(|lanes| run(Tile::from_lanes(lanes), start, stop)).collect();
    }
    stats.full_tile_steps = full.into_inner();
    (out, stats)
}

/// Log-likelihood of each hypothesis ([`super::filter::log_likelihood`]'s value) over one axis'
/// readings `z` (NaN = missing); `on_tile(done)` after each tile (for progress).
pub fn log_likelihoods(hyps: &[StateSpace], z: &[f64], p0: f64, on_tile: &(dyn Fn(usize) + Sync)) -> Vec<f64> {
    log_likelihoods_in_rounds(hyps, z, p0, FIRST_STOP, on_tile).0
}

/// [`log_likelihoods`] with the first round's pause at `first_stop` (the tests use short records), and
/// what the rounds did.
pub fn log_likelihoods_in_rounds(
    hyps: &[StateSpace],
    z: &[f64],
    p0: f64,
    first_stop: usize,
    on_tile: &(dyn Fn(usize) + Sync),
) -> (Vec<f64>, Rounds) {
    log_likelihoods_with(detect_isa(), hyps, z, p0, first_stop, on_tile).expect("detect_isa gives an available one")
}

/// [`log_likelihoods_in_rounds`] with the tiles compiled for `isa` (the tests run every one this CPU can);
/// an instruction set the CPU lacks is refused.
pub fn log_likelihoods_with(
    isa: Isa,
    hyps: &[StateSpace],
    z: &[f64],
    p0: f64,
    first_stop: usize,
    on_tile: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<f64>, Rounds), String> {
    let isa = isa.require()?;
    let n = hyps.first().map_or(0, |s| s.n);
    let rot = hyps.iter().any(|s| s.rot != 0.0);
    Ok(match (n, rot) {
        (0, _) => bank::<0, false>(isa, hyps, z, p0, first_stop, on_tile),
        (1, _) => bank::<1, false>(isa, hyps, z, p0, first_stop, on_tile),
        (2, false) => bank::<2, false>(isa, hyps, z, p0, first_stop, on_tile),
        (3, false) => bank::<3, false>(isa, hyps, z, p0, first_stop, on_tile),
        (4, false) => bank::<4, false>(isa, hyps, z, p0, first_stop, on_tile),
        (5, false) => bank::<5, false>(isa, hyps, z, p0, first_stop, on_tile),
        (2, true) => bank::<2, true>(isa, hyps, z, p0, first_stop, on_tile),
        (3, true) => bank::<3, true>(isa, hyps, z, p0, first_stop, on_tile),
        (4, true) => bank::<4, true>(isa, hyps, z, p0, first_stop, on_tile),
        (5, true) => bank::<5, true>(isa, hyps, z, p0, first_stop, on_tile),
        _ => unreachable!("at most MAX_STATES = 5 states (Model::parse)"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::composite::{simulate_axis, Model};

    /// A grid whose lanes settle from a few hundred readings to never, interleaved in every tile (walks
    /// Q 1e-24, whose P stays under the tolerance, to 1e-10, which settles in about 1e4 readings, and
    /// 1e-16 and 1e-13, which do not settle in 4e4; Gauss-Markov terms of 0.02 s to 1e4 s), with missing
    /// readings: the lanes are re-packed over several rounds, every value equals the plain recursion
    /// (1e-10 relative, as the engines' test), the full recursion does clearly less work than in one
    /// round (3/16 of the lanes settle within a few hundred readings and 3/16 within about 1e4 of the
    /// 4e4, flagged at the 16384 stop: about 0.7 of it is needed), and the values do not depend on the
    /// thread count. (Missing readings every few thousand would keep the 1e-10 walks from settling: after
    /// a prediction their P needs about 1e4 readings to return within 1e-13.)
    #[test]
    fn repacked_rounds_equal_the_recursion_and_save_full_steps() {
        let m = Model::parse("wn+rw+gm").unwrap();
        let dt = 0.01;
        let (rs, qs, vs, taus) = ([4e-5, 6e-5, 8e-5, 1e-4], [1e-24, 1e-16, 1e-13, 1e-10], [1e-9, 1e-8, 1e-7], [0.02, 0.05, 0.2, 1e4]);
        let mut hyps = Vec::new();
        // the fast-settling walks and the slow ones interleaved, so every first-round tile holds both
        for &tau in &taus {
            for &v in &vs {
                for &r in &rs {
                    for &q in &qs {
                        hyps.push(m.state_space(&[r, q, v, tau], dt));
                    }
                }
            }
        }
        hyps.truncate(hyps.len() - 5); // a short last tile
        let mut z = simulate_axis(&m, &[6e-5, 1e-12, 3e-8, 50.0], dt, 40_000, 11, 0);
        for k in (0..z.len()).filter(|&k| k == 3 || (2_000..2_004).contains(&k) || k == 35_011) {
            z[k] = f64::NAN;
        }
        let p0 = 1e-2;
        let (ll, rounds) = log_likelihoods_in_rounds(&hyps, &z, p0, 512, &|_| {});
        let (once, one) = log_likelihoods_in_rounds(&hyps, &z, p0, usize::MAX, &|_| {});
        assert!(rounds.rounds >= 4 && rounds.repacked > TILE, "{rounds:?}");
        assert_eq!((one.rounds, one.repacked), (1, 0), "{one:?}");
        assert!((rounds.full_tile_steps as f64) < 0.8 * one.full_tile_steps as f64, "re-packed {rounds:?} against one round {one:?}");
        for (i, ss) in hyps.iter().enumerate() {
            let want = super::super::filter::log_likelihood(ss, &z, p0);
            for (got, how) in [(ll[i], "re-packed"), (once[i], "one round")] {
                assert!((got - want).abs() < 1e-10 * want.abs(), "hypothesis {i} {how}: {got} vs the recursion {want}");
            }
        }
        let single = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let (ll1, rounds1) = single.install(|| log_likelihoods_in_rounds(&hyps, &z, p0, 512, &|_| {}));
        assert_eq!(rounds1, rounds);
        assert!(ll1.iter().zip(&ll).all(|(a, b)| a.to_bits() == b.to_bits()), "the values depend on the thread count");
    }
}
