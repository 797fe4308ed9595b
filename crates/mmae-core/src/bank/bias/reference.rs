//! The f64 reference engine: one plain loop per hypothesis, the oracle for every other engine. The
//! hypotheses are independent, so rayon spreads them over the cores; the arithmetic per hypothesis is the
//! same sequential loop as [`kf_step`](crate::bank::likelihood::kf_step) (results do not depend on the thread count).
use rayon::prelude::*;

use crate::bank::grid::Grid;
use crate::bank::likelihood::kf_step_m;
use crate::bank::types::{BankConfig, BankError, Engine, Moments, Sample};

/// Memory per hypothesis \[bytes\]: the bias (3 f64), P, the log weight, and the engine's own copy of Q, R.
pub const BYTES_PER_HYPOTHESIS: usize = 7 * 8;

/// The f64 reference bias engine: simple loops over hypotheses and axes, the oracle for every other engine.
pub struct ReferenceEngine {
    grid: Grid,
    floor: f64,
    /// Bias estimate per hypothesis [rad/s].
    b: Vec<[f64; 3]>,
    /// Prior variance P^- for the next sample [(rad/s)^2].
    p: Vec<f64>,
    /// Normalised log posterior.
    lw: Vec<f64>,
    /// Measurement dimension (BankConfig::axes).
    m: f64,
}

impl ReferenceEngine {
    /// Every hypothesis of `grid`, biases at their prior N(0, `cfg.p0`).
    pub fn new(grid: &Grid, cfg: &BankConfig) -> Self {
        let n = grid.len();
        ReferenceEngine {
            grid: grid.clone(),
            floor: cfg.floor,
            m: cfg.axes as f64,
            b: vec![[0.0; 3]; n],
            p: vec![cfg.p0; n],
            lw: vec![-(n as f64).ln(); n],
        }
    }
}

/// Log-sum-exp normalisation followed by the floor and a second normalisation (module docs, steps 2-3).
///
/// Returns the log of the sum before normalising: for a posterior normalised after the previous block, the
/// block's log evidence increment ln p(block | earlier blocks) (without a floor).
pub fn normalise(lw: &mut [f64], floor: f64) -> f64 {
    let lse = crate::stats::log_sum_exp;
    let c = lse(lw);
    lw.iter_mut().for_each(|x| *x -= c);
    if floor > 0.0 {
        let lf = floor.ln();
        lw.iter_mut().for_each(|x| *x = x.max(lf));
        let c = lse(lw);
        lw.iter_mut().for_each(|x| *x -= c);
    }
    c
}

/// Moments of a normalised log posterior (module docs, step 4).
pub fn moments_of(grid: &Grid, lw: &[f64], b: &[[f64; 3]]) -> Moments {
    let mut m = Moments::default();
    let mut best = f64::NEG_INFINITY;
    for i in 0..lw.len() {
        let p = lw[i].exp();
        let (q, r) = (grid.q[i], grid.r[i]);
        m.q_mean += p * q;
        m.q2_mean += p * q * q;
        m.r_mean += p * r;
        m.r2_mean += p * r * r;
        for a in 0..3 {
            m.b_mean[a] += p * b[i][a];
        }
        if lw[i] > best {
            best = lw[i];
            m.map_index = i;
        }
    }
    m.map_p = best.exp();
    m
}

impl Engine for ReferenceEngine {
    fn name(&self) -> String {
        "cpu (f64 reference)".into()
    }

    fn step_block(&mut self, block: &[Sample]) -> Result<Moments, BankError> {
        let (gq, gr, m) = (&self.grid.q, &self.grid.r, self.m);
        (&mut self.b, &mut self.p, &mut self.lw).into_par_iter().enumerate().with_min_len(64).for_each(|(i, (b, p, lw))| {
            let mut acc = 0.0;
            for s in block {
                acc += kf_step_m(b, p, gq[i], gr[i], s, m);
            }
            *lw += acc;
        });
        let _ = normalise(&mut self.lw, self.floor);
        Ok(moments_of(&self.grid, &self.lw, &self.b))
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        Ok(self.lw.iter().map(|x| x.exp()).collect())
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        Ok(self.b.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bank::likelihood::log_likelihood;
    use crate::bank::{Backend, Bank};

    fn data(seed: u64, t: usize, q: f64, r: f64) -> Vec<Sample> {
        let mut g = crate::model::simulate::rng(seed, 11);
        let mut b = crate::model::simulate::normal3(&mut g).map(|x| x * 0.01);
        (0..t)
            .map(|_| {
                let e = crate::model::simulate::normal3(&mut g);
                let z = std::array::from_fn(|a| b[a] + r.sqrt() * e[a]);
                let e1 = crate::model::simulate::normal3(&mut g);
                for a in 0..3 {
                    b[a] += q.sqrt() * e1[a];
                }
                Sample::new(z)
            })
            .collect()
    }

    /// The bank's weights equal the direct computation: product over all steps of the Gaussian densities
    /// (the joint density, see `likelihood_equals_joint_gaussian_density`), normalised over hypotheses.
    #[test]
    fn weights_equal_direct_normalised_likelihoods() {
        let grid = Grid::log_spaced(5, 4, (1e-9, 1e-6), (3e-5, 3e-4)).unwrap();
        let s = data(3, 400, 1e-7, 1e-4);
        for block_len in [1, 7, 400] {
            let cfg = BankConfig { p0: 1e-4, floor: 0.0, block_len, ..Default::default() };
            let mut bank = Bank::new(grid.clone(), cfg, Backend::Reference).unwrap();
            bank.process(&s, |_, _| {}).unwrap();
            let p = bank.posterior().unwrap();
            let ll: Vec<f64> = (0..grid.len()).map(|i| log_likelihood(&s, grid.q[i], grid.r[i], 1e-4)).collect();
            let m = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let z: f64 = ll.iter().map(|x| (x - m).exp()).sum();
            for i in 0..grid.len() {
                let direct = (ll[i] - m).exp() / z;
                assert!((p[i] - direct).abs() < 1e-10 * direct.max(1e-300) + 1e-300, "block {block_len} i {i}: {} vs {direct}", p[i]);
            }
        }
    }

    #[test]
    fn floor_keeps_weights_recoverable_and_normalised() {
        let grid = Grid::log_spaced(3, 3, (1e-9, 1e-6), (1e-5, 1e-3)).unwrap();
        let s = data(4, 3000, 1e-9, 1e-5);
        let cfg = BankConfig { p0: 1e-4, floor: 1e-6, block_len: 1, ..Default::default() };
        let mut bank = Bank::new(grid, cfg, Backend::Reference).unwrap();
        bank.process(&s, |_, _| {}).unwrap();
        let p = bank.posterior().unwrap();
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let pmin = p.iter().copied().fold(1.0, f64::min);
        // at the floor, up to the renormalisation (sum of floored weights >= 1)
        assert!(pmin > 0.99e-6 * (1.0 - 9e-6) && pmin < 1.01e-6, "min weight {pmin}");
    }
}
