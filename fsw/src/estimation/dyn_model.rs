//! Dynamics model, paper eqs. 22-30 and 51-52, derived from first
//! principles for one spacecraft.
//!
//! Euler's equation about the true COM: `J omega_dot = tau - omega x J omega`
//! (eq. 22 with the secondary's terms dropped: the relative terms of eqs.
//! 22-30 do not involve `d`). The thrusters' torque about the true COM is
//! `tau = sum_k (r_k - d) x F_k = tau_nom - d x F_net` (eq. 23 in the
//! physical lever-arm order; the paper's `F x (r - d)` has the opposite
//! sign), so the torque residual
//! `y = J omega_dot_meas + omega x J omega - tau_cmd = F_net x d = [F_net x] d`
//! is linear in `d` with `H = skew(F_net)`.
//!
//! Where the paper goes wrong as printed: eq. 28's matrix is not the product
//! `C_ji omega_dot_bj` it claims (and that term does not involve `d` anyway);
//! eq. 52 "inverts" the vector `J^-1 F`, which has no inverse: `F x d` loses
//! the component of `d` along `F`, `[F x]` is rank 2, and a single sample
//! can give only the minimum-norm solution [`min_norm_offset`]. Over samples
//! the information accumulates in a Kalman filter with `H_k = [F_k x]`.
//!
//! **The dynamics model carries information about `d` only when the
//! thrusters' net force is not zero.** With pure couples (the excitation of
//! the paper) `F_net = 0`, `y` does not depend on `d`, and the update is
//! skipped and flagged. Even with a net force the information is tiny: the
//! angular-acceleration noise (1e-6 rad/s^2) times J (about 1e3 kg m^2) is
//! 1e-3 N m per sample against `F x d` of 2e-4 m x 1e-4 N = 2e-8 N m.
//!
//! Internal units: `d` in micrometres, torques in uN m, forces in N (so that
//! `y [uN m] = F [N] x d [um]`).

use nalgebra::{Matrix3, RealField, SMatrix, SVector, Vector3};

use super::kf::{ConstantKf, KfError, UpdateReport};
use crate::math::{lit, skew};
use protocol::units::{UM_PER_M, UN_PER_N};

/// Euler's equation solved for the angular acceleration (eq. 22 for one
/// spacecraft): `omega_dot = J^-1 (tau - omega x J omega)`.
pub fn euler_angular_acceleration<T: RealField + Copy>(
    j: &Matrix3<T>,
    j_inv: &Matrix3<T>,
    omega: &Vector3<T>,
    tau: &Vector3<T>,
) -> Vector3<T> {
    j_inv * (tau - omega.cross(&(j * omega)))
}

/// The torque residual of eq. 51 (as it should read):
/// `y = J omega_dot + omega x J omega - tau_cmd`, which equals `F_net x d`
/// plus noise (eq. 23).
pub fn torque_residual<T: RealField + Copy>(
    j: &Matrix3<T>,
    omega: &Vector3<T>,
    omega_dot: &Vector3<T>,
    tau_cmd: &Vector3<T>,
) -> Vector3<T> {
    j * omega_dot + omega.cross(&(j * omega)) - tau_cmd
}

/// `H = [F_net x]`, so that `H d = F_net x d` (eqs. 23, 51).
pub fn dynamics_measurement_matrix<T: RealField + Copy>(f_net: &Vector3<T>) -> Matrix3<T> {
    skew(f_net)
}

/// The per-sample solution the paper's eq. 52 stands for: the minimum-norm
/// `d` with `F x d = y`, i.e. `d = y x F / |F|^2` (the pseudo-inverse of
/// `[F x]`); `None` when `F` is zero. The component of `d` along `F` is
/// unobservable from one sample.
pub fn min_norm_offset<T: RealField + Copy>(
    f_net: &Vector3<T>,
    y: &Vector3<T>,
) -> Option<Vector3<T>> {
    let f2 = f_net.norm_squared();
    if !f2.is_finite() || f2 <= T::zero() {
        return None;
    }
    let d = y.cross(f_net) / f2;
    d.iter().all(|v| v.is_finite()).then_some(d)
}

/// The dynamics-model filter over `d` (internal units: um).
#[derive(Debug, Clone)]
pub struct DynModel<T: RealField + Copy> {
    kf: ConstantKf<T, 3>,
}

impl<T: RealField + Copy> DynModel<T> {
    /// A filter at `d = 0` with 1-sigma `sigma_d_m` per axis.
    pub fn new(sigma_d_m: f64) -> Result<Self, KfError> {
        let s = sigma_d_m * UM_PER_M;
        Ok(Self {
            kf: ConstantKf::new(SVector::zeros(), SMatrix::identity() * lit::<T>(s * s))?,
        })
    }

    /// Prediction with a random walk on `d` (m^2/s) over `dt_s`.
    pub fn predict(&mut self, dt_s: T, q_d_m2_s: T) -> Result<(), KfError> {
        if q_d_m2_s <= T::zero() {
            return Ok(());
        }
        let um = lit::<T>(UM_PER_M);
        let q = q_d_m2_s * dt_s * um * um;
        self.kf.predict(&(SMatrix::identity() * q))
    }

    /// Update with a torque residual `y_nm` [N m], the net force `f_net_n`
    /// [N] and the residual's covariance `r_nm2` [(N m)^2].
    pub fn update(
        &mut self,
        y_nm: &Vector3<T>,
        f_net_n: &Vector3<T>,
        r_nm2: &Matrix3<T>,
        gate: Option<T>,
    ) -> Result<UpdateReport<T>, KfError> {
        let s = lit::<T>(UN_PER_N);
        let h = dynamics_measurement_matrix(f_net_n) * lit::<T>(UN_PER_N / UM_PER_M);
        self.kf.update(&(y_nm * s), &h, &(r_nm2 * (s * s)), gate)
    }

    /// `d` (m) and its covariance (m^2).
    pub fn d_m(&self) -> (Vector3<T>, Matrix3<T>) {
        let s = lit::<T>(1.0 / UM_PER_M);
        (self.kf.state() * s, self.kf.covariance() * (s * s))
    }

    /// The underlying filter (internal units).
    pub fn filter(&self) -> &ConstantKf<T, 3> {
        &self.kf
    }
}

/// A filter with `H = I` over a per-sample result `d` (um inside), the
/// paper's "Kalman preprocessing" of each model's results (section 3).
#[derive(Debug, Clone)]
pub struct DirectFilter<T: RealField + Copy> {
    kf: ConstantKf<T, 3>,
    r_um2: f64,
}

impl<T: RealField + Copy> DirectFilter<T> {
    /// Prior 1-sigma `sigma_d_m`, per-result 1-sigma `sigma_result_m`.
    pub fn new(sigma_d_m: f64, sigma_result_m: f64) -> Result<Self, KfError> {
        let s = sigma_d_m * UM_PER_M;
        let r = sigma_result_m * UM_PER_M;
        Ok(Self {
            kf: ConstantKf::new(SVector::zeros(), SMatrix::identity() * lit::<T>(s * s))?,
            r_um2: r * r,
        })
    }

    /// Update with one per-sample result `d_m` (m).
    pub fn update(&mut self, d_m: &Vector3<T>) -> Result<UpdateReport<T>, KfError> {
        let z = d_m * lit::<T>(UM_PER_M);
        let r = Matrix3::identity() * lit::<T>(self.r_um2);
        self.kf.update(&z, &Matrix3::identity(), &r, None)
    }

    /// `d` (m) and its covariance (m^2).
    pub fn d_m(&self) -> (Vector3<T>, Matrix3<T>) {
        let s = lit::<T>(1.0 / UM_PER_M);
        (self.kf.state() * s, self.kf.covariance() * (s * s))
    }

    /// The underlying filter (internal units).
    pub fn filter(&self) -> &ConstantKf<T, 3> {
        &self.kf
    }
}
