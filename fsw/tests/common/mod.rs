//! The small rigid-body plant the maneuver's closed-loop tests fly: three
//! axes at small angles from the line-of-sight frame, exact zero-order-hold
//! integration of J omega_dot = tau - omega x J omega, the thrusters' torque
//! about the true COM (eq. 23) with noise on every firing one, and a
//! constant gravity-gradient torque about Z. Independent of the flight
//! software's models; sim-host holds the full truth.

use fsw::ManeuverConfig;
use nalgebra::{UnitQuaternion, Vector3};

/// Principal moments of inertia, kg m^2.
pub const J: [f64; 3] = [1020.0, 1823.0, 1018.0];
/// True COM offset from the nominal one, body axes, m.
pub const D_M: [f64; 3] = [200e-6, 200e-6, 200e-6];
/// Gravity-gradient torque, body axes, N m.
pub const GG_TORQUE_NM: [f64; 3] = [0.0, 0.0, 4e-7];

/// One control step of the plant: `th` (small-angle attitude from the LOS
/// frame, rad) and `w` (rate relative to it, rad/s) advanced by `cfg.dt_s`
/// under the thrusts commanded, each firing thruster with `thrust_noise_n`
/// of noise drawn from `noise` (unit normal).
pub fn plant_step(
    cfg: &ManeuverConfig,
    thrust_n: &[f64],
    thrust_noise_n: f64,
    noise: &mut impl FnMut() -> f64,
    th: &mut Vector3<f64>,
    w: &mut Vector3<f64>,
) {
    let jm = Vector3::from(J);
    let d = Vector3::from(D_M);
    let mut tau = Vector3::from(GG_TORQUE_NM);
    for (spec, f) in cfg.thrusters.iter().zip(thrust_n.iter()) {
        if *f > 0.0 {
            let fk = *f + thrust_noise_n * noise();
            let fv = Vector3::from(spec.dir) * fk;
            tau += (Vector3::from(spec.r_m) - d).cross(&fv);
        }
    }
    let w_in = *w + Vector3::new(0.0, 0.0, cfg.orbit_rate_rad_s);
    let jw = w_in.component_mul(&jm);
    let acc = (tau - w_in.cross(&jw)).component_div(&jm);
    *th += *w * cfg.dt_s + acc * (0.5 * cfg.dt_s * cfg.dt_s);
    *w += acc * cfg.dt_s;
}

/// The star tracker and the gyro at time `t_s` for the plant's state, with
/// their noise (5 urad and 10 nrad/s per axis, drawn in that order from
/// `noise`): body-to-inertial quaternion (scalar last) with the LOS frame
/// turning at the orbit rate about Z, and the inertial body rate, rad/s.
pub fn attitude_sensors(
    cfg: &ManeuverConfig,
    t_s: f64,
    th: &Vector3<f64>,
    w: &Vector3<f64>,
    noise: &mut impl FnMut() -> f64,
) -> ([f64; 4], [f64; 3]) {
    let w_orb = cfg.orbit_rate_rad_s;
    let st_err = Vector3::new(noise(), noise(), noise()) * 5e-6;
    let q_los = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), w_orb * t_s);
    let q_bn = q_los * UnitQuaternion::from_scaled_axis(th + st_err);
    let gyro = w + Vector3::new(0.0, 0.0, w_orb) + Vector3::new(noise(), noise(), noise()) * 1e-8;
    let qv = q_bn.quaternion();
    ([qv.i, qv.j, qv.k, qv.w], [gyro.x, gyro.y, gyro.z])
}
