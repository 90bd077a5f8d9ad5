#![deny(clippy::indexing_slicing)]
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

//! The maneuver is carved by job, each in its own module with its own
//! state, and [`Maneuver`] composes them: `setup` (building it from the
//! configuration), `link` (link recovery), `observers` (the attitude
//! observers and their history), `fault` (the response to the fault
//! monitor), `guard` (driving the MPC guard) and `predict` (the command
//! for the step after).

pub mod allocation;
pub mod control;
pub mod excitation;
pub mod fdir;
pub mod mpc;
pub mod pointing;

mod fault;
mod guard;
mod link;
mod observers;
mod predict;
mod setup;

use nalgebra::{Matrix3, RealField, Vector3};

use crate::math::{all_finite, lit, quat_from_scalar_last, to_f64, vec3_from_f64, vec3_to_f64};
pub use allocation::{
    default_layout, AllocationError, Allocator, ThrusterSpec, WarmStart, MAX_THRUSTERS,
};
use control::{roll_error_rad, AxisLoop};
pub use excitation::{Channel, ExcitationPlan, Waveform};
use fault::{allocate_around_stuck, in_force};
pub use fault::{RECOVERY_BANDWIDTH_RAD_S, RECOVERY_S};
use heapless::Vec;
pub use link::missed_steps;
use link::Planned;
use observers::ObserverStep;
pub use observers::RESUME_SETTLE_S;
pub use predict::NextCommand;
use predict::{next_output, NextInputs};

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
    /// The second telescope's `cos a`, `sin a` (`None`: one telescope),
    /// in f64 for the roll measurement made at the boundary
    /// ([`Maneuver::beam2`] gives them in `T` for the guard).
    beam2_f64: Option<(f64, f64)>,
    hold_only: bool,
    damping: f64,
    /// The allocation's noise weights in force, and its warm start (valid
    /// for these weights only).
    weights: [f64; 3],
    warm: WarmStart<T>,
    guard: guard::Guard<T>,
    link: link::LinkRecovery<T>,
    fault: fault::FaultResponse<T>,
    obs: observers::Observers<T>,
    predict: predict::CommandPrediction<T>,
}

impl<T: RealField + Copy> Maneuver<T> {
    /// Build from the configuration.
    pub fn new(cfg: &ManeuverConfig) -> Result<Self, ManeuverError> {
        Self::prepare(cfg).map(|p| Self::from_prepared(cfg, p))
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

    /// The net force (N), torque about the nominal COM (N m) and firing
    /// count of per-thruster commands (N) this maneuver did not compute
    /// (a recorded command, `Onboard::estimation_only`), in the float type
    /// and by the sum its own allocation reports them with: for a command
    /// it did compute they are bit for bit the ones it reported.
    pub fn commanded_wrench(&self, thrust_n: &[f64; MAX_THRUSTERS]) -> ([f64; 3], [f64; 3], u8) {
        let forces_n = thrust_n.map(lit::<T>);
        let (force, torque) = self.alloc.wrench(&forces_n);
        let firing = forces_n
            .iter()
            .take(self.alloc.count())
            .filter(|f| **f > T::zero())
            .count();
        (
            vec3_to_f64(&force),
            vec3_to_f64(&torque),
            u8::try_from(firing).unwrap_or(u8::MAX),
        )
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
                    .torque_nm(t_s - self.link.plan_delay_s + 0.5 * self.dt_s),
            )
    }

    /// One control step. On error nothing changes (but for the plan
    /// cache, which is a memo of a function of time).
    pub fn step(&mut self, input: &ManeuverInput) -> Result<ManeuverOutput, ManeuverError> {
        // A function of the first sample's time alone, so it stays when
        // the step fails (the next first step then finds nothing to open).
        if self.link.last_step.is_none() {
            self.open_plan_late(input.t_s);
        }
        // What a step sets before it can fail goes back when it does.
        let (delay_s, recover_until_s) = (self.link.plan_delay_s, self.link.recover_until_s);
        let out = self.step_inner(input);
        if out.is_err() {
            self.link.recover_until_s = recover_until_s;
            if self.link.plan_delay_s != delay_s {
                self.link.plan_delay_s = delay_s;
                self.guard.plan_cache.t_s = None;
            }
        }
        out
    }

    fn step_inner(&mut self, input: &ManeuverInput) -> Result<ManeuverOutput, ManeuverError> {
        Self::check_input(input)?;
        let (uq, star_roll) = self.attitude(&input.star_q_bn)?;
        // Work on a copy so that an error leaves the state untouched.
        let mut next = self.axes;
        let (flew, recover_until_s) = self.catch_up_link(&mut next, input);
        let sensed = self.observe(&mut next, star_roll, input);
        // The fault response below changes the allocator, so a fault is
        // acted on only once this step cannot fail any more; the monitor
        // works on a copy until then.
        let (monitor, new_fault) = self.monitor_step(input, flew.as_ref(), sensed.innovation);
        if let Some(d) = new_fault {
            let departure_n = monitor.last_departure_n();
            self.replay_observers(&mut next, &d, &sensed.meas_rad, sensed.valid, &departure_n);
        }
        let fault_t_s = monitor.detected_t_s();
        // Excitation pauses without the attitude sensors and stops for good
        // on a thruster fault: the references are captured back to the LOS.
        let pause = sensed.paused_until_s.is_some_and(|t| input.t_s < t) || fault_t_s.is_some();
        let (decision, exc) = self.guarded_step(&next, pause, input.t_s);
        self.link.recover_until_s = recover_until_s;
        let gyro_torque = self.gyroscopic_torque(&next, &uq);
        let wanted = self.wanted_wrench(&next, &exc, pause, fault_t_s, input.t_s, gyro_torque);
        let (realloc, al) = self.allocate_step(new_fault.as_ref(), input.t_s, &wanted)?;
        let applied = self.j_inv * (al.torque_nm - gyro_torque);
        let history_step = ObserverStep::new(input.t_s, &sensed, &monitor, &next, applied);
        for ((ax, a_app), a_exc) in next.iter_mut().zip(applied.iter()).zip(exc.iter()) {
            ax.propagate(*a_app, *a_exc);
        }
        let (alloc, stuck) = in_force(&self.alloc, self.fault.stuck_wrench, &realloc);
        let (planned_next, al_next) = self.next_command(
            &next,
            &NextInputs {
                decision: &decision,
                pause,
                fault_t_s,
                t_s: input.t_s + self.dt_s,
                gyro_torque,
                alloc,
                stuck,
            },
        )?;
        self.record_history(history_step);
        self.axes = next;
        self.fault.monitor = monitor;
        self.obs.paused_until_s = sensed.paused_until_s;
        let commanded = Planned::of(applied, exc, &al);
        self.remember_step(input.t_s, commanded, planned_next, gyro_torque);
        self.keep_fault_response(realloc, &al);
        let mut out = self.output(&al, &decision);
        out.next = Some(next_output(&al_next));
        out.new_fault = new_fault;
        out.fault_hold = fault_t_s.is_some();
        Ok(out)
    }

    /// This step's thrusts for the wanted wrench `(force, torque)`, with
    /// the noise weights of its windows and the allocator a new fault
    /// leaves, built aside ([`Maneuver::fault_allocator`]) and returned
    /// for the caller to keep once the step cannot fail any more.
    fn allocate_step(
        &mut self,
        new_fault: Option<&fdir::Detection>,
        t_s: f64,
        (wanted_force, wanted_torque): &(Vector3<T>, Vector3<T>),
    ) -> Result<(Option<fault::Realloc<T>>, allocation::Allocation<T>), ManeuverError> {
        self.set_weights(t_s);
        // Only a new fault changes the allocator; it is built aside so that
        // an error leaves the old one in place.
        let realloc = self.fault_allocator(new_fault)?;
        // A kept basis may fire the failed thruster (the warm start is a
        // memo: resetting it changes no answer).
        if new_fault.is_some() {
            self.forget_warm_starts();
        }
        let (alloc, stuck) = in_force(&self.alloc, self.fault.stuck_wrench, &realloc);
        let al = allocate_around_stuck(alloc, stuck, wanted_force, wanted_torque, &mut self.warm)?;
        Ok((realloc, al))
    }

    /// Forget both allocations' warm starts: a kept basis holds for the
    /// costs and the thrusters it was found with only.
    fn forget_warm_starts(&mut self) {
        self.warm = WarmStart::default();
        *self.predict.warm_next.get_mut() = WarmStart::default();
    }

    /// The wrench wanted of the thrusters (force, torque about the nominal
    /// COM) for the excitation `exc` let through and the loops' state
    /// `next`: the commanded acceleration with the gyroscopic torque fed
    /// forward, and the planned force unless paused.
    fn wanted_wrench(
        &self,
        next: &[AxisLoop<T>; 3],
        exc: &Vector3<T>,
        pause: bool,
        fault_t_s: Option<f64>,
        t_s: f64,
        gyro_torque: Vector3<T>,
    ) -> (Vector3<T>, Vector3<T>) {
        let acc = self.commanded_accel(next, exc, fault_t_s, t_s);
        let wanted_torque = self.j * acc + gyro_torque;
        let wanted_force = if pause {
            Vector3::zeros()
        } else {
            self.planned_force(t_s)
        };
        (wanted_force, wanted_torque)
    }

    /// The noise weights of the windows running over this step (none when
    /// holding), given to the allocator when they change.
    fn set_weights(&mut self, t_s: f64) {
        let w = if self.hold_only {
            [0.0; 3]
        } else {
            self.cfg_plan
                .noise_weights(t_s - self.link.plan_delay_s + 0.5 * self.dt_s)
        };
        if w != self.weights {
            self.alloc.set_noise_weights(&w);
            self.forget_warm_starts();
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
            || self.link.recover_until_s.is_some_and(|t| t_s < t);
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
                    .force_n(t_s - self.link.plan_delay_s + 0.5 * self.dt_s),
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

/// Per-thruster forces at the f64 boundary.
fn thrusts_f64<T: RealField + Copy>(forces_n: &[T; MAX_THRUSTERS]) -> [f64; MAX_THRUSTERS] {
    let mut thrust_n = [0.0; MAX_THRUSTERS];
    for (o, f) in thrust_n.iter_mut().zip(forces_n.iter()) {
        *o = to_f64(*f);
    }
    thrust_n
}
