//! The exact maximum-likelihood fit of a composite model on one axis: its starts, the Nelder-Mead
//! search in ln theta, and the observed information (the Cramer-Rao covariance).
use crate::progress::Progress;
use mmae_core::bank::composite::filter;
use mmae_core::bank::Sample;
use mmae_core::model::composite::{Component, Model, Param, PRIOR_OSC_FREQ_LO};
use mmae_core::stats::optimize::{hessian, nelder_mead};

/// The maximum-likelihood fit of one model on one axis.
#[derive(Debug, Clone)]
pub struct MlFit {
    /// Parameters in natural units ([`Model::params`] order).
    pub theta: Vec<f64>,
    pub ln_l: f64,
    /// Cramer-Rao standard deviations of ln theta (NaN where the information is not positive definite).
    pub ln_sd: Vec<f64>,
    /// The Cramer-Rao covariance of ln theta (the inverse observed information), when positive definite.
    pub ln_cov: Option<Vec<Vec<f64>>>,
    pub passes: usize,
    pub seconds: f64,
    /// The models whose ML points were also starts ([`nested_start`]; set by [`select`](super::choice::select)).
    pub nested_from: Vec<String>,
}

/// One axis' readings as the composite filter reads them: NaN for a missing sample.
pub fn axis_readings(samples: &[Sample], a: usize) -> Vec<f64> {
    samples.iter().map(|s| if s.valid { s.z[a] } else { f64::NAN }).collect()
}

/// A parameter's prior range in ln theta.
pub(crate) fn ln_prior(p: &Param) -> (f64, f64) {
    (p.prior.0.ln(), p.prior.1.ln())
}

/// Start points of the ML fit: the method-of-moments (Q, R) of the paper's model, and for each
/// Gauss-Markov term every pair of variance {0.1, 1e-3} R and correlation time {0.03, 3, 300} s,
/// quantization at 0.01 R, the moving average at 0.1 and 0.5 R, an oscillation of variance 0.1 R at
/// the readings' spectral peak ([`spectral_peak`]) and at 0.2 and 0.6 of the Nyquist frequency, each
/// with tau of 3 and 30 periods; each clipped to the prior.
pub fn starts(model: &Model, z: &[f64], dt: f64) -> Vec<Vec<f64>> {
    let samples: Vec<Sample> = z.iter().map(|&v| if v.is_finite() { Sample::new([v, 0.0, 0.0]) } else { Sample::missing() }).collect();
    let (q0, r0) = crate::pipeline::identify::bank::moment_start(&samples, 1);
    let mut out: Vec<Vec<f64>> = vec![Vec::new()];
    for c in &model.components {
        let options: Vec<Vec<f64>> = match c {
            Component::Wn => vec![vec![r0]],
            Component::Rw => vec![vec![q0]],
            Component::Gm => [0.1, 1e-3].iter().flat_map(|v| [0.03, 3.0, 300.0].map(|t| vec![v * r0, t])).collect(),
            Component::Qn => vec![vec![0.01 * r0]],
            // a short output filter moves a fraction of the white noise into the average
            Component::Ma => vec![vec![0.1 * r0], vec![0.5 * r0]],
            // the likelihood is multimodal in the frequency: start at the peak and across the band
            Component::Osc => {
                let nyquist = 0.5 / dt;
                [spectral_peak(z, dt), 0.2 * nyquist, 0.6 * nyquist]
                    .iter()
                    .flat_map(|&f| [3.0, 30.0].map(|periods| vec![0.1 * r0, f, periods / f]))
                    .collect()
            }
        };
        out = out.iter().flat_map(|base| options.iter().map(move |o| base.iter().chain(o).copied().collect())).collect();
    }
    let params = model.params(dt);
    for s in &mut out {
        for (v, p) in s.iter_mut().zip(&params) {
            *v = if v.is_finite() && *v > 0.0 { v.clamp(p.prior.0, p.prior.1) } else { (p.prior.0 * p.prior.1).sqrt() };
        }
    }
    out
}

/// The frequency \[Hz\] of the largest bin of the readings' averaged periodogram (Welch: Hann-windowed
/// segments of 256 readings with no missing one, at most 2048 of them spread over the record), above
/// the lowest four bins (where the walk and slow terms rule). A start for an oscillation's frequency.
pub fn spectral_peak(z: &[f64], dt: f64) -> f64 {
    const L: usize = 256;
    let window: Vec<f64> = (0..L).map(|k| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / L as f64).cos()).collect();
    let segs: Vec<&[f64]> = z.chunks_exact(L).filter(|c| c.iter().all(|v| v.is_finite())).collect();
    let every = segs.len().div_ceil(2048).max(1);
    let mut power = vec![0.0; L / 2 + 1];
    let twiddle: Vec<(f64, f64)> = (0..L).map(|k| (2.0 * std::f64::consts::PI * k as f64 / L as f64).sin_cos()).collect();
    for seg in segs.iter().step_by(every) {
        let mean = seg.iter().sum::<f64>() / L as f64;
        let x: Vec<f64> = seg.iter().zip(&window).map(|(v, w)| (v - mean) * w).collect();
        for (b, pw) in power.iter_mut().enumerate().skip(4) {
            let (mut re, mut im) = (0.0, 0.0);
            for (k, v) in x.iter().enumerate() {
                let (sn, cs) = twiddle[(b * k) % L];
                re += v * cs;
                im -= v * sn;
            }
            *pw += re * re + im * im;
        }
    }
    let best = (4..power.len()).max_by(|&a, &b| power[a].total_cmp(&power[b])).unwrap_or(L / 8);
    best as f64 / (L as f64 * dt)
}

/// The ML point `theta` of `sub` as a start for `model`, when `model` nests `sub`: `sub`'s parameters
/// where `model` has the same components (in canonical order), every extra component negligible (a
/// variance 1e-6 R, a Gauss-Markov or oscillation tau of 1 s), so the start's likelihood is `sub`'s maximum; and where
/// `model` has a Gauss-Markov term in place of `sub`'s random walk, that term at tau = 1e4 s with the
/// walk's per-step variance (sigma^2 = Q tau / (2 dt); over records shorter than tau it is the walk);
/// and where `model` has an oscillation in place of a Gauss-Markov term, that term's variance and tau at
/// the lowest frequency the prior allows.
/// `None` when `model` does not nest `sub` this way. Why: the ML of a model must not end below that of a
/// model it contains, and from the generic starts it did (ADIS16405 y: wn+gm+gm+ma 18 nats below
/// wn+rw+gm+ma).
pub fn nested_start(model: &Model, sub: &Model, theta: &[f64], dt: f64) -> Option<Vec<f64>> {
    let r = theta[0];
    let has_rw = model.components.contains(&Component::Rw);
    let mut out = Vec::new();
    let (mut j, mut i) = (0, 0); // sub's component and parameter cursors
    for c in &model.components {
        let next = sub.components.get(j).copied();
        if next == Some(*c) {
            let k = c.n_params();
            out.extend_from_slice(&theta[i..i + k]);
            (j, i) = (j + 1, i + k);
        } else if next == Some(Component::Rw) && *c == Component::Gm && !has_rw {
            let tau = 1e4;
            out.extend([theta[i] * tau / (2.0 * dt), tau]);
            (j, i) = (j + 1, i + 1);
        } else if next == Some(Component::Gm) && *c == Component::Osc {
            // an oscillation at the prior's lowest frequency is, over lags much shorter than its
            // period (1000 s), the Gauss-Markov term it replaces (`model`'s own Gauss-Markov terms
            // come before its oscillation in canonical order, so this one of `sub`'s is left over)
            out.extend([theta[i], PRIOR_OSC_FREQ_LO, theta[i + 1]]);
            (j, i) = (j + 1, i + 2);
        } else {
            match c {
                Component::Wn => return None,
                Component::Rw => out.push(1e-12 * r),
                Component::Gm => out.extend([1e-6 * r, 1.0]),
                Component::Osc => out.extend([1e-6 * r, 0.25 / dt, 1.0]),
                Component::Ma | Component::Qn => out.push(1e-6 * r),
            }
        }
    }
    (j == sub.components.len()).then_some(out)
}

/// Maximises the exact log-likelihood ([`filter::log_likelihood_fast`]) over ln theta within the prior:
/// every start evaluated, Nelder-Mead (restarted once at a fifth of the step) from the best three, then
/// the observed information at the best point.
pub fn ml_fit(model: &Model, z: &[f64], dt: f64, p0: f64, progress: bool) -> MlFit {
    ml_fit_from(model, z, dt, p0, progress, &[])
}

/// [`ml_fit`] with `extra` starts (natural units, clipped to the prior) beside [`starts`]'.
pub fn ml_fit_from(model: &Model, z: &[f64], dt: f64, p0: f64, progress: bool, extra: &[Vec<f64>]) -> MlFit {
    let mut all = starts(model, z, dt);
    all.extend(extra.iter().cloned());
    exact_fit(model, z, dt, p0, progress, all, 3)
}

/// The exact ML fit from the given `starts` only (natural units; Nelder-Mead from the best two): the
/// fit of a model screened by Whittle's likelihood, started at its Whittle optimum ([`super::screen`]).
pub fn ml_fit_starts(model: &Model, z: &[f64], dt: f64, p0: f64, progress: bool, starts: Vec<Vec<f64>>) -> MlFit {
    exact_fit(model, z, dt, p0, progress, starts, 2)
}

/// [`ml_polish`] of the exact likelihood of `z` from `starts`, Nelder-Mead from the best `keep`.
fn exact_fit(model: &Model, z: &[f64], dt: f64, p0: f64, progress: bool, starts: Vec<Vec<f64>>, keep: usize) -> MlFit {
    ml_polish(model, dt, &|ss| filter::log_likelihood_fast(ss, z, p0), starts, keep, &format!("ML fit {}", model.name()), progress)
}

/// Maximises `ll` (a log-likelihood of the model's state space) over ln theta within the prior: every
/// start (natural units, clipped to the prior) evaluated, Nelder-Mead (restarted at a fifth and a
/// twentieth of the step) from the best `keep`, then the observed information at the best point. The
/// one optimiser of [`ml_fit`] and of the segment fits ([`super::stationarity`]).
pub fn ml_polish(
    model: &Model,
    dt: f64,
    ll: &(dyn Fn(&mmae_core::model::composite::StateSpace) -> f64 + Sync),
    starts: Vec<Vec<f64>>,
    keep: usize,
    label: &str,
    progress: bool,
) -> MlFit {
    ml_polish_theta(model, dt, &|theta| ll(&model.state_space(theta, dt)), starts, keep, label, progress)
}

/// [`ml_polish`] of a log-likelihood `ll` of the parameters themselves (natural units; Whittle's,
/// [`super::screen`]).
pub fn ml_polish_theta(
    model: &Model,
    dt: f64,
    ll: &(dyn Fn(&[f64]) -> f64 + Sync),
    starts: Vec<Vec<f64>>,
    keep: usize,
    label: &str,
    progress: bool,
) -> MlFit {
    let t0 = std::time::Instant::now();
    let params = model.params(dt);
    let passes = std::sync::atomic::AtomicUsize::new(0);
    let best = std::sync::Mutex::new(f64::NEG_INFINITY);
    let pb = Progress::counter(label, "likelihood passes", progress);
    // once the run is stopped every pass is NaN, the worst value to the optimiser, so the fit runs out in
    // microseconds a pass
    let stop = crate::run::stop();
    let raw = |x: &[f64]| {
        let theta: Vec<f64> = x.iter().map(|v| v.exp()).collect();
        let v = if stop.is_requested() { f64::NAN } else { ll(&theta) };
        let n = passes.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        let mut b = best.lock().unwrap_or_else(|e| e.into_inner());
        if v > *b {
            *b = v;
        }
        pb.count(n as u64, &format!("best ln L {:.6e}", *b));
        v
    };
    let bounded = |x: &[f64]| {
        let inside = x.iter().zip(&params).all(|(v, p)| {
            let (lo, hi) = ln_prior(p);
            *v >= lo && *v <= hi
        });
        if inside {
            raw(x)
        } else {
            f64::NEG_INFINITY
        }
    };
    use rayon::prelude::*;
    let all: Vec<Vec<f64>> = starts.iter().map(|s| s.iter().zip(&params).map(|(v, p)| v.clamp(p.prior.0, p.prior.1)).collect()).collect();
    let mut cands: Vec<(Vec<f64>, f64)> = all
        .into_par_iter()
        .map(|s| {
            let x: Vec<f64> = s.iter().map(|v| v.ln()).collect();
            let v = bounded(&x);
            (x, v)
        })
        .collect();
    cands.sort_by(|a, b| b.1.total_cmp(&a.1));
    let dim = params.len();
    let fits: Vec<(Vec<f64>, f64)> = cands
        .into_par_iter()
        .take(keep.max(1))
        .map(|(x, _)| {
            let mut x = x;
            // restarted at smaller steps: the Hessian below needs the optimum itself (off it, on the
            // shoulder of a ridge, the information was not positive definite)
            for scale in [1.0, 0.2, 0.05] {
                x = nelder_mead(&bounded, &x, scale, 1e-6, 300 * dim);
            }
            let v = bounded(&x);
            (x, v)
        })
        .collect();
    let (x, ln_l) = fits.into_iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((vec![0.0; dim], f64::NEG_INFINITY));
    let hm = hessian(&raw, &x, ln_l, 1e-3);
    pb.finish();
    let info = nalgebra::DMatrix::from_fn(dim, dim, |i, j| -hm[i][j]);
    let ln_cov: Option<Vec<Vec<f64>>> = info.clone().cholesky().map(|ch| {
        let cov = ch.inverse();
        (0..dim).map(|i| (0..dim).map(|j| cov[(i, j)]).collect()).collect()
    });
    // without a positive-definite information, each parameter's conditional sigma 1/sqrt(I_dd), tripled
    // (the marginal is wider where parameters correlate), for the grid to start from; NaN where I_dd <= 0
    let ln_sd: Vec<f64> = match &ln_cov {
        Some(c) => (0..dim).map(|d| c[d][d].sqrt()).collect(),
        None => (0..dim).map(|d| if info[(d, d)] > 0.0 { 3.0 / info[(d, d)].sqrt() } else { f64::NAN }).collect(),
    };
    MlFit {
        theta: x.iter().map(|v| v.exp()).collect(),
        ln_l,
        ln_sd,
        ln_cov,
        passes: passes.load(std::sync::atomic::Ordering::Relaxed),
        seconds: t0.elapsed().as_secs_f64(),
        nested_from: Vec::new(),
    }
}
