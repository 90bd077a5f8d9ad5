//! Laser-link pointing constraint (paper section 2.2.2, eqs. 13-15).
//!
//! # Derivation (eq. 14 as printed is mangled)
//!
//! For a quaternion `q = [qv, q4]` (scalar last, body to inertial, not
//! necessarily unit) the homogeneous rotation of a body vector `y` is
//!
//! `Rh(q) y = (q4^2 - |qv|^2) y + 2 (qv . y) qv + 2 q4 (qv x y)
//!          = |q|^2 y + 2 q4 (qv x y) + 2 qv x (qv x y)`,
//!
//! and `R(q) y = Rh(q) y / |q|^2` is the unit rotated beam `y'`. (The
//! printed eq. 14 writes `y^2` for `y`, `q_0` for `q4`, and `y^x q` for the
//! last term, i.e. the opposite rotation sense; we follow the project
//! convention above.) Then eq. 13, `x^T y' >= cos(theta_max)`, multiplied by
//! `|q|^2`, is the quadratic form `q^T M q >= 0` of eq. 15 with, in the
//! scalar-first block order the paper prints (`[q4; qv]`),
//!
//! `M = [[d2, b^T], [b, A]]`, `d2 = x^T y - cos(theta_max)`, `b = y x x`,
//! `A = x y^T + y x^T - (x^T y + cos(theta_max)) I`.
//!
//! The paper prints `(x^T y + 1)` in `A`; the exact term is
//! `x^T y + cos(theta_max)` (they differ by `2 sin^2(theta_max/2) |qv|^2`,
//! about `5e-17 |qv|^2`, which floating point cannot see anyway).
//!
//! # Numerics
//!
//! `cos(10 nrad) = 1 - 5e-17` is exactly `1.0` in f64, so `M` evaluated as
//! written cannot tell 0 from 10 nrad. [`quadratic_form_eq15`] therefore
//! evaluates the same number as
//! `q^T M q = |q|^2 (2 sin^2(theta_max/2) - |x - y'|^2 / 2)`
//! (exact for unit `x`, `y`), with `x - y'` formed from the small quantities
//! `x - y` and the quaternion terms, never from `y'` itself. For f32 the
//! inputs `x` and `y` must be representable to the nrad level, which holds
//! for the body-frame use (both near `+X`); in an arbitrary inertial frame
//! f32 cannot hold a unit vector to 1e-9 and only f64 is meaningful.

use nalgebra::{Matrix4, Quaternion, RealField, Vector3};

use crate::math::lit;

/// `2 sin^2(theta/2) = 1 - cos(theta)` without cancellation.
#[inline]
pub fn one_minus_cos<T: RealField + Copy>(theta_rad: T) -> T {
    let s = (theta_rad * lit::<T>(0.5)).sin();
    lit::<T>(2.0) * s * s
}

/// The matrix `M` of eq. 15, in the scalar-LAST order `[q1 q2 q3 q4]` used at
/// every boundary of this project (the paper prints the scalar-first block
/// order; this is the same matrix with rows and columns permuted):
/// `M = [[A, b], [b^T, d2]]`. Kept for what it means; do not evaluate
/// `q^T M q` with it at nrad scale (see the module docs), use
/// [`quadratic_form_eq15`].
pub fn pointing_matrix_eq15<T: RealField + Copy>(
    x: &Vector3<T>,
    y: &Vector3<T>,
    theta_max_rad: T,
) -> Matrix4<T> {
    let xy = x.dot(y);
    let c = theta_max_rad.cos();
    let d2 = xy - c;
    let b = y.cross(x);
    let a = x * y.transpose() + y * x.transpose() - nalgebra::Matrix3::identity() * (xy + c);
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&b);
    m.fixed_view_mut::<1, 3>(3, 0).copy_from(&b.transpose());
    m.m44 = d2;
    m
}

/// `x - R(q) y` formed from small quantities only (see module docs). `q`
/// need not be unit; returns `None` for a zero quaternion.
pub fn los_minus_rotated_beam<T: RealField + Copy>(
    q: &Quaternion<T>,
    x: &Vector3<T>,
    y: &Vector3<T>,
) -> Option<Vector3<T>> {
    let n2 = q.norm_squared();
    if n2 <= T::zero() || !n2.is_finite() {
        return None;
    }
    let qv = q.imag();
    let qxy = qv.cross(y);
    let corr = (qxy * q.w + qv.cross(&qxy)) * (lit::<T>(2.0) / n2);
    Some((x - y) - corr)
}

/// `q^T M q` of eq. 15, evaluated as `|q|^2 (2 sin^2(theta_max/2) - |x -
/// y'|^2 / 2)` so that it keeps nrad-level information in f32 and f64.
/// Non-negative means inside the cone. `x`, `y` unit. A zero quaternion
/// gives `None`.
pub fn quadratic_form_eq15<T: RealField + Copy>(
    q: &Quaternion<T>,
    x: &Vector3<T>,
    y: &Vector3<T>,
    theta_max_rad: T,
) -> Option<T> {
    let e = los_minus_rotated_beam(q, x, y)?;
    let n2 = q.norm_squared();
    Some(n2 * (one_minus_cos(theta_max_rad) - e.norm_squared() * lit::<T>(0.5)))
}

/// The angle between `x` and `R(q) y` (eq. 13's angle), `2 asin(|x - y'|/2)`,
/// accurate at nrad scale.
pub fn beam_angle_rad<T: RealField + Copy>(
    q: &Quaternion<T>,
    x: &Vector3<T>,
    y: &Vector3<T>,
) -> Option<T> {
    let e = los_minus_rotated_beam(q, x, y)?;
    let h = (e.norm() * lit::<T>(0.5)).min(T::one());
    Some(lit::<T>(2.0) * h.asin())
}

/// Physical beam tilt from the two tilt-sensor angles (about body Y and Z):
/// a beam turned by `a` about Y then by `b` about Z makes `cos(phi) = cos(a)
/// cos(b)` with the line of sight, so `sin^2(phi/2) = sa^2 + sb^2 - 2 sa^2
/// sb^2` with `sa = sin(a/2)`, `sb = sin(b/2)`: exact and free of
/// cancellation.
pub fn beam_tilt_from_sensors_rad<T: RealField + Copy>(tilt_y_rad: T, tilt_z_rad: T) -> T {
    let sa = (tilt_y_rad * lit::<T>(0.5)).sin();
    let sb = (tilt_z_rad * lit::<T>(0.5)).sin();
    let (sa2, sb2) = (sa * sa, sb * sb);
    let h2 = (sa2 + sb2 - lit::<T>(2.0) * sa2 * sb2).max(T::zero());
    lit::<T>(2.0) * h2.sqrt().min(T::one()).asin()
}

/// True when the beam tilt measured by the tilt sensors is within
/// `theta_max_rad` (compared on `sin^2(phi/2)`, so no angle is lost).
pub fn tilt_within_cone<T: RealField + Copy>(
    tilt_y_rad: T,
    tilt_z_rad: T,
    theta_max_rad: T,
) -> bool {
    let sa = (tilt_y_rad * lit::<T>(0.5)).sin();
    let sb = (tilt_z_rad * lit::<T>(0.5)).sin();
    let (sa2, sb2) = (sa * sa, sb * sb);
    let h2 = sa2 + sb2 - lit::<T>(2.0) * sa2 * sb2;
    let sm = (theta_max_rad * lit::<T>(0.5)).sin();
    h2 <= sm * sm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrix_form_matches_sound_form_at_large_angles() {
        // At 0.3 rad cos() is resolved, so the printed M must agree with the
        // sound evaluation: checks the derivation of M, not just the numerics.
        let x = Vector3::new(0.6_f64, 0.8, 0.0);
        let y = Vector3::new(0.0_f64, 0.6, 0.8);
        let q = Quaternion::new(0.9_f64, 0.1, -0.3, 0.2);
        let m = pointing_matrix_eq15(&x, &y, 0.3);
        let qs = nalgebra::Vector4::new(q.i, q.j, q.k, q.w);
        let direct = (qs.transpose() * m * qs).x;
        let sound = quadratic_form_eq15(&q, &x, &y, 0.3).unwrap_or(f64::NAN);
        assert!((direct - sound).abs() < 1e-12, "{direct} vs {sound}");
    }

    #[test]
    fn sensor_tilt_is_hypot_for_small_angles() {
        let t = beam_tilt_from_sensors_rad(3e-9_f32, 4e-9_f32);
        assert!((t - 5e-9).abs() < 1e-15);
        assert!(tilt_within_cone(6e-9_f32, 7.9e-9, 1e-8));
        assert!(!tilt_within_cone(6e-9_f32, 8.1e-9, 1e-8));
    }
}
