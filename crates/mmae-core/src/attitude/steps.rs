//! The steps of an attitude filter over a gyro record with absolute-attitude readings between its samples:
//! where each reading is taken and how far each propagation runs.
use super::Quat;
use crate::model::simulate::StarReading;

/// One step of the attitude filters on the gyro's clock: take `star` (if any) at the step's start, then
/// propagate with gyro reading `k` over `dt` \[s\]: a whole sample interval, or the part of one before or
/// after a reading that falls between two samples ([`StarReading::frac`]). `starts_sample`: the step
/// begins at sample k's time (where the truth is compared).
#[derive(Debug, Clone, Copy)]
pub struct Step {
    /// The gyro sample whose reading propagates.
    pub k: usize,
    /// How long it propagates \[s\].
    pub dt: f64,
    /// The reading taken at the step's start, if any (q_ref<-body).
    pub star: Option<Quat>,
    /// The step begins at sample `k`'s own time.
    pub starts_sample: bool,
}

/// The steps from the first reading on (the filters start at it, with its attitude); `stars` in time
/// order. The last sample does not propagate (dt 0).
pub fn steps(t: &[f64], stars: &[StarReading]) -> Vec<Step> {
    let n = t.len();
    let Some(first) = stars.first() else { return Vec::new() };
    let mut out = Vec::with_capacity(n.saturating_sub(first.index) + stars.len());
    let mut si = 1;
    for k in first.index..n {
        let d = if k + 1 < n { t[k + 1] - t[k] } else { 0.0 };
        let mut cur = if k == first.index { first.frac } else { 0.0 };
        let mut starts = cur == 0.0;
        let mut pending: Option<Quat> = None;
        while si < stars.len() && stars[si].index == k {
            let f = stars[si].frac.max(cur);
            if f > cur || pending.is_some() {
                out.push(Step { k, dt: (f - cur) * d, star: pending.take(), starts_sample: starts });
                starts = false;
                cur = f;
            }
            pending = Some(stars[si].q);
            si += 1;
        }
        out.push(Step { k, dt: (1.0 - cur) * d, star: pending, starts_sample: starts });
    }
    out
}
