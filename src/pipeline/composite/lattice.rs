//! What both hypothesis layouts share: one bank run, and the record of a declined principal-axes lattice.
use super::options::Options;
use crate::pipeline::error::PipelineError;
use crate::progress::Progress;
use crate::Result;
use mmae_core::bank::composite::{self as cb};
use mmae_core::model::composite::Model;

/// The likelihood a grid's hypotheses are valued by.
#[derive(Debug, Clone, Default)]
pub enum Likelihood {
    /// The exact Kalman filter of the readings: a bank of [`mmae_core::bank::composite`].
    #[default]
    Exact,
    /// Whittle's ([`super::screen::Whittle`]), moved to the exact scale by `shift` nats: the fast
    /// evidence path's lattices ([`super::choice::select`]).
    Whittle { lik: std::sync::Arc<super::screen::Whittle>, shift: f64 },
}

/// One bank run of either grid layout: progress, the software-adapter note, and the refusal of a
/// non-finite log-likelihood (naming the hypothesis' parameters, `point(i)`). With Whittle's likelihood
/// `hyps` only counts the hypotheses, each valued at `point(i)`.
pub(super) fn run_bank(
    model: &Model,
    hyps: &[mmae_core::model::composite::StateSpace],
    z: &[f64],
    opt: &Options,
    lik: &Likelihood,
    point: &dyn Fn(usize) -> Vec<f64>,
) -> Result<cb::Run> {
    let pb = Progress::new(hyps.len() as u64, &format!("bank {} ({} hypotheses)", model.name(), hyps.len()), opt.progress);
    let run = match lik {
        Likelihood::Exact => cb::run_hyps(opt.backend, hyps, z, opt.p0, &|m| pb.set(m as u64))?,
        Likelihood::Whittle { lik, shift } => {
            use rayon::prelude::*;
            let t0 = std::time::Instant::now();
            let points: Vec<Vec<f64>> = (0..hyps.len()).map(point).collect();
            let log_likelihood = points.par_iter().map(|p| lik.ln_l(model, p) + shift).collect();
            cb::Run {
                log_likelihood,
                engine: "Whittle's likelihood (binned periodogram)".into(),
                note: None,
                seconds: t0.elapsed().as_secs_f64(),
            }
        }
    };
    pb.finish();
    if let Some(note) = &run.note {
        crate::progress::note_once(note);
    }
    if let Some(bad) = run.log_likelihood.iter().position(|v| !v.is_finite()) {
        return Err(PipelineError::NonFinite {
            stage: "composite bank".into(),
            what: format!("ln L of hypothesis {bad} ({:?}) of {}", point(bad), model.name()),
            value: run.log_likelihood[bad],
        }
        .into());
    }
    Ok(run)
}

/// The pair (i, j), i < j, with the largest |correlation|.
pub(super) fn most_correlated(corr: &[Vec<f64>]) -> (usize, usize) {
    let mut best = (0, 1, -1.0);
    for i in 0..corr.len() {
        for j in 0..i {
            if corr[i][j].abs() > best.2 {
                best = (j, i, corr[i][j].abs());
            }
        }
    }
    (best.0, best.1)
}

/// Why [`fit_rotated`] gave the fit to the axis-aligned grid, and what its runs cost until then (counted
/// in the fallback's totals).
pub(super) struct Declined {
    pub(super) why: String,
    pub(super) runs: usize,
    pub(super) hypotheses_run: usize,
    pub(super) bank_seconds: f64,
}

impl Declined {
    pub(super) fn before_a_run(why: &str) -> Declined {
        Declined { why: why.into(), runs: 0, hypotheses_run: 0, bank_seconds: 0.0 }
    }
}
