//! Translational truth: RK4 on position and velocity in the inertial frame.
//!
//! The orbit step is the control step (0.1 s by default): at 1e8 m the
//! orbital rate is 2e-5 rad/s, so n dt = 2e-6 and the RK4 error per step,
//! of order (n dt)^5, is far below rounding; the point-mass period test
//! bounds the accumulated error.

use nalgebra::Vector3;

/// Inertial position and velocity of one spacecraft's true COM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitState {
    /// Position, inertial, m.
    pub r_m: Vector3<f64>,
    /// Velocity, inertial, m/s.
    pub v_m_s: Vector3<f64>,
}

/// One RK4 step; `accel(t, r)` returns the inertial acceleration, m/s^2.
#[inline]
pub fn rk4_step<F>(state: &OrbitState, t_s: f64, dt_s: f64, mut accel: F) -> OrbitState
where
    F: FnMut(f64, &Vector3<f64>) -> Vector3<f64>,
{
    let h = dt_s;
    let (r0, v0) = (state.r_m, state.v_m_s);
    let a1 = accel(t_s, &r0);
    let r2 = r0 + v0 * (0.5 * h);
    let v2 = v0 + a1 * (0.5 * h);
    let a2 = accel(t_s + 0.5 * h, &r2);
    let r3 = r0 + v2 * (0.5 * h);
    let v3 = v0 + a2 * (0.5 * h);
    let a3 = accel(t_s + 0.5 * h, &r3);
    let r4 = r0 + v3 * h;
    let v4 = v0 + a3 * h;
    let a4 = accel(t_s + h, &r4);
    OrbitState {
        r_m: r0 + (v0 + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0),
        v_m_s: v0 + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0),
    }
}

/// Unit normal of an orbit plane with inclination `inc_rad` and right
/// ascension of the ascending node `raan_rad`.
pub fn orbit_normal(inc_rad: f64, raan_rad: f64) -> Vector3<f64> {
    Vector3::new(
        inc_rad.sin() * raan_rad.sin(),
        -inc_rad.sin() * raan_rad.cos(),
        inc_rad.cos(),
    )
}

/// Circular-orbit state at argument of latitude `u_rad` (point-mass speed).
pub fn circular_state(
    gm_m3_s2: f64,
    radius_m: f64,
    inc_rad: f64,
    raan_rad: f64,
    u_rad: f64,
) -> OrbitState {
    let node = Vector3::new(raan_rad.cos(), raan_rad.sin(), 0.0);
    let h = orbit_normal(inc_rad, raan_rad);
    let q = h.cross(&node);
    let (su, cu) = u_rad.sin_cos();
    let speed = (gm_m3_s2 / radius_m).sqrt();
    OrbitState {
        r_m: (node * cu + q * su) * radius_m,
        v_m_s: (-node * su + q * cu) * speed,
    }
}

/// Right ascension of the ascending node of the osculating orbit, rad.
pub fn raan_rad(state: &OrbitState) -> f64 {
    let h = state.r_m.cross(&state.v_m_s);
    h.x.atan2(-h.y)
}
