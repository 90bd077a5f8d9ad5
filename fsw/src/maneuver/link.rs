//! Link recovery: what the thrusters flew when frames were lost on the
//! link ([`protocol::Flown`]), the steps no sensor frame closed, the plan
//! delay a step flown with nothing leaves, and a configuration that
//! arrives while its plan already runs.

use nalgebra::{Matrix3, RealField, Vector3};

use super::allocation::{Allocation, MAX_THRUSTERS};
use super::control::AxisLoop;
use super::excitation::{ExcitationPlan, Waveform};
use super::interface::ManeuverInput;
use crate::math::lit;

/// How long a maneuver configured mid-plan (after a restart, its state
/// lost) only holds before the plan's channels open again, s: the
/// observers start from nothing and need a few time constants (about
/// 2.5 s each at 0.4 rad/s) before the MPC can trust their prediction.
pub const RESTART_SETTLE_S: f64 = 20.0;

/// Most time the observers are carried over when sensor frames were lost
/// on the link, s: past that the model of what the thrusters did is a
/// guess, and the measurements take over.
pub const MAX_CATCH_UP_S: f64 = 60.0;

/// How long pitch and yaw close at [`super::RECOVERY_BANDWIDTH_RAD_S`] after a
/// step the thrusters flew with nothing (its command lost on the link), s.
pub const LINK_RECOVERY_S: f64 = 5.0;

/// How long the excitation stays off after the thrusters flew a command's
/// brake or hold ([`protocol::Flown::Brake`], [`protocol::Flown::Hold`]),
/// s: the hold left the body at rest where the plan had it moving, so the
/// references are captured back to the line of sight over that time and
/// the plan opens again at a whole period with its ramp (as after a
/// restart, [`RESTART_SETTLE_S`], but with the observers still good).
pub const LINK_HOLD_SETTLE_S: f64 = LINK_RECOVERY_S;

/// The link recovery's state.
#[derive(Debug, Clone)]
pub(super) struct LinkRecovery<T: RealField + Copy> {
    /// The last step taken, for the steps a lost frame changed.
    pub(super) last_step: Option<LastStep<T>>,
    /// Pitch and yaw close at the recovery bandwidth until then, s:
    /// configured mid-plan, or a step flown with nothing.
    pub(super) recover_until_s: Option<f64>,
    /// How far the plan runs behind the clock, s: a step the thrusters
    /// flew with nothing (its command and the plan for it lost on the
    /// link) skipped that step's excitation, and the plan resumes where it
    /// stopped (see [`LinkRecovery::catch_up`]).
    pub(super) plan_delay_s: f64,
    /// Control step, s.
    pub(super) dt_s: f64,
    /// The last step whose command the thrusters are known to have taken
    /// (a sensor frame said `Command` for it), and its fallback: what the
    /// steps after it flew while no command came.
    pub(super) anchor: Option<(f64, Fallback<T>)>,
    /// The excitation is off until then, s (a brake or hold flew).
    pub(super) paused_until_s: Option<f64>,
}

/// What a command has the thrusters fly two steps after it and then up to
/// [`protocol::FALLBACK_STEPS`] after it, should the commands after it be
/// lost.
#[derive(Debug, Clone, Copy)]
pub(super) struct Fallback<T: RealField + Copy> {
    pub(super) brake: Planned<T>,
    pub(super) hold: Planned<T>,
}

impl<T: RealField + Copy> Fallback<T> {
    /// What flies `age` steps after its command, from the second on.
    fn at(&self, age: f64) -> Option<Planned<T>> {
        if age < 1.5 {
            None
        } else if age < f64::from(protocol::BRAKE_STEPS) + 1.5 {
            Some(self.brake)
        } else if age < f64::from(protocol::FALLBACK_STEPS) + 0.5 {
            Some(self.hold)
        } else {
            None
        }
    }
}

/// The link's part of a step ([`LinkRecovery::catch_up_link`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct CatchUp<T: RealField + Copy> {
    /// What flew over the interval this sample closes, when it was not
    /// the command.
    pub(super) flew: Option<Planned<T>>,
    /// Until when pitch and yaw are to close at the recovery bandwidth,
    /// s (set once the guard has run).
    pub(super) recover_until_s: Option<f64>,
    /// The plan was put behind: the guard's plan cache is stale.
    pub(super) plan_moved: bool,
    /// A command's brake or hold flew: the plan is to open again later.
    pub(super) held: bool,
}

/// What a step commanded, or planned for the step after it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Planned<T: RealField + Copy> {
    /// Acceleration applied and fed forward, rad/s^2.
    pub(super) applied_rad_s2: Vector3<T>,
    pub(super) exc_rad_s2: Vector3<T>,
    /// Net force, N, and the thrusts, N.
    pub(super) force_n: Vector3<T>,
    pub(super) thrust_n: [T; MAX_THRUSTERS],
}

impl<T: RealField + Copy> Planned<T> {
    /// What the allocation `al` flies with the acceleration `applied`
    /// and the excitation `exc`.
    pub(super) fn of(
        applied_rad_s2: Vector3<T>,
        exc_rad_s2: Vector3<T>,
        al: &Allocation<T>,
    ) -> Self {
        Self {
            applied_rad_s2,
            exc_rad_s2,
            force_n: al.force_n,
            thrust_n: al.forces_n,
        }
    }
}

/// What the last step commanded, kept so that the observers and the fault
/// monitor follow what the thrusters really flew when a frame was lost on
/// the link (see [`protocol::Flown`]): its own command, the one planned
/// for its interval by the step before (`alt`), the one it planned for
/// the interval after (`next`), or nothing (the gyroscopic term alone).
#[derive(Debug, Clone, Copy)]
pub(super) struct LastStep<T: RealField + Copy> {
    pub(super) t_s: f64,
    pub(super) commanded: Planned<T>,
    pub(super) alt: Option<Planned<T>>,
    pub(super) next: Option<Planned<T>>,
    /// Its brake and hold.
    pub(super) fallback: Option<Fallback<T>>,
    /// With no thrust, rad/s^2.
    pub(super) free_rad_s2: Vector3<T>,
}

/// Control steps between two samples that no sensor frame closed (lost on
/// the link), at most [`MAX_CATCH_UP_S`] of them (the nearest whole number
/// of steps: 600 at 10 Hz).
pub fn missed_steps(t_last_s: f64, t_s: f64, dt_s: f64) -> u32 {
    let steps = libm::round((t_s - t_last_s) / dt_s);
    if steps > 1.0 {
        (steps - 1.0).min(libm::round(MAX_CATCH_UP_S / dt_s)) as u32
    } else {
        0
    }
}

impl<T: RealField + Copy> LinkRecovery<T> {
    /// Nothing lost yet, nothing to recover from, for control step `dt_s`.
    pub(super) fn new(dt_s: f64) -> Self {
        Self {
            last_step: None,
            recover_until_s: None,
            plan_delay_s: 0.0,
            dt_s,
            anchor: None,
            paused_until_s: None,
        }
    }

    /// A configuration that arrives while its plan already runs (the
    /// first sensor frame is later than a channel's start: a restart lost
    /// the state) holds first: every channel opens again at a whole period
    /// [`RESTART_SETTLE_S`] or more later ([`ExcitationPlan::start_no_earlier_than`]),
    /// and meanwhile pitch and yaw close at [`super::RECOVERY_BANDWIDTH_RAD_S`]:
    /// the observers start from rest while the body still moves with the
    /// excitation it was flying, and at the nominal bandwidth that rate
    /// carried the beam to 24 nrad.
    /// A function of the first sample's time only, so that a first step
    /// that fails and the one after it open the plan alike. Returns
    /// whether `plan` moved (the guard's plan cache is stale then).
    pub(super) fn open_plan_late(&mut self, plan: &mut ExcitationPlan, t0_s: f64) -> bool {
        let running = plan
            .shapes()
            .any(|(_, c)| c.waveform != Waveform::Off && c.start_s < t0_s);
        if running {
            plan.start_no_earlier_than(t0_s + RESTART_SETTLE_S);
            self.recover_until_s = Some(t0_s + RESTART_SETTLE_S);
        }
        running
    }

    /// Make the observers follow what the thrusters flew since the last
    /// sample ([`protocol::Flown`], newest first in `flown`) when it was
    /// not what that sample commanded: its interval flew the step before's
    /// plan for it, the last command taken's brake or hold, or nothing; a
    /// step no sensor frame closed (lost on the link) flew the fallback of
    /// the last command taken by its age, or nothing. Steps further back
    /// than the frame tells are taken to have flown what the thrusters
    /// fly when nothing is lost. Counts the steps flown with nothing in
    /// `skipped` and with a brake or hold in `held`; returns what flew
    /// over the interval this sample closes, when it was not the command
    /// (for the fault monitor), and moves the anchor (the last command
    /// taken) when the frame says the last one was.
    pub(super) fn catch_up(
        &mut self,
        next: &mut [AxisLoop<T>; 3],
        t_s: f64,
        flown: &[protocol::Flown; protocol::FLOWN_HISTORY],
        counts: &mut (u32, u32),
    ) -> Option<Planned<T>> {
        use protocol::Flown;
        // By reference: a copy of the last step (five plans, about 1 KB in
        // f64) cost more than most of what is read of it.
        let last = self.last_step.as_ref()?;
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
        let closing_said = said(0).unwrap_or(Flown::Command);
        if closing_said == Flown::Command {
            self.anchor = last.fallback.map(|f| (last.t_s, f));
        }
        // The fallback of the last command taken `age` steps after it,
        // for an interval starting at `t0_s`.
        let dt_s = self.dt_s;
        let anchor = self.anchor.as_ref();
        let fallback_at = |t0_s: f64| anchor.and_then(|(ta, f)| f.at((t0_s - *ta) / dt_s));
        let mut closing = match closing_said {
            Flown::Command => None,
            Flown::Next => Some(last.alt.unwrap_or(nothing)),
            Flown::Brake | Flown::Hold => {
                counts.1 += 1;
                Some(fallback_at(last.t_s).unwrap_or(nothing))
            }
            Flown::Nothing => {
                counts.0 += 1;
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
            let t0_s = last.t_s + f64::from(j) * self.dt_s;
            let planned = match said(j) {
                Some(Flown::Nothing) => None,
                Some(Flown::Next) | None if j == 1 && closing_said == Flown::Command => last.next,
                Some(Flown::Brake | Flown::Hold) | None => {
                    let f = fallback_at(t0_s);
                    counts.1 += u32::from(f.is_some());
                    f
                }
                Some(_) => None,
            };
            let flew = planned.unwrap_or_else(|| {
                counts.0 += 1;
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

    /// The link's part of a step: carry the observers over what the
    /// thrusters flew since the last sample ([`LinkRecovery::catch_up`]),
    /// and put the plan behind by the steps flown with nothing.
    pub(super) fn catch_up_link(
        &mut self,
        next: &mut [AxisLoop<T>; 3],
        input: &ManeuverInput,
    ) -> CatchUp<T> {
        let mut counts = (0u32, 0u32);
        let flew = self.catch_up(next, input.t_s, &input.flown, &mut counts);
        let (skipped, held) = counts;
        // Steps flown with nothing put the plan behind by as much: the
        // references stopped with the thrusters, and the excitation takes
        // up where it stopped, so no half of a couple goes missing (at the
        // loop's bandwidth alone that half, 2e-8 rad/s, carried the beam
        // 85 nrad out).
        let plan_delay_s = self.plan_delay_s + f64::from(skipped) * self.dt_s;
        let recover_until_s = if skipped > 0 {
            self.plan_delay_s = plan_delay_s;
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
        let recover_until_s = if held > 0 {
            // The hold took the body to rest off the plan: pitch and yaw
            // close fast while the references are captured back.
            let until = input.t_s + LINK_HOLD_SETTLE_S;
            Some(recover_until_s.map_or(until, |t| t.max(until)))
        } else {
            recover_until_s
        };
        CatchUp {
            flew,
            recover_until_s,
            plan_moved: skipped > 0,
            held: held > 0,
        }
    }

    /// Keep what the step at `t_s` commanded and planned for the step
    /// after, for the next sample to follow what really flew (`j_inv`:
    /// the inverse inertia, for the acceleration with no thrust).
    pub(super) fn remember_step(
        &mut self,
        j_inv: &Matrix3<T>,
        t_s: f64,
        commanded: Planned<T>,
        next: Planned<T>,
        fallback: Fallback<T>,
        gyro_torque: Vector3<T>,
    ) {
        let alt = self.last_step.as_ref().and_then(|l| {
            let consecutive = missed_steps(l.t_s, t_s, self.dt_s) == 0 && t_s > l.t_s;
            if consecutive {
                l.next
            } else {
                None
            }
        });
        self.last_step = Some(LastStep {
            t_s,
            commanded,
            alt,
            next: Some(next),
            fallback: Some(fallback),
            free_rad_s2: -(*j_inv * gyro_torque),
        });
    }
}
