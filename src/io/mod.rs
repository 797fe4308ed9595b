//! Files in and out: gyro CSV input with precise errors, CSV histories and summary.json output, and the
//! noise exports for other estimators ([`export`]).
pub mod csv_in;
pub mod error;
pub mod export;
pub mod logs;
pub mod out;

pub use csv_in::{read_recording, RateUnits, ReadOptions, TimeUnit};
pub use error::InputError;
pub use out::OutputError;
