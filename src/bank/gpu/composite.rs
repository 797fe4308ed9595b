//! placeholder, replaced below
use crate::model::composite::StateSpace;
pub fn log_likelihoods(_h: &[StateSpace], _z: &[f64], _p0: f64, _p: &(dyn Fn(usize) + Sync)) -> Result<(Vec<f64>, String, Option<String>), super::GpuError> {
    Err(super::GpuError::NoAdapter("composite GPU kernel not built yet".into()))
}
