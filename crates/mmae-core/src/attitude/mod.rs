//! Attitude: quaternion conventions and the multiplicative EKF (paper Sec. II.C).
pub mod ekf;
pub mod quat;
pub mod steps;

pub use ekf::{AttitudeEkf, GyroNoise, Innovation};
pub use quat::Quat;
