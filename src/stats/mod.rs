//! Statistics on records and residuals: the Allan deviation with its intervals and coefficients
//! ([`allan`]), whiteness tests ([`whiteness`]), the special functions they need ([`special`]), and the
//! optimiser of the maximum-likelihood fits ([`optimize`]).
pub mod allan;
pub mod optimize;
pub mod special;
pub mod whiteness;
