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
        let mut x = [T::zero(); MAX_THRUSTERS];
        add_couple(&mut x, pitch, torque_nm.y);
        add_couple(&mut x, yaw, torque_nm.z);
        let fraction = headroom(alloc, &[T::zero(); MAX_THRUSTERS], &x);
        for xk in x.iter_mut() {
            *xk *= fraction;
        }
        let mut r = [T::zero(); MAX_THRUSTERS];
        add_couple(&mut r, roll, torque_nm.x);
        let fraction = headroom(alloc, &x, &r);
        // Clamped as well: the fractions' rounding can put a thrust at its
        // maximum one f32 step above it.
        for (k, (xk, rk)) in x.iter_mut().zip(r.iter()).enumerate() {
            let max = alloc.max_n(k).unwrap_or_else(T::zero);
            *xk = (*xk + *rk * fraction).min(max);
            if *xk < lit(MIN_COMMAND_N) {
                *xk = T::zero();
            }
        }
        x
    }
}

/// Add the couple of `size` N m about an axis (`signs`: its couples per
/// N m, positive and negative) to the thrusts `x`.
fn add_couple<T: RealField + Copy>(
    x: &mut [T; MAX_THRUSTERS],
    [pos, neg]: &[[T; MAX_THRUSTERS]; 2],
    size: T,
) {
    let (couple, size) = if size >= T::zero() {
        (pos, size)
    } else {
        (neg, -size)
    };
    for (xk, c) in x.iter_mut().zip(couple.iter()) {
        *xk += *c * size;
    }
}

/// The largest fraction in [0, 1] of the non-negative thrusts `add` that
/// the thrusts `base` leave room for under every thruster's maximum.
fn headroom<T: RealField + Copy>(
    alloc: &Allocator<T>,
    base: &[T; MAX_THRUSTERS],
    add: &[T; MAX_THRUSTERS],
) -> T {
    let mut fraction = T::one();
    for (k, (b, a)) in base.iter().zip(add.iter()).enumerate() {
        let room = alloc.max_n(k).unwrap_or_else(T::zero) - *b;
        if *a > T::zero() && *a * fraction > room {
            fraction = (room / *a).max(T::zero());
        }
    }
    fraction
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
