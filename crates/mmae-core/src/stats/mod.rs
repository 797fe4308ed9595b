//! Statistics on records and residuals: the Allan deviation with its intervals and coefficients
//! ([`allan`]), whiteness tests ([`whiteness`]), the binned periodogram of Whittle's likelihood ([`periodogram`]), the special functions they need ([`special`]), and the
//! optimiser of the maximum-likelihood fits ([`optimize`]), the [`median`] that the sample interval,
//! the bench's latencies and the spike check take, and the [`log_sum_exp`] of the reference bank's
//! normalisation, the model probabilities and the sampled evidence.
pub mod allan;

/// ln(2 pi), the Gaussian density's constant.
pub const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The median of `v` (its upper median for an even count: the element a sort puts at index len / 2;
/// NaN for none). Reorders `v`.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// ln sum_i e^{v_i}, by the largest term (m + ln sum e^{v_i - m}): no overflow or underflow for the
/// log-likelihoods of 1e6 readings. NEG_INFINITY for none; NaN where every term is NEG_INFINITY.
pub fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

pub mod optimize;
pub mod periodogram;
pub mod special;
pub mod whiteness;
