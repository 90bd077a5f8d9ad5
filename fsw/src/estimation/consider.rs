//! What the accelerometer model cannot separate from the thrusters' own
//! errors: a consider covariance (docs/design.md, "Thruster knowledge").
//!
//! The model removes the commanded net force, `a - F_cmd / m`. A thruster
//! that pushes a little off its catalogued direction, or a little harder or
//! softer than commanded, leaves `f_j eps_j / m` in that difference, where
//! `eps_j = delta_dir_j + s_j dir_j` is its (constant, unknown) error: two
//! perpendicular direction components of 1-sigma `sigma_dir` and a scale
//! component along `dir_j` of 1-sigma `sigma_scale`. The thrusters of a
//! couple follow the excitation, so this error follows `omega_dot` and the
//! filter reads it as `omega_dot x l`: a bias, not noise, and no innovation
//! shows it (measured in the truth: 0.6 m of `l` per rad of misalignment,
//! 0.3 m per unit of scale error on the designed maneuver).
//!
//! The filter does not estimate the 3 n errors (they are not separable from
//! `l` by this maneuver); it carries their effect. With the measurement
//! `z = H x + D eps + v`, `D = [f_1 I, ..., f_n I] / m`, the estimate error
//! of the filter that ignores `eps` is `e = S eps + (noise)`, with the
//! sensitivity recursion (Schmidt's consider filter, no update of `eps`)
//! `S+ = (I - K H) S- + K D = S- - K (H S- - D)` at every accepted update
//! and `S` unchanged by the prediction (`F = I`). The covariance of `l`
//! the estimator reports is then `P_ll + sum_j S_lj C_j S_lj^T`, with
//! `C_j = sigma_dir^2 (I - dir_j dir_j^T) + sigma_scale^2 dir_j dir_j^T`.
//!
//! Left out, on purpose and measured small: the torque of the same errors
//! in the commanded-torque regressor (a relative error of order
//! `sigma_dir` in `omega_dot`, i.e. `sigma_dir` of `l` itself, 0.2 um at
//! 1e-3 rad and 200 um).

use nalgebra::{Matrix3, RealField, SMatrix, Vector3};

use super::scaling::ACC_UNITS_PER_M_S2;
use crate::math::lit;
use protocol::MAX_THRUSTERS;

/// Columns of the sensitivity: three error components per thruster.
pub const COLUMNS: usize = 3 * MAX_THRUSTERS;

/// `C_j = sigma_dir^2 (I - u u^T) + sigma_scale^2 u u^T` for a thruster
/// pushing along `dir` (normalised here): the covariance of its error
/// `eps_j`, two direction components and one of scale. `None` for a
/// direction that is zero or not finite.
pub fn thruster_error_covariance(
    dir: &[f64; 3],
    sigma_dir_rad: f64,
    sigma_scale: f64,
) -> Option<Matrix3<f64>> {
    let u = Vector3::from(*dir);
    let n2 = u.norm_squared();
    if n2 <= 0.0 || !n2.is_finite() {
        return None;
    }
    let uu = u * u.transpose() / n2;
    Some(
        (Matrix3::identity() - uu) * (sigma_dir_rad * sigma_dir_rad)
            + uu * (sigma_scale * sigma_scale),
    )
}

/// The sensitivity of the accelerometer model's state to the thrusters'
/// errors, and the errors' covariance.
#[derive(Debug, Clone)]
pub struct ThrusterConsider<T: RealField + Copy> {
    /// `d x_hat / d eps`, internal state units per unit error.
    s: SMatrix<T, 9, COLUMNS>,
    /// `C_j`, dimensionless.
    cov: [Matrix3<T>; MAX_THRUSTERS],
    /// Thrusters in the layout.
    n: usize,
    /// Internal acceleration units per newton of this spacecraft.
    acc_units_per_n: T,
}

impl<T: RealField + Copy> ThrusterConsider<T> {
    /// `None` when the catalogue is taken as exact (both sigmas zero): then
    /// nothing is computed and the estimator is what it was without it.
    /// Directions beyond [`MAX_THRUSTERS`] or a non-positive mass give
    /// `None` too (the configuration check refuses both before this).
    pub fn new(
        dirs: &[[f64; 3]],
        sigma_dir_rad: f64,
        sigma_scale: f64,
        mass_kg: f64,
    ) -> Option<Self> {
        let known = |s: f64| s.is_finite() && s >= 0.0;
        if !(known(sigma_dir_rad) && known(sigma_scale))
            || (sigma_dir_rad == 0.0 && sigma_scale == 0.0)
            || dirs.len() > MAX_THRUSTERS
            || !(mass_kg.is_finite() && mass_kg > 0.0)
        {
            return None;
        }
        let mut cov = [Matrix3::zeros(); MAX_THRUSTERS];
        for (c, d) in cov.iter_mut().zip(dirs) {
            *c = thruster_error_covariance(d, sigma_dir_rad, sigma_scale)?.map(lit);
        }
        Some(Self {
            s: SMatrix::zeros(),
            cov,
            n: dirs.len(),
            acc_units_per_n: lit(ACC_UNITS_PER_M_S2 / mass_kg),
        })
    }

    /// After an accepted update with gain `k` and measurement matrix `h`
    /// (internal units), the thrusts `thrust_n` of the step the sample
    /// averages: `S <- S - K (H S - D)`.
    // Thruster by thruster, so that no 9 x 48 temporary sits in the frame
    // of the estimator's step (the firmware's stack is its RAM; measured:
    // 8.6 KB of f64 stack). `j < n <= MAX_THRUSTERS` (checked in `new`), so
    // every view lies inside `S`.
    #[inline(never)]
    pub fn after_update(
        &mut self,
        k: &SMatrix<T, 9, 3>,
        h: &SMatrix<T, 3, 9>,
        thrust_n: &[f64; MAX_THRUSTERS],
    ) {
        for (j, f) in thrust_n.iter().take(self.n).enumerate() {
            let mut s_j = self.s.fixed_view_mut::<9, 3>(0, 3 * j);
            let mut hs_minus_d: Matrix3<T> = h * &s_j;
            if *f != 0.0 {
                let v = lit::<T>(*f) * self.acc_units_per_n;
                for i in 0..3 {
                    if let Some(x) = hs_minus_d.get_mut((i, i)) {
                        *x -= v;
                    }
                }
            }
            s_j -= k * hs_minus_d;
        }
    }

    /// `sum_j S_lj C_j S_lj^T`: the covariance of `l` the thruster errors
    /// leave, internal units (um^2).
    pub fn l_covariance(&self) -> Matrix3<T> {
        let mut out = Matrix3::zeros();
        for (j, c) in self.cov.iter().take(self.n).enumerate() {
            let s_lj = self.s.fixed_view::<3, 3>(0, 3 * j);
            out += s_lj * c * s_lj.transpose();
        }
        out
    }

    /// The states `first..first + count` were re-opened to their prior
    /// (see [`super::accel_model`], lock-out): they no longer depend on
    /// what the thrusters did before.
    pub fn forget_states(&mut self, first: usize, count: usize) {
        for i in first..first + count {
            if i < self.s.nrows() {
                self.s.row_mut(i).fill(T::zero());
            }
        }
    }
}
