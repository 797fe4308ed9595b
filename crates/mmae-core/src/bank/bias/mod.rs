//! The paper's hypothesis filter (Sec. II.B): a scalar Kalman filter of the gyro bias per hypothesis
//! (Q_i, R_i) and axis, weighted by the Gaussian likelihood of its residuals (Eqs. 3-4). Its engines, beside
//! the attitude and composite kinds': [`reference`](mod@reference) (f64, the oracle) and [`fast`] (f64, vectorised tiles,
//! the steady-state shortcut); the GPU engine is `bank::gpu` (shaders/bias).
pub mod fast;
pub mod reference;
