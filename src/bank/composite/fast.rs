//! The fast CPU engine for composite models: tiles of [`TILE`] hypotheses in structure-of-arrays, the
//! filter of [`super::filter`] vectorised across the tile's lanes (AVX-512 or AVX2 chosen at run time,
//! the same loops compiled for each), monomorphised over the state count and over whether F has an
//! oscillation's rotation block (`ROT`: models without one run the diagonal loops unchanged), rayon
//! over tiles.
//!
//! Steady-state shortcut (as the bias engine's, [`crate::bank::fast`]): the covariance and the regressor
//! filter do not depend on the data, so once every lane of a tile is at its fixed point
//! ([`super::filter::converged`]) the tile switches to the frozen loop, which per reading and lane is the
//! mean update (n multiply-adds for the innovation, n for the states) and two sums.
use super::filter::{Sums, CONVERGED, X_CONVERGED};
use crate::bank::fast::{detect_isa, ln_fast, Isa};
use crate::model::composite::{StateSpace, MAX_STATES as S};

/// Lanes per tile.
pub const TILE: usize = 32;
/// Readings between two fixed-point tests of a tile in the full recursion.
const CHECK_EVERY: usize = 16;

/// Host bytes per hypothesis at the most states: the tile's columns (a, c, P, h, f, w, m, rot, rm and
/// the four sums) and the materialised state space.
pub const BYTES_PER_HYPOTHESIS: usize = 8 * (2 * S + S * S + 4 * S + 2 + 4) + std::mem::size_of::<StateSpace>();

type Col<const N: usize> = [[f64; TILE]; N];

struct Tile<const N: usize, const ROT: bool> {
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

impl<const N: usize, const ROT: bool> Tile<N, ROT> {
    fn new(hyps: &[StateSpace]) -> Tile<N, ROT> {
        // pad a short last tile with copies of its first hypothesis
        let at = |l: usize| &hyps[if l < hyps.len() { l } else { 0 }];
        let col =
            |g: &dyn Fn(&StateSpace, usize) -> f64| -> [[f64; TILE]; N] { std::array::from_fn(|j| std::array::from_fn(|l| g(at(l), j))) };
        let mut p = [[[0.0; TILE]; N]; N];
        for (j, row) in p.iter_mut().enumerate() {
            row[j] = std::array::from_fn(|l| at(l).p0[j]);
        }
        Tile {
            h: col(&|s, j| s.h[j]),
            f: col(&|s, j| s.f[j]),
            rot: std::array::from_fn(|l| at(l).rot),
            w: col(&|s, j| s.w[j]),
            m: col(&|s, j| s.m[j]),
            rm: std::array::from_fn(|l| at(l).rm),
            a: [[0.0; TILE]; N],
            c: [[0.0; TILE]; N],
            p,
            n: 0.0,
            ln_s: [0.0; TILE],
            ee: [0.0; TILE],
            ex: [0.0; TILE],
            xx: [0.0; TILE],
        }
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
    /// (session 13, 2-core Xeon).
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
    /// fixed point ([`super::filter::converged`]'s test on P); (gain, 1/S, ln S) per lane either way.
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
                all &= moved[l] <= CONVERGED * scale[l];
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

    fn log_likelihoods(&self, p0: f64) -> [f64; TILE] {
        std::array::from_fn(|l| Sums { n: self.n, ln_s: self.ln_s[l], ee: self.ee[l], ex: self.ex[l], xx: self.xx[l] }.log_likelihood(p0))
    }
}

#[inline(always)]
fn run_tile<const N: usize, const ROT: bool>(hyps: &[StateSpace], z: &[f64], p0: f64) -> [f64; TILE] {
    let mut t = Tile::<N, ROT>::new(hyps);
    let (mut k, mut checks) = (0, 0usize);
    while k < z.len() {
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
    t.log_likelihoods(p0)
}

macro_rules! isa_variants {
    ($name:ident, $n:literal, $rot:literal) => {
        fn $name(isa: Isa, hyps: &[StateSpace], z: &[f64], p0: f64) -> [f64; TILE] {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512dq,avx512vl,fma")]
                unsafe fn avx512(hyps: &[StateSpace], z: &[f64], p0: f64) -> [f64; TILE] {
                    run_tile::<$n, $rot>(hyps, z, p0)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2(hyps: &[StateSpace], z: &[f64], p0: f64) -> [f64; TILE] {
                    run_tile::<$n, $rot>(hyps, z, p0)
                }
                match isa {
                    // SAFETY: detect_isa() found these features on this CPU
                    Isa::Avx512 => return unsafe { avx512(hyps, z, p0) },
                    Isa::Avx2 => return unsafe { avx2(hyps, z, p0) },
                    _ => {}
                }
            }
            let _ = isa;
            run_tile::<$n, $rot>(hyps, z, p0)
        }
    };
}
isa_variants!(tile0, 0, false);
isa_variants!(tile1, 1, false);
isa_variants!(tile2, 2, false);
isa_variants!(tile3, 3, false);
isa_variants!(tile4, 4, false);
isa_variants!(tile5, 5, false);
isa_variants!(tile2_rot, 2, true);
isa_variants!(tile3_rot, 3, true);
isa_variants!(tile4_rot, 4, true);
isa_variants!(tile5_rot, 5, true);

/// Log-likelihood of each hypothesis ([`super::filter::log_likelihood`]'s value) over one axis'
/// readings `z` (NaN = missing); `on_tile(done)` after each tile (for progress).
pub fn log_likelihoods(hyps: &[StateSpace], z: &[f64], p0: f64, on_tile: &(dyn Fn(usize) + Sync)) -> Vec<f64> {
    use rayon::prelude::*;
    let isa = detect_isa();
    let n = hyps.first().map_or(0, |s| s.n);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let tiles: Vec<[f64; TILE]> = hyps
        .par_chunks(TILE)
        .map(|chunk| {
            let rot = chunk.iter().any(|s| s.rot != 0.0);
            let r = match (n, rot) {
                (0, _) => tile0(isa, chunk, z, p0),
                (1, _) => tile1(isa, chunk, z, p0),
                (2, false) => tile2(isa, chunk, z, p0),
                (3, false) => tile3(isa, chunk, z, p0),
                (4, false) => tile4(isa, chunk, z, p0),
                (5, false) => tile5(isa, chunk, z, p0),
                (2, true) => tile2_rot(isa, chunk, z, p0),
                (3, true) => tile3_rot(isa, chunk, z, p0),
                (4, true) => tile4_rot(isa, chunk, z, p0),
                (5, true) => tile5_rot(isa, chunk, z, p0),
                _ => unreachable!("at most MAX_STATES = 5 states (Model::parse)"),
            };
            on_tile(done.fetch_add(chunk.len(), std::sync::atomic::Ordering::Relaxed) + chunk.len());
            r
        })
        .collect();
    tiles.iter().flatten().take(hyps.len()).copied().collect()
}
