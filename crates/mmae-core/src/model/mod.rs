//! The gyro noise model of the paper (Eq. 1), its units, and a seeded simulator.
pub mod composite;
pub mod scenario;
pub mod simulate;
pub mod units;

/// The gyro's axes, in the order of every `[f64; 3]` (file columns gx, gy, gz), as tables and summary.json
/// name them.
pub const AXIS_NAMES: [&str; 3] = ["x", "y", "z"];

pub use scenario::{ModelError, RateProfile, Scenario, StarTracker};
pub use simulate::{simulate, Recording};
