//! Command prediction: the command planned for the step after this one,
//! sent along should that step's own be lost ([`protocol::Flown::Next`]).

use core::cell::RefCell;
use nalgebra::{RealField, Vector3};

use super::allocation::{self, AllocationError, Allocator, WarmStart};
use super::fault::allocate_around_stuck;
use super::interface::{thrusts_f64, NextCommand};
use super::mpc;
use crate::math::vec3_to_f64;

/// The command prediction's state.
#[derive(Debug, Clone)]
pub(super) struct CommandPrediction<T: RealField + Copy> {
    /// Warm start of the allocation of the next step's command (the
    /// excitation alternates from step to step, so it has its own). In a
    /// cell so that [`CommandPrediction::allocate`] (`&self`) updates it
    /// where it is: a working copy in and out was 6.4 KB moved per step in
    /// f64. It is a memo like `warm`, so a step that fails after updating
    /// it changes no answer.
    pub(super) warm_next: RefCell<WarmStart<T>>,
}

/// What the next step's command is built from besides the predicted
/// state: this step's MPC decision and mode, and the allocator in force.
pub(super) struct NextInputs<'a, T: RealField + Copy> {
    pub(super) decision: &'a mpc::MpcDecision<T>,
    pub(super) pause: bool,
    /// Roll's excitation flies through the pause (`guard::roll_flies`).
    pub(super) roll_on: bool,
    pub(super) fault_t_s: Option<f64>,
    /// The step the command is for.
    pub(super) t: crate::time::Instant,
    pub(super) gyro_torque: Vector3<T>,
    pub(super) alloc: &'a Allocator<T>,
    pub(super) stuck: (Vector3<T>, Vector3<T>),
}

impl<T: RealField + Copy> CommandPrediction<T> {
    /// Nothing predicted yet.
    pub(super) fn new() -> Self {
        Self {
            warm_next: RefCell::new(WarmStart::default()),
        }
    }

    /// Forget the warm start: a kept basis holds for the costs and the
    /// thrusters it was found with only.
    pub(super) fn forget(&mut self) {
        *self.warm_next.get_mut() = WarmStart::default();
    }

    /// The thrusts of the next step's wanted wrench `(force, torque)`,
    /// allocated like this step's (around a stuck thruster, with the
    /// allocator in force of `n`), warm-started from the last prediction.
    pub(super) fn allocate(
        &self,
        n: &NextInputs<'_, T>,
        wanted_force: &Vector3<T>,
        wanted_torque: &Vector3<T>,
    ) -> Result<allocation::Allocation<T>, AllocationError> {
        // Never borrowed elsewhere (the flight software has one thread and
        // this is not re-entered); were it, a fresh memo gives the same
        // answer, cold.
        let mut cold = None;
        let mut borrowed = self.warm_next.try_borrow_mut();
        let warm = match borrowed.as_deref_mut() {
            Ok(w) => w,
            Err(_) => cold.insert(WarmStart::default()),
        };
        allocate_around_stuck(n.alloc, n.stuck, wanted_force, wanted_torque, warm)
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
