//! The lattice along the Cramer-Rao covariance's principal axes, grown along its tails.
use super::lattice::{most_correlated, run_bank, Declined};
use super::ml::{ln_prior, MlFit};
use super::options::{Options, EDGE, K_SIGMA};
use super::posterior::{quantile, Identified, ModelFit, ParamPosterior};
use crate::progress::Scope;
use crate::Result;
use mmae_core::bank::composite::{self as cb};
use mmae_core::bank::memory;
use mmae_core::model::composite::{Model, Param};

/// Bins of the marginal histograms of a rotated grid.
const ROTATED_BINS: usize = 24;

/// How far a rotated lattice may grow, in runs and in multiples of its first hypothesis count, before
/// the posterior is deemed too far from the CRB's Gaussian for this layout (each growth runs only the
/// new hypotheses).
const ROTATED_RUNS: usize = 4;

const ROTATED_GROWTH: usize = 6;

/// After [`ROTATED_RUNS`], the largest outer-slice mass (relative to its axis' peak slice) kept: a tail
/// cut there moves the moments by well under a tenth of a posterior sigma (the tail beyond the lattice,
/// decaying at least as fast as the slices inside, holds about that fraction of the mass a few sigmas
/// out), where the axis-aligned fallback on such a ridge can collapse a parameter onto one cell.
const ROTATED_TAIL: f64 = 1e-2;

/// How far inside the prior [CRB sigmas of ln theta] the ML point must lie on every parameter for
/// `fit_rotated`: a posterior truncated one sigma from its mode keeps a spread of 0.8 of the CRB's
/// (well above the half at which the lattice is too coarse for it); closer, the bounded optimum may be
/// the bound itself.
pub const ML_INSIDE: f64 = 1.0;

/// Points per principal axis of `fit_rotated`'s first lattice for `points` per parameter: odd (the ML
/// point is a hypothesis) and at least 5 (why: in `fit_rotated`). Two point counts with the same value
/// give the same lattice, so [`select`](super::choice::select) does not run it twice.
pub fn rotated_points(points: usize) -> usize {
    if points.is_multiple_of(2) { points - 1 } else { points }.max(5)
}

/// Per parameter of a principal-axes lattice (hypotheses `lnx` in ln theta, posterior weights `w`,
/// lattice ln theta = mu + L u, step `h` in u): does the posterior run into the prior's (lower, upper)
/// bound. The lattice's coordinates along ln theta_d are not a grid, so they are binned at the largest
/// change one lattice step makes in ln theta_d (h max_j |L_dj|): the posterior runs into a bound when
/// the bin against it, within one such step of the bound, holds more than [`EDGE`] of the peak bin's
/// mass (the axis-aligned grid's test, per grid value).
pub(super) fn bound_mass(params: &[Param], lnx: &[Vec<f64>], w: &[f64], l: &nalgebra::DMatrix<f64>, h: f64) -> Vec<(bool, bool)> {
    (0..params.len())
        .map(|d| {
            let (plo, phi) = ln_prior(&params[d]);
            let step = h * (0..params.len()).map(|j| l[(d, j)].abs()).fold(0.0, f64::max);
            let (a, b) = lnx.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x[d]), b.max(x[d])));
            let bins = (((b - a) / step).ceil() as usize).clamp(1, 4096);
            let width = ((b - a) / bins as f64).max(1e-12);
            let mut m = vec![0.0; bins];
            for (x, wi) in lnx.iter().zip(w) {
                m[(((x[d] - a) / width) as usize).min(bins - 1)] += wi;
            }
            let peak = m.iter().cloned().fold(0.0, f64::max);
            (a < plo + step && m[0] > EDGE * peak, b > phi - step && m[bins - 1] > EDGE * peak)
        })
        .collect()
}

/// The bank on a grid along the posterior's principal axes: hypotheses ln theta = ln theta_ML + L u,
/// L L' the Cramer-Rao covariance of ln theta, u on a regular lattice of `points` per axis over +-k
/// (k = K_SIGMA + 1/2; each side of an axis whose outer slice still holds mass doubles its reach at the
/// same step, [`ROTATED_RUNS`], [`ROTATED_GROWTH`], [`ROTATED_TAIL`]). Where the
/// posterior is near-Gaussian in ln theta but its parameters are correlated (a random walk against a slow
/// Gauss-Markov term, a Gauss-Markov variance against its time constant), an axis-aligned grid spaced by
/// the marginal sigmas samples the ridge at several conditional sigmas per step, which biases the
/// moments and the evidence; here the spacing is 2k / (points - 1) sigmas along every principal axis, so
/// moments and ln Z are exact to e^(-2 pi^2 / h^2) (Poisson summation; 3e-9 at h = 1). Every cell has
/// the same volume h^d |L| in ln theta, so ln Z = ln sum L_i + d ln h + ln|L| - sum_d ln W_d over the
/// hypotheses inside the prior's box. Used when the information is positive definite and the ML point
/// lies [`ML_INSIDE`] CRB sigmas inside the prior on every parameter; otherwise `Err(why)` (the
/// axis-aligned grid with its widening, which also reports what is not identified, takes over and
/// records why). The lattice, the first or one grown along a tail, may reach past the prior: its cells
/// outside are dropped (the evidence is then the integral over the prior, as it must be), and a
/// parameter whose posterior runs into the bound ([`bound_mass`]) is reported bounded, exempt from the
/// check that its spread is at most twice the CRB's. Why: in six and seven dimensions the axis-aligned
/// grid that takes over puts a correlated posterior on one of its few points (ADIS16405 z,
/// wn+gm+osc+ma: ln Z 554 nats below its own ML, from a grown lattice declined; x and y,
/// the same model, whose ML oscillation frequency is at its floor, within a CRB sigma of it, or whose
/// information there is singular, still go to it and are flagged [`ParamPosterior::resolved`]).
pub(super) fn fit_rotated(
    model: &Model,
    z: &[f64],
    dt: f64,
    opt: &Options,
    lik: &super::lattice::Likelihood,
    ml: &MlFit,
    points: usize,
) -> Result<std::result::Result<ModelFit, Declined>> {
    let params = model.params(dt);
    let mut lat = match Lattice::new(&params, ml, points) {
        Ok(l) => l,
        Err(why) => return Ok(Err(Declined::before_a_run(&why))),
    };
    let dim = params.len();
    let (n, k0) = (lat.n, K_SIGMA + 0.5);
    let cap = ROTATED_GROWTH.saturating_mul(n.saturating_pow(dim as u32));
    // ln L of every lattice point run so far: a grown lattice runs only its new points
    let mut cache: std::collections::HashMap<Vec<i64>, f64> = std::collections::HashMap::new();
    let mut spent = Declined::before_a_run("");
    let mut engine = String::new();
    let mut how = vec![format!(
        "ML ln L {:.6e} at {}; grid along the CRB's principal axes, {n}^{dim} over +-{k0} sigmas (step {:.3})",
        ml.ln_l,
        params.iter().zip(&ml.theta).map(|(p, v)| format!("{} {v:.3e}", p.name)).collect::<Vec<_>>().join(", "),
        lat.h
    )];
    let n_valid = z.iter().filter(|v| v.is_finite()).count() as u64;
    loop {
        let (counts, shape) = (lat.counts(), lat.shape());
        let total = counts.iter().try_fold(1usize, |a, &c| a.checked_mul(c)).unwrap_or(usize::MAX);
        if total > cap {
            spent.why = format!("the posterior's tails need a lattice of {shape} (over {ROTATED_GROWTH}x the first)");
            return Ok(Err(spent));
        }
        let (cells, pts) = lat.cells_inside(total);
        let new: Vec<usize> = (0..cells.len()).filter(|&i| !cache.contains_key(&cells[i])).collect();
        memory::check_bytes_in(
            &format!("{} grid {shape}", model.name()),
            new.len() as u64,
            cb::fast::BYTES_PER_HYPOTHESIS as u64 + 8 * dim as u64 + 16,
            opt.backend.name(),
            n_valid * 8,
            dim as u32,
        )?;
        if !new.is_empty() {
            let _scope = Scope::enter(&format!("principal-axes lattice {shape}"));
            let hyps: Vec<mmae_core::model::composite::StateSpace> = new.iter().map(|&i| model.state_space(&pts[i], dt)).collect();
            let run = run_bank(model, &hyps, z, opt, lik, &|i| pts[new[i]].clone())?;
            for (&i, &v) in new.iter().zip(&run.log_likelihood) {
                cache.insert(cells[i].clone(), v);
            }
            spent.hypotheses_run += hyps.len();
            spent.bank_seconds += run.seconds;
            engine = run.engine;
        }
        spent.runs += 1;
        let ll: Vec<f64> = cells.iter().map(|c| cache[c]).collect();
        let (map, max) = ll.iter().enumerate().fold((0, f64::NEG_INFINITY), |(bi, bv), (i, &v)| if v > bv { (i, v) } else { (bi, bv) });
        let mut w: Vec<f64> = ll.iter().map(|v| (v - max).exp()).collect();
        let tot: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= tot);
        let shell = lat.shell(&cells, &w);
        let grown: Vec<String> = shell
            .iter()
            .enumerate()
            .flat_map(|(d, &(a, b))| [(a > EDGE).then(|| format!("-u{}", d + 1)), (b > EDGE).then(|| format!("+u{}", d + 1))])
            .flatten()
            .collect();
        if !grown.is_empty() && spent.runs < ROTATED_RUNS {
            for (d, &(a, b)) in shell.iter().enumerate() {
                if a > EDGE {
                    lat.lo[d] *= 2;
                }
                if b > EDGE {
                    lat.hi[d] *= 2;
                }
            }
            how.push(format!("run {}: mass on the outer shell, reach doubled along {}", spent.runs, grown.join(" ")));
            continue;
        }
        // the run budget spent: a tail cut at under ROTATED_TAIL of the peak slice is kept (and named);
        // more, and the posterior is not the near-Gaussian one this layout assumes
        let worst = shell.iter().enumerate().map(|(d, &(a, b))| (d, a.max(b))).fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m });
        if worst.1 > ROTATED_TAIL {
            spent.why = format!("mass on the outer shell after {} runs ({:.1e} of the peak along u{})", spent.runs, worst.1, worst.0 + 1);
            return Ok(Err(spent));
        }
        let tail_cut =
            (worst.1 > EDGE).then(|| format!("posterior tail cut at {:.1e} of the peak along principal axis u{}", worst.1, worst.0 + 1));
        let ln_prior_w: f64 = params.iter().map(|p| ln_prior(p).1 - ln_prior(p).0).map(f64::ln).sum();
        let ln_evidence = max + tot.ln() + dim as f64 * lat.h.ln() + lat.ln_det_l - ln_prior_w;
        let posterior = Weighted { pts, w, map };
        let fit = match lat.posterior(ml, &posterior, &mut how) {
            Ok(f) => f,
            Err(why) => {
                spent.why = why;
                return Ok(Err(spent));
            }
        };
        let extents: Vec<String> =
            (0..dim).map(|d| format!("[{:.2}, {:.2}]", lat.h * lat.lo[d] as f64, lat.h * lat.hi[d] as f64)).collect();
        how.push(format!("u in {}", extents.join(" x ")));
        return Ok(Ok(ModelFit {
            model: model.clone(),
            ml: ml.clone(),
            layout: format!(
                "{} along the CRB's principal axes, step {:.3} sigmas ({} inside the prior)",
                if counts.iter().all(|&c| c == n) { format!("{n}^{dim}") } else { shape },
                lat.h,
                posterior.pts.len()
            ),
            earlier: Vec::new(),
            points: posterior.pts,
            grid: None,
            ln_evidence,
            params: fit.params,
            ln_corr: fit.ln_corr,
            pair: fit.pair,
            weights: posterior.w,
            engine,
            bank_seconds: spent.bank_seconds,
            runs: spent.runs,
            hypotheses_run: spent.hypotheses_run,
            how: how.join("; "),
            unresolved: tail_cut.into_iter().collect(),
            sampled: None,
        }));
    }
}

/// A principal-axes lattice: hypotheses ln theta = mu + L u, u = h i with i in `lo..=hi` per principal
/// axis (L L' the Cramer-Rao covariance of ln theta, mu = ln theta_ML).
struct Lattice<'a> {
    params: &'a [Param],
    mu: Vec<f64>,
    l: nalgebra::DMatrix<f64>,
    ln_det_l: f64,
    /// The CRB sigmas of ln theta.
    sd: Vec<f64>,
    /// Points per axis of the first lattice, its half-width in steps, and the step in u.
    n: usize,
    half: i64,
    h: f64,
    lo: Vec<i64>,
    hi: Vec<i64>,
}

/// The hypotheses inside the prior (natural units), their normalised posterior weights and the MAP's
/// index.
struct Weighted {
    pts: Vec<Vec<f64>>,
    w: Vec<f64>,
    map: usize,
}

/// The posterior on a lattice, as [`ModelFit`] holds it.
struct LatticePosterior {
    params: Vec<ParamPosterior>,
    ln_corr: Vec<Vec<f64>>,
    pair: Option<(usize, usize, Vec<f64>)>,
}

impl<'a> Lattice<'a> {
    /// The first lattice for `points` per parameter around the ML fit, or why there is none: the
    /// information not positive definite, or the ML point within [`ML_INSIDE`] CRB sigmas of a bound.
    fn new(params: &'a [Param], ml: &MlFit, points: usize) -> std::result::Result<Lattice<'a>, String> {
        let dim = params.len();
        let Some(cov) = &ml.ln_cov else { return Err("the ML point's information is not positive definite".into()) };
        let cm = nalgebra::DMatrix::from_fn(dim, dim, |i, j| cov[i][j]);
        let Some(ch) = cm.cholesky() else { return Err("the CRB covariance has no Cholesky factor".into()) };
        let l = ch.l();
        let ln_det_l: f64 = (0..dim).map(|d| l[(d, d)].ln()).sum();
        let mu: Vec<f64> = ml.theta.iter().map(|v| v.ln()).collect();
        let sd: Vec<f64> = (0..dim).map(|d| cov[d][d].sqrt()).collect();
        // the ML point must lie at least ML_INSIDE CRB sigmas inside the prior on every parameter: the
        // lattice is laid out from the curvature at an interior maximum, and a bounded optimum near the
        // bound may be the bound itself, where the gradient is not zero and the Hessian is not the
        // posterior's (a component the record cannot tell from absent, its variance at the floor)
        if let Some(d) = (0..dim).find(|&d| {
            let (plo, phi) = ln_prior(&params[d]);
            !(mu[d] - ML_INSIDE * sd[d] > plo && mu[d] + ML_INSIDE * sd[d] < phi)
        }) {
            return Err(format!("the ML point's {} is within {ML_INSIDE} CRB sigma of the prior's bound", params[d].name));
        }
        // odd, so the ML point is a hypothesis; the lattice u = h i, i in lo..=hi per principal axis, starts
        // at +-k0 sigmas, and each side that still carries mass doubles its reach (the step fixed; a
        // posterior with a long tail along a ridge, a random walk traded for a slower Gauss-Markov term,
        // is followed without coarsening the core), up to ROTATED_GROWTH x the first lattice's hypotheses
        // at least 5 per axis (step 2.25 sigmas): 3 would put the only neighbours of the ML point at 4.5
        // sigmas (weight e^-10), a posterior no wider than one cell, so a 6- or 7-parameter model's rotated
        // lattice at 4 points per parameter was always declined (as the axis-aligned grid's 4-point floor,
        // this lets such a model's bank exceed the budget: 5^6 = 15,625, 5^7 = 78,125)
        let n = rotated_points(points);
        let half = ((n - 1) / 2) as i64;
        let h = (K_SIGMA + 0.5) / half as f64;
        Ok(Lattice { params, mu, l, ln_det_l, sd, n, half, h, lo: vec![-half; dim], hi: vec![half; dim] })
    }

    fn counts(&self) -> Vec<usize> {
        self.lo.iter().zip(&self.hi).map(|(lo, hi)| (hi - lo + 1) as usize).collect()
    }

    fn shape(&self) -> String {
        self.counts().iter().map(|c| c.to_string()).collect::<Vec<_>>().join("x")
    }

    /// The lattice's cells (of `total`, last axis fastest) whose points lie inside the prior, and those
    /// points (natural units). The lattice may reach past the prior, the first one (an ML point a few
    /// sigmas from a bound) as a grown one (along a tail, a Gauss-Markov time constant's towards the walk
    /// it becomes): its cells outside are dropped, and a parameter whose posterior runs into the bound is
    /// reported bounded, not identified.
    fn cells_inside(&self, total: usize) -> (Vec<Vec<i64>>, Vec<Vec<f64>>) {
        let dim = self.params.len();
        let mut cells: Vec<Vec<i64>> = Vec::with_capacity(total);
        let mut pts: Vec<Vec<f64>> = Vec::with_capacity(total);
        let mut c = self.lo.clone();
        for _ in 0..total {
            let u: Vec<f64> = c.iter().map(|&ci| self.h * ci as f64).collect();
            let x: Vec<f64> = (0..dim).map(|i| self.mu[i] + (0..=i).map(|j| self.l[(i, j)] * u[j]).sum::<f64>()).collect();
            let inside = x.iter().zip(self.params).all(|(v, p)| {
                let (plo, phi) = ln_prior(p);
                *v >= plo && *v <= phi
            });
            if inside {
                pts.push(x.iter().map(|v| v.exp()).collect());
                cells.push(c.clone());
            }
            for d in (0..dim).rev() {
                c[d] += 1;
                if c[d] <= self.hi[d] {
                    break;
                }
                c[d] = self.lo[d];
            }
        }
        (cells, pts)
    }

    /// Per principal axis, the mass of its (first, last) u-slice relative to its peak slice: the shell
    /// test of the lattice's growth.
    fn shell(&self, cells: &[Vec<i64>], w: &[f64]) -> Vec<(f64, f64)> {
        let counts = self.counts();
        let mut slices: Vec<Vec<f64>> = counts.iter().map(|&c| vec![0.0; c]).collect();
        for (cell, &wi) in cells.iter().zip(w) {
            for (d, s) in slices.iter_mut().enumerate() {
                s[(cell[d] - self.lo[d]) as usize] += wi;
            }
        }
        slices
            .iter()
            .map(|s| {
                let peak = s.iter().cloned().fold(0.0, f64::max);
                (s[0] / peak, s[s.len() - 1] / peak)
            })
            .collect()
    }

    /// The posterior on the last lattice: moments, bounds, correlations and binned marginals; or why the
    /// lattice does not describe it (a spread not within a factor 2 of the CRB's). Adds the bounds the
    /// posterior runs into to `how`.
    fn posterior(&self, ml: &MlFit, post: &Weighted, how: &mut Vec<String>) -> std::result::Result<LatticePosterior, String> {
        let (params, dim, w) = (self.params, self.params.len(), &post.w);
        let lnx: Vec<Vec<f64>> = post.pts.iter().map(|p| p.iter().map(|v| v.ln()).collect()).collect();
        let m1: Vec<f64> = (0..dim).map(|d| lnx.iter().zip(w).map(|(x, wi)| wi * x[d]).sum()).collect();
        let ln_sd_post: Vec<f64> =
            (0..dim).map(|d| lnx.iter().zip(w).map(|(x, wi)| wi * (x[d] - m1[d]).powi(2)).sum::<f64>().sqrt()).collect();
        let bound = bound_mass(params, &lnx, w, &self.l, self.h);
        let bounded: Vec<String> = (0..dim)
            .filter(|&d| bound[d] != (false, false))
            .map(|d| {
                let side = match bound[d] {
                    (true, true) => "floor and ceiling",
                    (true, false) => "floor",
                    _ => "ceiling",
                };
                format!("{} at its {side}", params[d].name)
            })
            .collect();
        if !bounded.is_empty() {
            how.push(format!("the posterior runs into the prior: {}", bounded.join(", ")));
        }
        // the layout assumes the posterior's core is the CRB's Gaussian: its spread above half the CRB
        // on every parameter (narrower, and the lattice, spaced in CRB sigmas, is too coarse for it),
        // and below twice the CRB on every parameter not bounded by the prior unless the lattice grew
        // (a posterior that wide without growing means the CRB does not describe it; one the lattice
        // followed along a tail is held, the outer slices tested above: ADIS16405 z's wn+gm+osc+ma,
        // gm1_var at 3.1 CRBs); else the axis-aligned grid (which adapts to any shape) takes
        // over
        let grew = (0..dim).any(|d| self.lo[d] != -self.half || self.hi[d] != self.half);
        let off = |d: usize| {
            let narrow = ln_sd_post[d] <= 0.5 * self.sd[d];
            let wide = !grew && bound[d] == (false, false) && ln_sd_post[d] >= 2.0 * self.sd[d];
            narrow || wide || !ln_sd_post[d].is_finite()
        };
        if let Some(d) = (0..dim).find(|&d| off(d)) {
            return Err(format!(
                "{}'s posterior spread in ln theta {:.3} is not within a factor 2 of its CRB {:.3}{}",
                params[d].name,
                ln_sd_post[d],
                self.sd[d],
                if grew { " (below half of it, on a grown lattice)" } else { "" }
            ));
        }
        let ln_corr: Vec<Vec<f64>> = (0..dim)
            .map(|i| {
                (0..dim)
                    .map(|j| {
                        let cv: f64 = lnx.iter().zip(w).map(|(x, wi)| wi * (x[i] - m1[i]) * (x[j] - m1[j])).sum();
                        cv / (ln_sd_post[i] * ln_sd_post[j]).max(1e-300)
                    })
                    .collect()
            })
            .collect();
        // the marginal histograms span the hypotheses' range in each ln theta
        let bins: Vec<(f64, f64)> = (0..dim)
            .map(|d| {
                let (a, b) = lnx.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x[d]), b.max(x[d])));
                (a, ((b - a) / ROTATED_BINS as f64).max(1e-12))
            })
            .collect();
        let bin_of = |d: usize, x: f64| (((x - bins[d].0) / bins[d].1).floor().max(0.0) as usize).min(ROTATED_BINS - 1);
        let params_post: Vec<ParamPosterior> = params
            .iter()
            .enumerate()
            .map(|(d, p)| {
                let axis: Vec<f64> = (0..ROTATED_BINS).map(|b| (bins[d].0 + (b as f64 + 0.5) * bins[d].1).exp()).collect();
                let mut marg = vec![0.0; ROTATED_BINS];
                for (x, wi) in lnx.iter().zip(w) {
                    marg[bin_of(d, x[d])] += wi;
                }
                let mean: f64 = post.pts.iter().zip(w).map(|(x, wi)| wi * x[d]).sum();
                let var: f64 = post.pts.iter().zip(w).map(|(x, wi)| wi * (x[d] - mean).powi(2)).sum();
                ParamPosterior {
                    param: p.clone(),
                    mean,
                    std: var.sqrt(),
                    ln_mean: m1[d],
                    ln_std: ln_sd_post[d],
                    map: post.pts[post.map][d],
                    lo: quantile(&axis, &marg, 0.025),
                    hi: quantile(&axis, &marg, 0.975),
                    ml: ml.theta[d],
                    ml_sd: ml.theta[d] * ml.ln_sd[d],
                    identified: Identified::from_bounds(bound[d], &axis, &marg),
                    resolved: true,
                    axis,
                    marginal: marg,
                }
            })
            .collect();
        let pair = (dim >= 2).then(|| {
            let (bi, bj) = most_correlated(&ln_corr);
            let mut m2 = vec![0.0; ROTATED_BINS * ROTATED_BINS];
            for (x, wi) in lnx.iter().zip(w) {
                m2[bin_of(bi, x[bi]) * ROTATED_BINS + bin_of(bj, x[bj])] += wi;
            }
            (bi, bj, m2)
        });
        Ok(LatticePosterior { params: params_post, ln_corr, pair })
    }
}
