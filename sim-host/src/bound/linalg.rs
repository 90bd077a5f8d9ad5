//! The bound's own linear algebra (host side; the flight software has its
//! own in `fsw::math` and `fsw::estimation::kf`).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// `[v x]`, so that `skew(a) b = a x b` (host side; the flight software has
/// its own in `fsw::math`).
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The Joseph covariance of one scalar update with gain `k` and `P h`
/// already at hand, re-symmetrised, for any state size (the
/// accelerometer channel's 9 states, the attitude-response channel's 11;
/// `super::joseph_update` says how the products are associated).
pub(super) fn joseph_covariance_n<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    h: &SVector<f64, N>,
    ph: &SVector<f64, N>,
    k: &SVector<f64, N>,
    r: f64,
) {
    let x = *p - k * ph.transpose();
    let xh = x * h;
    let updated = x - xh * k.transpose() + k * k.transpose() * r;
    *p = (updated + updated.transpose()) * 0.5;
}
