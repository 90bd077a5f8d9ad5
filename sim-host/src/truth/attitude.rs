//! Rigid-body attitude truth: Euler's equations (eqs. 17-18), quaternion
//! kinematics (eq. 8), relative attitude and rate (eqs. 10-12, 19).
//!
//! Quaternions here are nalgebra's (scalar `w`), body-to-inertial: `q_bn`
//! rotates body vectors into the inertial frame; omega is in body axes.
//!
//! Integrator: classical RK4 at the control step (0.1 s by default) with the
//! thruster torque held over the step (zero-order hold, so it is exact inside
//! the step) and the disturbance torques evaluated at each RK4 stage. Why
//! 0.1 s suffices: the only state-dependent terms are the gyroscopic term
//! omega x J omega and the attitude-dependent disturbances; both vary at the
//! body rate |omega| (about 1e-5 rad/s in the science mode, 1e-3 rad/s in the
//! tests), so |omega| dt <= 1e-4 and the RK4 local error, of order
//! (|omega| dt)^5, is below 1e-20 relative per step. The torque-free
//! conservation test bounds the accumulated error at 1e-12 over 10,000 s.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// Inertia of one rigid body and its inverse (precomputed once).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// Full inertia matrix about the true COM, body axes, kg m^2.
    pub inertia_kg_m2: Matrix3<f64>,
    /// Its inverse.
    pub inertia_inv: Matrix3<f64>,
}

impl RigidBody {
    /// `None` when `inertia_kg_m2` is not symmetric positive definite.
    pub fn new(inertia_kg_m2: Matrix3<f64>) -> Option<Self> {
        let asym = (inertia_kg_m2 - inertia_kg_m2.transpose()).abs().max();
        if !inertia_kg_m2.iter().all(|x| x.is_finite()) || asym > 1e-12 * inertia_kg_m2.abs().max()
        {
            return None;
        }
        nalgebra::Cholesky::new(inertia_kg_m2)?;
        let inertia_inv = inertia_kg_m2.try_inverse()?;
        Some(Self {
            inertia_kg_m2,
            inertia_inv,
        })
    }
}

/// Attitude state of one spacecraft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeState {
    /// Body-to-inertial attitude.
    pub q_bn: UnitQuaternion<f64>,
    /// Body rate relative to inertial, body axes, rad/s.
    pub omega_rad_s: Vector3<f64>,
}

/// Euler's rotational equations, eqs. 17-18:
/// `omega_dot = J^-1 (tau - omega x J omega)`.
#[inline]
pub fn euler_omega_dot(
    body: &RigidBody,
    omega_rad_s: &Vector3<f64>,
    torque_nm: &Vector3<f64>,
) -> Vector3<f64> {
    body.inertia_inv * (torque_nm - omega_rad_s.cross(&(body.inertia_kg_m2 * omega_rad_s)))
}

/// Quaternion kinematics, eq. 8: `q_dot = 1/2 q (x) [omega; 0]` (body rate,
/// body-to-inertial quaternion).
#[inline]
pub fn quaternion_rate(q: &Quaternion<f64>, omega_rad_s: &Vector3<f64>) -> Quaternion<f64> {
    let w = Quaternion::from_parts(0.0, *omega_rad_s);
    (q * w) * 0.5
}

/// One RK4 step of length `dt_s` from time `t_s`. `torque_nm(t, q_bn, omega)`
/// is the total torque about the true COM in body axes; it is called at the
/// four RK4 stages with the stage attitude (normalised) and rate.
pub fn rk4_step<F>(
    body: &RigidBody,
    state: &AttitudeState,
    t_s: f64,
    dt_s: f64,
    mut torque_nm: F,
) -> AttitudeState
where
    F: FnMut(f64, &UnitQuaternion<f64>, &Vector3<f64>) -> Vector3<f64>,
{
    let q0 = *state.q_bn.quaternion();
    let w0 = state.omega_rad_s;
    let mut deriv = |t: f64, q: &Quaternion<f64>, w: &Vector3<f64>| {
        let qu = UnitQuaternion::new_normalize(*q);
        let tau = torque_nm(t, &qu, w);
        (quaternion_rate(q, w), euler_omega_dot(body, w, &tau))
    };
    let h = dt_s;
    let (kq1, kw1) = deriv(t_s, &q0, &w0);
    let (kq2, kw2) = deriv(
        t_s + 0.5 * h,
        &(q0 + kq1 * (0.5 * h)),
        &(w0 + kw1 * (0.5 * h)),
    );
    let (kq3, kw3) = deriv(
        t_s + 0.5 * h,
        &(q0 + kq2 * (0.5 * h)),
        &(w0 + kw2 * (0.5 * h)),
    );
    let (kq4, kw4) = deriv(t_s + h, &(q0 + kq3 * h), &(w0 + kw3 * h));
    let q1 = q0 + (kq1 + kq2 * 2.0 + kq3 * 2.0 + kq4) * (h / 6.0);
    let w1 = w0 + (kw1 + kw2 * 2.0 + kw3 * 2.0 + kw4) * (h / 6.0);
    AttitudeState {
        q_bn: UnitQuaternion::new_normalize(q1),
        omega_rad_s: w1,
    }
}

/// Rotational kinetic energy `1/2 omega^T J omega`, J.
pub fn kinetic_energy_j(body: &RigidBody, state: &AttitudeState) -> f64 {
    0.5 * state
        .omega_rad_s
        .dot(&(body.inertia_kg_m2 * state.omega_rad_s))
}

/// Angular momentum in inertial axes `C_bn J omega`, N m s.
pub fn angular_momentum_inertial(body: &RigidBody, state: &AttitudeState) -> Vector3<f64> {
    state.q_bn * (body.inertia_kg_m2 * state.omega_rad_s)
}

/// Relative attitude, eq. 10, `q_ij = q_i (x) q_j^-1` in the paper's
/// convention (quaternions from inertial to body). With the body-to-inertial
/// quaternions used here that is `conj(q_bn_i) (x) q_bn_j`: the rotation that
/// takes j-body vectors into i-body axes (its matrix is C_ji of eq. 20).
pub fn relative_attitude(
    q_bn_i: &UnitQuaternion<f64>,
    q_bn_j: &UnitQuaternion<f64>,
) -> UnitQuaternion<f64> {
    q_bn_i.inverse() * q_bn_j
}

/// Relative angular velocity, eq. 19: `omega_ij = omega_i - C_ji omega_j`
/// (i-body axes).
pub fn relative_angular_velocity(
    q_bn_i: &UnitQuaternion<f64>,
    q_bn_j: &UnitQuaternion<f64>,
    omega_i_rad_s: &Vector3<f64>,
    omega_j_rad_s: &Vector3<f64>,
) -> Vector3<f64> {
    omega_i_rad_s - relative_attitude(q_bn_i, q_bn_j) * omega_j_rad_s
}

/// Rotation angle of `q` relative to `q_ref`, rad, in [0, pi], computed as
/// `2 atan2(|v|, |w|)` so that nrad angles keep full precision.
pub fn rotation_angle_rad(q_ref: &UnitQuaternion<f64>, q: &UnitQuaternion<f64>) -> f64 {
    let dq = q_ref.inverse() * q;
    2.0 * dq.imag().norm().atan2(dq.w.abs())
}
