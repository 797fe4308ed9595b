//! The chosen attitude EKF's consistency by rate: its NIS over the slower and the faster half of its
//! updates, and the faster half's excess innovation variance split by the gyro's rotation axis, which
//! says what kind of error remains (an error in the angle turned, or of the axis).
use mmae_core::model::simulate::StarReading;
use mmae_core::model::Recording;

use super::ekf_run;

/// Where an update's innovation `y` exceeds its predicted covariance `S`, split by the gyro's rotation
/// axis `u = w~ / |w~|` at the update: `along = (u'y)^2 - u'S u` and `across = (|y|^2 - (u'y)^2 -
/// (tr S - u'S u)) / 2` (per axis) \[rad^2\]. Each has mean 0 for a consistent filter; an error in the angle
/// turned about the axis (a rate-dependent scale factor, timing between the gyro and the reference) shows
/// in `along` only, an error of the axis itself (misalignment) in `across`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateAxes {
    pub along: f64,
    pub across: f64,
}

impl RateAxes {
    pub fn of(y: &nalgebra::Vector3<f64>, s: &nalgebra::Matrix3<f64>, gyro: &[f64; 3]) -> RateAxes {
        let w = nalgebra::Vector3::from(*gyro);
        let u = if w.norm() > 0.0 { w / w.norm() } else { nalgebra::Vector3::x() };
        let (ya, sa) = (u.dot(y), (s * u).dot(&u));
        RateAxes { along: ya * ya - sa, across: (y.norm_squared() - ya * ya - (s.trace() - sa)) / 2.0 }
    }
}

/// The chosen EKF's NIS over the slower and the faster half of its updates (by the gyro's |w| at the
/// update): where a constant (Q, R) cannot follow an effective noise that grows with the rate (scale-factor
/// and misalignment errors), the fast half's NIS is far above 3 and the slow half's at or below it. The
/// fast half's excess innovation variance is split by the rotation axis ([`RateAxes`]) to say
/// what kind of error it is.
pub struct NisByRate {
    pub split_rad_s: f64,
    pub slow: f64,
    pub fast: f64,
    pub median: f64,
    /// The fast half's mean excess innovation variance along the rotation axis and across it (per axis)
    /// \[rad^2\].
    pub fast_along: f64,
    pub fast_across: f64,
}

/// The share of an excess innovation variance along the rotation axis above which the report calls most
/// of it an error in the angle turned: half (the axis then holds as much as the two across it together;
/// an isotropic excess puts a third on it).
const ALONG_SHARE: f64 = 0.5;

impl NisByRate {
    pub fn of(rec: &Recording, stars: &[StarReading], run: &ekf_run::EkfRun) -> Option<NisByRate> {
        // one NIS per update after the first reading (the EKF starts there)
        if run.nis.len() != stars.len().saturating_sub(1) || run.nis.len() < 10 {
            return None;
        }
        let rate = |k: usize| rec.gyro[k].iter().map(|g| g * g).sum::<f64>().sqrt();
        let rates: Vec<f64> = stars[1..].iter().map(|s| rate(s.index)).collect();
        let split = mmae_core::stats::median(&mut rates.clone());
        let mean_of = |x: &dyn Fn(usize) -> f64, fast: bool| {
            let v: Vec<f64> = (0..rates.len()).filter(|&i| (rates[i] > split) == fast).map(x).collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        let mean = |fast: bool| mean_of(&|i| run.nis[i], fast);
        // run.axes holds one entry per update, beside run.nis
        Some(NisByRate {
            split_rad_s: split,
            slow: mean(false),
            fast: mean(true),
            median: mmae_core::stats::median(&mut run.nis.clone()),
            fast_along: mean_of(&|i| run.axes[i].along, true),
            fast_across: mean_of(&|i| run.axes[i].across, true),
        })
    }

    /// The fast half's excess variance along the rotation axis as a share of its excess over all three
    /// axes (None where there is no excess to share).
    pub fn along_share(&self) -> Option<f64> {
        let total = self.fast_along + 2.0 * self.fast_across;
        (total > 0.0 && self.fast_along.is_finite()).then(|| (self.fast_along / total).clamp(0.0, 1.0))
    }

    /// What the fast half's excess is, in words (empty where it has no excess to share).
    fn kind_words(&self) -> String {
        match self.along_share() {
            Some(a) if a > ALONG_SHARE => format!(
                "; {:.0} % of the faster half's excess innovation variance lies along the rotation axis (a third if it were isotropic): most of it is an error in the angle turned, growing with the rate (a rate-dependent scale factor, or timing between the gyro and the reference), which a constant calibration M does not remove",
                100.0 * a
            ),
            Some(a) => format!(
                "; {:.0} % of the faster half's excess innovation variance lies along the rotation axis (a third if it were isotropic): spread over the axes (errors of the axis, as a misalignment makes, or an isotropic noise)",
                100.0 * a
            ),
            None => String::new(),
        }
    }

    pub fn words(&self) -> String {
        format!(
            "; mean NIS {:.2} over the updates slower than {:.3} rad/s and {:.2} over the faster ones (median NIS {:.2}, chi-square(3) 2.37){}",
            self.slow,
            self.split_rad_s,
            self.fast,
            self.median,
            if self.fast > 1.5 * self.slow {
                format!(": the effective noise grows with the rate, which one constant (Q, R) cannot follow{}", self.kind_words())
            } else {
                String::new()
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    /// Monte Carlo (seeded): innovations drawn from N(0, S) have mean excess 0 along and across the axis;
    /// drawn from N(0, S + c u u') the excess is c along and 0 across. 20,000 draws: each mean's sd is
    /// about sqrt(2) s / sqrt(20,000) = 0.01 s (s the scale of S), the bounds are 0.05 s (5 sd).
    #[test]
    fn the_excess_is_split_along_and_across_the_rotation_axis() {
        use rand::{Rng, SeedableRng};
        use rand_distr::StandardNormal;
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let a = Matrix3::new(1.0, 0.2, -0.1, 0.0, 0.8, 0.3, 0.0, 0.0, 1.2) * 1e-3;
        let s = a * a.transpose();
        let gyro = [2.0, -1.0, 0.5];
        let u = Vector3::from(gyro).normalize();
        let scale = s.trace() / 3.0;
        for c in [0.0, 2.0 * scale] {
            let cov = s + u * u.transpose() * c;
            let l = cov.cholesky().unwrap().l();
            let n = 20_000;
            let (mut along, mut across) = (0.0, 0.0);
            for _ in 0..n {
                let z = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
                let r = RateAxes::of(&(l * z), &s, &gyro);
                along += r.along / n as f64;
                across += r.across / n as f64;
            }
            assert!((along - c).abs() < 0.05 * scale && across.abs() < 0.05 * scale, "c {c:e}: along {along:e}, across {across:e}");
        }
    }

    /// End to end: a 6-state EKF with an unmodelled gyro error, the body swinging about one fixed axis at
    /// up to 3 rad/s (so the error accumulated between two readings keeps its direction in the body). A
    /// scale-factor error (the angle turned wrong) puts most of the faster half's excess along the
    /// rotation axis; a misalignment (a small rotation of the axes: the error dM w is perpendicular to w)
    /// puts it across.
    #[test]
    fn a_scale_error_shows_along_the_axis_and_a_misalignment_across() {
        use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
        let profile = RateProfile::Slew { amplitude: [3.0, 0.0, 0.0], period_s: [2.0, 1.0, 1.0], phase: [0.0; 3] };
        let mut shares = vec![];
        for (scale_factor, misalignment) in [([2e-3; 3], [0.0; 3]), ([0.0; 3], [1.2e-3, -1e-3, 1.4e-3])] {
            let s = Scenario {
                duration_s: 120.0,
                q: [1e-12; 3],
                r: [1e-6; 3],
                profile: profile.clone(),
                scale_factor,
                misalignment,
                ..Scenario::demo(4)
            };
            let rec = mmae_core::model::simulate(&s);
            let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, 4);
            let noise = ekf_run::NoiseSchedule::Constant(mmae_core::attitude::GyroNoise { q: s.q[0], r: s.r[0] });
            let run = ekf_run::run_ekf(&rec, &stars, &noise, 1e-3, s.bias0_sigma, &|_| true);
            let n = NisByRate::of(&rec, &stars, &run).unwrap();
            println!(
                "scale {scale_factor:?}, misalignment {misalignment:?}: NIS slow {:.2} fast {:.2}, along {:.2e} across {:.2e}, share {:?}",
                n.slow,
                n.fast,
                n.fast_along,
                n.fast_across,
                n.along_share()
            );
            // the error shows: an excess of at least a tenth of the star variance (1e-6 rad^2)
            assert!(n.fast_along + 2.0 * n.fast_across > 1e-7, "no excess: along {:e}, across {:e}", n.fast_along, n.fast_across);
            shares.push(n.along_share().unwrap());
        }
        assert!(shares[0] > 0.8 && shares[1] < 0.2, "shares along the axis {shares:?}");
    }
}
