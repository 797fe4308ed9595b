//! The attitude-level MMAE on a record (issue 9): a bank of attitude EKFs over (Q, R), weighted by their
//! star-tracker innovations ([`crate::bank::attitude`]), and what its posterior gives the attitude filter.
//! Also the hindsight search over the same grid (the best any fixed tuning could do against the truth).
use super::ekf_run::{run_ekf, EkfRun, NoiseSchedule};
use super::identify::{run_bank_on, Identification, RunOptions};
use crate::attitude::GyroNoise;
use crate::bank::attitude::{AttitudeSample, AttitudeStart, InnovationLikelihood};
use crate::bank::{Backend, Bank, BankConfig, Grid};
use crate::model::simulate::StarReading;
use crate::model::Recording;
use crate::Result;
use rayon::prelude::*;

/// The default hypothesis grid: Q over 1e-18..1e-6 (one point per decade) and R over 1e-7..1e-1
/// (four per decade), 13 x 25 = 325 hypotheses. It spans the sensor's own noise (R ~ 1e-6..1e-4 for
/// MEMS gyros) up to the effective noise of a filter whose error budget is dominated by scale factor,
/// misalignment and timing in fast motion (R ~ 1e-3..1e-2 on BROAD).
pub const DEFAULT_SHAPE: (usize, usize) = (13, 25);
pub const DEFAULT_Q_RANGE: (f64, f64) = (1e-18, 1e-6);
pub const DEFAULT_R_RANGE: (f64, f64) = (1e-7, 1e-1);

/// Samples per block by default (normalisation once per block; without a floor the posterior does not
/// depend on it).
pub const BLOCK: usize = 1000;

/// The attitude bank's samples from the first star reading on (the filters start there), and their start.
pub fn samples(
    rec: &Recording,
    stars: &[StarReading],
    sigma_star: f64,
    sigma_b0: f64,
    likelihood: InnovationLikelihood,
) -> (Vec<AttitudeSample>, usize, AttitudeStart) {
    let k0 = stars[0].index;
    let mut next = 1;
    let out = (k0..rec.len())
        .map(|k| {
            let star = if next < stars.len() && stars[next].index == k {
                next += 1;
                Some(stars[next - 1].q)
            } else {
                None
            };
            AttitudeSample { gyro: rec.gyro[k], dt: if k + 1 < rec.len() { rec.t[k + 1] - rec.t[k] } else { 0.0 }, star }
        })
        .collect();
    (out, k0, AttitudeStart { q0: stars[0].q, sigma_star, sigma_b0, likelihood })
}

/// How an attitude bank runs, beside its grid and star sigma.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BankRun {
    /// Initial bias uncertainty, 1 sigma [rad/s].
    pub sigma_b0: f64,
    pub likelihood: InnovationLikelihood,
    /// Probability floor (0 = off) and samples per block.
    pub floor: f64,
    pub block_len: usize,
    pub backend: Backend,
    pub progress: bool,
}

impl BankRun {
    /// The defaults of `mmae attitude` on `backend`.
    pub fn new(sigma_b0: f64, likelihood: InnovationLikelihood, backend: Backend) -> Self {
        BankRun { sigma_b0, likelihood, floor: 0.0, block_len: BLOCK, backend, progress: false }
    }
}

/// Runs the attitude bank; the identification's per-sample schedule covers the whole record (the samples
/// before the first star reading take the first block's values; the EKF starts at that reading anyway).
pub fn identify(
    rec: &Recording,
    stars: &[StarReading],
    grid: Grid,
    grid_how: String,
    sigma_star: f64,
    run: &BankRun,
) -> Result<Identification> {
    let (smp, k0, start) = samples(rec, stars, sigma_star, run.sigma_b0, run.likelihood);
    let cfg = BankConfig { p0: run.sigma_b0 * run.sigma_b0, floor: run.floor, block_len: run.block_len, ..Default::default() };
    let (engine, note) = run.backend.attitude_engine(&grid, &cfg, &start)?;
    if let Some(n) = note {
        super::progress::note_once(&n);
    }
    let bank = Bank::with_engine(grid, cfg, engine)?;
    let opt = RunOptions { cfg, backend: run.backend, record_hypotheses: false, max_points: 2000, progress: run.progress };
    let mut id = run_bank_on(bank, &smp, &rec.t[k0..], grid_how, None, &opt)?;
    let first = id.per_sample.first().copied().unwrap_or(GyroNoise { q: 0.0, r: 0.0 });
    let mut full = vec![first; k0];
    full.append(&mut id.per_sample);
    id.per_sample = full;
    Ok(id)
}

/// Point estimates of (Q, R) from a posterior over a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointEstimates {
    /// The most probable hypothesis.
    pub map: GyroNoise,
    /// The posterior mean E[Q], E[R].
    pub mean: GyroNoise,
    /// The posterior geometric mean exp(E[ln Q]), exp(E[ln R]) (the mean on the grid's log scale).
    pub log_mean: GyroNoise,
}

pub fn point_estimates(id: &Identification) -> PointEstimates {
    let m = &id.moments;
    let g = &id.grid;
    let (mut lq, mut lr, mut s) = (0.0, 0.0, 0.0);
    for (i, p) in id.posterior.iter().enumerate() {
        lq += p * g.q[i].ln();
        lr += p * g.r[i].ln();
        s += p;
    }
    PointEstimates {
        map: GyroNoise { q: g.q[m.map_index], r: g.r[m.map_index] },
        mean: GyroNoise { q: m.q_mean, r: m.r_mean },
        log_mean: GyroNoise { q: (lq / s).exp(), r: (lr / s).exp() },
    }
}

/// The hindsight search: the RMS error against the truth of the EKF at every grid point (an oracle: it
/// needs the truth). Returns the RMS per hypothesis and the best one's index.
pub fn best_fixed(
    rec: &Recording,
    stars: &[StarReading],
    grid: &Grid,
    sigma_star: f64,
    sigma_b0: f64,
    evaluate: &(dyn Fn(usize) -> bool + Sync),
) -> (Vec<f64>, usize) {
    let rms: Vec<f64> = (0..grid.len())
        .into_par_iter()
        .map(|i| ekf_with(rec, stars, GyroNoise { q: grid.q[i], r: grid.r[i] }, sigma_star, sigma_b0, evaluate).rms)
        .collect();
    let best = (0..rms.len()).filter(|&i| rms[i].is_finite()).min_by(|&a, &b| rms[a].total_cmp(&rms[b])).unwrap_or(0);
    (rms, best)
}

/// An EKF run with a constant noise.
pub fn ekf_with(
    rec: &Recording,
    stars: &[StarReading],
    n: GyroNoise,
    sigma_star: f64,
    sigma_b0: f64,
    evaluate: &dyn Fn(usize) -> bool,
) -> EkfRun {
    run_ekf(rec, stars, &NoiseSchedule::Constant(n), sigma_star, sigma_b0, evaluate)
}

/// The star-noise dimension: one bank over (Q, R) per candidate star-tracker sigma of the filters, the
/// three-dimensional posterior's marginal over sigma from each bank's evidence (equal prior over the
/// candidates), and the most probable sigma's bank.
pub struct StarSearch {
    /// Candidate sigmas [rad].
    pub sigmas: Vec<f64>,
    pub ln_evidence: Vec<f64>,
    /// Posterior probability of each sigma.
    pub posterior: Vec<f64>,
    /// Index of the most probable sigma.
    pub best: usize,
    /// Its bank's identification.
    pub id: Identification,
}

/// The default candidates: the given sigma times 2^(k/2), k = -2..4 (half to four times it).
pub fn star_sigma_candidates(sigma: f64) -> Vec<f64> {
    (-2..=4).map(|k| sigma * 2f64.powf(k as f64 / 2.0)).collect()
}

/// Runs [`identify`] once per sigma in `sigmas` and keeps the most probable (module docs of [`StarSearch`]).
pub fn identify_over_star_sigma(
    rec: &Recording,
    stars: &[StarReading],
    grid: &Grid,
    grid_how: &str,
    sigmas: &[f64],
    run: &BankRun,
) -> Result<StarSearch> {
    let mut best: Option<(usize, Identification)> = None;
    let mut lz = Vec::with_capacity(sigmas.len());
    for (j, &s) in sigmas.iter().enumerate() {
        let id = identify(rec, stars, grid.clone(), format!("{grid_how}; star sigma {s:.3e} rad"), s, run)?;
        let z = id.ln_evidence.unwrap_or(f64::NEG_INFINITY);
        lz.push(z);
        if best.as_ref().is_none_or(|(b, _)| z > lz[*b]) {
            best = Some((j, id));
        }
    }
    let (b, id) = best.expect("at least one star sigma");
    let m = lz.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = lz.iter().map(|z| (z - m).exp()).collect();
    let sum: f64 = w.iter().sum();
    Ok(StarSearch { sigmas: sigmas.to_vec(), posterior: w.iter().map(|x| x / sum).collect(), ln_evidence: lz, best: b, id })
}
