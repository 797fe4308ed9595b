//! Gyro noise units, both ways, and datasheet presets.
//!
//! The paper's discrete model (Stearns & Tomizuka, Eq. 1) uses per-step variances:
//! `Q` = variance of the bias increment per sample, `R` = variance of the white rate noise per sample,
//! both in (rad/s)^2. Continuous-time noise figures relate to them as (sample interval `dt` in s):
//!
//! * angle random walk (ARW) `sigma_v` [rad/sqrt(s)]: `R = sigma_v^2 / dt`
//! * rate random walk (RRW) `sigma_u` [rad/s^1.5]:    `Q = sigma_u^2 * dt`
//!
//! Source: Farrenkopf's gyro model as used by Markley & Crassidis, *Fundamentals of Spacecraft Attitude
//! Determination and Control* (2014), Sec. 4.7 (discrete simulation of `sigma_v`, `sigma_u`), and
//! IEEE Std 952-1997, Annex C (ARW `N` and RRW `K` from the Allan variance: `sigma_A^2(tau) = N^2/tau` and
//! `K^2 tau / 3`).
//!
//! Conversions between the units datasheets use (IEEE Std 952 / datasheet practice):
//! * ARW in deg/sqrt(h) = sigma_v [rad/sqrt(s)] * (180/pi) * 60   (sqrt(3600 s/h) = 60)
//! * noise density in deg/s/sqrt(Hz) equals ARW in deg/sqrt(s) numerically (white noise, one-sided PSD)
//! * RRW in deg/h/sqrt(h) = sigma_u [rad/s^1.5] * (180/pi) * 3600 * 60

use std::f64::consts::PI;

const DEG: f64 = PI / 180.0;

/// Angle random walk `sigma_v` [rad/sqrt(s)] -> `R` [(rad/s)^2 per sample] for sample interval `dt` \[s\].
pub fn r_from_arw(sigma_v: f64, dt: f64) -> f64 {
    sigma_v * sigma_v / dt
}
/// `R` [(rad/s)^2 per sample] -> angle random walk `sigma_v` [rad/sqrt(s)].
pub fn arw_from_r(r: f64, dt: f64) -> f64 {
    (r * dt).sqrt()
}
/// Rate random walk `sigma_u` [rad/s^1.5] -> `Q` [(rad/s)^2 per sample].
pub fn q_from_rrw(sigma_u: f64, dt: f64) -> f64 {
    sigma_u * sigma_u * dt
}
/// `Q` [(rad/s)^2 per sample] -> rate random walk `sigma_u` [rad/s^1.5].
pub fn rrw_from_q(q: f64, dt: f64) -> f64 {
    (q / dt).sqrt()
}
/// rad/sqrt(s) -> deg/sqrt(h).
pub fn arw_to_deg_per_sqrt_h(sigma_v: f64) -> f64 {
    sigma_v / DEG * 60.0
}
/// deg/sqrt(h) -> rad/sqrt(s).
pub fn arw_from_deg_per_sqrt_h(a: f64) -> f64 {
    a * DEG / 60.0
}
/// Noise density deg/s/sqrt(Hz) -> ARW rad/sqrt(s).
pub fn arw_from_noise_density_deg(nd: f64) -> f64 {
    nd * DEG
}
/// rad/s^1.5 -> deg/h/sqrt(h).
pub fn rrw_to_deg_per_h_sqrt_h(sigma_u: f64) -> f64 {
    sigma_u / DEG * 3600.0 * 60.0
}
/// deg/h/sqrt(h) -> rad/s^1.5.
pub fn rrw_from_deg_per_h_sqrt_h(k: f64) -> f64 {
    k * DEG / 3600.0 / 60.0
}

/// Continuous-time noise figures of one gyro, with where they come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroSpec {
    /// Angle random walk sigma_v [rad/sqrt(s)].
    pub sigma_v: f64,
    /// Rate random walk sigma_u [rad/s^1.5].
    pub sigma_u: f64,
}

impl GyroSpec {
    /// Per-step (Q, R) [(rad/s)^2] at sample interval `dt` \[s\].
    pub fn qr(&self, dt: f64) -> (f64, f64) {
        (q_from_rrw(self.sigma_u, dt), r_from_arw(self.sigma_v, dt))
    }
}

/// Averaging time \[s\] at which a datasheet's "in-run bias stability" is read as the Allan deviation of a
/// rate random walk to derive `sigma_u` (datasheets give no RRW figure). With `sigma_A(tau) = K sqrt(tau/3)`
/// (IEEE 952 Annex C), `K = B sqrt(3 / tau)`. tau = 100 s is our choice; for the ADIS16405 it gives
/// K = 2.1e-5 rad/s^1.5, close to the 1.5e-5 an Allan fit of the real static record found (shared/data).
pub const BIAS_STABILITY_TAU_S: f64 = 100.0;

/// Named datasheet presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Analog Devices ADIS16400/16405 (one gyro core): the datasheet's specifications table, gyroscope
    /// section: rate noise density 0.05 deg/s/sqrt(Hz) rms and in-run bias stability 0.007 deg/s (1 sigma).
    Adis16400,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Preset; 1] = [Preset::Adis16400];

    /// Other names the preset is known by (`adis16405` is the same gyro core).
    pub fn aliases(&self) -> &'static [&'static str] {
        match self {
            Preset::Adis16400 => &["adis16405", "adis"],
        }
    }

    /// One line on the datasheet it holds.
    pub fn help(&self) -> &'static str {
        match self {
            Preset::Adis16400 => "Analog Devices ADIS16400/16405: 0.05 deg/s/sqrt(Hz) noise density, 0.007 deg/s in-run bias stability",
        }
    }

    /// The preset's name (`adis16400`).
    pub fn name(&self) -> &'static str {
        match self {
            Preset::Adis16400 => "adis16400",
        }
    }
    /// Noise density [deg/s/sqrt(Hz)] and in-run bias stability [deg/s] as printed on the datasheet.
    pub fn datasheet(&self) -> (f64, f64) {
        match self {
            Preset::Adis16400 => (0.05, 0.007),
        }
    }
    /// The datasheet as continuous-time noise (sigma_v, sigma_u).
    pub fn spec(&self) -> GyroSpec {
        let (nd, bs) = self.datasheet();
        GyroSpec { sigma_v: arw_from_noise_density_deg(nd), sigma_u: bs * DEG * (3.0 / BIAS_STABILITY_TAU_S).sqrt() }
    }
}

impl std::fmt::Display for Preset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Preset {
    type Err = String;
    /// A preset by its name or an alias, in any case.
    fn from_str(s: &str) -> Result<Preset, String> {
        let s = s.to_ascii_lowercase();
        Preset::ALL.into_iter().find(|p| p.name() == s || p.aliases().contains(&s.as_str())).ok_or_else(|| format!("unknown preset '{s}'"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let dt = 0.01;
        assert!((arw_from_r(r_from_arw(1.3e-3, dt), dt) - 1.3e-3).abs() < 1e-15);
        assert!((rrw_from_q(q_from_rrw(2.0e-5, dt), dt) - 2.0e-5).abs() < 1e-18);
        assert!((arw_from_deg_per_sqrt_h(arw_to_deg_per_sqrt_h(7e-4)) - 7e-4).abs() < 1e-16);
        assert!((rrw_from_deg_per_h_sqrt_h(rrw_to_deg_per_h_sqrt_h(3e-5)) - 3e-5).abs() < 1e-18);
    }

    #[test]
    fn adis_noise_density_matches_hand_conversion() {
        // 0.05 deg/s/sqrt(Hz) = 0.05 deg/sqrt(s) = 3 deg/sqrt(h).
        let s = Preset::Adis16400.spec();
        assert!((arw_to_deg_per_sqrt_h(s.sigma_v) - 3.0).abs() < 1e-12);
        // R at 100 Hz: (0.05 * pi/180)^2 / 0.01
        let (_, r) = s.qr(0.01);
        assert!((r - (0.05f64.to_radians()).powi(2) / 0.01).abs() < 1e-18);
    }
}
