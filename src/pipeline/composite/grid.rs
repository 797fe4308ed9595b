//! The axis-aligned log grid around the ML point: its runs, widening and narrowing, and the posterior
//! and evidence on it ([module docs](super)).
use super::lattice::{most_correlated, run_bank, Declined};
use super::ml::{ln_prior, MlFit};
use super::options::{Options, EDGE, GRID_BYTES_PER_HYPOTHESIS, K_SIGMA, MAX_RUNS, RESOLVED};
use super::posterior::{quantile, Identified, ModelFit, ParamPosterior};
use crate::progress::Scope;
use crate::Result;
use mmae_core::bank::composite::NdGrid;
use mmae_core::bank::memory;
use mmae_core::model::composite::{Model, Param};

pub(super) struct Analysis {
    pub(super) weights: Vec<f64>,
    pub(super) ln_sum: f64,
    pub(super) marginals: Vec<Vec<f64>>,
    pub(super) ln_mean: Vec<f64>,
    pub(super) ln_sd: Vec<f64>,
    pub(super) ln_corr: Vec<Vec<f64>>,
    pub(super) map: usize,
}

pub(super) fn analyse(grid: &NdGrid, ll: &[f64]) -> Analysis {
    let dim = grid.dim();
    let (map, max) = ll.iter().enumerate().fold((0, f64::NEG_INFINITY), |(bi, bv), (i, &v)| if v > bv { (i, v) } else { (bi, bv) });
    let mut weights: Vec<f64> = ll.iter().map(|v| (v - max).exp()).collect();
    let total: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= total);
    let ln_axes: Vec<Vec<f64>> = grid.axes.iter().map(|a| a.iter().map(|v| v.ln()).collect()).collect();
    let mut marginals: Vec<Vec<f64>> = grid.axes.iter().map(|a| vec![0.0; a.len()]).collect();
    let mut s1 = vec![0.0; dim];
    let mut s2 = vec![vec![0.0; dim]; dim];
    let mut c = vec![0usize; dim];
    for &w in &weights {
        for d in 0..dim {
            marginals[d][c[d]] += w;
            let x = ln_axes[d][c[d]];
            s1[d] += w * x;
            for e in 0..=d {
                s2[d][e] += w * x * ln_axes[e][c[e]];
            }
        }
        // odometer: the last parameter varies fastest
        for d in (0..dim).rev() {
            c[d] += 1;
            if c[d] < grid.axes[d].len() {
                break;
            }
            c[d] = 0;
        }
    }
    let ln_sd: Vec<f64> = (0..dim).map(|d| (s2[d][d] - s1[d] * s1[d]).max(0.0).sqrt()).collect();
    let ln_corr = (0..dim)
        .map(|d| {
            (0..dim)
                .map(|e| {
                    let (a, b) = (d.max(e), d.min(e));
                    let cov = s2[a][b] - s1[a] * s1[b];
                    if ln_sd[d] > 0.0 && ln_sd[e] > 0.0 {
                        cov / (ln_sd[d] * ln_sd[e])
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    Analysis { weights, ln_sum: max + total.ln(), marginals, ln_mean: s1, ln_sd, ln_corr, map }
}

/// Where an axis-aligned grid begins.
pub(super) enum GridStart<'a> {
    /// The ranges (natural units) of an earlier pass's final grid (the ranking pass's, when the chosen
    /// model is run again finer).
    Ranges(&'a NdGrid),
    /// The ML point +- [`K_SIGMA`] CRB sigmas, the principal-axes lattice having declined (why, and what
    /// its runs cost, counted in this fit's totals).
    Ml(Declined),
}

/// Per parameter, the first grid's range in ln theta: ML +- [`K_SIGMA`] CRB sigmas (at least +-0.01 decade;
/// +-3 decades where the CRB is not finite or wider), clipped to the prior, an ML point on a bound getting
/// the whole width on the inside.
fn ranges_from_ml(params: &[Param], ml: &MlFit) -> Vec<(f64, f64)> {
    let ln10 = std::f64::consts::LN_10;
    params
        .iter()
        .enumerate()
        .map(|(d, p)| {
            let (plo, phi) = ln_prior(p);
            let c = ml.theta[d].ln();
            let sd = ml.ln_sd[d];
            let half = if sd.is_finite() && K_SIGMA * sd < 3.0 * ln10 { (K_SIGMA * sd).max(0.01 * ln10) } else { 3.0 * ln10 };
            if c - half < plo {
                (plo, (plo + 2.0 * half).min(phi))
            } else if c + half > phi {
                ((phi - 2.0 * half).max(plo), phi)
            } else {
                (c - half, c + half)
            }
        })
        .collect()
}

/// What one run's posterior asks of the next grid ([module docs](super), "Grid choice").
struct Adjustment {
    /// The next run's ranges in ln theta.
    next: Vec<(f64, f64)>,
    /// (parameter, true: widened (mass at a grid edge inside the prior) / false: narrowed (under three
    /// grid steps)).
    changed: Vec<(usize, bool)>,
    /// The parameters under three grid steps that too few points per parameter leave as they are.
    coarse: Vec<usize>,
    /// Per parameter: the marginal carries mass at its (low, high) grid edge.
    mass: Vec<(bool, bool)>,
}

fn adjustment(params: &[Param], ranges: &[(f64, f64)], grid: &NdGrid, a: &Analysis) -> Adjustment {
    let mut next = ranges.to_vec();
    let mut changed: Vec<(usize, bool)> = Vec::new();
    let mut coarse: Vec<usize> = Vec::new();
    let mass: Vec<(bool, bool)> = a
        .marginals
        .iter()
        .map(|m| {
            let peak = m.iter().cloned().fold(0.0, f64::max);
            (m[0] > EDGE * peak, m[m.len() - 1] > EDGE * peak)
        })
        .collect();
    for d in 0..params.len() {
        let (plo, phi) = ln_prior(&params[d]);
        let (lo, hi) = ranges[d];
        let w = hi - lo;
        let h = grid.ln_step(d);
        let (at_lo, at_hi) = (mass[d].0 && lo > plo + 1e-9, mass[d].1 && hi < phi - 1e-9);
        if at_lo || at_hi {
            if at_lo {
                next[d].0 = (lo - w).max(plo);
            }
            if at_hi {
                next[d].1 = (hi + w).min(phi);
            }
            changed.push((d, true));
        } else if a.ln_sd[d] < 3.0 * h && 0.5 * w > 6.0 * a.ln_sd[d].max(h) {
            // a posterior on one or two grid values says only that its sigma is below a step: at
            // least +-2 steps around its mean
            let half = ((K_SIGMA + 0.5) * a.ln_sd[d]).max(2.0 * h);
            next[d] = ((a.ln_mean[d] - half).max(plo), (a.ln_mean[d] + half).min(phi));
            changed.push((d, false));
        } else if a.ln_sd[d] < RESOLVED * h {
            // the rule above needs more than 13 points per parameter to narrow
            coarse.push(d);
        }
    }
    Adjustment { next, changed, coarse, mass }
}

/// Fits `model` on one axis' readings `z` (interval `dt` \[s\]) given its ML fit on an axis-aligned log
/// grid, `points` per parameter, from `start`: grid choice, bank runs, posterior, evidence ([module
/// docs](super)).
#[allow(clippy::too_many_arguments)]
pub(super) fn fit_grid(
    model: &Model,
    z: &[f64],
    dt: f64,
    opt: &Options,
    lik: &super::lattice::Likelihood,
    ml: MlFit,
    points: usize,
    start: GridStart,
) -> Result<ModelFit> {
    let params = model.params(dt);
    let dim = params.len();
    let mut ranges = match &start {
        GridStart::Ranges(g) => g.axes.iter().map(|a| (a[0].ln(), a[a.len() - 1].ln())).collect(),
        GridStart::Ml(_) => ranges_from_ml(&params, &ml),
    };
    let mut how = vec![format!(
        "ML ln L {:.6e} at {}; grid {}, {points} per parameter",
        ml.ln_l,
        params.iter().zip(&ml.theta).map(|(p, v)| format!("{} {v:.3e}", p.name)).collect::<Vec<_>>().join(", "),
        if matches!(start, GridStart::Ranges(_)) { "from the given ranges".to_string() } else { format!("ML +-{K_SIGMA} CRB sigmas") }
    )];
    // the declined principal-axes runs count in the totals, not in this grid's MAX_RUNS
    let spent = match start {
        GridStart::Ml(d) => {
            how.push(format!("principal-axes grid declined: {}", d.why));
            d
        }
        GridStart::Ranges(_) => Declined::before_a_run("not tried"), // nothing spent when not tried
    };
    let (mut runs, mut hyps_run, mut bank_seconds) = (0, 0, 0.0);
    let n_valid = z.iter().filter(|v| v.is_finite()).count() as u64;
    loop {
        let grid = NdGrid::log_spaced(&ranges.iter().map(|(a, b)| (a.exp(), b.exp())).collect::<Vec<_>>(), &vec![points; dim])?;
        memory::check_bytes_in(
            &format!("{} grid {points}^{dim}", model.name()),
            grid.len() as u64,
            GRID_BYTES_PER_HYPOTHESIS,
            opt.backend.name(),
            n_valid * 8,
            dim as u32,
        )?;
        let run = {
            let _scope = Scope::enter(&format!("axis-aligned grid, run {}", runs + 1));
            run_bank(model, &grid.state_spaces(model, dt), z, opt, lik, &|i| grid.point(i))?
        };
        runs += 1;
        hyps_run += grid.len();
        bank_seconds += run.seconds;
        let a = analyse(&grid, &run.log_likelihood);
        let adj = adjustment(&params, &ranges, &grid, &a);
        if !adj.changed.is_empty() && runs < MAX_RUNS {
            ranges = adj.next;
            let words: Vec<String> =
                adj.changed.iter().map(|&(d, wide)| format!("{} {}", params[d].name, if wide { "widened" } else { "narrowed" })).collect();
            how.push(format!("run {runs}: {}", words.join(", ")));
            continue;
        }
        let unresolved: Vec<String> = adj
            .changed
            .iter()
            .map(|&(d, wide)| format!("{} {}", params[d].name, if wide { "cut at the grid's edge" } else { "under three grid steps" }))
            .chain(adj.coarse.iter().map(|&d| format!("{} under three grid steps", params[d].name)))
            .collect();
        if !unresolved.is_empty() {
            how.push(format!("left after run {runs}: {}", unresolved.join(", ")));
        }
        let post = posteriors(&params, &ml, &grid, &a, &ranges, &adj.mass);
        return Ok(ModelFit {
            ln_evidence: evidence(&params, &grid, &a),
            pair: pair(&grid, &a),
            model: model.clone(),
            ml,
            points: (0..grid.len()).map(|i| grid.point(i)).collect(),
            layout: format!("axis-aligned log grid {points}^{dim}"),
            earlier: Vec::new(),
            grid: Some(grid),
            params: post,
            ln_corr: a.ln_corr,
            weights: a.weights,
            engine: run.engine,
            bank_seconds: bank_seconds + spent.bank_seconds,
            runs: runs + spent.runs,
            hypotheses_run: hyps_run + spent.hypotheses_run,
            how: how.join("; "),
            unresolved,
            sampled: None,
        });
    }
}

/// ln Z on the grid: the rectangle rule, each cell's prior mass prod_d h_d / W_d ([module docs](super),
/// "Evidence").
fn evidence(params: &[Param], grid: &NdGrid, a: &Analysis) -> f64 {
    a.ln_sum
        + params
            .iter()
            .enumerate()
            .map(|(d, p)| {
                let (plo, phi) = ln_prior(p);
                (grid.ln_step(d) / (phi - plo)).ln()
            })
            .sum::<f64>()
}

/// Each parameter's posterior on the grid's last run (`ranges` its ranges in ln theta, `mass` whether
/// each marginal carries mass at its (low, high) edge): at a prior bound, not identified; at a grid edge
/// inside the prior, cut.
fn posteriors(
    params: &[Param],
    ml: &MlFit,
    grid: &NdGrid,
    a: &Analysis,
    ranges: &[(f64, f64)],
    mass: &[(bool, bool)],
) -> Vec<ParamPosterior> {
    let map_point = grid.point(a.map);
    params
        .iter()
        .enumerate()
        .map(|(d, p)| {
            let axis = grid.axes[d].clone();
            let marg = a.marginals[d].clone();
            let mean: f64 = axis.iter().zip(&marg).map(|(x, w)| x * w).sum();
            let var: f64 = axis.iter().zip(&marg).map(|(x, w)| w * (x - mean).powi(2)).sum();
            let (plo, phi) = ln_prior(p);
            let (mass_lo, mass_hi) = mass[d];
            let edge_lo = mass_lo && ranges[d].0 <= plo + 1e-9;
            let edge_hi = mass_hi && ranges[d].1 >= phi - 1e-9;
            let cut = (mass_lo && !edge_lo) || (mass_hi && !edge_hi);
            let identified = if cut { Identified::Cut } else { Identified::from_bounds((edge_lo, edge_hi), &axis, &marg) };
            ParamPosterior {
                param: p.clone(),
                mean,
                std: var.sqrt(),
                ln_mean: a.ln_mean[d],
                ln_std: a.ln_sd[d],
                map: map_point[d],
                lo: quantile(&axis, &marg, 0.025),
                hi: quantile(&axis, &marg, 0.975),
                ml: ml.theta[d],
                ml_sd: ml.theta[d] * ml.ln_sd[d],
                identified,
                resolved: a.ln_sd[d] >= RESOLVED * grid.ln_step(d),
                axis,
                marginal: marg,
            }
        })
        .collect()
}

/// The most correlated pair and its 2-D marginal on the grid (none for one parameter).
fn pair(grid: &NdGrid, a: &Analysis) -> Option<(usize, usize, Vec<f64>)> {
    (grid.dim() >= 2).then(|| {
        let (bi, bj) = most_correlated(&a.ln_corr);
        let (ni, nj) = (grid.axes[bi].len(), grid.axes[bj].len());
        let mut m2 = vec![0.0; ni * nj];
        for (k, &w) in a.weights.iter().enumerate() {
            let c = grid.coords(k);
            m2[c[bi] * nj + c[bj]] += w;
        }
        (bi, bj, m2)
    })
}
