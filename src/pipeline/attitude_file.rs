//! `mmae attitude`: the paper's experiment (Sec. IV.B) on a recorded file with a truth attitude: star-tracker
//! readings simulated from the truth (seeded), the real gyro, EKF errors against the truth for the MMAE's
//! online noise, a datasheet preset and optionally user-given noise.
use super::ekf_run::{run_ekf, EkfRun, NoiseSchedule};
use super::error::PipelineError;
use super::identify::Identification;
use crate::attitude::GyroNoise;
use crate::model::simulate::{star_readings, Recording};
use crate::model::StarTracker;

pub struct AttitudeResult {
    pub mmae: EkfRun,
    pub fixed: EkfRun,
    pub user: Option<EkfRun>,
    pub fixed_noise: GyroNoise,
    pub evaluated: usize,
    pub star_readings: usize,
}

/// Runs the EKFs. `evaluate(k)`: samples that count (truth present and, for BROAD, `moving = 1`).
pub fn run(
    rec: &Recording,
    id: &Identification,
    st: &StarTracker,
    seed: u64,
    fixed: GyroNoise,
    user: Option<GyroNoise>,
    sigma_b0: f64,
) -> Result<AttitudeResult, PipelineError> {
    let data = |m: &str| PipelineError::Data { file: rec.source.clone(), message: m.to_string() };
    let truth = rec.truth_q.as_ref().ok_or_else(|| data("field 'qw,qx,qy,qz': attitude needs truth columns qw,qx,qy,qz"))?;
    let stars = star_readings(rec, st, seed);
    if stars.len() < 2 {
        return Err(data("fewer than 2 star-tracker readings could be made from the truth"));
    }
    let moving = rec.moving.clone();
    let eval = move |k: usize| truth[k].is_some() && moving.as_ref().is_none_or(|m| m[k]);
    let evaluated = (0..rec.len()).filter(|&k| eval(k)).count();
    let s = st.sigma_rad;
    let mmae = run_ekf(rec, &stars, &NoiseSchedule::PerSample(&id.per_sample), s, sigma_b0, &eval);
    let fixed_run = run_ekf(rec, &stars, &NoiseSchedule::Constant(fixed), s, sigma_b0, &eval);
    let user_run = user.map(|u| run_ekf(rec, &stars, &NoiseSchedule::Constant(u), s, sigma_b0, &eval));
    if evaluated == 0 {
        return Err(data("no sample has both a truth attitude and motion to score the attitude error on"));
    }
    Ok(AttitudeResult { mmae, fixed: fixed_run, user: user_run, fixed_noise: fixed, evaluated, star_readings: stars.len() })
}
