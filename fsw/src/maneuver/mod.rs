//! Calibration maneuver (paper section 2.2): excitation, thruster
//! allocation, the closed attitude loop, the pointing cone and the MPC guard,
//! behind one entry point, [`Maneuver`].
//!
//! Sign conventions at this boundary: `tilt_rad = [about body +Y, about body
//! +Z]` is the body attitude relative to the line-of-sight frame (the frame
//! with +X on the true LOS and +Z on the plane normal), small angles, so a
//! positive body rotation about +Y increases `tilt_rad[0]`. A second
//! telescope's `tilt2_rad` is the same about its own y and z axes (line of
//! sight at `beam2_azimuth_rad` from +X about +Z), `[-sin a theta_x + cos a
//! theta_y, theta_z]`: it is what makes roll both observable at nrad and a
//! pointing constraint. The star-tracker quaternion is scalar last, body to
//! inertial.

pub mod allocation;
pub mod control;
pub mod excitation;
pub mod fdir;
pub mod mpc;
pub mod pointing;

use core::cell::RefCell;
use heapless::Vec;
use nalgebra::{Matrix3, RealField, Vector2, Vector3};

use crate::math::{all_finite, lit, quat_from_scalar_last, to_f64, vec3_from_f64, vec3_to_f64};
pub use allocation::{
    default_layout, AllocationError, Allocator, ThrusterSpec, WarmStart, MAX_THRUSTERS,
};
use control::{roll_error_rad, steady_kalman_gain, AxisLoop};
pub use excitation::{Channel, ExcitationPlan, Waveform};
use mpc::{AxisModel, MAX_HORIZON, MAX_TAIL};

/// How long pitch and yaw close at the recovery bandwidth after a
/// thruster fault, s.
pub const RECOVERY_S: f64 = 20.0;
/// Their bandwidth meanwhile, rad/s.
pub const RECOVERY_BANDWIDTH_RAD_S: f64 = 3.0;

/// How long the excitation stays paused after the tilt sensor is back, s:
/// the pitch and yaw observers ran open loop through the dropout and need
/// a few of their time constants to settle before the MPC can trust their
/// prediction again (resuming at once took the beam to 11.8 nrad after a
/// 10 s dropout).
pub const RESUME_SETTLE_S: f64 = 5.0;

/// How long a maneuver configured mid-plan (after a restart, its state
/// lost) only holds before the plan's channels open again, s: the
/// observers start from nothing and need a few time constants (about
/// 2.5 s each at 0.4 rad/s) before the MPC can trust their prediction.
pub const RESTART_SETTLE_S: f64 = 20.0;

/// Most control steps the observers are carried over when sensor frames
/// were lost on the link (60 s at 10 Hz): past that the model of what the
/// thrusters did is a guess, and the measurements take over.
pub const MAX_CATCH_UP_STEPS: u32 = 600;

/// How long pitch and yaw close at [`RECOVERY_BANDWIDTH_RAD_S`] after a
/// step the thrusters flew with nothing (its command lost on the link), s.
pub const LINK_RECOVERY_S: f64 = 5.0;

/// Configuration of the maneuver (SI units, f64 at this boundary).
#[derive(Debug, Clone, PartialEq)]
pub struct ManeuverConfig {
    /// Control step, s.
    pub dt_s: f64,
    /// Inertia about the nominal COM, body, kg m^2.
    pub inertia_kgm2: [[f64; 3]; 3],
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
    /// Gyro, body, rad/s (checked only: too noisy for a nrad loop).
    pub gyro_rad_s: [f64; 3],
    /// Beam tilt about body Y and Z, rad.
    pub tilt_rad: [f64; 2],
    /// Star tracker, scalar last, body to inertial.
    pub star_q_bn: [f64; 4],
    /// The tilt sample is valid (false: pitch and yaw propagate only, and
    /// the excitation pauses until [`RESUME_SETTLE_S`] after it is back).
    pub valid: bool,
    /// The star-tracker sample is valid (false: roll propagates only, with
    /// one telescope; with two it is not the roll sensor).
    pub star_valid: bool,
    /// The second telescope's tilt about its own y and z axes, rad (zero
    /// with one telescope).
    pub tilt2_rad: [f64; 2],
    /// The second telescope's tilt sample is valid (with two telescopes,
    /// false: roll propagates only, and the excitation pauses as for the
    /// first; ignored with one).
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

/// The onboard maneuver: one `step` per control period.
#[derive(Debug, Clone)]
pub struct Maneuver<T: RealField + Copy> {
    cfg_plan: ExcitationPlan,
    j: Matrix3<T>,
    j_inv: Matrix3<T>,
    alloc: Allocator<T>,
    axes: [AxisLoop<T>; 3],
    n_inertial: Vector3<T>,
    orbit_rate: T,
    dt_s: f64,
    theta_max: T,
    rho: T,
    /// Capture bandwidth of pitch and yaw, rad/s: the configured one, or
    /// less where the thrusters cannot give it ([`Maneuver::capture_rates`]).
    capture: [T; 2],
    /// The same for roll, used with a second telescope only.
    capture_roll: T,
    /// The second telescope's `cos a`, `sin a` (`None`: one telescope),
    /// in f64 for the roll measurement made at the boundary
    /// ([`Maneuver::beam2`] gives them in `T` for the guard).
    beam2_f64: Option<(f64, f64)>,
    horizon: usize,
    tail: usize,
    mpc_enabled: bool,
    hold_only: bool,
    damping: f64,
    /// The excitation is paused until then (a tilt dropout), s.
    paused_until_s: Option<f64>,
    plan_cache: PlanCache<T>,
    /// The allocation's noise weights in force, and its warm start (valid
    /// for these weights only).
    weights: [f64; 3],
    warm: WarmStart<T>,
    monitor: fdir::ThrusterMonitor<T>,
    /// The wrench a stuck-on thruster gives whatever it is told (force,
    /// torque about the nominal COM), once it is isolated.
    stuck_wrench: (Vector3<T>, Vector3<T>),
    /// What the thrusters were expected to give over the step the next
    /// sample closes: net force, N, and the commands, N.
    expected_force_n: Vector3<T>,
    last_thrust_n: [T; MAX_THRUSTERS],
    /// The last [`HISTORY`] samples, oldest overwritten first.
    history: [ObserverStep<T>; HISTORY],
    history_head: usize,
    /// The last step taken, for the steps a lost frame changed.
    last_step: Option<LastStep<T>>,
    /// Warm start of the allocation of the next step's command (the
    /// excitation alternates from step to step, so it has its own). In a
    /// cell so that `next_command` (`&self`) updates it where it is: a
    /// working copy in and out was 6.4 KB moved per step in f64. It is a
    /// memo like `warm`, so a step that fails after updating it changes
    /// no answer.
    warm_next: RefCell<WarmStart<T>>,
    /// Pitch and yaw close at the recovery bandwidth until then, s:
    /// configured mid-plan, or a step flown with nothing.
    recover_until_s: Option<f64>,
    /// How far the plan runs behind the clock, s: a step the thrusters
    /// flew with nothing (its command and the plan for it lost on the
    /// link) skipped that step's excitation, and the plan resumes where it
    /// stopped (see [`Maneuver::catch_up`]).
    plan_delay_s: f64,
}

/// What [`Maneuver::prepare`] found: the parts of a maneuver whose
/// building can fail.
#[derive(Debug)]
pub(crate) struct Prepared<T: RealField + Copy> {
    h: usize,
    tl: usize,
    jf: Matrix3<f64>,
    jf_inv: Matrix3<f64>,
    nn: f64,
    alloc: Allocator<T>,
    monitor: fdir::ThrusterMonitor<T>,
    axes: [AxisLoop<T>; 3],
    capture: [f64; 2],
    capture_roll: f64,
}

/// What a step commanded, or planned for the step after it.
#[derive(Debug, Clone, Copy)]
struct Planned<T: RealField + Copy> {
    /// Acceleration applied and fed forward, rad/s^2.
    applied_rad_s2: Vector3<T>,
    exc_rad_s2: Vector3<T>,
    /// Net force, N, and the thrusts, N.
    force_n: Vector3<T>,
    thrust_n: [T; MAX_THRUSTERS],
}

/// What the last step commanded, kept so that the observers and the fault
/// monitor follow what the thrusters really flew when a frame was lost on
/// the link (see [`protocol::Flown`]): its own command, the one planned
/// for its interval by the step before (`alt`), the one it planned for
/// the interval after (`next`), or nothing (the gyroscopic term alone).
#[derive(Debug, Clone, Copy)]
struct LastStep<T: RealField + Copy> {
    t_s: f64,
    commanded: Planned<T>,
    alt: Option<Planned<T>>,
    next: Option<Planned<T>>,
    /// With no thrust, rad/s^2.
    free_rad_s2: Vector3<T>,
}

/// Control steps between two samples that no sensor frame closed (lost on
/// the link), at most [`MAX_CATCH_UP_STEPS`].
pub fn missed_steps(t_last_s: f64, t_s: f64, dt_s: f64) -> u32 {
    let steps = libm::round((t_s - t_last_s) / dt_s);
    if steps > 1.0 {
        (steps - 1.0).min(f64::from(MAX_CATCH_UP_STEPS)) as u32
    } else {
        0
    }
}

/// Samples of observer history kept for the replay after an isolation:
/// enough to reach back to the onset of the slowest isolation.
const HISTORY: usize = fdir::ISOLATE_MAX_SAMPLES as usize + 2;

/// What the attitude observers did at one sample, kept so that once a
/// thruster fault is isolated they can be run again from its onset with
/// the fault's torque in the model: until then they had propagated
/// without it, and the rate they lag by is what carries the beam out.
#[derive(Debug, Clone, Copy)]
struct ObserverStep<T: RealField + Copy> {
    /// Sample time, s.
    t_s: f64,
    /// The sample's angles (roll, pitch tilt, yaw tilt), rad, and whether
    /// the observers used them (star tracker, tilt).
    meas_rad: Vector3<T>,
    valid: [bool; 2],
    /// The fault monitor's force departure at the sample, N.
    departure_n: Vector3<T>,
    /// Angle, rate and disturbance per axis after the sample's update.
    state: [[T; 3]; 3],
    /// Acceleration applied over the step that starts here, rad/s^2.
    applied_rad_s2: Vector3<T>,
}

impl<T: RealField + Copy> ObserverStep<T> {
    fn empty() -> Self {
        Self {
            t_s: f64::NAN,
            meas_rad: Vector3::zeros(),
            valid: [false; 2],
            departure_n: Vector3::zeros(),
            state: [[T::zero(); 3]; 3],
            applied_rad_s2: Vector3::zeros(),
        }
    }
}

/// The planned pitch/yaw excitation over the horizon, kept from step to
/// step: the plan is a pure function of time, and consecutive steps share
/// all but one of its samples, so a step evaluates one new sample (three
/// waveforms) instead of `horizon` of them. A memo, not state: whatever it
/// holds, the plan it yields is the one recomputed from scratch (up to the
/// rounding of `t + j dt` against `t_prev + (j + 1) dt`).
#[derive(Debug, Clone)]
struct PlanCache<T: RealField + Copy> {
    /// Sample `j` (at `t_s + j dt`) lives at `ring[(head + j) % horizon]`.
    ring: [Vector2<T>; MAX_HORIZON],
    /// The roll samples alike, kept with a second telescope only (roll is
    /// not guarded with one).
    roll_ring: [T; MAX_HORIZON],
    head: usize,
    /// Step time the ring was built for.
    t_s: Option<f64>,
}

impl<T: RealField + Copy> Maneuver<T> {
    /// Build from the configuration.
    pub fn new(cfg: &ManeuverConfig) -> Result<Self, ManeuverError> {
        Self::prepare(cfg).map(|p| Self::from_prepared(cfg, p))
    }

    /// Everything of [`Maneuver::new`] that can fail; [`Maneuver::from_prepared`]
    /// cannot. Apart, so that a caller can build the maneuver where it
    /// stays: a `?` in the same expression made the whole maneuver (8 KB in
    /// f32) a temporary on the configuration's stack.
    pub(crate) fn prepare(cfg: &ManeuverConfig) -> Result<Prepared<T>, ManeuverError> {
        Self::check_config(cfg)?;
        let (h, tl) = Self::mpc_steps(cfg)?;
        let jf = Self::inertia_f64(cfg);
        let jf_inv = jf.try_inverse().ok_or(ManeuverError::SingularInertia)?;
        let n = Vector3::from(cfg.plane_normal_inertial);
        let nn = n.norm();
        if nn <= 0.0 {
            return Err(ManeuverError::BadConfig);
        }
        let alloc = Allocator::new(&cfg.thrusters)?;
        let monitor =
            fdir::ThrusterMonitor::new(&cfg.monitor, &alloc).ok_or(ManeuverError::BadConfig)?;
        let axes = Self::axis_loops(cfg, &jf, &jf_inv)?;
        let [capture_roll, capture_y, capture_z] = Self::capture_rates(cfg, &jf)?;
        let capture = [capture_y, capture_z];
        Ok(Prepared {
            h,
            tl,
            jf,
            jf_inv,
            nn,
            alloc,
            monitor,
            axes,
            capture,
            capture_roll,
        })
    }

    /// The maneuver from what [`Maneuver::prepare`] found for `cfg`.
    // Always inlined: built where the caller puts it (the configuration's
    // slot). Out of line, its 8 KB result was a temporary of the
    // configuration's frame on the target (`.ci/fsw-cost`, f32, with
    // `Link::push` also put back out of line: the configuring stack 60.0 KB
    // before, 52.7 KB after).
    #[inline(always)]
    pub(crate) fn from_prepared(cfg: &ManeuverConfig, p: Prepared<T>) -> Self {
        Self {
            cfg_plan: cfg.plan,
            j: p.jf.map(lit),
            j_inv: p.jf_inv.map(lit),
            alloc: p.alloc,
            axes: p.axes,
            n_inertial: vec3_from_f64(cfg.plane_normal_inertial) / lit::<T>(p.nn),
            orbit_rate: lit(cfg.orbit_rate_rad_s),
            dt_s: cfg.dt_s,
            theta_max: lit(cfg.theta_max_rad),
            rho: lit(cfg.theta_max_rad - cfg.mpc_margin_rad),
            capture: p.capture.map(lit),
            capture_roll: lit(p.capture_roll),
            beam2_f64: Self::beam2_trig(cfg),
            horizon: p.h,
            tail: p.tl,
            mpc_enabled: cfg.mpc_enabled,
            hold_only: cfg.hold_only,
            damping: cfg.damping,
            paused_until_s: None,
            plan_cache: PlanCache {
                ring: [Vector2::zeros(); MAX_HORIZON],
                roll_ring: [T::zero(); MAX_HORIZON],
                head: 0,
                t_s: None,
            },
            weights: [0.0; 3],
            warm: WarmStart::default(),
            monitor: p.monitor,
            stuck_wrench: (Vector3::zeros(), Vector3::zeros()),
            expected_force_n: Vector3::zeros(),
            last_thrust_n: [T::zero(); MAX_THRUSTERS],
            history: [ObserverStep::empty(); HISTORY],
            history_head: 0,
            last_step: None,
            warm_next: RefCell::new(WarmStart::default()),
            recover_until_s: None,
            plan_delay_s: 0.0,
        }
    }

    /// Share of an axis' pure-couple authority the capture may ask for; the
    /// rest is left to the feedback.
    const CAPTURE_AUTHORITY_SHARE: f64 = 0.8;

    /// The capture bandwidth of pitch and yaw the thrusters can give. The
    /// MPC's stop tail assumes that a dropped excitation reference is
    /// captured with `-ws^2 theta_ref - 2 ws omega_ref`; from the worst
    /// reference the plan can leave inside the cone (`rho`, and the peak
    /// reference rate of the shapes running together, flown inside it) that
    /// must stay within the axis' authority, so `ws^2 rho + 2 ws omega_max
    /// <= share * authority` caps `ws`. A stop check that assumed more
    /// capture than the thrusters make would accept plans it cannot stop.
    // One allocator for the three axes: one per axis cost 0.5 KB more of
    // the configuring stack on the target (f32).
    fn capture_rates(cfg: &ManeuverConfig, jf: &Matrix3<f64>) -> Result<[f64; 3], ManeuverError> {
        let alloc = Allocator::<f64>::new(&cfg.thrusters)?;
        let rho = cfg.theta_max_rad - cfg.mpc_margin_rad;
        let roll = match Self::beam2_trig(cfg) {
            Some(trig) => Self::capture_rate(cfg, jf, &alloc, 0, Self::roll_cone_rad(rho, trig))?,
            None => cfg.mpc_capture_rad_s,
        };
        Ok([
            roll,
            Self::capture_rate(cfg, jf, &alloc, 1, rho)?,
            Self::capture_rate(cfg, jf, &alloc, 2, rho)?,
        ])
    }

    fn capture_rate(
        cfg: &ManeuverConfig,
        jf: &Matrix3<f64>,
        alloc: &Allocator<f64>,
        axis: usize,
        rho: f64,
    ) -> Result<f64, ManeuverError> {
        let jkk = jf.get((axis, axis)).copied().unwrap_or(f64::NAN);
        let omega_max = Self::peak_reference_rate(&cfg.plan, axis, jkk, rho);
        let authority = Self::couple_authority_nm(alloc, axis)? / jkk;
        let a = Self::CAPTURE_AUTHORITY_SHARE * authority;
        let ws = (libm::sqrt(omega_max * omega_max + rho * a) - omega_max) / rho;
        if !(ws.is_finite() && ws > 0.0) {
            return Err(ManeuverError::BadConfig);
        }
        Ok(cfg.mpc_capture_rad_s.min(ws))
    }

    /// `cos a`, `sin a` of the second telescope, if there is one.
    fn beam2_trig(cfg: &ManeuverConfig) -> Option<(f64, f64)> {
        cfg.beam2_azimuth_rad.map(|a| (libm::cos(a), libm::sin(a)))
    }

    /// How far roll can be off the LOS with both beams inside `rho`: beam
    /// 2 is tilted by `-sin a theta_x + cos a theta_y` with `|theta_y| <=
    /// rho`, so `|theta_x| <= rho (1 + |cos a|) / |sin a|`, rad.
    fn roll_cone_rad(rho: f64, (cos_a, sin_a): (f64, f64)) -> f64 {
        rho * (1.0 + libm::fabs(cos_a)) / libm::fabs(sin_a)
    }

    /// The largest sum of the shapes' reference-rate bounds on `axis` over
    /// the sets of shapes that run together (the set only grows at a start,
    /// so the starts cover them all), rad/s.
    fn peak_reference_rate(plan: &ExcitationPlan, axis: usize, j_kgm2: f64, rho: f64) -> f64 {
        plan.shapes()
            .map(|(_, at)| {
                plan.shapes()
                    .filter(|(k, ch)| *k == axis && ch.is_active(at.start_s))
                    .map(|(_, ch)| ch.peak_rate_bound_rad_s(j_kgm2, rho))
                    .sum::<f64>()
            })
            .fold(0.0, f64::max)
    }

    /// The largest pure couple about body `axis` in both signs, N m, by
    /// bisection on its size (the allocator's own answer beyond capability
    /// is a lower bound, not the largest).
    fn couple_authority_nm(alloc: &Allocator<f64>, axis: usize) -> Result<f64, ManeuverError> {
        let mut worst = f64::INFINITY;
        for sign in [1.0, -1.0] {
            let torque = |size: f64| {
                let mut t = Vector3::zeros();
                if let Some(v) = t.get_mut(axis) {
                    *v = sign * size;
                }
                t
            };
            // Start from what the allocator finds for a far larger probe.
            let probe = alloc.allocate(&Vector3::zeros(), &torque(10.0))?;
            let (mut lo, mut hi) = (probe.scale * 10.0, 10.0_f64);
            hi = hi.min(4.0 * lo.max(f64::MIN_POSITIVE));
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if alloc.fits(&Vector3::zeros(), &torque(mid))? {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            worst = worst.min(lo);
        }
        Ok(worst)
    }

    /// Everything the maneuver divides by or takes a root of must be finite
    /// and positive, and the noise margin must leave some cone to fly in:
    /// checked once here so that no step can meet a NaN from the configuration.
    fn check_config(cfg: &ManeuverConfig) -> Result<(), ManeuverError> {
        let scalars = [
            cfg.dt_s,
            cfg.theta_max_rad,
            cfg.orbit_rate_rad_s,
            cfg.damping,
            cfg.tilt_noise_rad,
            cfg.star_noise_rad,
            cfg.torque_noise_nm,
            cfg.bias_walk_rad_s2,
            cfg.mpc_horizon_s,
            cfg.mpc_tail_s,
            cfg.mpc_margin_rad,
            cfg.mpc_capture_rad_s,
        ];
        let positive = [
            cfg.dt_s,
            cfg.theta_max_rad,
            cfg.damping,
            cfg.tilt_noise_rad,
            cfg.star_noise_rad,
            cfg.mpc_capture_rad_s,
        ];
        if !all_finite(&scalars)
            || positive.iter().any(|v| *v <= 0.0)
            || !cfg
                .natural_freq_rad_s
                .iter()
                .all(|v| v.is_finite() && *v > 0.0)
            || !cfg.inertia_kgm2.iter().flatten().all(|v| v.is_finite())
            || !all_finite(&cfg.plane_normal_inertial)
            || !all_finite(&cfg.initial_disturbance_nm)
            || !cfg.plan.is_valid()
            || cfg.mpc_margin_rad < 0.0
            || cfg.mpc_margin_rad >= cfg.theta_max_rad
            || cfg.torque_noise_nm <= 0.0
            || cfg.bias_walk_rad_s2 < 0.0
            || cfg
                .beam2_azimuth_rad
                .is_some_and(|a| !(a.is_finite() && libm::fabs(libm::sin(a)) >= 0.1))
        {
            return Err(ManeuverError::BadConfig);
        }
        Ok(())
    }

    /// The MPC horizon and stop tail in control steps: the guard's buffers are
    /// sized at compile time, so a configuration asking for more is refused
    /// rather than truncated.
    fn mpc_steps(cfg: &ManeuverConfig) -> Result<(usize, usize), ManeuverError> {
        let steps = |s: f64| libm::round(s / cfg.dt_s);
        let (h, tl) = (steps(cfg.mpc_horizon_s), steps(cfg.mpc_tail_s));
        if !(0.0..=MAX_HORIZON as f64).contains(&h) || !(0.0..=MAX_TAIL as f64).contains(&tl) {
            return Err(ManeuverError::BadConfig);
        }
        Ok((h as usize, tl as usize))
    }

    /// The inertia in f64: the observer design and the inverse are done at
    /// full precision whatever the flight width.
    fn inertia_f64(cfg: &ManeuverConfig) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| {
            cfg.inertia_kgm2
                .get(r)
                .and_then(|row| row.get(c))
                .copied()
                .unwrap_or(f64::NAN)
        })
    }

    /// One loop per axis (roll, pitch, yaw): each observer is designed for its
    /// own sensor (star tracker on roll, tilt on pitch and yaw) and its own
    /// inertia, and the integral action starts from the modelled disturbance
    /// so that it does not have to converge to it in flight. With a second
    /// telescope roll's sensor is the two tilts ([`control::roll_from_tilts_rad`]),
    /// whose noise is `sigma_tilt sqrt(1 + cos^2 a) / |sin a|` (0.65 nrad at
    /// 60 deg for 0.5 nrad tilts, against the star tracker's 5 urad).
    fn axis_loops(
        cfg: &ManeuverConfig,
        jf: &Matrix3<f64>,
        jf_inv: &Matrix3<f64>,
    ) -> Result<[AxisLoop<T>; 3], ManeuverError> {
        let roll_noise_rad = match Self::beam2_trig(cfg) {
            Some((cos_a, sin_a)) => {
                cfg.tilt_noise_rad * libm::sqrt(1.0 + cos_a * cos_a) / libm::fabs(sin_a)
            }
            None => cfg.star_noise_rad,
        };
        let meas = [roll_noise_rad, cfg.tilt_noise_rad, cfg.tilt_noise_rad];
        let mut axes = [AxisLoop::new([0.0; 3], 1.0, 1.0, cfg.dt_s); 3];
        for (k, ax) in axes.iter_mut().enumerate() {
            let jkk = jf.get((k, k)).copied().unwrap_or(f64::NAN);
            if jkk.is_nan() || jkk <= 0.0 {
                return Err(ManeuverError::BadConfig);
            }
            let sigma_a = cfg.torque_noise_nm / jkk;
            let m = meas.get(k).copied().unwrap_or(f64::NAN);
            let g = steady_kalman_gain(cfg.dt_s, sigma_a, cfg.bias_walk_rad_s2, m)
                .ok_or(ManeuverError::ObserverDesign)?;
            let wn = cfg.natural_freq_rad_s.get(k).copied().unwrap_or(f64::NAN);
            *ax = AxisLoop::new(g, wn, cfg.damping, cfg.dt_s);
        }
        let b0 = jf_inv * Vector3::from(cfg.initial_disturbance_nm);
        for (ax, b) in axes.iter_mut().zip(b0.iter()) {
            ax.bias = lit(*b);
        }
        Ok(axes)
    }

    /// Estimated attitude error from the LOS frame (roll, pitch, yaw), rad.
    pub fn estimated_angles_rad(&self) -> [f64; 3] {
        self.axes.each_ref().map(|a| to_f64(a.theta))
    }

    /// Estimated constant disturbance torque (J times the observer bias),
    /// body, N m.
    pub fn estimated_disturbance_nm(&self) -> [f64; 3] {
        let b = Vector3::new(self.axes[0].bias, self.axes[1].bias, self.axes[2].bias);
        vec3_to_f64(&(self.j * b))
    }

    /// Excitation acceleration held over the step starting at `t_s`. The
    /// waveform is sampled at the middle of the step: a left-point
    /// zero-order hold of a cosine carries a constant rate error `a(0) dt /
    /// 2` (1e-8 rad/s for the 2e-4 N m roll cosine: 40 urad in 4000 s), the
    /// midpoint hold has none.
    fn excitation_alpha(&self, t_s: f64) -> Vector3<T> {
        self.j_inv
            * vec3_from_f64::<T>(
                self.cfg_plan
                    .torque_nm(t_s - self.plan_delay_s + 0.5 * self.dt_s),
            )
    }

    /// The planned pitch/yaw excitation of the step the cache was last
    /// brought to, in time order: `first` (the sample applied this step),
    /// then the ring from sample 1 on.
    fn cached_plan(
        &self,
        first: Vector2<T>,
        horizon: usize,
    ) -> impl Iterator<Item = Vector2<T>> + '_ {
        let ring = self.plan_cache.ring.get(..horizon).unwrap_or(&[]);
        let (older, newer) = ring.split_at(self.plan_cache.head.min(ring.len()));
        core::iter::once(first)
            .chain(newer.iter().chain(older.iter()).skip(1).copied())
            .take(horizon)
    }

    /// [`Maneuver::cached_plan`] for roll (kept with a second telescope
    /// only).
    fn cached_roll_plan(&self, first: T, horizon: usize) -> impl Iterator<Item = T> + '_ {
        let ring = self.plan_cache.roll_ring.get(..horizon).unwrap_or(&[]);
        let (older, newer) = ring.split_at(self.plan_cache.head.min(ring.len()));
        core::iter::once(first)
            .chain(newer.iter().chain(older.iter()).skip(1).copied())
            .take(horizon)
    }

    /// Bring the plan cache to the step at `t_s`: shift by one sample when
    /// `t_s` is the previous step plus `dt` (to 1e-6 dt), else rebuild.
    fn refresh_plan(&mut self, t_s: f64) {
        let h = self.horizon.min(MAX_HORIZON);
        if h == 0 {
            return;
        }
        let dt = self.dt_s;
        let next = self
            .plan_cache
            .t_s
            .is_some_and(|tp| libm::fabs(t_s - (tp + dt)) <= 1e-6 * dt);
        if next {
            // The slot of the old sample 0 takes the new last sample.
            let slot = self.plan_cache.head;
            let a = self.excitation_alpha(t_s + dt * (h - 1) as f64);
            if let Some(r) = self.plan_cache.ring.get_mut(slot) {
                *r = Vector2::new(a.y, a.z);
            }
            if self.beam2_f64.is_some() {
                if let Some(r) = self.plan_cache.roll_ring.get_mut(slot) {
                    *r = a.x;
                }
            }
            self.plan_cache.head = if slot + 1 >= h { 0 } else { slot + 1 };
        } else {
            for j in 0..h {
                let a = self.excitation_alpha(t_s + dt * j as f64);
                if let Some(r) = self.plan_cache.ring.get_mut(j) {
                    *r = Vector2::new(a.y, a.z);
                }
                if let Some(r) = self.plan_cache.roll_ring.get_mut(j) {
                    *r = a.x;
                }
            }
            self.plan_cache.head = 0;
        }
        self.plan_cache.t_s = Some(t_s);
    }

    /// One control step. On error nothing changes (but for the plan
    /// cache, which is a memo of a function of time).
    pub fn step(&mut self, input: &ManeuverInput) -> Result<ManeuverOutput, ManeuverError> {
        // A function of the first sample's time alone, so it stays when
        // the step fails (the next first step then finds nothing to open).
        if self.last_step.is_none() {
            self.open_plan_late(input.t_s);
        }
        // What a step sets before it can fail goes back when it does.
        let (delay_s, recover_until_s) = (self.plan_delay_s, self.recover_until_s);
        let out = self.step_inner(input);
        if out.is_err() {
            self.recover_until_s = recover_until_s;
            if self.plan_delay_s != delay_s {
                self.plan_delay_s = delay_s;
                self.plan_cache.t_s = None;
            }
        }
        out
    }

    fn step_inner(&mut self, input: &ManeuverInput) -> Result<ManeuverOutput, ManeuverError> {
        Self::check_input(input)?;
        let (uq, roll) = self.attitude(&input.star_q_bn)?;
        // Work on a copy so that an error leaves the state untouched.
        let mut next = self.axes;
        let mut skipped = 0u32;
        let flew = self.catch_up(&mut next, input.t_s, &input.flown, &mut skipped);
        // Steps flown with nothing put the plan behind by as much: the
        // references stopped with the thrusters, and the excitation takes
        // up where it stopped, so no half of a couple goes missing (at the
        // loop's bandwidth alone that half, 2e-8 rad/s, carried the beam
        // 85 nrad out).
        let plan_delay_s = self.plan_delay_s + f64::from(skipped) * self.dt_s;
        let recover_until_s = if skipped > 0 {
            self.plan_delay_s = plan_delay_s;
            self.plan_cache.t_s = None;
            // A half of a couple the thrusters did not fly leaves the body
            // a rate off the plan (2e-8 rad/s), and when more than one
            // frame went missing in a row the flight software can only
            // guess which steps flew what: at the recovery bandwidth the
            // loop takes out what it got wrong before it carries the beam
            // out (at 0.4 rad/s, 86 nrad after five bad steps in 0.7 s).
            let until = input.t_s + LINK_RECOVERY_S;
            Some(self.recover_until_s.map_or(until, |t| t.max(until)))
        } else {
            self.recover_until_s
        };
        let (expected_force_n, flew_thrust_n) = match &flew {
            Some(p) => (p.force_n, p.thrust_n),
            None => (self.expected_force_n, self.last_thrust_n),
        };
        let (roll, roll_valid) = self.roll_measurement(roll, input);
        let innovation = Self::update_observers(&mut next, roll, roll_valid, input);
        let paused_until_s = if self.tilts_valid(input) {
            self.paused_until_s
        } else {
            Some(input.t_s + RESUME_SETTLE_S)
        };
        // The fault response below changes the allocator, so a fault is
        // acted on only once this step cannot fail any more; the monitor
        // works on a copy until then.
        let mut monitor = self.monitor;
        let new_fault = if input.accel_valid {
            monitor.step(
                &fdir::MonitorInput {
                    t_s: input.t_s,
                    accel_m_s2: vec3_from_f64(input.accel_m_s2),
                    expected_force_n,
                    thrust_n: &flew_thrust_n,
                    innovation_rad: innovation,
                },
                &self.alloc,
                &self.j_inv,
            )
        } else {
            None
        };
        let meas_rad = Vector3::new(roll, lit(input.tilt_rad[0]), lit(input.tilt_rad[1]));
        if let Some(d) = new_fault {
            self.replay_observers(
                &mut next,
                &d,
                &meas_rad,
                [roll_valid, input.valid],
                &monitor.last_departure_n(),
            );
        }
        let fault_hold = monitor.detected_t_s().is_some();
        // Excitation pauses without the attitude sensors and stops for good
        // on a thruster fault: the references are captured back to the LOS.
        let pause = paused_until_s.is_some_and(|t| input.t_s < t) || fault_hold;
        let alpha_exc = if self.hold_only || pause {
            Vector3::zeros()
        } else {
            self.excitation_alpha(input.t_s)
        };
        let mut decision = self.guard_decision(&next, &alpha_exc, input.t_s);
        if pause && !self.hold_only {
            decision.stopped = true;
            decision.scale = T::zero();
            decision.axis_scale = [T::zero(); 2];
            decision.roll_scale = T::zero();
        }
        let exc = self.guarded_excitation(&next, &alpha_exc, &decision, pause);
        self.recover_until_s = recover_until_s;
        let acc = self.commanded_accel(&next, &exc, monitor.detected_t_s(), input.t_s);
        let gyro_torque = self.gyroscopic_torque(&next, &uq);
        let wanted_torque = self.j * acc + gyro_torque;
        let wanted_force = if pause {
            Vector3::zeros()
        } else {
            self.planned_force(input.t_s)
        };
        self.set_weights(input.t_s);
        // Only a new fault changes the allocator; it is built aside so that
        // an error leaves the old one in place.
        let realloc = match new_fault {
            Some(d) => {
                let mut a = self.alloc.clone();
                let mut st = self.stuck_wrench;
                Self::reallocate(&mut a, &mut st, &d)?;
                Some((a, st))
            }
            None => None,
        };
        let (alloc, stuck) = match &realloc {
            Some((a, st)) => (a, *st),
            None => (&self.alloc, self.stuck_wrench),
        };
        // A kept basis may fire the failed thruster (the warm start is a
        // memo: resetting it changes no answer).
        if new_fault.is_some() {
            self.warm = WarmStart::default();
            *self.warm_next.get_mut() = WarmStart::default();
        }
        let al =
            allocate_around_stuck(alloc, stuck, &wanted_force, &wanted_torque, &mut self.warm)?;
        let applied = self.j_inv * (al.torque_nm - gyro_torque);
        let history_step = ObserverStep {
            t_s: input.t_s,
            meas_rad,
            valid: [roll_valid, input.valid],
            departure_n: monitor.last_departure_n(),
            state: next.map(|a| [a.theta, a.omega, a.bias]),
            applied_rad_s2: applied,
        };
        for ((ax, a_app), a_exc) in next.iter_mut().zip(applied.iter()).zip(exc.iter()) {
            ax.propagate(*a_app, *a_exc);
        }
        let (planned_next, al_next) = self.next_command(
            &next,
            &NextInputs {
                decision: &decision,
                pause,
                fault_t_s: monitor.detected_t_s(),
                t_s: input.t_s + self.dt_s,
                gyro_torque,
                alloc,
                stuck,
            },
        )?;
        self.record_history(history_step);
        self.axes = next;
        self.monitor = monitor;
        self.paused_until_s = paused_until_s;
        let alt = self.last_step.and_then(|l| {
            let consecutive = missed_steps(l.t_s, input.t_s, self.dt_s) == 0 && input.t_s > l.t_s;
            if consecutive {
                l.next
            } else {
                None
            }
        });
        self.last_step = Some(LastStep {
            t_s: input.t_s,
            commanded: Planned {
                applied_rad_s2: applied,
                exc_rad_s2: exc,
                force_n: al.force_n,
                thrust_n: al.forces_n,
            },
            alt,
            next: Some(planned_next),
            free_rad_s2: -(self.j_inv * gyro_torque),
        });
        if let Some((a, st)) = realloc {
            self.alloc = a;
            self.stuck_wrench = st;
        }
        self.expected_force_n = al.force_n;
        self.last_thrust_n = al.forces_n;
        let mut out = self.output(&al, &decision);
        out.next = Some(next_output(&al_next));
        out.new_fault = new_fault;
        out.fault_hold = fault_hold;
        Ok(out)
    }

    /// A configuration that arrives while its plan already runs (the
    /// first sensor frame is later than a channel's start: a restart lost
    /// the state) holds first: every channel opens again at a whole period
    /// [`RESTART_SETTLE_S`] or more later ([`ExcitationPlan::start_no_earlier_than`]),
    /// and meanwhile pitch and yaw close at [`RECOVERY_BANDWIDTH_RAD_S`]:
    /// the observers start from rest while the body still moves with the
    /// excitation it was flying, and at the nominal bandwidth that rate
    /// carried the beam to 24 nrad.
    /// A function of the first sample's time only, so that a first step
    /// that fails and the one after it open the plan alike.
    fn open_plan_late(&mut self, t0_s: f64) {
        let running = self
            .cfg_plan
            .shapes()
            .any(|(_, c)| c.waveform != Waveform::Off && c.start_s < t0_s);
        if running {
            self.cfg_plan.start_no_earlier_than(t0_s + RESTART_SETTLE_S);
            self.plan_cache.t_s = None;
            self.recover_until_s = Some(t0_s + RESTART_SETTLE_S);
        }
    }

    /// Make the observers follow what the thrusters flew since the last
    /// sample ([`protocol::Flown`], newest first in `flown`) when it was
    /// not what that sample commanded: its interval flew the step before's
    /// plan for it, or nothing; a step no sensor frame closed (lost on the
    /// link) flew the last command's plan for it, or nothing. Steps further
    /// back than the frame tells are taken to have flown what the thrusters
    /// fly when nothing is lost. Counts the steps flown with nothing in
    /// `skipped`; returns what flew over the interval this sample closes,
    /// when it was not the command (for the fault monitor).
    fn catch_up(
        &self,
        next: &mut [AxisLoop<T>; 3],
        t_s: f64,
        flown: &[protocol::Flown; protocol::FLOWN_HISTORY],
        skipped: &mut u32,
    ) -> Option<Planned<T>> {
        use protocol::Flown;
        let last = self.last_step?;
        let nothing = Planned {
            applied_rad_s2: last.free_rad_s2,
            exc_rad_s2: Vector3::zeros(),
            force_n: Vector3::zeros(),
            thrust_n: [T::zero(); MAX_THRUSTERS],
        };
        let missed = missed_steps(last.t_s, t_s, self.dt_s);
        // What the frame says flew over interval `j` after the last sample
        // (0: the one its command was for).
        let said = |j: u32| flown.get((missed - j) as usize).copied();
        let mut closing = match said(0).unwrap_or(Flown::Command) {
            Flown::Command => None,
            Flown::Next => Some(last.alt.unwrap_or(nothing)),
            Flown::Nothing => {
                *skipped += 1;
                Some(nothing)
            }
        };
        if let Some(flew) = closing {
            // The interval was propagated with the command: move the
            // observers and the references by the difference.
            let dt = lit::<T>(self.dt_s);
            let half_dt2 = dt * dt * lit::<T>(0.5);
            let da = flew.applied_rad_s2 - last.commanded.applied_rad_s2;
            let de = flew.exc_rad_s2 - last.commanded.exc_rad_s2;
            for ((ax, a), e) in next.iter_mut().zip(da.iter()).zip(de.iter()) {
                ax.theta += *a * half_dt2;
                ax.omega += *a * dt;
                ax.theta_ref += *e * half_dt2;
                ax.omega_ref += *e * dt;
            }
        }
        for j in 1..=missed {
            let planned = if j == 1 {
                last.next
                    .filter(|_| said(1).unwrap_or(Flown::Next) != Flown::Nothing)
            } else {
                None
            };
            let flew = planned.unwrap_or_else(|| {
                *skipped += 1;
                nothing
            });
            for ((ax, a_app), a_exc) in next
                .iter_mut()
                .zip(flew.applied_rad_s2.iter())
                .zip(flew.exc_rad_s2.iter())
            {
                ax.propagate(*a_app, *a_exc);
            }
            closing = Some(flew);
        }
        closing
    }

    /// The command for the step after this one, should its own not come:
    /// the plan's excitation at `t_s` and the feedback on the state the
    /// observers predict for then, allocated like this step's.
    fn next_command(
        &self,
        predicted: &[AxisLoop<T>; 3],
        n: &NextInputs<'_, T>,
    ) -> Result<(Planned<T>, allocation::Allocation<T>), ManeuverError> {
        let alpha_exc = if self.hold_only || n.pause {
            Vector3::zeros()
        } else {
            self.excitation_alpha(n.t_s)
        };
        let exc = self.guarded_excitation(predicted, &alpha_exc, n.decision, n.pause);
        let acc = self.commanded_accel(predicted, &exc, n.fault_t_s, n.t_s);
        let wanted_torque = self.j * acc + n.gyro_torque;
        let wanted_force = if n.pause {
            Vector3::zeros()
        } else {
            self.planned_force(n.t_s)
        };
        // Never borrowed elsewhere (the flight software has one thread and
        // this is not re-entered); were it, a fresh memo gives the same
        // answer, cold.
        let mut cold = None;
        let mut borrowed = self.warm_next.try_borrow_mut();
        let warm = match borrowed.as_deref_mut() {
            Ok(w) => w,
            Err(_) => cold.insert(WarmStart::default()),
        };
        let al = allocate_around_stuck(n.alloc, n.stuck, &wanted_force, &wanted_torque, warm)?;
        let planned = Planned {
            applied_rad_s2: self.j_inv * (al.torque_nm - n.gyro_torque),
            exc_rad_s2: exc,
            force_n: al.force_n,
            thrust_n: al.forces_n,
        };
        Ok((planned, al))
    }

    fn record_history(&mut self, step: ObserverStep<T>) {
        if let Some(slot) = self.history.get_mut(self.history_head) {
            *slot = step;
        }
        self.history_head = (self.history_head + 1) % HISTORY;
    }

    /// Run the observers again from the sample before the fault's onset to
    /// this one (`meas_rad`, `departure_n`), with the torque of the
    /// isolated thruster in each step's applied acceleration: the force
    /// the monitor saw over the step along the thruster's direction, times
    /// its torque arm. Only the angle, rate and disturbance states change
    /// (the references follow the excitation, which the fault did not
    /// touch). Nothing happens when the history does not reach back far
    /// enough, or the fault names no thruster.
    fn replay_observers(
        &self,
        next: &mut [AxisLoop<T>; 3],
        d: &fdir::Detection,
        meas_rad: &Vector3<T>,
        valid: [bool; 2],
        departure_n: &Vector3<T>,
    ) {
        let Some((u, tau)) = d
            .thruster
            .and_then(|k| self.alloc.unit_wrench(usize::from(k)))
        else {
            return;
        };
        let fault_alpha = |departure: &Vector3<T>| self.j_inv * tau * departure.dot(&u);
        // The sample before the onset, oldest first from there.
        let half = 0.5 * self.dt_s;
        let Some(start) = (0..HISTORY).find(|&i| {
            let j = (self.history_head + i) % HISTORY;
            self.history
                .get(j)
                .is_some_and(|h| (h.t_s - (d.onset_t_s - self.dt_s)).abs() < half)
        }) else {
            return;
        };
        let entry = |i: usize| self.history.get((self.history_head + i) % HISTORY);
        let Some(first) = entry(start) else {
            return;
        };
        let mut axes = *next;
        for (ax, st) in axes.iter_mut().zip(first.state.iter()) {
            [ax.theta, ax.omega, ax.bias] = *st;
        }
        let mut prev = *first;
        for i in start + 1..=HISTORY {
            // The samples after the start, then this one.
            let (meas, valid, departure) = match entry(i).filter(|_| i < HISTORY) {
                Some(h) => (h.meas_rad, h.valid, h.departure_n),
                None => (*meas_rad, valid, *departure_n),
            };
            let alpha = prev.applied_rad_s2 + fault_alpha(&departure);
            for (k, ax) in axes.iter_mut().enumerate() {
                ax.propagate(alpha[k], T::zero());
                let used = if k == 0 { valid[0] } else { valid[1] };
                if used {
                    ax.update(meas[k]);
                }
            }
            match entry(i).filter(|_| i < HISTORY) {
                Some(h) => prev = *h,
                None => break,
            }
        }
        for (n, ax) in next.iter_mut().zip(axes.iter()) {
            n.theta = ax.theta;
            n.omega = ax.omega;
            n.bias = ax.bias;
        }
    }

    /// Fly without an isolated failed thruster: a stuck-on one keeps giving
    /// its maximum, which the rest must now counter (`stuck`); a stuck-off
    /// one is simply left out. A fault with no thruster changes nothing
    /// here (the excitation stops all the same).
    fn reallocate(
        alloc: &mut Allocator<T>,
        stuck: &mut (Vector3<T>, Vector3<T>),
        d: &fdir::Detection,
    ) -> Result<(), ManeuverError> {
        let Some(k) = d.thruster.map(usize::from) else {
            return Ok(());
        };
        if d.kind == fdir::FaultKind::ThrusterStuckOn {
            let (u, tau) = alloc
                .unit_wrench(k)
                .ok_or(ManeuverError::Allocation(AllocationError::BadLayout))?;
            let max_n = alloc
                .max_n(k)
                .ok_or(ManeuverError::Allocation(AllocationError::BadLayout))?;
            *stuck = (stuck.0 + u * max_n, stuck.1 + tau * max_n);
        }
        alloc.disable(k)?;
        Ok(())
    }

    /// The noise weights of the windows running over this step (none when
    /// holding), given to the allocator when they change.
    fn set_weights(&mut self, t_s: f64) {
        let w = if self.hold_only {
            [0.0; 3]
        } else {
            self.cfg_plan
                .noise_weights(t_s - self.plan_delay_s + 0.5 * self.dt_s)
        };
        if w != self.weights {
            self.alloc.set_noise_weights(&w);
            // A kept basis holds for the costs it was found with only.
            self.warm = WarmStart::default();
            *self.warm_next.get_mut() = WarmStart::default();
            self.weights = w;
        }
    }

    /// The gyro is only checked, but a NaN anywhere in the frame means the
    /// frame cannot be trusted, so it is refused before any state changes.
    fn check_input(input: &ManeuverInput) -> Result<(), ManeuverError> {
        if !input.t_s.is_finite()
            || !all_finite(&input.gyro_rad_s)
            || !all_finite(&input.tilt_rad)
            || !all_finite(&input.star_q_bn)
            || !all_finite(&input.tilt2_rad)
        {
            return Err(ManeuverError::BadInput);
        }
        Ok(())
    }

    /// The star-tracker attitude and the roll error it measures: the roll
    /// loop has no other sensor, and a zero quaternion is refused here
    /// rather than normalised into a meaningless attitude.
    fn attitude(
        &self,
        star_q_bn: &[f64; 4],
    ) -> Result<(nalgebra::UnitQuaternion<T>, T), ManeuverError> {
        let q = quat_from_scalar_last(star_q_bn.map(lit::<T>));
        let uq = nalgebra::UnitQuaternion::try_new(q, T::default_epsilon())
            .ok_or(ManeuverError::BadInput)?;
        let roll = roll_error_rad(&q, &self.n_inertial).ok_or(ManeuverError::BadInput)?;
        Ok((uq, roll))
    }

    /// Roll is observed by its sensor (the star tracker, or with a second
    /// telescope the two tilts: [`Maneuver::roll_measurement`]), pitch and
    /// yaw by the beam tilt (far finer, and what the cone is about).
    /// Each only with its sensor valid. Returns the pitch and yaw
    /// innovations (the fault monitor's torque evidence; zero without a
    /// tilt sample).
    fn update_observers(
        next: &mut [AxisLoop<T>; 3],
        roll: T,
        roll_valid: bool,
        input: &ManeuverInput,
    ) -> Vector2<T> {
        let [ax, ay, az] = next;
        let [tilt_y, tilt_z] = input.tilt_rad;
        if roll_valid {
            ax.update(roll);
        }
        if input.valid {
            Vector2::new(ay.update(lit(tilt_y)), az.update(lit(tilt_z)))
        } else {
            Vector2::zeros()
        }
    }

    /// Roll and whether it was measured this sample: the star tracker's
    /// (`star_roll`) with one telescope; with two, from the tilts
    /// ([`control::roll_from_tilts_rad`]), valid only when both are: a tilt dropout
    /// propagates roll open loop as it does pitch and yaw, rather than fall
    /// back to a sensor ten thousand times noisier at a bandwidth designed
    /// for nrad.
    fn roll_measurement(&self, star_roll: T, input: &ManeuverInput) -> (T, bool) {
        match self.beam2_f64 {
            None => (star_roll, input.star_valid),
            Some((cos_a, sin_a)) => (
                lit(control::roll_from_tilts_rad(
                    input.tilt_rad[0],
                    input.tilt2_rad[0],
                    cos_a,
                    sin_a,
                )),
                input.valid && input.tilt2_valid,
            ),
        }
    }

    /// The second telescope for the guard, in `T`.
    fn beam2(&self) -> Option<mpc::Beam2<T>> {
        self.beam2_f64.map(|(c, s)| mpc::Beam2 {
            cos_a: lit(c),
            sin_a: lit(s),
        })
    }

    /// Both beams' tilt samples valid (the second only counts when there
    /// is one): without them the excitation pauses.
    fn tilts_valid(&self, input: &ManeuverInput) -> bool {
        input.valid && (self.beam2_f64.is_none() || input.tilt2_valid)
    }

    /// The MPC's excitation scale for pitch and yaw. Holding pointing has
    /// nothing to guard: the scale is zero, and the guard is not run. What
    /// it would add is a predicted margin (no command depends on it: the
    /// only one it could change is the capture after a stop, which from the
    /// references a hold never moves off zero is zero too) that only an
    /// estimate frame carries, and a hold sends none; it cost the holding
    /// spacecraft as much as the calibrating one every step.
    fn guard_decision(
        &mut self,
        next: &[AxisLoop<T>; 3],
        alpha_exc: &Vector3<T>,
        t_s: f64,
    ) -> mpc::MpcDecision<T> {
        let full = if self.hold_only { T::zero() } else { T::one() };
        let mut decision = mpc::MpcDecision {
            scale: full,
            axis_scale: [full; 2],
            roll_scale: full,
            predicted_margin_rad: T::zero(),
            stopped: false,
        };
        if let (Some(beam2), true) = (self.beam2(), self.guarded()) {
            self.refresh_plan(t_s);
            let model = Self::axis_models(next);
            let plan = self
                .cached_plan(Vector2::new(alpha_exc.y, alpha_exc.z), self.horizon)
                .zip(self.cached_roll_plan(alpha_exc.x, self.horizon))
                .map(|(pyz, px)| Vector3::new(px, pyz.x, pyz.y));
            let [cy, cz] = self.capture;
            return mpc::guard_iter_two_beams(
                &model,
                plan,
                self.tail,
                lit(self.dt_s),
                [self.capture_roll, cy, cz],
                beam2,
                self.rho,
                self.theta_max,
            );
        }
        if self.mpc_enabled && !self.hold_only {
            self.refresh_plan(t_s);
            let model = Self::pitch_yaw_models(next);
            // Sample 0 is the excitation applied this step; the rest come
            // from the ring in time order.
            let plan = self.cached_plan(Vector2::new(alpha_exc.y, alpha_exc.z), self.horizon);
            decision = mpc::guard_iter(
                &model,
                plan,
                self.tail,
                lit(self.dt_s),
                self.capture,
                self.rho,
                self.theta_max,
            );
        }
        decision
    }

    /// Whether a guard ran this step (see [`Maneuver::guard_decision`]).
    fn guarded(&self) -> bool {
        self.mpc_enabled && !self.hold_only
    }

    /// The MPC predicts from a loop as it stands after this step's
    /// measurement update, so that its prediction starts where the
    /// controller does.
    fn axis_model(a: &AxisLoop<T>) -> AxisModel<T> {
        AxisModel {
            theta: a.theta,
            omega: a.omega,
            theta_ref: a.theta_ref,
            omega_ref: a.omega_ref,
            kp: a.kp,
            kd: a.kd,
        }
    }

    /// [`Maneuver::pitch_yaw_models`] with roll first, for two telescopes.
    fn axis_models(next: &[AxisLoop<T>; 3]) -> [AxisModel<T>; 3] {
        next.each_ref().map(Self::axis_model)
    }

    /// Pitch and yaw's models, for one telescope.
    fn pitch_yaw_models(next: &[AxisLoop<T>; 3]) -> [AxisModel<T>; 2] {
        let [_, pitch, yaw] = next;
        [Self::axis_model(pitch), Self::axis_model(yaw)]
    }

    /// The excitation fed forward and driving the references: pitch and
    /// yaw at the MPC's scale, or the capture back to the LOS once it found
    /// no admissible scale; with one telescope roll is outside the cone and
    /// keeps its full excitation (none when holding), with two it tilts the
    /// second beam and is scaled and captured like the others.
    fn guarded_excitation(
        &self,
        next: &[AxisLoop<T>; 3],
        alpha_exc: &Vector3<T>,
        decision: &mpc::MpcDecision<T>,
        pause: bool,
    ) -> Vector3<T> {
        let [sy, sz] = decision.axis_scale;
        let roll_scale = if self.hold_only || pause {
            T::zero()
        } else {
            T::one()
        };
        let (ey, ez) = if decision.stopped {
            (
                next[1].capture_accel(self.capture[0]),
                next[2].capture_accel(self.capture[1]),
            )
        } else {
            (alpha_exc.y * sy, alpha_exc.z * sz)
        };
        let ex = match self.beam2_f64 {
            None => alpha_exc.x * roll_scale,
            Some(_) if self.hold_only => T::zero(),
            Some(_) if decision.stopped => next[0].capture_accel(self.capture_roll),
            Some(_) => alpha_exc.x * decision.roll_scale,
        };
        Vector3::new(ex, ey, ez)
    }

    /// Each axis' loop closes on its own estimate around the excitation it
    /// feeds forward; for [`RECOVERY_S`] after a thruster fault pitch and
    /// yaw close at [`RECOVERY_BANDWIDTH_RAD_S`] instead: the fault turned
    /// the beam for the samples it took to find it, and at the nominal
    /// 0.4 rad/s the rate it left (about 2e-8 rad/s) would carry the beam
    /// some 50 nrad out before the loop brought it back.
    fn commanded_accel(
        &self,
        next: &[AxisLoop<T>; 3],
        exc: &Vector3<T>,
        fault_t_s: Option<f64>,
        t_s: f64,
    ) -> Vector3<T> {
        let recovering = fault_t_s.is_some_and(|t0| t_s < t0 + RECOVERY_S)
            || self.recover_until_s.is_some_and(|t| t_s < t);
        if recovering {
            let wn = lit::<T>(RECOVERY_BANDWIDTH_RAD_S);
            let kp = wn * wn;
            let kd = lit::<T>(2.0 * self.damping) * wn;
            // With a second telescope roll tilts a beam, and recovers too.
            let roll = if self.beam2_f64.is_some() {
                next[0].command_with(exc.x, kp, kd)
            } else {
                next[0].command(exc.x)
            };
            Vector3::new(
                roll,
                next[1].command_with(exc.y, kp, kd),
                next[2].command_with(exc.z, kp, kd),
            )
        } else {
            Vector3::new(
                next[0].command(exc.x),
                next[1].command(exc.y),
                next[2].command(exc.z),
            )
        }
    }

    /// Rate relative to inertial: the LOS frame turns at the orbit rate
    /// about the plane normal; the gyroscopic torque is fed forward.
    fn gyroscopic_torque(
        &self,
        next: &[AxisLoop<T>; 3],
        uq: &nalgebra::UnitQuaternion<T>,
    ) -> Vector3<T> {
        let n_b = uq.inverse_transform_vector(&self.n_inertial);
        let w = n_b * self.orbit_rate + Vector3::new(next[0].omega, next[1].omega, next[2].omega);
        w.cross(&(self.j * w))
    }

    /// The force excitation is sampled at mid-step, like the torque one
    /// ([`Maneuver::excitation_alpha`]), and is off when holding.
    fn planned_force(&self, t_s: f64) -> Vector3<T> {
        if self.hold_only {
            Vector3::zeros()
        } else {
            vec3_from_f64::<T>(
                self.cfg_plan
                    .force_n(t_s - self.plan_delay_s + 0.5 * self.dt_s),
            )
        }
    }

    /// The command frame reports what the thrusters will actually produce
    /// (the allocation's wrench, not the wanted one), since that is what
    /// the estimator must be fed; the margin is NaN when no MPC ran (MPC
    /// off, or holding).
    fn output(
        &self,
        al: &allocation::Allocation<T>,
        decision: &mpc::MpcDecision<T>,
    ) -> ManeuverOutput {
        let thrust_n = thrusts_f64(&al.forces_n);
        let margin = if self.guarded() {
            to_f64(decision.predicted_margin_rad)
        } else {
            f64::NAN
        };
        ManeuverOutput {
            thrust_n,
            n_thrusters: u8::try_from(al.count).unwrap_or(u8::MAX),
            torque_cmd_nm: vec3_to_f64(&al.torque_nm),
            force_cmd_n: vec3_to_f64(&al.force_n),
            n_firing: al.n_firing,
            excitation_scale: to_f64(decision.scale),
            axis_scale: [
                to_f64(decision.roll_scale),
                to_f64(decision.axis_scale[0]),
                to_f64(decision.axis_scale[1]),
            ],
            predicted_margin_rad: margin,
            saturated: al.saturated,
            excitation_stopped: decision.stopped,
            new_fault: None,
            fault_hold: false,
            next: None,
        }
    }
}

/// The thrusts for a wanted wrench when a stuck-on thruster gives
/// `stuck` (force, torque) whatever it is told: the rest is allocated
/// (warm-started from `warm`), and the result is the whole wrench flown.
fn allocate_around_stuck<T: RealField + Copy>(
    alloc: &Allocator<T>,
    stuck: (Vector3<T>, Vector3<T>),
    force_n: &Vector3<T>,
    torque_nm: &Vector3<T>,
    warm: &mut WarmStart<T>,
) -> Result<allocation::Allocation<T>, AllocationError> {
    let mut al = alloc.allocate_warm(&(force_n - stuck.0), &(torque_nm - stuck.1), warm)?;
    al.force_n += stuck.0;
    al.torque_nm += stuck.1;
    Ok(al)
}

/// Per-thruster forces at the f64 boundary.
fn thrusts_f64<T: RealField + Copy>(forces_n: &[T; MAX_THRUSTERS]) -> [f64; MAX_THRUSTERS] {
    let mut thrust_n = [0.0; MAX_THRUSTERS];
    for (o, f) in thrust_n.iter_mut().zip(forces_n.iter()) {
        *o = to_f64(*f);
    }
    thrust_n
}

/// What the next step's command is built from besides the predicted
/// state: this step's MPC decision and mode, and the allocator in force.
struct NextInputs<'a, T: RealField + Copy> {
    decision: &'a mpc::MpcDecision<T>,
    pause: bool,
    fault_t_s: Option<f64>,
    /// The step the command is for, s.
    t_s: f64,
    gyro_torque: Vector3<T>,
    alloc: &'a Allocator<T>,
    stuck: (Vector3<T>, Vector3<T>),
}

/// The wire's view of the next step's command.
fn next_output<T: RealField + Copy>(al: &allocation::Allocation<T>) -> NextCommand {
    NextCommand {
        thrust_n: thrusts_f64(&al.forces_n),
        torque_cmd_nm: vec3_to_f64(&al.torque_nm),
        force_cmd_n: vec3_to_f64(&al.force_n),
        n_firing: al.n_firing,
    }
}

/// Concrete f32 and f64 instances keep the generic code honest in no_std
/// builds (docs/design.md, "Build notes").
pub type ManeuverF32 = Maneuver<f32>;
/// See [`ManeuverF32`].
pub type ManeuverF64 = Maneuver<f64>;

/// A concrete use of both widths (compiled into the library).
pub fn build_both(cfg: &ManeuverConfig) -> Result<(ManeuverF32, ManeuverF64), ManeuverError> {
    Ok((Maneuver::new(cfg)?, Maneuver::new(cfg)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cached_plan_is_the_plan_recomputed_from_scratch() -> Result<(), ManeuverError> {
        // Three cosines with incommensurate periods, switched on at
        // different times; steps in sequence, then a time jump (rebuild).
        let cos = |amplitude: f64, period_s: f64, start_s: f64| Channel {
            waveform: Waveform::Cosine,
            amplitude,
            period_s,
            start_s,
            ..Channel::OFF
        };
        let mut plan = ExcitationPlan::NONE;
        plan.torque = [
            cos(2e-4, 16.0, 0.0),
            cos(1e-4, 1.7, 0.35),
            cos(8e-5, 1.27, 2.0),
        ];
        let mut m = Maneuver::<f64>::new(&ManeuverConfig::paper(plan))?;
        let h = m.horizon;
        assert!(h > 2);
        let times = (0..200)
            .map(|k| f64::from(k) * 0.1)
            .chain([50.0, 50.1, 50.2]);
        for t in times {
            m.refresh_plan(t);
            let a0 = m.excitation_alpha(t);
            let got: heapless::Vec<Vector2<f64>, MAX_HORIZON> =
                m.cached_plan(Vector2::new(a0.y, a0.z), h).collect();
            assert_eq!(got.len(), h);
            for (j, g) in got.iter().enumerate() {
                let a = m.excitation_alpha(t + 0.1 * j as f64);
                let want = Vector2::new(a.y, a.z);
                assert!(
                    (g - want).norm() <= 1e-9 * want.norm() + 1e-30,
                    "t {t} j {j}: {g} vs {want}"
                );
            }
        }
        Ok(())
    }
}
