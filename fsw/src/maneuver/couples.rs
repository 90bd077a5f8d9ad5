//! Pure couples found once per allocator, so that the thrusts of a
//! wanted torque with no force cost a few dozen multiply-adds instead of
//! a linear program: what a command's brake and hold are built from
//! ([`protocol::Flown::Brake`], [`protocol::Flown::Hold`]). Solving the
//! two by the allocator every step was 76,000 more instructions a step
//! on average and 427,000 at worst in the f32 firmware (`.ci/fsw-cost`).

use nalgebra::{RealField, Vector3};

use super::allocation::{AllocationError, Allocator, MAX_THRUSTERS, MIN_COMMAND_N};
use crate::math::lit;

/// Torque each couple is found for, N m: well inside any axis' authority
/// (a thruster gives 1e-4 N on arms near 1 m), so the allocator does not
/// scale it, and far above its rounding. The allocator's optimum of a
/// wrench in one direction scales with it while no thrust reaches its
/// bound, so the couple per N m is the same for any smaller torque.
const PROBE_NM: f64 = 1.0e-6;

/// The thrusts of a pure couple of 1 N m about each body axis, either
/// sign (`per_nm[axis][0]` positive, `[1]` negative), N per N m.
#[derive(Debug, Clone, Copy)]
pub(super) struct Couples<T: RealField + Copy> {
    per_nm: [[[T; MAX_THRUSTERS]; 2]; 3],
}

impl<T: RealField + Copy> Couples<T> {
    /// The allocator's own pure couples (its optimum for a torque about
    /// one axis and no force), six solves. An axis and sign the layout
    /// cannot turn gets no couple (zero thrusts).
    pub(super) fn new(alloc: &Allocator<T>) -> Result<Self, AllocationError> {
        let mut per_nm = [[[T::zero(); MAX_THRUSTERS]; 2]; 3];
        for (axis, signs) in per_nm.iter_mut().enumerate() {
            for (sign, couple) in [T::one(), -T::one()].into_iter().zip(signs.iter_mut()) {
                let mut torque = Vector3::zeros();
                if let Some(t) = torque.get_mut(axis) {
                    *t = sign * lit::<T>(PROBE_NM);
                }
                let al = alloc.allocate(&Vector3::zeros(), &torque)?;
                let got = al.torque_nm.get(axis).copied().unwrap_or_else(T::zero) * sign;
                if got > lit::<T>(PROBE_NM * 1e-3) {
                    for (c, f) in couple.iter_mut().zip(al.forces_n.iter()) {
                        *c = *f / got;
                    }
                }
            }
        }
        Ok(Self { per_nm })
    }

    /// Non-negative thrusts of `torque_nm` with no force, each within its
    /// thruster's maximum in `alloc`, N: the sum of the axes' couples.
    /// Pitch and yaw (the beam's axes) come first, scaled down together
    /// should a thrust pass its maximum; roll gets what headroom is left,
    /// scaled down alone. Scaled down whole, a brake of roll's rate (as
    /// large as the plan's roll acceleration, which the allocator flies
    /// on six thrusters where roll's couple has two) cut the brake of
    /// pitch: 10.47 nrad on `fault-link-noise` (`comcal montecarlo --runs
    /// 64 --seed 2026`, run 60). Commands below [`MIN_COMMAND_N`] are
    /// zeroed, as the allocator does (a thruster commanded at all fires
    /// with its whole noise).
    pub(super) fn thrusts(
        &self,
        alloc: &Allocator<T>,
        torque_nm: &Vector3<T>,
    ) -> [T; MAX_THRUSTERS] {
        let [roll, pitch, yaw] = &self.per_nm;
        let (pitch, pitch_nm) = signed(pitch, torque_nm.y);
        let (yaw, yaw_nm) = signed(yaw, torque_nm.z);
        let (roll, roll_nm) = signed(roll, torque_nm.x);
        // Over the layout's thrusters only, each bound read once, and
        // each thruster's sum and its part of the headroom in one pass:
        // past the layout every couple is zero, so every thrust stays
        // zero, and each thrust's operations are those of summing the
        // couples whole and then scaling (the same numbers, at a third
        // of the instructions: this ran twice a step on each spacecraft).
        let max = alloc.max_thrusts_n();
        let mut x = [T::zero(); MAX_THRUSTERS];
        let mut fraction = T::one();
        for (((xk, p), y), m) in x.iter_mut().zip(pitch).zip(yaw).zip(max) {
            *xk = T::zero() + *p * pitch_nm + *y * yaw_nm;
            fraction = headroom(fraction, *m - T::zero(), *xk);
        }
        let mut r = [T::zero(); MAX_THRUSTERS];
        let mut roll_fraction = T::one();
        for (((xk, rk), c), m) in x.iter_mut().zip(r.iter_mut()).zip(roll).zip(max) {
            *xk *= fraction;
            *rk = T::zero() + *c * roll_nm;
            roll_fraction = headroom(roll_fraction, *m - *xk, *rk);
        }
        // Clamped as well: the fractions' rounding can put a thrust at its
        // maximum one f32 step above it.
        let floor = lit::<T>(MIN_COMMAND_N);
        for ((xk, rk), m) in x.iter_mut().zip(r.iter()).zip(max) {
            *xk = (*xk + *rk * roll_fraction).min(*m);
            if *xk < floor {
                *xk = T::zero();
            }
        }
        x
    }
}

/// The couple per N m of an axis for a torque of `size` N m about it
/// (`signs`: its couples per N m, positive and negative), and the torque's
/// size.
fn signed<T: RealField + Copy>(
    [pos, neg]: &[[T; MAX_THRUSTERS]; 2],
    size: T,
) -> (&[T; MAX_THRUSTERS], T) {
    if size >= T::zero() {
        (pos, size)
    } else {
        (neg, -size)
    }
}

/// The largest fraction, at most `fraction`, of a thruster's non-negative
/// thrust `add` that fits in its `room`: taken over every thruster in
/// turn, the largest fraction in [0, 1] of the thrusts added that leaves
/// each within its maximum.
#[inline]
fn headroom<T: RealField + Copy>(fraction: T, room: T, add: T) -> T {
    if add > T::zero() && add * fraction > room {
        (room / add).max(T::zero())
    } else {
        fraction
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::default_layout;

    #[test]
    fn a_sum_of_couples_gives_the_torque_and_no_force() -> Result<(), AllocationError> {
        let alloc = Allocator::<f64>::new(&default_layout())?;
        let couples = Couples::new(&alloc)?;
        let wanted = Vector3::new(3.0e-8, -2.0e-7, 5.0e-9);
        let x = couples.thrusts(&alloc, &wanted);
        assert!(x.iter().all(|f| *f >= 0.0));
        let (force, torque) = alloc.wrench(&x);
        assert!(force.norm() < 1e-18, "{force}");
        assert!(
            (torque - wanted).norm() < 1e-15 * wanted.norm().max(1.0),
            "{torque}"
        );
        // Beyond the layout's authority pitch and yaw come first: with a
        // roll far beyond its couple's reach, they are flown whole and
        // roll gets what is left, every thrust within its maximum.
        let big = Vector3::new(1.0, 1.0e-6, -2.0e-6);
        let x = couples.thrusts(&alloc, &big);
        for (k, f) in x.iter().enumerate().take(alloc.count()) {
            assert!(*f <= alloc.max_n(k).unwrap_or(0.0) * (1.0 + 1e-12));
        }
        let (force, torque) = alloc.wrench(&x);
        assert!(force.norm() < 1e-15, "{force}");
        assert!((torque.y - big.y).abs() < 1e-15 && (torque.z - big.z).abs() < 1e-15);
        assert!(torque.x > 1.0e-5 && torque.x < 1.0, "{torque}");
        // Pitch and yaw beyond reach are scaled down together: the
        // direction kept.
        let big = Vector3::new(0.0, 1.0, -2.0);
        let (_, torque) = alloc.wrench(&couples.thrusts(&alloc, &big));
        assert!(torque.x.abs() < 1e-15 && torque.y > 1.0e-6);
        assert!((torque.z / torque.y + 2.0).abs() < 1e-9, "{torque}");
        Ok(())
    }
}
