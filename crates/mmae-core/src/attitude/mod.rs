//! Attitude: quaternion conventions, the multiplicative EKF (paper Sec. II.C) and its variants with the
//! gyro's calibration as states.
pub mod calibrated;
pub mod ekf;
pub mod quat;
pub mod steps;

pub use calibrated::{AnyCalibratedEkf, Calibration, CalibrationModel};
pub use ekf::{AttitudeEkf, GyroNoise, Innovation};
pub use quat::Quat;
