//! What the maneuver takes and gives at its f64 boundary: its
//! configuration, one step's input and output, the command planned for
//! the step after, and why it refuses any of them. A leaf: the jobs of
//! the maneuver and [`super::Maneuver`] import these, and they import
//! nothing of the maneuver's but its parts below the jobs.

use heapless::Vec;

use super::allocation::{AllocationError, ThrusterSpec, MAX_THRUSTERS};
use super::excitation::ExcitationPlan;
use super::fdir;
use crate::math::to_f64;
use crate::time::Instant;
use nalgebra::RealField;

/// Configuration of the maneuver (SI units, f64 at this boundary).
#[derive(Debug, Clone, PartialEq)]
pub struct ManeuverConfig {
    /// Control step, s.
    pub dt_s: f64,
    /// Inertia about the nominal COM, body, kg m^2.
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Thruster layout.
    pub thrusters: Vec<ThrusterSpec, MAX_THRUSTERS>,
    /// Excitation plan (torque channels about X, Y, Z; force channels).
    pub plan: ExcitationPlan,
    /// Pointing cone half-angle, rad.
    pub theta_max_rad: f64,
    /// Constellation-plane normal, inertial (unit).
    pub plane_normal_inertial: [f64; 3],
    /// Orbital rate about the plane normal (LOS rotation rate), rad/s.
    pub orbit_rate_rad_s: f64,
    /// Controller natural frequency per axis (roll, pitch, yaw), rad/s.
    pub natural_freq_rad_s: [f64; 3],
    /// Controller damping ratio.
    pub damping: f64,
    /// Tilt-sensor white noise per sample, rad (observer design).
    pub tilt_noise_rad: f64,
    /// Star-tracker roll noise per sample, rad (observer design).
    pub star_noise_rad: f64,
    /// Gyro white noise per sample, rad/s (the rate measurement of an
    /// axis whose angle sensor is out).
    pub gyro_noise_rad_s: f64,
    /// Thrust-noise torque per sample, N m (observer design).
    pub torque_noise_nm: f64,
    /// Disturbance-acceleration random walk per sample, rad/s^2 (sets the
    /// speed of the integral action).
    pub bias_walk_rad_s2: f64,
    /// Initial estimate of the constant disturbance torque (for example the
    /// modelled gravity-gradient torque), body, N m; the integral action
    /// starts from it instead of from zero (it converges in about 30 s
    /// either way, but an unmodelled 4e-7 N m holds yaw about 4 nrad off
    /// meanwhile).
    pub initial_disturbance_nm: [f64; 3],
    /// MPC on (off: the excitation is applied at full scale, unguarded).
    pub mpc_enabled: bool,
    /// MPC horizon, s (at most 64 steps).
    pub mpc_horizon_s: f64,
    /// MPC stop tail (prediction after the horizon with the reference
    /// dropped), s (at most 160 steps).
    pub mpc_tail_s: f64,
    /// Noise margin kept inside the cone, rad.
    pub mpc_margin_rad: f64,
    /// The guard's tube (`tube.rs`, docs/guard.md): each predicted step
    /// kept within `theta_max_rad - max(b_j, mpc_margin_rad)`, `b_j` the
    /// bound computed at configuration. Off: every step within
    /// `theta_max_rad - mpc_margin_rad`, and no tube is computed.
    pub guard_tube: bool,
    /// Bandwidth of the capture reference used when excitation stops
    /// (critically damped, fed forward), rad/s.
    pub mpc_capture_rad_s: f64,
    /// Hold pointing only (the secondary): no excitation.
    pub hold_only: bool,
    /// The thruster fault monitor's configuration ([`fdir`]).
    pub monitor: fdir::MonitorConfig,
    /// A second telescope: its line of sight in the body X-Y plane at this
    /// angle from +X about +Z, rad (`|sin a| >= 0.1`); `None` for one. With
    /// it roll tilts a beam, so roll is measured by the two tilts instead of
    /// the star tracker (its observer designed for their noise, its
    /// bandwidth `natural_freq_rad_s[0]`, which the configuration frame sets
    /// to the control bandwidth then) and guarded by the MPC like pitch and
    /// yaw.
    pub beam2_azimuth_rad: Option<f64>,
}

/// One control step's input (sensor frame), f64 at the boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManeuverInput {
    /// Sample time since scenario start, s.
    pub t_s: f64,
    /// The same time in whole nanoseconds (the sensor frame's own count):
    /// what the f32 build does its time arithmetic in.
    pub t_ns: i64,
    /// Gyro, body, rad/s: too noisy for a nrad loop, it measures an
    /// axis' rate only while the axis' angle sensor is out.
    pub gyro_rad_s: [f64; 3],
    /// The gyro sample is valid.
    pub gyro_valid: bool,
    /// Beam tilt about body Y and Z, rad.
    pub tilt_rad: [f64; 2],
    /// Star tracker, scalar last, body to inertial.
    pub star_q_bn: [f64; 4],
    /// The tilt sample is valid (false: pitch and yaw propagate on the
    /// gyro, and the excitation pauses until
    /// [`RESUME_SETTLE_S`](super::RESUME_SETTLE_S) after it is back).
    pub valid: bool,
    /// The star-tracker sample is valid (false: roll propagates on the
    /// gyro, with one telescope; with two it is not the roll sensor).
    pub star_valid: bool,
    /// The second telescope's tilt about its own y and z axes, rad (zero
    /// with one telescope).
    pub tilt2_rad: [f64; 2],
    /// The second telescope's tilt sample is valid (with two telescopes,
    /// false: roll propagates on the gyro, and the excitation pauses as
    /// for the first; ignored with one).
    pub tilt2_valid: bool,
    /// Accelerometer, body, m/s^2 (mean over the step that just ended):
    /// the thruster fault monitor's input.
    pub accel_m_s2: [f64; 3],
    /// The accelerometer sample is valid.
    pub accel_valid: bool,
    /// What the thrusters flew over the step this sample closes and the
    /// ones before it, newest first.
    pub flown: [protocol::Flown; protocol::FLOWN_HISTORY],
}

impl ManeuverInput {
    /// The sample time as an [`Instant`].
    pub fn at(&self) -> Instant {
        Instant {
            s: self.t_s,
            ns: self.t_ns,
        }
    }
}

/// One control step's output (command frame), f64 at the boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManeuverOutput {
    /// Per-thruster force, N (first `n_thrusters` used).
    pub thrust_n: [f64; MAX_THRUSTERS],
    /// Number of thrusters in the layout.
    pub n_thrusters: u8,
    /// Torque the thrusters produce about the nominal COM, body, N m
    /// (excitation plus control: what the estimator should use).
    pub torque_cmd_nm: [f64; 3],
    /// Net force the thrusters produce, body, N.
    pub force_cmd_n: [f64; 3],
    /// Thrusters commanded above zero.
    pub n_firing: u8,
    /// Scale applied to the pitch/yaw excitation, in [0, 1] (with a second
    /// telescope, the smallest of roll, pitch and yaw).
    pub excitation_scale: f64,
    /// The scale of each axis' excitation (roll, pitch, yaw); roll's is 1
    /// with one telescope unless holding or paused (it is not guarded).
    pub axis_scale: [f64; 3],
    /// Predicted distance to the cone edge over the MPC horizon and its stop
    /// tail, rad (NaN when no guard ran: the MPC is off, or the maneuver
    /// only holds).
    pub predicted_margin_rad: f64,
    /// The allocation had to scale the wanted wrench down.
    pub saturated: bool,
    /// No admissible excitation, a sensor dropout or a thruster fault:
    /// pitch/yaw excitation stopped this step.
    pub excitation_stopped: bool,
    /// The thruster fault this step detected (once).
    pub new_fault: Option<fdir::Detection>,
    /// A thruster fault was detected at this step or before: the
    /// excitation is off for good.
    pub fault_hold: bool,
    /// The command for the step after, should its own not come.
    pub next: Option<NextCommand>,
    /// The thrusts of the brake and the hold ([`protocol::Flown::Brake`],
    /// [`protocol::Flown::Hold`]) as the wire carries them, each the
    /// largest single-precision value not above the thrust
    /// ([`thrusts_single`]), N.
    pub fallback_thrust_n: Option<[[f32; MAX_THRUSTERS]; 2]>,
}

/// Maneuver failures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ManeuverError {
    /// A configuration value is out of range or non-finite.
    BadConfig,
    /// The inertia matrix is not invertible.
    SingularInertia,
    /// The observer gain design did not converge.
    ObserverDesign,
    /// An input value is non-finite or the quaternion is zero.
    BadInput,
    /// Thruster allocation failed.
    Allocation(AllocationError),
}

impl core::fmt::Display for ManeuverError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadConfig => f.write_str("maneuver configuration out of range or not finite"),
            Self::SingularInertia => f.write_str("inertia not invertible"),
            Self::ObserverDesign => f.write_str("observer gain design did not converge"),
            Self::BadInput => f.write_str("maneuver input not finite or zero quaternion"),
            Self::Allocation(e) => write!(f, "{e}"),
        }
    }
}

impl From<AllocationError> for ManeuverError {
    fn from(e: AllocationError) -> Self {
        ManeuverError::Allocation(e)
    }
}

/// The command planned for the step after, should its own be lost
/// ([`protocol::Flown::Next`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NextCommand {
    /// Per-thruster force, N.
    pub thrust_n: [f64; MAX_THRUSTERS],
    /// Torque about the nominal COM, body, N m.
    pub torque_cmd_nm: [f64; 3],
    /// Net force, body, N.
    pub force_cmd_n: [f64; 3],
    /// Thrusters firing.
    pub n_firing: u8,
}

/// Per-thruster forces at the f64 boundary.
pub(super) fn thrusts_f64<T: RealField + Copy>(
    forces_n: &[T; MAX_THRUSTERS],
) -> [f64; MAX_THRUSTERS] {
    let mut thrust_n = [0.0; MAX_THRUSTERS];
    for (o, f) in thrust_n.iter_mut().zip(forces_n.iter()) {
        *o = to_f64(*f);
    }
    thrust_n
}

/// Per-thruster forces as the wire's single precision carries them, each
/// the largest `f32` not above its force ([`single_not_above`]), so that
/// a thrust at its maximum stays within it. The f32 build's forces are
/// those values already: taken as they are, not through a double (about
/// a hundred soft-double instructions a thrust on a single-precision
/// FPU, 24 thrusts a step).
pub(super) fn thrusts_single<T: RealField + Copy>(
    forces_n: &[T; MAX_THRUSTERS],
) -> [f32; MAX_THRUSTERS] {
    let mut thrust_n = [0.0; MAX_THRUSTERS];
    for (o, f) in thrust_n.iter_mut().zip(forces_n.iter()) {
        let any: &dyn core::any::Any = f;
        *o = match any.downcast_ref::<f32>() {
            Some(single) => *single,
            None => single_not_above(to_f64(*f)),
        };
    }
    thrust_n
}

/// The largest f32 not above `f` (a thrust at its maximum stays within
/// it when the wire carries it in single precision).
pub(crate) fn single_not_above(f: f64) -> f32 {
    let x = f as f32;
    // With `x` above zero (its bits: as a float comparison the compiler
    // turns it into one of `f`, in software double) both are positive and
    // not NaN, so `f64::from(x) > f` is their bits' order: the same answer
    // with no software-double comparison for every thruster.
    let positive = (1..=f32::INFINITY.to_bits()).contains(&x.to_bits());
    if positive && f64::from(x).to_bits() > f.to_bits() {
        f32::from_bits(x.to_bits().saturating_sub(1))
    } else {
        x
    }
}
