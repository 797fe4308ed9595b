//! Statistics on records and residuals: the Allan deviation with its intervals and coefficients
//! ([`allan`]), whiteness tests ([`whiteness`]), the special functions they need ([`special`]), and the
//! optimiser of the maximum-likelihood fits ([`optimize`]), and the [`median`] that the sample interval,
//! the bench's latencies and the spike check take.
pub mod allan;

/// The median of `v` (its upper median for an even count: the element a sort puts at index len / 2;
/// NaN for none). Reorders `v`.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

pub mod optimize;
pub mod special;
pub mod whiteness;
