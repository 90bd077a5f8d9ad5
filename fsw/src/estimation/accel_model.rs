//! Accelerometer model, paper eqs. 31-35 and 49-50.
//!
//! The test mass sits at the nominal COM, so its position from the true COM
//! is `l = -d`. With `l` constant (eq. 32) the accelerometer reads
//! `a = omega_dot x l + omega x (omega x l) + a_gg + a_ng + noise`, i.e.
//! `a = A l + alpha t + beta` (eqs. 33, 35) where
//! `A = [omega_dot x] + [omega x][omega x]`.
//!
//! **Eq. 34 is misprinted in the paper**: the diagonal of `[omega x]^2` is
//! `-(w_y^2 + w_z^2)`, `-(w_x^2 + w_z^2)`, `-(w_x^2 + w_y^2)` (the paper drops
//! the minus signs), and its off-diagonal `(1,2)` entry is
//! `w_x w_y - wdot_z` while `(2,1)` is `w_x w_y + wdot_z` (the paper writes
//! `wdot_z - w_x w_y` for `(1,2)`, which cannot hold together with its
//! `(2,1)`). [`rotation_regressor`] builds `A` from the two cross products,
//! which is eq. 34 as it should read.
//!
//! The drift `alpha t + beta` (gravity gradient, SRP, anything slow) is
//! estimated together with `l`: state `x = [l, alpha, beta]`,
//! `H_k = [A_k, t_k I, I]`.
//!
//! Internal scaling (so that `f32` has the dynamic range it needs):
//! `l` in micrometres, accelerations in units of 1e-10 m/s^2, time in
//! kiloseconds from the first sample, so `alpha` is in 1e-10 m/s^2 per ks.
//! In these units `A` is multiplied by [`REGRESSOR_SCALE`] (1e4).

use nalgebra::{Matrix3, RealField, SMatrix, SVector, Vector3};

use super::consider::ThrusterConsider;
use super::kf::{ConstantKf, KfError, UpdateReport};
use super::scaling::ACC_UNITS_PER_M_S2;
use crate::math::{lit, skew};
use crate::time::{single, Instant};
use protocol::units::UM_PER_M;
use protocol::MAX_THRUSTERS;

/// Seconds per internal time unit (kiloseconds): a filter scaling, not a
/// unit conversion (it keeps `t_k` near 1 so `f32` resolves `alpha t`).
pub const TIME_UNIT_S: f64 = 1e3;
/// `A` [1/s^2] times this maps `l` [um] to acceleration units [1e-10 m/s^2].
pub const REGRESSOR_SCALE: f64 = ACC_UNITS_PER_M_S2 / UM_PER_M;

/// Consecutive gated samples after which the drift states `alpha`, `beta`
/// are re-opened to their prior. One spike accepted among the first
/// samples, while the gate is still wide, puts `beta` tens of sigmas off
/// with a covariance already small; every later sample then fails the gate
/// and the filter never learns again (1 run in 64 on `optimal` with 1% of
/// samples spiked at 50 sigma: 99.96% gated, the estimate left at its
/// prior). Twenty in a row never happens otherwise: at the gate's
/// significance of 1e-2 it is 1e-40, and even with 3% of samples spiked it
/// is 1e-30.
pub const LOCKOUT_SAMPLES: u16 = 20;

/// Why a per-sample inversion (eq. 50) failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum InversionError {
    /// `A` is singular or too ill-conditioned to invert in this precision
    /// (`A = [omega_dot x]` alone is always rank 2).
    SingularRegressor,
    /// The result is not finite.
    NonFinite,
}

/// `A(omega, omega_dot) = [omega_dot x] + [omega x][omega x]`, eq. 34 (as it
/// should read: see the module doc), so that `A l = omega_dot x l +
/// omega x (omega x l)` (eq. 32).
pub fn rotation_regressor<T: RealField + Copy>(
    omega: &Vector3<T>,
    omega_dot: &Vector3<T>,
) -> Matrix3<T> {
    let w = skew(omega);
    skew(omega_dot) + w * w
}

/// Eq. 50: the paper's per-sample inversion `X1 = A^-1 a_rota`, with
/// `a_rota = a - alpha t - beta` (eq. 49). Typed error when `A` is singular
/// to working precision (relative determinant below `1e3 eps`).
pub fn per_sample_inversion<T: RealField + Copy>(
    a_mat: &Matrix3<T>,
    a_rota: &Vector3<T>,
) -> Result<Vector3<T>, InversionError> {
    let norm = a_mat.norm();
    let det = a_mat.determinant();
    let tol = lit::<T>(1e3) * T::default_epsilon() * norm * norm * norm;
    if !det.is_finite() || norm <= T::zero() || det.abs() <= tol {
        return Err(InversionError::SingularRegressor);
    }
    let inv = inverse3(a_mat).ok_or(InversionError::SingularRegressor)?;
    let x = inv * a_rota;
    if x.iter().all(|v| v.is_finite()) {
        Ok(x)
    } else {
        Err(InversionError::NonFinite)
    }
}

/// The inverse of a 3x3 matrix by its cofactors, `None` when the
/// determinant is zero: nalgebra's `try_inverse` for this size, operation
/// for operation (so the same bits), written here because the generic
/// `try_inverse` keeps an LU branch for larger sizes whose slicing can
/// panic, and the flight build must not link a panic.
fn inverse3<T: RealField + Copy>(m: &Matrix3<T>) -> Option<Matrix3<T>> {
    let (m11, m12, m13) = (m.m11, m.m12, m.m13);
    let (m21, m22, m23) = (m.m21, m.m22, m.m23);
    let (m31, m32, m33) = (m.m31, m.m32, m.m33);
    let minor_m12_m23 = m22 * m33 - m32 * m23;
    let minor_m11_m23 = m21 * m33 - m31 * m23;
    let minor_m11_m22 = m21 * m32 - m31 * m22;
    let det = m11 * minor_m12_m23 - m12 * minor_m11_m23 + m13 * minor_m11_m22;
    if det == T::zero() {
        return None;
    }
    Some(Matrix3::new(
        minor_m12_m23 / det,
        (m13 * m32 - m33 * m12) / det,
        (m12 * m23 - m22 * m13) / det,
        -minor_m11_m23 / det,
        (m11 * m33 - m31 * m13) / det,
        (m13 * m21 - m23 * m11) / det,
        minor_m11_m22 / det,
        (m12 * m31 - m32 * m11) / det,
        (m11 * m22 - m21 * m12) / det,
    ))
}

/// Measurement matrix `H_k = [A_k, t_k I, I]` in internal units.
pub fn accel_measurement_matrix<T: RealField + Copy>(
    a_scaled: &Matrix3<T>,
    t_ks: T,
) -> SMatrix<T, 3, 9> {
    let mut h = SMatrix::<T, 3, 9>::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(a_scaled);
    h.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(Matrix3::identity() * t_ks));
    h.fixed_view_mut::<3, 3>(0, 6)
        .copy_from(&Matrix3::identity());
    h
}

/// The accelerometer-model filter over `[l, alpha, beta]` (internal units).
#[derive(Debug, Clone)]
pub struct AccelModel<T: RealField + Copy> {
    kf: ConstantKf<T, 9>,
    /// The first sample's instant, from which `t_k` counts.
    t0: Option<Instant>,
    /// The thrusters' errors the filter carries but does not estimate
    /// (`None`: the catalogue is exact).
    consider: Option<ThrusterConsider<T>>,
    /// Prior variances of `alpha` and `beta` (internal units), for a
    /// re-opening after a lock-out.
    drift_prior: [T; 2],
    /// Times the drift states were re-opened ([`LOCKOUT_SAMPLES`]).
    reopened: u32,
}

/// Initial uncertainties of the accelerometer model (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelPrior {
    /// 1-sigma of each component of `l` (m).
    pub sigma_l_m: f64,
    /// 1-sigma of each component of the drift rate `alpha` (m/s^3).
    pub sigma_alpha_m_s3: f64,
    /// 1-sigma of each component of the bias `beta` (m/s^2).
    pub sigma_beta_m_s2: f64,
}

impl<T: RealField + Copy> AccelModel<T> {
    /// No prior yet: only a place for [`AccelModel::init`] to fill (the
    /// estimator builds its models where they stay).
    pub(crate) fn blank() -> Self {
        Self {
            kf: ConstantKf::blank(),
            t0: None,
            consider: None,
            drift_prior: [T::zero(); 2],
            reopened: 0,
        }
    }

    /// [`AccelModel::new`] in place, the consider state dropped.
    pub(crate) fn init(&mut self, prior: &AccelPrior) -> Result<(), KfError> {
        let sl = prior.sigma_l_m * UM_PER_M;
        let sa = prior.sigma_alpha_m_s3 * ACC_UNITS_PER_M_S2 * TIME_UNIT_S;
        let sb = prior.sigma_beta_m_s2 * ACC_UNITS_PER_M_S2;
        let mut diag = SVector::<T, 9>::zeros();
        for (i, v) in diag.iter_mut().enumerate() {
            let s = match i {
                0..=2 => sl,
                3..=5 => sa,
                _ => sb,
            };
            *v = lit(s * s);
        }
        self.kf
            .init(SVector::zeros(), SMatrix::from_diagonal(&diag))?;
        self.t0 = None;
        self.consider = None;
        self.drift_prior = [lit(sa * sa), lit(sb * sb)];
        self.reopened = 0;
        Ok(())
    }

    /// Time in internal units (ks from the first sample, or from `t`
    /// itself before one), in `T`: in f64 the seconds' difference over
    /// [`TIME_UNIT_S`] as before; in f32 the nanoseconds' (exact) in `f32`
    /// over 1e12, two roundings (1.2e-7 of `t_k`, a fraction of a
    /// millisecond of the drift's clock at 3600 s), and no software double.
    fn t_ks(&self, t: Instant) -> T {
        let t0 = self.t0.unwrap_or(t);
        if single::<T>() {
            nalgebra::convert(t.ns.saturating_sub(t0.ns) as f32 / 1e12_f32)
        } else {
            lit((t.s - t0.s) / TIME_UNIT_S)
        }
    }

    /// Prediction with process noise on `l` (random walk, m^2/s) and on
    /// `beta` ((m/s^2)^2/s) over `dt_s`.
    pub fn predict(&mut self, dt_s: T, q_l_m2_s: T, q_beta_m2_s5: T) -> Result<(), KfError> {
        if q_l_m2_s <= T::zero() && q_beta_m2_s5 <= T::zero() {
            return Ok(());
        }
        let (um, acc) = (lit::<T>(UM_PER_M), lit::<T>(ACC_UNITS_PER_M_S2));
        let ql = q_l_m2_s * dt_s * um * um;
        let qb = q_beta_m2_s5 * dt_s * acc * acc;
        let q = SVector::<T, 9>::from_fn(|i, _| match i {
            0..=2 => ql,
            6..=8 => qb,
            _ => T::zero(),
        });
        self.kf.predict_diagonal(&q)
    }

    /// Carry the thrusters' errors in the covariance from now on
    /// ([`super::consider`]), the consider state built where it stays (by
    /// value it was a 2.3 KB temporary on the configuration's stack);
    /// `false`, and none carried, where [`ThrusterConsider::new`] gives
    /// none.
    pub fn consider_thrusters(
        &mut self,
        dirs: &[[f64; 3]],
        sigma_dir_rad: f64,
        sigma_scale: f64,
        mass_kg: f64,
    ) -> bool {
        self.consider = ThrusterConsider::new(dirs, sigma_dir_rad, sigma_scale, mass_kg);
        self.consider.is_some()
    }

    /// Update with one accelerometer sample `a_m_s2` (the commanded
    /// net-force acceleration already removed), the regressor `a_mat`
    /// [1/s^2], per-axis noise variance `r_m2_s4` [(m/s^2)^2], the gate, and
    /// the thrusts `thrust_n` of the step the sample averages (for the
    /// consider covariance only).
    pub fn update(
        &mut self,
        t: Instant,
        a_m_s2: &Vector3<T>,
        a_mat: &Matrix3<T>,
        r_m2_s4: [T; 3],
        gate: Option<T>,
        thrust_n: &[f64; MAX_THRUSTERS],
    ) -> Result<UpdateReport<T>, KfError> {
        let t0 = self.t0.unwrap_or(t);
        let t_ks = self.t_ks(t);
        let z = a_m_s2 * lit::<T>(ACC_UNITS_PER_M_S2);
        let h = accel_measurement_matrix(&(a_mat * lit::<T>(REGRESSOR_SCALE)), t_ks);
        let u2 = lit::<T>(ACC_UNITS_PER_M_S2 * ACC_UNITS_PER_M_S2);
        let r = SMatrix::<T, 3, 3>::from_diagonal(&Vector3::from(r_m2_s4.map(|v| v * u2)));
        let (rep, gain) = self.kf.update_with_gain(&z, &h, &r, gate)?;
        if let (Some(c), Some(k)) = (self.consider.as_mut(), gain) {
            c.after_update(&k, &h, thrust_n);
        }
        self.t0 = Some(t0);
        if self.kf.gated_in_a_row() >= LOCKOUT_SAMPLES {
            self.reopen_drift();
        }
        Ok(rep)
    }

    /// A lock-out ([`LOCKOUT_SAMPLES`]): forget the drift states, keep `l`.
    fn reopen_drift(&mut self) {
        let [va, vb] = self.drift_prior;
        self.kf.reopen_states(3, &[va, va, va, vb, vb, vb]);
        if let Some(c) = self.consider.as_mut() {
            c.forget_states(3, 6);
        }
        self.reopened = self.reopened.saturating_add(1);
    }

    /// Times the drift states were re-opened after a lock-out.
    pub fn reopened(&self) -> u32 {
        self.reopened
    }

    /// The estimated drift `alpha t + beta` at `t` (m/s^2).
    pub fn drift_m_s2(&self, t: Instant) -> Vector3<T> {
        let x = self.kf.state();
        let alpha = x.fixed_rows::<3>(3).into_owned();
        let beta = x.fixed_rows::<3>(6).into_owned();
        (alpha * self.t_ks(t) + beta) / lit::<T>(ACC_UNITS_PER_M_S2)
    }

    /// `l` (m) and its covariance (m^2): the filter's, plus what the
    /// thrusters' errors leave when they are not taken as exact.
    pub fn l_m(&self) -> (Vector3<T>, Matrix3<T>) {
        let s = lit::<T>(1.0 / UM_PER_M);
        let l = self.kf.state().fixed_rows::<3>(0).into_owned() * s;
        let mut p = self.kf.covariance().fixed_view::<3, 3>(0, 0).into_owned();
        if let Some(c) = &self.consider {
            p += c.l_covariance();
        }
        (l, p * (s * s))
    }

    /// The underlying filter (internal units).
    pub fn filter(&self) -> &ConstantKf<T, 9> {
        &self.kf
    }
}

impl core::fmt::Display for InversionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::SingularRegressor => {
                f.write_str("per-sample inversion: regressor singular or too ill-conditioned")
            }
            Self::NonFinite => f.write_str("per-sample inversion: result not finite"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cofactor inverse is nalgebra's, bit for bit, in both precisions.
    #[test]
    fn inverse3_is_nalgebras_try_inverse() {
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..1000 {
            let m = Matrix3::<f64>::from_fn(|_, _| next());
            let same64 = match (inverse3(&m), m.try_inverse()) {
                (Some(a), Some(b)) => a
                    .iter()
                    .zip(b.iter())
                    .all(|(p, q)| p.to_bits() == q.to_bits()),
                (a, b) => a.is_none() && b.is_none(),
            };
            assert!(same64);
            let m32 = m.map(|v| v as f32);
            let same = match (inverse3(&m32), m32.try_inverse()) {
                (Some(a), Some(b)) => a
                    .iter()
                    .zip(b.iter())
                    .all(|(p, q)| p.to_bits() == q.to_bits()),
                (a, b) => a.is_none() && b.is_none(),
            };
            assert!(same);
        }
        assert!(inverse3(&Matrix3::<f64>::zeros()).is_none());
        assert!(Matrix3::<f64>::zeros().try_inverse().is_none());
    }
}
