//! The attitude-level MMAE on a record: a bank of attitude EKFs over (Q, R), weighted by their
//! star-tracker innovations ([`mmae_core::bank::attitude`]), and what its posterior gives the attitude filter.
//! Also the hindsight search over the same grid (the best any fixed tuning could do against the truth).
use crate::pipeline::attitude::ekf_run::{run_ekf, EkfRun, NoiseSchedule};
use crate::pipeline::identify::bank::{run_bank_on, Identification, RunOptions};
use crate::Result;
use mmae_core::attitude::{Calibration, GyroNoise};
use mmae_core::bank::attitude::{samples, AttitudeStart, InnovationLikelihood};
use mmae_core::bank::{Backend, Bank, BankConfig, Grid};
use mmae_core::model::simulate::StarReading;
use mmae_core::model::Recording;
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
    /// The calibration each filter estimates (`None`: the paper's 6-state filter).
    pub calibration: Option<Calibration>,
}

impl BankRun {
    /// The defaults of `mmae attitude` on `backend`.
    pub fn new(sigma_b0: f64, likelihood: InnovationLikelihood, backend: Backend) -> Self {
        BankRun { sigma_b0, likelihood, floor: 0.0, block_len: BLOCK, backend, progress: false, calibration: None }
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
    let (smp, ks, start) = samples(rec, stars, sigma_star, run.sigma_b0, run.likelihood);
    let start = AttitudeStart { calibration: run.calibration, ..start };
    let cfg = BankConfig { p0: run.sigma_b0 * run.sigma_b0, floor: run.floor, block_len: run.block_len, ..Default::default() };
    let (engine, note) = run.backend.attitude_engine(&grid, &cfg, &start)?;
    if let Some(n) = note {
        crate::progress::note_once(&n);
    }
    let mut bank = Bank::with_engine(grid, cfg, engine)?;
    bank.set_stop(crate::run::stop());
    let opt = RunOptions { cfg, backend: run.backend, record_hypotheses: false, max_points: 2000, progress: run.progress };
    let t: Vec<f64> = ks.iter().map(|&k| rec.t[k]).collect();
    let mut id = run_bank_on(bank, &smp, &t, grid_how, None, &opt)?;
    // one value per gyro sample: the last step's of each (a reading between samples splits one)
    let first = id.per_sample.first().copied().unwrap_or(GyroNoise { q: 0.0, r: 0.0 });
    let mut full = vec![first; rec.len()];
    for (&k, n) in ks.iter().zip(&id.per_sample) {
        full[k] = *n;
    }
    id.per_sample = full;
    Ok(id)
}

/// Point estimates of (Q, R) from a posterior over a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointEstimates {
    /// The most probable hypothesis.
    pub map: GyroNoise,
    /// The posterior mean E\[Q\], E\[R\].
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

/// The hindsight search: the fixed tuning (gyro offset, Q, R) with the lowest RMS attitude error against the
/// truth, at the star sigma given (an oracle: it needs the truth, and no real filter could have it).
pub struct Oracle {
    /// The best tuning: the gyro's offset \[s\] and its noise.
    pub offset_s: f64,
    pub noise: GyroNoise,
    /// Its RMS error \[rad\], and its run.
    pub rms: f64,
    pub run: EkfRun,
    /// RMS error of every point of the coarse grid at the starting offset, and the best one's index.
    pub coarse: (Vec<f64>, usize),
    /// EKF runs in all.
    pub runs: usize,
}

/// The oracle's search: every point of `grid` at the offset `offset0` (the truth's, [`crate::pipeline::attitude::offset::from_truth`]),
/// then `rounds` ([`ORACLE_ROUNDS`] in `mmae attitude`) rounds of a 5 x 5 x 5 pattern around the best (offset +- 1 ms, Q +- 1 decade, R +-
/// 0.25 decade at first, halved each round): a local search past the grid's spacing in all three.
#[allow(clippy::too_many_arguments)]
pub fn best_fixed(
    rec: &Recording,
    stars: &[StarReading],
    grid: &Grid,
    offset0: f64,
    sigma_star: f64,
    sigma_b0: f64,
    evaluate: &(dyn Fn(usize) -> bool + Sync),
    rounds: usize,
) -> Oracle {
    let rms_at = |tau: f64, pts: &[(f64, f64)]| -> Vec<f64> {
        let (al, sg) = on_gyro_clock(rec, stars, tau);
        pts.par_iter().map(|&(q, r)| ekf_with(&al, &sg, GyroNoise { q, r }, sigma_star, sigma_b0, evaluate).rms).collect()
    };
    let pts: Vec<(f64, f64)> = (0..grid.len()).map(|i| (grid.q[i], grid.r[i])).collect();
    let rms = rms_at(offset0, &pts);
    let ib = (0..rms.len()).filter(|&i| rms[i].is_finite()).min_by(|&a, &b| rms[a].total_cmp(&rms[b])).unwrap_or(0);
    let mut best = (offset0, grid.q[ib], grid.r[ib], rms[ib]);
    let mut runs = rms.len();
    let (mut dt, mut dq, mut dr) = (1e-3, 10f64, 10f64.powf(0.25));
    for _ in 0..rounds {
        let (t0, q0, r0) = (best.0, best.1, best.2);
        for i in -2..=2 {
            let tau = t0 + i as f64 * dt / 2.0;
            let pts: Vec<(f64, f64)> =
                (-2..=2).flat_map(|a| (-2..=2).map(move |b| (q0 * dq.powf(a as f64 / 2.0), r0 * dr.powf(b as f64 / 2.0)))).collect();
            let v = rms_at(tau, &pts);
            runs += v.len();
            for (k, &e) in v.iter().enumerate() {
                if e.is_finite() && e < best.3 {
                    best = (tau, pts[k].0, pts[k].1, e);
                }
            }
        }
        dt /= 2.0;
        dq = dq.sqrt();
        dr = dr.sqrt();
    }
    let (al, sg) = on_gyro_clock(rec, stars, best.0);
    let run = ekf_with(&al, &sg, GyroNoise { q: best.1, r: best.2 }, sigma_star, sigma_b0, evaluate);
    Oracle { offset_s: best.0, noise: GyroNoise { q: best.1, r: best.2 }, rms: best.3, run, coarse: (rms, ib), runs }
}

/// A record and its readings (on the reference clock) for a gyro that lags that clock by `offset` \[s\]: the
/// truth resampled to the gyro's clock ([`Recording::shift_truth`]: it only scores) and the readings placed
/// on it ([`mmae_core::model::simulate::readings_on_gyro_clock`]); the gyro as recorded.
pub fn on_gyro_clock(rec: &Recording, stars: &[StarReading], offset: f64) -> (Recording, Vec<StarReading>) {
    let mut al = rec.clone();
    al.shift_truth(offset);
    (al, mmae_core::model::simulate::readings_on_gyro_clock(&rec.t, stars, offset))
}

/// Refinement rounds of the oracle's local search.
pub const ORACLE_ROUNDS: usize = 4;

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

/// The default candidates: the given sigma times 2^(k/2), k = -2..4 (half to four times it).
pub fn star_sigma_candidates(sigma: f64) -> Vec<f64> {
    (-2..=4).map(|k| sigma * 2f64.powf(k as f64 / 2.0)).collect()
}
