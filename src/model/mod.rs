//! The gyro noise model of the paper (Eq. 1), its units, and a seeded simulator.
pub mod scenario;
pub mod simulate;
pub mod units;

pub use scenario::{ModelError, RateProfile, Scenario, StarTracker};
pub use simulate::{simulate, Recording};
