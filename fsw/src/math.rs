//! Basic math written once for the whole project: skew matrices, scalar-last
//! quaternion conversions, and literal conversion into the generic float.
//!
//! Quaternion convention at every boundary: scalar last, `[q1 q2 q3 q4]`
//! (paper eq. 1), `q4 = cos(phi/2)`. Inside we use nalgebra's `Quaternion`
//! (scalar stored as `w`); these helpers are the only place that converts.

use nalgebra::{Matrix3, Quaternion, RealField, Vector3};

/// A `f64` literal in the generic float `T` (rounds to nearest for `f32`).
#[inline]
pub fn lit<T: RealField + Copy>(x: f64) -> T {
    nalgebra::convert::<f64, T>(x)
}

/// Widen a generic float to `f64` (exact for `f32` and `f64`).
#[inline]
pub fn to_f64<T: RealField + Copy>(x: T) -> f64 {
    nalgebra::try_convert::<T, f64>(x).unwrap_or(f64::NAN)
}

/// The cross-product matrix `[v x]`, so that `skew(v) * w == v.cross(&w)`.
#[inline]
pub fn skew<T: RealField + Copy>(v: &Vector3<T>) -> Matrix3<T> {
    let z = T::zero();
    Matrix3::new(z, -v.z, v.y, v.z, z, -v.x, -v.y, v.x, z)
}

/// Scalar-last array `[q1 q2 q3 q4]` to a nalgebra quaternion.
#[inline]
pub fn quat_from_scalar_last<T: RealField + Copy>(q: [T; 4]) -> Quaternion<T> {
    Quaternion::new(q[3], q[0], q[1], q[2])
}

/// `[T; 3]` from a `[f64; 3]` wire value.
#[inline]
pub fn vec3_from_f64<T: RealField + Copy>(v: [f64; 3]) -> Vector3<T> {
    Vector3::new(lit(v[0]), lit(v[1]), lit(v[2]))
}

/// A `Vector3<T>` widened to the `[f64; 3]` wire value.
#[inline]
pub fn vec3_to_f64<T: RealField + Copy>(v: &Vector3<T>) -> [f64; 3] {
    [to_f64(v.x), to_f64(v.y), to_f64(v.z)]
}

/// True when every component is finite: the bits with the sign cleared
/// below the infinity's (the non-negative doubles order as their bits,
/// and the infinities and NaNs lie above every finite one), which is
/// `is_finite` for every `f64` and no software-double comparison on a
/// single-precision FPU.
#[inline]
pub fn all_finite(v: &[f64]) -> bool {
    v.iter()
        .all(|x| x.to_bits() & !(1 << 63) < f64::INFINITY.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skew_is_cross_product() {
        let a = Vector3::new(1.0_f64, -2.0, 3.5);
        let b = Vector3::new(-0.25_f64, 4.0, 1.0);
        let diff = skew(&a) * b - a.cross(&b);
        assert!(diff.norm() < 1e-15);
    }

    #[test]
    fn f32_concrete_use_compiles_with_libm() {
        // A concrete f32 use keeps nalgebra's libm path honest in no_std builds.
        let v = Vector3::new(3.0_f32, 4.0, 0.0);
        assert!((v.norm() - 5.0).abs() < 1e-6);
        assert_eq!(lit::<f32>(0.5), 0.5_f32);
    }
}
