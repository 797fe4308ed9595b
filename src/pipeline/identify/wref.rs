//! The bias channel z = w~ - w_ref that the bank identifies Q and R from.
use crate::pipeline::error::PipelineError;
use mmae_core::attitude::quat;
use mmae_core::bank::Sample;
use mmae_core::model::Recording;

/// Where the reference rate w_ref comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WRef {
    /// w_ref = 0: a static record (the gyro reads bias plus noise).
    Zero,
    /// The true rate: the simulator's, or else the rate differentiated from the truth attitude,
    /// w_ref\[k\] = log(q\[k\]* (x) q[k+1]) / (t[k+1] - t\[k\]) (the paper's robot arm took it from joint encoders).
    Truth,
    /// w_ref = 0 on samples where the `moving` mask is 0; other samples only predict.
    Rest,
}

impl WRef {
    /// The default for a record: its true rate when simulated, rest phases when it has a motion mask,
    /// the differentiated truth when it has a truth attitude, else zero (static).
    pub fn default_for(rec: &Recording) -> WRef {
        if rec.truth_rate.is_some() {
            WRef::Truth
        } else if rec.moving.is_some() {
            WRef::Rest
        } else if rec.truth_q.is_some() {
            WRef::Truth
        } else {
            WRef::Zero
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            WRef::Zero => "zero",
            WRef::Truth => "truth",
            WRef::Rest => "rest",
        }
    }
}

/// The bank's input for a record and a reference; errors say what the record lacks.
pub fn bias_channel(rec: &Recording, w_ref: WRef) -> Result<Vec<Sample>, PipelineError> {
    let data = |m: &str| PipelineError::Data { file: rec.source.clone(), message: m.to_string() };
    let n = rec.len();
    match w_ref {
        WRef::Zero => Ok(rec.gyro.iter().map(|g| Sample::new(*g)).collect()),
        WRef::Rest => {
            let m = rec.moving.as_ref().ok_or_else(|| data("a rest-phase reference rate needs a 'moving' column"))?;
            Ok((0..n).map(|k| if m[k] { Sample::missing() } else { Sample::new(rec.gyro[k]) }).collect())
        }
        WRef::Truth => {
            if let Some(w) = &rec.truth_rate {
                return Ok((0..n).map(|k| Sample::new(std::array::from_fn(|a| rec.gyro[k][a] - w[k][a]))).collect());
            }
            let tq = rec.truth_q.as_ref().ok_or_else(|| data("a truth reference rate needs truth columns qw,qx,qy,qz"))?;
            Ok((0..n)
                .map(|k| match (tq[k], tq.get(k + 1).copied().flatten()) {
                    (Some(a), Some(b)) => {
                        let d = quat::error_rotvec(&a, &b);
                        let dt = rec.t[k + 1] - rec.t[k];
                        Sample::new(std::array::from_fn(|i| rec.gyro[k][i] - d[i] / dt))
                    }
                    _ => Sample::missing(),
                })
                .collect())
        }
    }
}
