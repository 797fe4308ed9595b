//! The paper's hypothesis filter (Sec. II.B): a scalar Kalman filter of the gyro bias per hypothesis
//! (Q_i, R_i) and axis, weighted by the Gaussian likelihood of its residuals (Eqs. 3-4). Its engines, beside
//! the attitude and composite kinds': [`reference`](mod@reference) (f64, the oracle) and [`fast`] (f64, vectorised tiles,
//! the steady-state shortcut); the GPU engine is `bank::gpu` (shaders/bias).
pub mod fast;
pub mod reference;

use crate::bank::Sample;
use crate::model::simulate::{normal3, rng};

/// A seeded bias-channel record for bank tests and benchmarks: z = b + v per axis, b a random walk with
/// variance `q` per step [(rad/s)^2] from N(0, 0.01^2) [rad/s], v white with variance `r`; every
/// `missing_every`-th sample is missing (0 = none).
pub fn simulated(seed: u64, t: usize, q: f64, r: f64, missing_every: usize) -> Vec<Sample> {
    let mut g = rng(seed, 77);
    let mut b = normal3(&mut g).map(|x| x * 0.01);
    (0..t)
        .map(|k| {
            let e = normal3(&mut g);
            let z = std::array::from_fn(|a| b[a] + r.sqrt() * e[a]);
            let e1 = normal3(&mut g);
            for a in 0..3 {
                b[a] += q.sqrt() * e1[a];
            }
            if missing_every > 0 && k % missing_every == missing_every - 1 {
                Sample::missing()
            } else {
                Sample::new(z)
            }
        })
        .collect()
}
