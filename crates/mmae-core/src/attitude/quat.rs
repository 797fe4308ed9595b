//! Quaternion conventions, in one place.
//!
//! **Internal convention** (everywhere inside the crate): Hamilton quaternions, `q = q_ref<-body`
//! (a body vector maps to the reference frame as `v_ref = q v_body q*`), propagated by body rates with
//! right multiplication `q[k+1] = q[k] (x) exp(w dt / 2)`. Stored as nalgebra's `UnitQuaternion<f64>`.
//!
//! **The paper** (Stearns & Tomizuka, Sec. II.C, after Lefferts, Markley & Shuster 1982) writes
//! `q = [q1 q2 q3 q4]` scalar-last in Shuster's convention for the attitude matrix A = A_body<-ref, with
//! `q_dot = 1/2 Omega(w) q`. The Shuster quaternion of A_body<-ref has *the same four numbers* as the Hamilton
//! quaternion q_ref<-body (A(q_shuster) = R(q_hamilton)^T), so the paper's `[q1 q2 q3 q4]` is our
//! `(x, y, z, w)`; [`to_paper_scalar_last`] and [`from_paper_scalar_last`] do only that reordering.
//!
//! **BROAD files** (shared/data/broad): Hamilton, scalar first, q_ENU<-sensor: our convention with the
//! reference frame = ENU; [`from_scalar_first`] reads them.
//!
//! The attitude error is the body-frame rotation vector `dtheta` with `q_true = q_est (x) exp(dtheta / 2)`;
//! its first three quaternion components are `dtheta / 2` (the paper's `delta alpha` up to that factor 2).
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Attitude q_ref<-body (Hamilton).
pub type Quat = UnitQuaternion<f64>;

/// The identity rotation (1, 0, 0, 0).
pub fn identity() -> Quat {
    Quat::identity()
}

/// Hamilton product a (x) b.
pub fn mul(a: &Quat, b: &Quat) -> Quat {
    a * b
}

/// exp of a rotation vector `v` \[rad\]: the unit quaternion (cos(|v|/2), sin(|v|/2) v/|v|).
/// Series for small |v| so the result is exact to rounding at v -> 0.
pub fn exp_rotvec(v: &[f64; 3]) -> Quat {
    let th2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    let th = th2.sqrt();
    let (c, s) = if th < 1e-4 {
        // cos(th/2) = 1 - th^2/8 + th^4/384; sin(th/2)/th = 1/2 - th^2/48 + th^4/3840
        (1.0 - th2 / 8.0 + th2 * th2 / 384.0, 0.5 - th2 / 48.0 + th2 * th2 / 3840.0)
    } else {
        ((0.5 * th).cos(), (0.5 * th).sin() / th)
    };
    Quat::new_unchecked(Quaternion::new(c, s * v[0], s * v[1], s * v[2]))
}

/// log of a unit quaternion as a rotation vector \[rad\], angle in [0, pi] (q and -q give the same).
pub fn log_rotvec(q: &Quat) -> [f64; 3] {
    let (mut w, mut v) = (q.w, Vector3::new(q.i, q.j, q.k));
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let n = v.norm();
    let f = if n < 1e-8 { 2.0 / w * (1.0 - n * n / (3.0 * w * w)) } else { 2.0 * n.atan2(w) / n };
    [v.x * f, v.y * f, v.z * f]
}

/// One step of the kinematics (paper Eq. 6 discretised): q (x) exp(w dt / 2), `w` body rate [rad/s].
pub fn propagate(q: &Quat, w: &[f64; 3], dt: f64) -> Quat {
    let mut out = q * exp_rotvec(&[w[0] * dt, w[1] * dt, w[2] * dt]);
    out.renormalize_fast();
    out
}

/// Body-frame error rotation vector from `est` to `truth`: log(est* (x) truth) \[rad\].
pub fn error_rotvec(est: &Quat, truth: &Quat) -> [f64; 3] {
    log_rotvec(&(est.inverse() * truth))
}

/// Error angle |log(est* (x) truth)| \[rad\].
pub fn error_angle(est: &Quat, truth: &Quat) -> f64 {
    let e = error_rotvec(est, truth);
    (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
}

/// Tolerance on |q| for quaternions read from files (a file quaternion off by more is an input error).
pub const UNIT_TOL: f64 = 1e-3;

/// A quaternion from scalar-first numbers (w, x, y, z); `Err(norm)` if |q| is not 1 within [`UNIT_TOL`].
pub fn from_scalar_first(w: f64, x: f64, y: f64, z: f64) -> Result<Quat, f64> {
    let n = (w * w + x * x + y * y + z * z).sqrt();
    if !n.is_finite() || (n - 1.0).abs() > UNIT_TOL {
        return Err(n);
    }
    Ok(Quat::new_normalize(Quaternion::new(w, x, y, z)))
}

/// Our quaternion as the paper's scalar-last `[q1 q2 q3 q4]`.
pub fn to_paper_scalar_last(q: &Quat) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// The paper's scalar-last `[q1 q2 q3 q4]` as our quaternion.
pub fn from_paper_scalar_last(p: [f64; 4]) -> Quat {
    Quat::new_normalize(Quaternion::new(p[3], p[0], p[1], p[2]))
}

/// Rotates a body vector into the reference frame: q v q*.
pub fn rotate(q: &Quat, v: &[f64; 3]) -> [f64; 3] {
    let r = q * Vector3::new(v[0], v[1], v[2]);
    [r.x, r.y, r.z]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use proptest::prelude::*;

    fn rv() -> impl Strategy<Value = [f64; 3]> {
        // rotation vectors with angle < pi (log's principal range), including tiny ones
        (prop::array::uniform3(-1.0f64..1.0), -12.0f64..0.45).prop_map(|(d, e)| {
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
            let a = 10f64.powf(e).min(3.1);
            [d[0] / n * a, d[1] / n * a, d[2] / n * a]
        })
    }

    /// Rodrigues' formula, independent of the quaternion code.
    fn rodrigues(v: &[f64; 3]) -> Matrix3<f64> {
        let th = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let k = Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0);
        if th < 1e-12 {
            return Matrix3::identity() + k;
        }
        Matrix3::identity() + k * (th.sin() / th) + k * k * ((1.0 - th.cos()) / (th * th))
    }

    fn mat(q: &Quat) -> Matrix3<f64> {
        q.to_rotation_matrix().into_inner()
    }

    proptest! {
        #[test]
        fn exp_log_round_trip(v in rv()) {
            let back = log_rotvec(&exp_rotvec(&v));
            for i in 0..3 { prop_assert!((back[i] - v[i]).abs() < 1e-12 * (1.0 + v[i].abs()) + 1e-15); }
        }

        #[test]
        fn exp_matches_rodrigues(v in rv()) {
            prop_assert!((mat(&exp_rotvec(&v)) - rodrigues(&v)).abs().max() < 1e-12);
        }

        #[test]
        fn composition_is_matrix_product(a in rv(), b in rv()) {
            let (qa, qb) = (exp_rotvec(&a), exp_rotvec(&b));
            prop_assert!((mat(&mul(&qa, &qb)) - rodrigues(&a) * rodrigues(&b)).abs().max() < 1e-12);
        }

        #[test]
        fn inverse_undoes(a in rv(), b in rv()) {
            let (qa, qb) = (exp_rotvec(&a), exp_rotvec(&b));
            let back = mul(&mul(&qa, &qb), &qb.inverse());
            prop_assert!(error_angle(&back, &qa) < 1e-12);
            prop_assert!((error_rotvec(&qa, &mul(&qa, &qb)).iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)) < 1e-11);
        }

        #[test]
        fn paper_order_round_trip(a in rv()) {
            let q = exp_rotvec(&a);
            prop_assert!(error_angle(&from_paper_scalar_last(to_paper_scalar_last(&q)), &q) < 1e-14);
        }

        #[test]
        fn constant_rate_propagation_is_exact(w in rv()) {
            // 100 steps of w*dt with dt = 0.01 equal one rotation by w * 1 s (rotations about one axis commute)
            let mut q = identity();
            for _ in 0..100 { q = propagate(&q, &w, 0.01); }
            prop_assert!(error_angle(&q, &exp_rotvec(&w)) < 1e-12);
        }
    }

    #[test]
    fn shuster_matrix_is_transpose_of_hamilton() {
        // Paper / Lefferts-Markley-Shuster: A(q) = (q4^2 - |q13|^2) I + 2 q13 q13^T - 2 q4 [q13 x]
        let q = exp_rotvec(&[0.3, -0.5, 0.9]);
        let p = to_paper_scalar_last(&q);
        let q13 = nalgebra::Vector3::new(p[0], p[1], p[2]);
        let cross = Matrix3::new(0.0, -p[2], p[1], p[2], 0.0, -p[0], -p[1], p[0], 0.0);
        let a = Matrix3::identity() * (p[3] * p[3] - q13.norm_squared()) + q13 * q13.transpose() * 2.0 - cross * (2.0 * p[3]);
        assert!((a - mat(&q).transpose()).abs().max() < 1e-14);
    }

    #[test]
    fn rejects_non_unit() {
        assert!(from_scalar_first(1.0, 0.1, 0.0, 0.0).is_err());
        assert!(from_scalar_first(f64::NAN, 0.0, 0.0, 0.0).is_err());
        assert!(from_scalar_first(0.0, 0.0, 1.0, 0.0).is_ok());
    }
}
