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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::default_layout;

    /// The largest pure torque along `axis` (zero net force) the allocator
    /// can give, N m, by bisection on [`Allocator::fits`].
    fn authority_nm(a: &Allocator<f64>, axis: &Vector3<f64>) -> f64 {
        let (mut lo, mut hi) = (0.0, 1e-3);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if matches!(a.fits(&Vector3::zeros(), &(axis * mid)), Ok(true)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    #[test]
    fn without_any_one_thruster_every_axis_keeps_a_pure_couple_of_one_arm() {
        // Hand count for the benchmark layout (100 uN, arms 1 m and 0.5 m):
        // with all twelve, each sign of roll has a Z couple on the 1 m arm
        // and a Y couple on the 0.5 m one (3e-4 N m), pitch a Z couple and
        // an X couple (3e-4), yaw an X and a Y couple, both on 1 m (4e-4).
        // Without one thruster its couple is gone, and what it shared
        // with the other (a thruster of the same direction) cannot be
        // balanced without undoing it: the other couple is left, at least
        // 0.5 m times 200 uN, 1e-4 N m. Thruster 5 (+Z at
        // (1, -1, -0.5)) is the secondary's stuck-off thruster of
        // `fault-secondary-stuck-off`; the hold it loses asks for a few
        // uN m.
        let full = Allocator::<f64>::new(&default_layout());
        assert!(full.is_ok());
        let Ok(full) = full else { return };
        for k in 0..full.count() {
            let mut a = full.clone();
            assert!(a.disable(k).is_ok());
            for (i, (unit, all_hand)) in [
                (Vector3::x(), 3e-4),
                (Vector3::y(), 3e-4),
                (Vector3::z(), 4e-4),
            ]
            .into_iter()
            .enumerate()
            {
                for sign in [1.0, -1.0] {
                    let axis = unit * sign;
                    let all = authority_nm(&full, &axis);
                    let without = authority_nm(&a, &axis);
                    assert!(
                        (all - all_hand).abs() < 1e-9,
                        "all twelve, axis {i} {sign}: {all}"
                    );
                    assert!(
                        without >= 1e-4 - 1e-9,
                        "without {k}, axis {i} {sign}: {without}"
                    );
                    let al = a.allocate(&Vector3::zeros(), &(axis * without));
                    assert!(al.is_ok());
                    let Ok(al) = al else { return };
                    assert_eq!(al.forces_n.get(k).copied(), Some(0.0), "fired {k}");
                    assert!(
                        al.force_n.norm() < 1e-12 && (al.torque_nm - axis * without).norm() < 1e-10
                    );
                }
            }
        }
    }
}
