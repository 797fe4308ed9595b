//! Statistics on records and residuals: the Allan deviation with its intervals and coefficients
//! ([`allan`]), whiteness tests ([`whiteness`]), and the special functions they need ([`special`]).
pub mod allan;
pub mod special;
pub mod whiteness;
