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
//! for the step after). Each job's methods are on its own state and take
//! what they need of the rest as arguments; what they all share (the
//! configuration, a step's input and output, the errors) is the leaf
//! `interface`. No job imports this module.

pub mod allocation;
pub mod control;
pub mod excitation;
pub mod fdir;
pub mod mpc;
pub mod pointing;

mod couples;
mod fault;
mod guard;
mod interface;
mod knowledge;
mod link;
mod observers;
mod predict;
mod setup;
mod tube;

use nalgebra::{Matrix3, RealField, Vector3};

use crate::math::{all_finite, lit, quat_from_scalar_last, to_f64, vec3_from_f64, vec3_to_f64};
use crate::time::{missed_steps_ns, ns_from_s, single, Instant};
pub use allocation::{
    default_layout, AllocationError, Allocator, ThrusterSpec, WarmStart, MAX_THRUSTERS,
};
use control::{roll_error_rad, AxisLoop};
use couples::Couples;
pub use excitation::{Channel, ExcitationPlan, Waveform};
use fault::{allocate_around_stuck, in_force, FaultResponse};
pub use fault::{RECOVERY_BANDWIDTH_RAD_S, RECOVERY_S};
use guard::{Guard, PlanCache};
#[cfg(test)]
pub(crate) use interface::single_not_above;
use interface::{thrusts_f64, thrusts_single};
pub use interface::{ManeuverConfig, ManeuverError, ManeuverInput, ManeuverOutput, NextCommand};
pub use link::missed_steps;
pub(crate) use link::MAX_CATCH_UP_S;
use link::{CatchUp, Fallback, LinkRecovery, Planned};
pub use observers::RESUME_SETTLE_S;
use observers::{ObserverStep, Observers};
use predict::{next_output, CommandPrediction, NextInputs};
use setup::Prepared;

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
    /// The second telescope's `cos a`, `sin a` (`None`: one telescope):
    /// with it roll recovers like pitch and yaw.
    beam2_f64: Option<(f64, f64)>,
    hold_only: bool,
    damping: f64,
    /// The allocation's noise weights in force, and its warm start (valid
    /// for these weights only).
    weights: [f64; 3],
    warm: WarmStart<T>,
    /// The pure couples of `alloc` (the brake and hold are built of them).
    couples: Couples<T>,
    guard: Guard<T>,
    link: LinkRecovery<T>,
    fault: FaultResponse<T>,
    obs: Observers<T>,
    predict: CommandPrediction<T>,
}

/// [`missed_steps`] between two sensor frames' times, ns: in f64 on their
/// seconds (the f64 build's numbers as they were), in f32 in integer
/// nanoseconds ([`missed_steps_ns`]), with no software double.
pub fn missed_steps_between<T>(t_last_ns: u64, t_ns: u64, dt_s: f64) -> u32 {
    if single::<T>() {
        let ns = |t: u64| i64::try_from(t).unwrap_or(i64::MAX);
        let (dt_ns, max_ns) = (ns_from_s(dt_s), ns_from_s(MAX_CATCH_UP_S));
        missed_steps_ns(ns(t_last_ns), ns(t_ns), dt_ns, max_ns)
    } else {
        missed_steps(t_last_ns as f64 * 1e-9, t_ns as f64 * 1e-9, dt_s)
    }
}

/// Excitation acceleration held over the step starting at `t`, rad/s^2,
/// of the plan `plan` run `plan_delay_s` behind the clock: the torque
/// over the inertia (`j_inv` its inverse). The waveform is sampled at the
/// middle of the step: a left-point zero-order hold of a cosine carries a
/// constant rate error `a(0) dt / 2` (1e-8 rad/s for the 2e-4 N m roll
/// cosine: 40 urad in 4000 s), the midpoint hold has none.
fn excitation_alpha_at<T: RealField + Copy>(
    j_inv: &Matrix3<T>,
    plan: &ExcitationPlan,
    plan_delay_s: f64,
    dt_s: f64,
    t: Instant,
) -> Vector3<T> {
    *j_inv * plan.torque_mid_step::<T>(t, plan_delay_s, dt_s)
}

impl<T: RealField + Copy> Maneuver<T> {
    /// Build from the configuration.
    pub fn new(cfg: &ManeuverConfig) -> Result<Self, ManeuverError> {
        Self::prepare(cfg).map(|p| Self::from_prepared(cfg, p))
    }

    /// Everything of [`Maneuver::new`] that can fail
    /// ([`setup::prepare`]); [`Maneuver::from_prepared`] cannot.
    pub(crate) fn prepare(cfg: &ManeuverConfig) -> Result<Prepared<T>, ManeuverError> {
        setup::prepare(cfg)
    }

    /// The maneuver from what [`Maneuver::prepare`] found for `cfg`.
    // Always inlined: built where the caller puts it (the configuration's
    // slot). Out of line, its 8 KB result was a temporary of the
    // configuration's frame on the target (`.ci/fsw-cost`, f32, with
    // `Link::push` also put back out of line: the configuring stack 60.0 KB
    // before, 52.7 KB after).
    #[inline(always)]
    pub(crate) fn from_prepared(cfg: &ManeuverConfig, p: Prepared<T>) -> Self {
        let beam2_f64 = setup::beam2_trig(cfg);
        Self {
            cfg_plan: cfg.plan,
            j: p.jf.map(lit),
            j_inv: p.jf_inv.map(lit),
            alloc: p.alloc,
            axes: p.axes,
            n_inertial: vec3_from_f64(cfg.plane_normal_inertial) / lit::<T>(p.nn),
            orbit_rate: lit(cfg.orbit_rate_rad_s),
            dt_s: cfg.dt_s,
            beam2_f64,
            hold_only: cfg.hold_only,
            damping: cfg.damping,
            weights: [0.0; 3],
            warm: WarmStart::default(),
            couples: p.couples,
            guard: Guard {
                theta_max: lit(cfg.theta_max_rad),
                rho: lit(cfg.theta_max_rad - cfg.mpc_margin_rad),
                inv_radius: p.inv_radius.map(|t| t.map(lit)),
                capture: p.capture.map(lit),
                capture_roll: lit(p.capture_roll),
                horizon: p.h,
                tail: p.tl,
                mpc_enabled: cfg.mpc_enabled,
                hold_only: cfg.hold_only,
                dt_s: cfg.dt_s,
                dt: Instant::from_s(cfg.dt_s),
                beam2_f64,
                plan_cache: PlanCache::empty(),
                misalloc: p.misalloc,
            },
            link: LinkRecovery::new(cfg.dt_s),
            fault: FaultResponse::new(p.monitor),
            obs: Observers::new(
                cfg,
                beam2_f64,
                &p.noise,
                [0, 1, 2].map(|k| p.jf.get((k, k)).copied().unwrap_or(f64::NAN)),
            ),
            predict: CommandPrediction::new(),
        }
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

    /// Excitation acceleration held over the step starting at `t`
    /// ([`excitation_alpha_at`]).
    fn excitation_alpha(&self, t: Instant) -> Vector3<T> {
        excitation_alpha_at(
            &self.j_inv,
            &self.cfg_plan,
            self.link.plan_delay_s,
            self.dt_s,
            t,
        )
    }

    /// The guard's part of the step at `t` ([`Guard::step`]), with the
    /// plan as flown.
    fn guarded_step(
        &mut self,
        next: &[AxisLoop<T>; 3],
        pause: bool,
        roll_on: bool,
        t: Instant,
    ) -> (mpc::MpcDecision<T>, Vector3<T>) {
        let (j_inv, plan) = (&self.j_inv, &self.cfg_plan);
        let (plan_delay_s, dt_s) = (self.link.plan_delay_s, self.dt_s);
        let alpha = |t: Instant| excitation_alpha_at(j_inv, plan, plan_delay_s, dt_s, t);
        self.guard.step(next, pause, roll_on, t, &alpha)
    }

    /// One control step. On error nothing changes (but for the plan
    /// cache, which is a memo of a function of time).
    pub fn step(&mut self, input: &ManeuverInput) -> Result<ManeuverOutput, ManeuverError> {
        // A function of the first sample's time alone, so it stays when
        // the step fails (the next first step then finds nothing to open).
        if self.link.last_step.is_none() && self.link.open_plan_late(&mut self.cfg_plan, input.t_s)
        {
            self.guard.forget_plan();
        }
        // What a step sets before it can fail goes back when it does.
        let (delay_s, recover_until_s) = (self.link.plan_delay_s, self.link.recover_until_s);
        let (anchor, paused_until_s) = (self.link.anchor, self.link.paused_until_s);
        // The plan as it was, kept only by a step that holds it
        // ([`Maneuver::hold_plan`], the one change a step makes to it): a
        // copy every step was about 190 instructions.
        let mut plan_before_hold = None;
        let out = self.step_inner(input, &mut plan_before_hold);
        if out.is_err() {
            self.link.recover_until_s = recover_until_s;
            self.link.anchor = anchor;
            if self.link.paused_until_s != paused_until_s {
                self.link.paused_until_s = paused_until_s;
                if let Some(plan) = plan_before_hold {
                    self.cfg_plan = plan;
                }
                self.guard.forget_plan();
            }
            if self.link.plan_delay_s != delay_s {
                self.link.plan_delay_s = delay_s;
                self.guard.forget_plan();
            }
        }
        out
    }

    fn step_inner(
        &mut self,
        input: &ManeuverInput,
        plan_before_hold: &mut Option<ExcitationPlan>,
    ) -> Result<ManeuverOutput, ManeuverError> {
        Self::check_input(input)?;
        let (uq, star_roll) = self.attitude(&input.star_q_bn)?;
        // Work on a copy so that an error leaves the state untouched.
        let mut next = self.axes;
        let caught = self.link.catch_up_link(&mut next, input);
        self.replan_after_loss(&caught, &mut next, input.t_s, plan_before_hold);
        let recover_until_s = caught.recover_until_s;
        let sensed = self.obs.observe(&mut next, star_roll, input);
        // The fault response below changes the allocator, so a fault is
        // acted on only once this step cannot fail any more; the monitor
        // works on a copy until then.
        let (monitor, new_fault) = self.fault.monitor_step(
            input,
            caught.flew.as_ref(),
            sensed.innovation,
            &self.alloc,
            &self.j_inv,
        );
        if let Some(d) = new_fault {
            let departure_n = monitor.last_departure_n();
            let (alloc, j_inv) = (&self.alloc, &self.j_inv);
            self.obs
                .replay(&mut next, &d, &sensed, &departure_n, alloc, j_inv);
        }
        let fault_t_s = monitor.detected_t_s();
        let (pause, roll_on) = self.pauses(sensed.paused_until_s, fault_t_s, input.t_s);
        let now = input.at();
        let (decision, exc) = self.guarded_step(&next, pause, roll_on, now);
        self.link.recover_until_s = recover_until_s;
        let gyro_torque = self.gyroscopic_torque(&next, &uq);
        let wanted = self.wanted_wrench(&next, &exc, pause, fault_t_s, now, gyro_torque);
        let (realloc, al) = self.allocate_step(new_fault.as_ref(), now, &wanted)?;
        let applied = self.j_inv * (al.torque_nm - gyro_torque);
        let history_step = ObserverStep::new(input.t_s, &sensed, &monitor, &next, applied);
        for ((ax, a_app), a_exc) in next.iter_mut().zip(applied.iter()).zip(exc.iter()) {
            ax.propagate(*a_app, *a_exc);
        }
        let (alloc, stuck) = in_force(&self.alloc, self.fault.stuck_wrench, &realloc);
        let inputs = NextInputs {
            decision: &decision,
            pause,
            roll_on,
            fault_t_s,
            t: self.next_time(input),
            gyro_torque,
            alloc,
            stuck,
        };
        let (planned_next, al_next) = self.next_command(&next, &inputs)?;
        // A new fault's allocator has its own couples.
        let fresh = realloc.as_ref().map(|(a, _)| Couples::new(a)).transpose()?;
        let couples = fresh.as_ref().unwrap_or(&self.couples);
        let (fallback, fallback_thrust_n) = self.fallback(couples, &next, &planned_next, &inputs);
        self.obs.record(history_step);
        self.axes = next;
        self.fault.monitor = monitor;
        self.obs.paused_until_s = sensed.paused_until_s;
        self.obs.carried = sensed.carried;
        self.obs.knowledge.note(&al.forces_n);
        let commanded = Planned::of(applied, exc, &al);
        self.link.remember_step(
            &self.j_inv,
            input.t_s,
            commanded,
            planned_next,
            fallback,
            gyro_torque,
        );
        self.fault.keep(&mut self.alloc, realloc, &al);
        if let Some(c) = fresh {
            self.couples = c;
        }
        let mut out = self.output(&al, &decision);
        out.next = Some(next_output(&al_next));
        out.fallback_thrust_n = Some(fallback_thrust_n);
        out.new_fault = new_fault;
        out.fault_hold = fault_t_s.is_some();
        Ok(out)
    }

    /// The next step's time: its seconds for the recovery's comparisons
    /// (f64 in both builds), its nanoseconds for the f32 excitation.
    fn next_time(&self, input: &ManeuverInput) -> Instant {
        Instant {
            s: input.t_s + self.dt_s,
            ns: input.t_ns.saturating_add(self.guard.dt.ns),
        }
    }

    /// Whether the excitation pauses at `t_s`, and whether roll's flies
    /// through the pause ([`guard::roll_flies`]): it pauses without the
    /// attitude sensors (until `sensor_paused_until_s`) and after a brake
    /// or hold (`LinkRecovery::paused_until_s`), and stops for good on a
    /// thruster fault (detected at `fault_t_s`); the references are
    /// captured back to the LOS. A brake or hold stopped roll's reference
    /// too ([`Maneuver::hold_plan`]).
    fn pauses(
        &self,
        sensor_paused_until_s: Option<f64>,
        fault_t_s: Option<f64>,
        t_s: f64,
    ) -> (bool, bool) {
        let sensor_pause = sensor_paused_until_s.is_some_and(|t| t_s < t);
        let link_pause = self.link.paused_until_s.is_some_and(|t| t_s < t);
        let pause = sensor_pause || link_pause || fault_t_s.is_some();
        let roll_on = guard::roll_flies(
            self.hold_only,
            self.beam2_f64.is_some(),
            sensor_pause,
            fault_t_s.is_some() || link_pause,
        );
        (pause, roll_on)
    }

    /// This step's thrusts for the wanted wrench `(force, torque)`, with
    /// the noise weights of its windows and the allocator a new fault
    /// leaves, built aside ([`FaultResponse::fault_allocator`]) and returned
    /// for the caller to keep once the step cannot fail any more.
    fn allocate_step(
        &mut self,
        new_fault: Option<&fdir::Detection>,
        t: Instant,
        (wanted_force, wanted_torque): &(Vector3<T>, Vector3<T>),
    ) -> Result<(Option<fault::Realloc<T>>, allocation::Allocation<T>), ManeuverError> {
        self.set_weights(t);
        // Only a new fault changes the allocator; it is built aside so that
        // an error leaves the old one in place.
        let realloc = self.fault.fault_allocator(&self.alloc, new_fault)?;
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
        self.predict.forget();
    }

    /// The command for the step after this one, should its own not come:
    /// the plan's excitation at `t_s` and the feedback on the state the
    /// observers predict for then, allocated like this step's.
    fn next_command(
        &self,
        predicted: &[AxisLoop<T>; 3],
        n: &NextInputs<'_, T>,
    ) -> Result<(Planned<T>, allocation::Allocation<T>), ManeuverError> {
        let alpha_exc = guard::paused_alpha(self.hold_only, n.pause, n.roll_on, || {
            self.excitation_alpha(n.t)
        });
        let exc = self
            .guard
            .excitation(predicted, &alpha_exc, n.decision, n.pause && !n.roll_on);
        let (wanted_force, wanted_torque) =
            self.wanted_wrench(predicted, &exc, n.pause, n.fault_t_s, n.t, n.gyro_torque);
        let al = self.predict.allocate(n, &wanted_force, &wanted_torque)?;
        let planned = Planned::of(self.j_inv * (al.torque_nm - n.gyro_torque), exc, &al);
        Ok((planned, al))
    }

    /// The plan after what the link lost (`caught`): put behind by steps
    /// flown with nothing (the guard's plan cache is stale), held after a
    /// brake or hold ([`Maneuver::hold_plan`]).
    /// The plan before the hold goes into `plan_before_hold`, for a step
    /// that fails to put back.
    fn replan_after_loss(
        &mut self,
        caught: &CatchUp<T>,
        next: &mut [AxisLoop<T>; 3],
        t_s: f64,
        plan_before_hold: &mut Option<ExcitationPlan>,
    ) {
        if caught.plan_moved {
            self.guard.forget_plan();
        }
        if caught.held {
            plan_before_hold.get_or_insert(self.cfg_plan);
            self.hold_plan(next, t_s);
        }
    }

    /// A command's brake or hold flew: the body is at rest where the plan
    /// had it moving, so the excitation stays off (its references captured
    /// back to the line of sight) for [`link::LINK_HOLD_SETTLE_S`], and the
    /// plan opens again after it at a whole period with its ramp. With one
    /// telescope nothing captures the roll reference: it is stopped where
    /// it is, so that it does not run off at the rate the hold took out.
    fn hold_plan(&mut self, next: &mut [AxisLoop<T>; 3], t_s: f64) {
        if self.beam2_f64.is_none() {
            next[0].omega_ref = T::zero();
        }
        let until = t_s + link::LINK_HOLD_SETTLE_S;
        self.link.paused_until_s = Some(self.link.paused_until_s.map_or(until, |t| t.max(until)));
        self.cfg_plan
            .start_no_earlier_than(until - self.link.plan_delay_s);
        self.guard.forget_plan();
    }

    /// What the thrusters fly should the commands after the next step's be
    /// lost ([`Fallback`]): from the state `predicted` after this step and
    /// the next step's plan `planned_next`, a brake that takes the body's
    /// rate from the line of sight out over [`protocol::BRAKE_STEPS`]
    /// steps (roll by no more than
    /// the plan's own roll acceleration, which the thrusters have), then a
    /// hold that keeps it there; both feed the disturbance and the
    /// gyroscopic torque forward and carry no excitation and no force.
    /// Both are sums of the allocator's pure couples (`couples`, found
    /// once per allocator), not solves: the allocator's own optimum for
    /// them was 76,000 instructions a step more in the f32 firmware.
    /// The references move with the body, so that the loop's error is
    /// what it was when the commands stopped; holding only, they stay on
    /// the line of sight, where nothing else would bring them back.
    fn fallback(
        &self,
        couples: &Couples<T>,
        predicted: &[AxisLoop<T>; 3],
        planned_next: &Planned<T>,
        n: &NextInputs<'_, T>,
    ) -> (Fallback<T>, [[f32; MAX_THRUSTERS]; 2]) {
        let mut after = *predicted;
        for ((ax, a_app), a_exc) in after
            .iter_mut()
            .zip(planned_next.applied_rad_s2.iter())
            .zip(planned_next.exc_rad_s2.iter())
        {
            ax.propagate(*a_app, *a_exc);
        }
        let dt = lit::<T>(self.dt_s);
        let roll_limit = planned_next.applied_rad_s2.x.abs();
        let brake_s = dt * lit::<T>(f64::from(protocol::BRAKE_STEPS));
        let mut net = Vector3::new(after[0].omega, after[1].omega, after[2].omega) / -brake_s;
        net.x = net.x.max(-roll_limit).min(roll_limit);
        // The hold takes nothing of where the brake leaves the body but
        // the disturbance (the observers' bias, which propagating them
        // leaves as it is): the brake's two steps need not be propagated.
        let bias = Vector3::new(after[0].bias, after[1].bias, after[2].bias);
        let brake = self.by_couples(couples, &net, &bias, n);
        let hold = self.by_couples(couples, &Vector3::zeros(), &bias, n);
        let thrusts = [
            thrusts_single(&brake.thrust_n),
            thrusts_single(&hold.thrust_n),
        ];
        (Fallback { brake, hold }, thrusts)
    }

    /// A step of the fallback ([`Maneuver::fallback`]) that takes the
    /// acceleration `net` out, the disturbance (`bias`) and the gyroscopic
    /// torque fed forward: the sum of the allocator's pure couples for its
    /// torque, around a stuck thruster's.
    fn by_couples(
        &self,
        couples: &Couples<T>,
        net: &Vector3<T>,
        bias: &Vector3<T>,
        n: &NextInputs<'_, T>,
    ) -> Planned<T> {
        let (stuck_force, stuck_torque) = n.stuck;
        let wanted_torque = self.j * (net - bias) + n.gyro_torque;
        // A stuck-on thruster gives its torque whatever it is told.
        let forces_n = couples.thrusts(n.alloc, &(wanted_torque - stuck_torque));
        let (force_n, torque_nm) = n.alloc.wrench(&forces_n);
        let torque_nm = torque_nm + stuck_torque;
        let applied = self.j_inv * (torque_nm - n.gyro_torque);
        let body = if self.hold_only {
            Vector3::zeros()
        } else {
            applied + bias
        };
        Planned {
            applied_rad_s2: applied,
            exc_rad_s2: body,
            force_n: force_n + stuck_force,
            thrust_n: forces_n,
        }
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
        t: Instant,
        gyro_torque: Vector3<T>,
    ) -> (Vector3<T>, Vector3<T>) {
        let acc = self.commanded_accel(next, exc, fault_t_s, t.s);
        let wanted_torque = self.j * acc + gyro_torque;
        let wanted_force = if pause {
            Vector3::zeros()
        } else {
            self.planned_force(t)
        };
        (wanted_force, wanted_torque)
    }

    /// The noise weights of the windows running over this step (none when
    /// holding), given to the allocator when they change.
    fn set_weights(&mut self, t: Instant) {
        let w = if self.hold_only {
            [0.0; 3]
        } else {
            self.cfg_plan
                .noise_weights_mid_step::<T>(t, self.link.plan_delay_s, self.dt_s)
        };
        if w != self.weights {
            self.alloc.set_noise_weights(&w);
            self.forget_warm_starts();
            self.weights = w;
        }
    }

    /// A NaN anywhere in the frame (the gyro's too, which only a dropout
    /// uses) means the frame cannot be trusted, so it is refused before
    /// any state changes.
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
    /// ([`excitation_alpha_at`]), and is off when holding.
    fn planned_force(&self, t: Instant) -> Vector3<T> {
        if self.hold_only {
            Vector3::zeros()
        } else {
            self.cfg_plan
                .force_mid_step(t, self.link.plan_delay_s, self.dt_s)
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
        let margin = if self.guard.guarded() {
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
            fallback_thrust_n: None,
        }
    }
}
