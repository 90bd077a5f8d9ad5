//! Fault response: the thruster fault monitor ([`fdir`]) fed with what
//! the thrusters were expected to give, and what a fault it finds changes:
//! the allocation without the failed thruster, the wrench a stuck-on one
//! keeps giving, and the recovery bandwidth after it.

use nalgebra::{Matrix3, RealField, Vector2, Vector3};

use super::allocation::{self, AllocationError, Allocator, WarmStart, MAX_THRUSTERS};
use super::fdir;
use super::interface::{ManeuverError, ManeuverInput};
use super::link::Planned;
use crate::math::vec3_from_f64;

/// How long pitch and yaw close at the recovery bandwidth after a
/// thruster fault, s.
pub const RECOVERY_S: f64 = 20.0;

/// Their bandwidth meanwhile, rad/s.
pub const RECOVERY_BANDWIDTH_RAD_S: f64 = 3.0;

/// The fault response's state.
#[derive(Debug, Clone)]
pub(super) struct FaultResponse<T: RealField + Copy> {
    pub(super) monitor: fdir::ThrusterMonitor<T>,
    /// The wrench a stuck-on thruster gives whatever it is told (force,
    /// torque about the nominal COM), once it is isolated.
    pub(super) stuck_wrench: (Vector3<T>, Vector3<T>),
    /// What the thrusters were expected to give over the step the next
    /// sample closes: net force, N, and the commands, N.
    pub(super) expected_force_n: Vector3<T>,
    pub(super) last_thrust_n: [T; MAX_THRUSTERS],
}

/// Fly without an isolated failed thruster: a stuck-on one keeps giving
/// its maximum, which the rest must now counter (`stuck`); a stuck-off
/// one is simply left out. A fault with no thruster changes nothing
/// here (the excitation stops all the same).
fn reallocate<T: RealField + Copy>(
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

/// The thrusts for a wanted wrench when a stuck-on thruster gives
/// `stuck` (force, torque) whatever it is told: the rest is allocated
/// (warm-started from `warm`), and the result is the whole wrench flown.
pub(super) fn allocate_around_stuck<T: RealField + Copy>(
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

impl<T: RealField + Copy> FaultResponse<T> {
    /// No fault yet: the monitor `monitor` starts, nothing stuck, nothing
    /// expected.
    pub(super) fn new(monitor: fdir::ThrusterMonitor<T>) -> Self {
        Self {
            monitor,
            stuck_wrench: (Vector3::zeros(), Vector3::zeros()),
            expected_force_n: Vector3::zeros(),
            last_thrust_n: [T::zero(); MAX_THRUSTERS],
        }
    }

    /// One sample of the fault monitor, on a copy (the caller keeps it
    /// once the step cannot fail any more), fed with what the thrusters
    /// flew over the interval the sample closes: `flew` when it was not
    /// the command, else the command; `alloc` and `j_inv` are the layout
    /// in force and the inverse inertia. Returns the copy and the fault
    /// it completed, if any.
    pub(super) fn monitor_step(
        &self,
        input: &ManeuverInput,
        flew: Option<&Planned<T>>,
        innovation_rad: Vector2<T>,
        alloc: &Allocator<T>,
        j_inv: &Matrix3<T>,
    ) -> (fdir::ThrusterMonitor<T>, Option<fdir::Detection>) {
        let (expected_force_n, flew_thrust_n) = match flew {
            Some(p) => (p.force_n, p.thrust_n),
            None => (self.expected_force_n, self.last_thrust_n),
        };
        let mut monitor = self.monitor;
        let new_fault = if input.accel_valid {
            monitor.step(
                &fdir::MonitorInput {
                    t_s: input.t_s,
                    accel_m_s2: vec3_from_f64(input.accel_m_s2),
                    expected_force_n,
                    thrust_n: &flew_thrust_n,
                    innovation_rad,
                },
                alloc,
                j_inv,
            )
        } else {
            None
        };
        (monitor, new_fault)
    }

    /// The allocator (from `alloc`, the one in force) and stuck wrench a
    /// new fault leaves, built aside ([`reallocate`]); `None` without one.
    pub(super) fn fault_allocator(
        &self,
        alloc: &Allocator<T>,
        new_fault: Option<&fdir::Detection>,
    ) -> Result<Option<Realloc<T>>, ManeuverError> {
        let Some(d) = new_fault else {
            return Ok(None);
        };
        let mut a = alloc.clone();
        let mut st = self.stuck_wrench;
        reallocate(&mut a, &mut st, d)?;
        Ok(Some((a, st)))
    }

    /// Keep what the step found once it cannot fail any more: the
    /// allocator a new fault left (into `alloc`, the maneuver's), and what
    /// the thrusters are expected to give over the step the next sample
    /// closes.
    pub(super) fn keep(
        &mut self,
        alloc: &mut Allocator<T>,
        realloc: Option<Realloc<T>>,
        al: &allocation::Allocation<T>,
    ) {
        if let Some((a, st)) = realloc {
            *alloc = a;
            self.stuck_wrench = st;
        }
        self.expected_force_n = al.force_n;
        self.last_thrust_n = al.forces_n;
    }
}

/// An allocator rebuilt for a new fault, and the stuck wrench with it.
pub(super) type Realloc<T> = (Allocator<T>, (Vector3<T>, Vector3<T>));

/// The allocator and stuck wrench in force: the ones a new fault left
/// (`realloc`), else the present ones.
pub(super) fn in_force<'a, T: RealField + Copy>(
    alloc: &'a Allocator<T>,
    stuck: (Vector3<T>, Vector3<T>),
    realloc: &'a Option<Realloc<T>>,
) -> (&'a Allocator<T>, (Vector3<T>, Vector3<T>)) {
    match realloc {
        Some((a, st)) => (a, *st),
        None => (alloc, stuck),
    }
}
