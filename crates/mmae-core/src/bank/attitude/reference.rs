//! The f64 reference attitude bank: one [`AttitudeEkf`] (or, with a calibration, one
//! [`AnyCalibratedEkf`]) per hypothesis, stepped by the same code as the single EKF of the pipeline,
//! rayon over hypotheses (results do not depend on the thread count).
use rayon::prelude::*;

use super::{AttitudeSample, AttitudeStart};
use crate::attitude::{AnyCalibratedEkf, AttitudeEkf, GyroNoise, Innovation, Quat};
use crate::bank::bias::reference::{moments_of, normalise};
use crate::bank::grid::Grid;
use crate::bank::types::{BankConfig, BankError, Engine, Moments};

/// Memory per hypothesis \[bytes\]: the EKF (quaternion 32, bias 24, 6x6 covariance 288, star variance 8),
/// the log weight and the engine's copy of Q, R.
pub const BYTES_PER_HYPOTHESIS: usize = 32 + 24 + 288 + 8 + 8 + 16;

/// A filter the reference engine steps: the 6-state EKF or a calibrated one.
pub trait BankFilter: Clone + Send + Sync {
    /// Propagates over `dt` \[s\] with `gyro` [rad/s].
    fn propagate(&mut self, gyro: &[f64; 3], dt: f64, noise: GyroNoise);
    /// The star update and its innovation.
    fn update_innovation(&mut self, meas: &Quat) -> Result<Innovation, crate::attitude::ekf::EkfError>;
    /// The bias estimate [rad/s].
    fn bias(&self) -> [f64; 3];
}

impl BankFilter for AttitudeEkf {
    fn propagate(&mut self, gyro: &[f64; 3], dt: f64, noise: GyroNoise) {
        AttitudeEkf::propagate(self, gyro, dt, noise)
    }
    fn update_innovation(&mut self, meas: &Quat) -> Result<Innovation, crate::attitude::ekf::EkfError> {
        AttitudeEkf::update_innovation(self, meas)
    }
    fn bias(&self) -> [f64; 3] {
        [self.b.x, self.b.y, self.b.z]
    }
}

impl BankFilter for AnyCalibratedEkf {
    fn propagate(&mut self, gyro: &[f64; 3], dt: f64, noise: GyroNoise) {
        AnyCalibratedEkf::propagate(self, gyro, dt, noise)
    }
    fn update_innovation(&mut self, meas: &Quat) -> Result<Innovation, crate::attitude::ekf::EkfError> {
        AnyCalibratedEkf::update_innovation(self, meas)
    }
    fn bias(&self) -> [f64; 3] {
        let b = self.b();
        [b.x, b.y, b.z]
    }
}

/// The f64 reference attitude engine: one filter per hypothesis ([`AttitudeEkf`], or a calibrated one),
/// rayon over them (the oracle).
pub struct AttitudeReferenceEngine<F: BankFilter = AttitudeEkf> {
    grid: Grid,
    floor: f64,
    likelihood: super::InnovationLikelihood,
    filters: Vec<F>,
    /// ln of the evidence so far: the grid-prior-weighted marginal likelihood of the star innovations.
    ln_evidence: f64,
    /// Normalised log posterior.
    lw: Vec<f64>,
}

impl AttitudeReferenceEngine<AttitudeEkf> {
    /// Every hypothesis of `grid` started at `start` (its calibration ignored: see
    /// [`AttitudeReferenceEngine::calibrated`]).
    pub fn new(grid: &Grid, cfg: &BankConfig, start: &AttitudeStart) -> Self {
        let f = AttitudeEkf::new(start.q0, [0.0; 3], start.sigma_star, start.sigma_b0, start.sigma_star);
        Self::of(f, grid, cfg, start)
    }
}

impl AttitudeReferenceEngine<AnyCalibratedEkf> {
    /// Every hypothesis of `grid` a filter of `cal`'s calibration, started at `start`.
    pub fn calibrated(grid: &Grid, cfg: &BankConfig, start: &AttitudeStart, cal: crate::attitude::Calibration) -> Self {
        let f = AnyCalibratedEkf::new(start.q0, [0.0; 3], start.sigma_star, start.sigma_b0, start.sigma_star, cal);
        Self::of(f, grid, cfg, start)
    }
}

impl<F: BankFilter> AttitudeReferenceEngine<F> {
    fn of(f: F, grid: &Grid, cfg: &BankConfig, start: &AttitudeStart) -> Self {
        let n = grid.len();
        AttitudeReferenceEngine {
            grid: grid.clone(),
            floor: cfg.floor,
            likelihood: start.likelihood,
            filters: vec![f; n],
            lw: vec![-(n as f64).ln(); n],
            ln_evidence: 0.0,
        }
    }
}

impl<F: BankFilter> Engine<AttitudeSample> for AttitudeReferenceEngine<F> {
    fn name(&self) -> String {
        format!("reference attitude EKF bank (f64, {} threads)", rayon::current_num_threads())
    }

    fn step_block(&mut self, block: &[AttitudeSample]) -> Result<Moments, BankError> {
        let grid = &self.grid;
        let lik = self.likelihood;
        // a star update whose innovation covariance is not positive definite sets the weight to zero
        self.filters.par_iter_mut().zip(self.lw.par_iter_mut()).enumerate().for_each(|(i, (f, lw))| {
            let noise = GyroNoise { q: grid.q[i], r: grid.r[i] };
            for s in block {
                if let Some(m) = &s.star {
                    *lw = match f.update_innovation(m) {
                        Ok(inn) => *lw + lik.log_density(&inn),
                        Err(_) => f64::NEG_INFINITY,
                    };
                }
                if s.dt > 0.0 {
                    f.propagate(&s.gyro, s.dt, noise);
                }
            }
        });
        if self.lw.iter().all(|x| *x == f64::NEG_INFINITY) {
            return Err(BankError::InvalidSample { index: 0, what: "every hypothesis' innovation covariance failed".into() });
        }
        self.ln_evidence += normalise(&mut self.lw, self.floor);
        let b: Vec<[f64; 3]> = self.filters.iter().map(BankFilter::bias).collect();
        Ok(moments_of(grid, &self.lw, &b))
    }

    fn ln_evidence(&self) -> Option<f64> {
        Some(self.ln_evidence)
    }

    fn posterior(&mut self) -> Result<Vec<f64>, BankError> {
        Ok(self.lw.iter().map(|x| x.exp()).collect())
    }

    fn biases(&mut self) -> Result<Vec<[f64; 3]>, BankError> {
        Ok(self.filters.iter().map(BankFilter::bias).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::quat;
    use crate::bank::Bank;
    use crate::model::simulate::{simulate, star_readings};
    use crate::model::Scenario;

    /// Each hypothesis' filter (made by `filter`) run alone over `samples`, its innovations scored by
    /// `score` and summed: the direct log-likelihoods the bank's weights must equal.
    fn direct_log_likelihoods<F: BankFilter>(
        grid: &Grid,
        samples: &[AttitudeSample],
        filter: impl Fn() -> F,
        score: impl Fn(&Innovation) -> f64,
    ) -> Vec<f64> {
        (0..grid.len())
            .map(|i| {
                let mut f = filter();
                let mut sum = 0.0;
                for smp in samples {
                    if let Some(q) = &smp.star {
                        sum += score(&f.update_innovation(q).unwrap());
                    }
                    if smp.dt > 0.0 {
                        f.propagate(&smp.gyro, smp.dt, GyroNoise { q: grid.q[i], r: grid.r[i] });
                    }
                }
                sum
            })
            .collect()
    }

    /// The posterior `p` against direct log-likelihoods `ll` normalised by log-sum-exp (to 1e-9); returns
    /// ln of their mean likelihood (the evidence under the uniform grid prior).
    fn assert_posterior_is(p: &[f64], ll: &[f64]) -> f64 {
        let mx = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = ll.iter().map(|x| (x - mx).exp()).sum();
        for i in 0..ll.len() {
            let direct = (ll[i] - mx).exp() / z;
            assert!((p[i] - direct).abs() < 1e-9, "hypothesis {i}: {} vs {direct}", p[i]);
        }
        mx + z.ln() - (ll.len() as f64).ln()
    }

    /// The bank's log weights equal independently run single EKFs' summed innovation log-densities
    /// (the direct likelihood sum), and the truth's neighbourhood wins on a simulated record.
    #[test]
    fn weights_are_the_single_filters_likelihoods() {
        for lik in [super::super::InnovationLikelihood::Gaussian, super::super::InnovationLikelihood::DEFAULT] {
            weights_are_the_single_filters_likelihoods_for(lik);
        }
    }

    /// The same for the calibrated filters: a bank of 15-state filters (a record with a known M) weighs
    /// its hypotheses by their single filters' summed innovation log-densities, and its evidence is their
    /// mean likelihood.
    #[test]
    fn calibrated_weights_are_the_single_filters_likelihoods() {
        use crate::attitude::{AnyCalibratedEkf, Calibration, CalibrationModel};
        let s = Scenario {
            duration_s: 40.0,
            profile: crate::model::RateProfile::hand_held(),
            scale_factor: [5e-3, -4e-3, 6e-3],
            nonorthogonality: [2e-3, -3e-3, 1e-3],
            ..Scenario::demo(4)
        };
        let rec = simulate(&s);
        let stars = star_readings(&rec, &s.star_tracker, 4);
        let grid = Grid::centred(3, s.q[0], s.r[0], 2.0).unwrap();
        let lik = super::super::InnovationLikelihood::Gaussian;
        let (samples, _, start) = super::super::samples(&rec, &stars, s.star_tracker.sigma_rad, s.bias0_sigma, lik);
        let cal = Calibration { model: CalibrationModel::Full, sigma0: 0.01, walk: 1e-4 };
        let start = AttitudeStart { calibration: Some(cal), ..start };
        let cfg = BankConfig { p0: 1.0, floor: 0.0, block_len: 100, ..Default::default() };
        let engine = crate::bank::Backend::Reference.attitude_engine(&grid, &cfg, &start).unwrap().0;
        let mut bank = Bank::with_engine(grid.clone(), cfg, engine).unwrap();
        bank.process(&samples, |_, _| {}).unwrap();
        let p = bank.posterior().unwrap();
        let make = || AnyCalibratedEkf::new(start.q0, [0.0; 3], start.sigma_star, start.sigma_b0, start.sigma_star, cal);
        let ll = direct_log_likelihoods(&grid, &samples, make, |inn| inn.log_density);
        let direct = assert_posterior_is(&p, &ll);
        let lz = bank.ln_evidence().unwrap();
        assert!((lz - direct).abs() < 1e-9 * direct.abs(), "ln Z {lz} vs {direct}");
    }

    fn weights_are_the_single_filters_likelihoods_for(lik: super::super::InnovationLikelihood) {
        let s = Scenario { duration_s: 60.0, ..Scenario::demo(3) };
        let rec = simulate(&s);
        let stars = star_readings(&rec, &s.star_tracker, 3);
        let grid = Grid::centred(5, s.q[0], s.r[0], 2.0).unwrap();
        let (samples, k0, start) = super::super::samples(&rec, &stars, s.star_tracker.sigma_rad, s.bias0_sigma, lik);
        let cfg = BankConfig { p0: 1.0, floor: 0.0, block_len: 250, ..Default::default() };
        let mut bank = Bank::with_engine(grid.clone(), cfg, Box::new(AttitudeReferenceEngine::new(&grid, &cfg, &start))).unwrap();
        let m = bank.process(&samples, |_, _| {}).unwrap();
        let p = bank.posterior().unwrap();
        // direct: each hypothesis alone, its log-likelihood summed, normalised by log-sum-exp; independent
        // of the engine's path: the Gaussian as the EKF reports it, the Student-t from its formula with S's
        // determinant taken directly
        let make = || AttitudeEkf::new(start.q0, [0.0; 3], start.sigma_star, start.sigma_b0, start.sigma_star);
        let ll = direct_log_likelihoods(&grid, &samples, make, |inn| match lik {
            super::super::InnovationLikelihood::Gaussian => inn.log_density,
            super::super::InnovationLikelihood::StudentT { nu } => -0.5 * inn.ln_det_s - 0.5 * (nu + 3.0) * (1.0 + inn.nis / nu).ln(),
        });
        let direct = assert_posterior_is(&p, &ll);
        // the evidence: ln sum_i (1/N) exp(ll_i) (the direct Student-t sum above omits its constants)
        if lik == super::super::InnovationLikelihood::Gaussian {
            let lz = bank.ln_evidence().unwrap();
            assert!((lz - direct).abs() < 1e-9 * direct.abs(), "ln Z {lz} vs {direct}");
        }
        // with the Gaussian likelihood (the simulator's innovations are Gaussian) the truth (the grid's
        // centre, half-decade steps) or a neighbour holds the MAP: 60 star updates resolve R to a factor of
        // about 2. (The Student-t with the EKF's S as its scale selects a filter whose S is smaller than the
        // innovations' covariance: here R one decade low, ARCHITECTURE.md.)
        let (iq, ir) = (m.map_index / 5, m.map_index % 5);
        if lik == super::super::InnovationLikelihood::Gaussian {
            assert!(iq.abs_diff(2) <= 1 && ir.abs_diff(2) <= 1, "MAP at ({iq}, {ir})");
        } else {
            assert!(ir < 2, "Student-t MAP at ({iq}, {ir})");
        }
        assert!(quat::error_angle(&stars[0].q, &rec.truth_q.as_ref().unwrap()[k0[0]].unwrap()) < 0.01);
    }
}
