//! Command prediction: the command planned for the step after this one,
//! sent along should that step's own be lost ([`protocol::Flown::Next`]).

use core::cell::RefCell;
use nalgebra::{RealField, Vector3};

use super::allocation::{self, Allocator, WarmStart, MAX_THRUSTERS};
use super::control::AxisLoop;
use super::fault::allocate_around_stuck;
use super::link::Planned;
use super::{mpc, thrusts_f64, Maneuver, ManeuverError};
use crate::math::vec3_to_f64;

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

/// The command prediction's state.
#[derive(Debug, Clone)]
pub(super) struct CommandPrediction<T: RealField + Copy> {
    /// Warm start of the allocation of the next step's command (the
    /// excitation alternates from step to step, so it has its own). In a
    /// cell so that `next_command` (`&self`) updates it where it is: a
    /// working copy in and out was 6.4 KB moved per step in f64. It is a
    /// memo like `warm`, so a step that fails after updating it changes
    /// no answer.
    pub(super) warm_next: RefCell<WarmStart<T>>,
}

/// What the next step's command is built from besides the predicted
/// state: this step's MPC decision and mode, and the allocator in force.
pub(super) struct NextInputs<'a, T: RealField + Copy> {
    pub(super) decision: &'a mpc::MpcDecision<T>,
    pub(super) pause: bool,
    pub(super) fault_t_s: Option<f64>,
    /// The step the command is for, s.
    pub(super) t_s: f64,
    pub(super) gyro_torque: Vector3<T>,
    pub(super) alloc: &'a Allocator<T>,
    pub(super) stuck: (Vector3<T>, Vector3<T>),
}

impl<T: RealField + Copy> Maneuver<T> {
    /// The command for the step after this one, should its own not come:
    /// the plan's excitation at `t_s` and the feedback on the state the
    /// observers predict for then, allocated like this step's.
    pub(super) fn next_command(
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
        let (wanted_force, wanted_torque) =
            self.wanted_wrench(predicted, &exc, n.pause, n.fault_t_s, n.t_s, n.gyro_torque);
        // Never borrowed elsewhere (the flight software has one thread and
        // this is not re-entered); were it, a fresh memo gives the same
        // answer, cold.
        let mut cold = None;
        let mut borrowed = self.predict.warm_next.try_borrow_mut();
        let warm = match borrowed.as_deref_mut() {
            Ok(w) => w,
            Err(_) => cold.insert(WarmStart::default()),
        };
        let al = allocate_around_stuck(n.alloc, n.stuck, &wanted_force, &wanted_torque, warm)?;
        let planned = Planned::of(self.j_inv * (al.torque_nm - n.gyro_torque), exc, &al);
        Ok((planned, al))
    }
}

/// The wire's view of the next step's command.
pub(super) fn next_output<T: RealField + Copy>(al: &allocation::Allocation<T>) -> NextCommand {
    NextCommand {
        thrust_n: thrusts_f64(&al.forces_n),
        torque_cmd_nm: vec3_to_f64(&al.torque_nm),
        force_cmd_n: vec3_to_f64(&al.force_n),
        n_firing: al.n_firing,
    }
}
