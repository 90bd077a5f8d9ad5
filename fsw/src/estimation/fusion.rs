//! Inverse-variance fusion of the two models' estimates, paper eqs. 53-54.
//!
//! Eq. 53's loss, minimised, gives eq. 54: each estimate weighted by the
//! other's variance. In matrix form, with each model's own covariance:
//! `P_f = (P1^-1 + P2^-1)^-1`, `x_f = P_f (P1^-1 x1 + P2^-1 x2)`, evaluated
//! as `K = P1 (P1 + P2)^-1`, `x_f = x1 + K (x2 - x1)`, `P_f = P1 - K P1`
//! (the same thing without inverting a nearly singular `P`). Or, as in the
//! paper, with fixed standard deviations `s1`, `s2`; the reported covariance
//! is then the one the fixed weights actually give, `w1^2 P1 + w2^2 P2`.

use nalgebra::{Cholesky, Matrix3, RealField, Vector3};

use crate::math::lit;

pub use protocol::FusionWeights;

/// Why a fusion failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FusionError {
    /// `P1 + P2` is not positive definite.
    SingularCovariance,
    /// A weight or a result is not finite (e.g. `s1 = s2 = 0`).
    NonFinite,
}

/// Eqs. 53-54 in matrix form: the minimum-variance combination of two
/// independent estimates.
pub fn fuse_covariance<T: RealField + Copy>(
    x1: &Vector3<T>,
    p1: &Matrix3<T>,
    x2: &Vector3<T>,
    p2: &Matrix3<T>,
) -> Result<(Vector3<T>, Matrix3<T>), FusionError> {
    let chol = Cholesky::new(p1 + p2).ok_or(FusionError::SingularCovariance)?;
    // K = P1 (P1 + P2)^-1 = ((P1 + P2)^-1 P1)^T.
    let k = chol.solve(p1).transpose();
    let x = x1 + k * (x2 - x1);
    let p = p1 - k * p1;
    let p = (p + p.transpose()) * lit::<T>(0.5);
    if x.iter().chain(p.iter()).all(|v| v.is_finite()) {
        Ok((x, p))
    } else {
        Err(FusionError::NonFinite)
    }
}

/// Eq. 54 with fixed `s1`, `s2` (m): `x = (x1 s2^2 + x2 s1^2) / (s1^2 + s2^2)`.
pub fn fuse_fixed<T: RealField + Copy>(
    x1: &Vector3<T>,
    p1: &Matrix3<T>,
    x2: &Vector3<T>,
    p2: &Matrix3<T>,
    s1: f64,
    s2: f64,
) -> Result<(Vector3<T>, Matrix3<T>), FusionError> {
    let den = s1 * s1 + s2 * s2;
    let w1 = s2 * s2 / den;
    let w2 = s1 * s1 / den;
    if !(w1.is_finite() && w2.is_finite()) {
        return Err(FusionError::NonFinite);
    }
    let (w1, w2) = (lit::<T>(w1), lit::<T>(w2));
    let x = x1 * w1 + x2 * w2;
    let p = p1 * (w1 * w1) + p2 * (w2 * w2);
    if x.iter().chain(p.iter()).all(|v| v.is_finite()) {
        Ok((x, p))
    } else {
        Err(FusionError::NonFinite)
    }
}

/// Fusion by `mode`.
pub fn fuse<T: RealField + Copy>(
    mode: FusionWeights,
    x1: &Vector3<T>,
    p1: &Matrix3<T>,
    x2: &Vector3<T>,
    p2: &Matrix3<T>,
) -> Result<(Vector3<T>, Matrix3<T>), FusionError> {
    match mode {
        FusionWeights::Covariance => fuse_covariance(x1, p1, x2, p2),
        FusionWeights::Fixed { s1_m, s2_m } => fuse_fixed(x1, p1, x2, p2, s1_m, s2_m),
    }
}

impl core::fmt::Display for FusionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::SingularCovariance => f.write_str("fusion: P1 + P2 is not positive definite"),
            Self::NonFinite => f.write_str("fusion: a weight or the result is not finite"),
        }
    }
}
