//! Mirror of shaders/shared/bank_layout.wgsl: `ln_acc`, `quant`, the merges, the workgroup tree and the
//! level-1 / level-2 walks every kernel shares.
use crate::bank::gpu::layout::*;

/// WGSL `frexp` for positive normal x: (fract in [0.5, 1), exp) with x = fract 2^exp.
fn frexp(x: f32) -> (f32, i32) {
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 126;
    (f32::from_bits((bits & 0x807f_ffff) | (126 << 23)), e)
}

/// WGSL `ln_acc` (bank_layout.wgsl): the same operations in the same order.
#[allow(clippy::excessive_precision)] // the constants are the WGSL literals, digit for digit
pub fn ln_acc(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693359375;
    const LN2_LO: f32 = -2.12194440e-4;
    let (mut m, e) = frexp(x);
    let mut e = e as f32;
    if m < 0.70710677 {
        m *= 2.0;
        e -= 1.0;
    }
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let poly = s2 * (0.33333334 + s2 * (0.2 + s2 * (0.14285715 + s2 * 0.11111111)));
    e * LN2_HI + (e * LN2_LO + (2.0 * s + 2.0 * s * poly))
}

/// WGSL `quant` (round half to even, like WGSL's `round`).
pub fn quant(x: f32) -> f32 {
    (x * 1024.0).round_ties_even() / 1024.0
}

/// WGSL `lse_merge(a, b.m, b.idx, b.s)`.
pub(crate) fn lse_merge(a: Partial, b: &Partial) -> Partial {
    let mut o = a;
    let mx = a.m.max(b.m);
    o.s = a.s * (a.m - mx).exp() + b.s * (b.m - mx).exp();
    o.m = mx;
    if b.m > a.m || (b.m == a.m && b.idx < a.idx) {
        o.idx = b.idx;
    }
    o
}

pub(crate) fn sum_merge(a: Partial, b: &Partial) -> Partial {
    let mut o = a;
    o.s = a.s + b.s;
    o.sq = a.sq + b.sq;
    o.sq2 = a.sq2 + b.sq2;
    o.sr = a.sr + b.sr;
    o.sr2 = a.sr2 + b.sr2;
    o.sbx = a.sbx + b.sbx;
    o.sby = a.sby + b.sby;
    o.sbz = a.sbz + b.sbz;
    o
}

/// The shared-memory tree of a workgroup: slot l merges slot l + h for h = WG/2, ..., 1.
pub(crate) fn tree(slots: &mut [Partial; WG], merge: impl Fn(Partial, &Partial) -> Partial) -> Partial {
    let mut h = WG / 2;
    while h > 0 {
        for l in 0..h {
            slots[l] = merge(slots[l], &slots[l + h]);
        }
        h >>= 1;
    }
    slots[0]
}

/// Level 1 as every per-hypothesis kernel runs it: invocation i of workgroup g computes `f(i)` for
/// hypothesis i = g WG + l < n (an empty partial beyond), then the workgroup's tree goes to its record.
pub(crate) fn level1(
    p: &Params,
    parts: &mut [Partial],
    merge: impl Fn(Partial, &Partial) -> Partial + Copy,
    mut f: impl FnMut(usize) -> Partial,
) {
    let n = p.n as usize;
    let mut slots = [Partial::EMPTY; WG];
    for wg in 0..n.div_ceil(WG) {
        for (l, slot) in slots.iter_mut().enumerate() {
            let i = wg * WG + l;
            *slot = if i < n { f(i) } else { Partial::EMPTY };
        }
        parts[p.part_base as usize + wg] = tree(&mut slots, merge);
    }
}

/// Level 2 as the reduce kernels run it: invocation l merges records l, l + WG, ... in order, then the tree.
pub(crate) fn level2(p: &Params, parts: &[Partial], merge: impl Fn(Partial, &Partial) -> Partial + Copy) -> Partial {
    let mut slots = [Partial::EMPTY; WG];
    for (l, slot) in slots.iter_mut().enumerate() {
        *slot = parts[..p.n_parts as usize].iter().skip(l).step_by(WG).fold(Partial::EMPTY, merge);
    }
    tree(&mut slots, merge)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ln_acc against the f64 log over positive normal f32 values, including subnormal-adjacent and huge.
    #[test]
    #[allow(clippy::approx_constant)] // values either side of sqrt(2) and 1/sqrt(2), where ln_acc branches
    fn ln_acc_is_within_two_ulp() {
        let mut worst = 0f64;
        let mut x = 1.5e-38f32;
        while x < 3e38 {
            for f in [1.0f32, 1.0000001, 1.2345, 1.4142135, 1.4142137, 0.70710677, 0.9999999, 1.9999999] {
                let v = x * f;
                if !v.is_normal() {
                    continue;
                }
                let exact = (v as f64).ln();
                let ulp = (exact as f32).abs().max(f32::MIN_POSITIVE) as f64 * f32::EPSILON as f64;
                let err = (ln_acc(v) as f64 - exact).abs() / ulp.max(1e-45);
                worst = worst.max(if exact == 0.0 { (ln_acc(v) as f64).abs() / 1e-7 } else { err });
            }
            x *= 1.37;
        }
        assert!(worst <= 2.0, "worst error {worst} ulp");
        assert_eq!(ln_acc(1.0), 0.0);
    }
}
