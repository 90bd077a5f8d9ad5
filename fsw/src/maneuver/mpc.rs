//! Model predictive guard on the pointing cone (paper eq. 16, figure 6).
//!
//! Eq. 16 writes the accumulated rotation `Q_k = Q_1 (x) ... (x) Q_{k-1}` as
//! `[cos(dtheta/2); (dtheta/dtheta) sin(dtheta/2)]`: as printed it divides
//! the angle by itself (the axis `e = dtheta_vec/|dtheta_vec|` is meant) and
//! puts the scalar first, against eq. 1. What it stands for is: predict the
//! rotation from the initial (LOS-aligned) attitude over the coming steps
//! and keep it inside the cone. For the small pitch/yaw angles of this
//! problem the quaternion test `q^T M q >= 0` of eq. 15 with `x = y = +X`
//! is exactly `sin^2(theta/2) >= |qv x x|^2 / |q|^2` with `|qv x x| =
//! sin(|(theta_y, theta_z)|/2)` to third order, i.e. the disc
//! `theta_y^2 + theta_z^2 <= rho^2` used here.
//!
//! The prediction runs the same discrete closed loop the controller runs
//! (rigid body, ZOH, the planned excitation fed forward and tracked as the
//! reference) for `horizon` steps, then a `tail` in which the reference is
//! dropped (what happens if excitation stops), so that a plan is only
//! accepted if stopping after it is also safe. The predicted angle is
//! `P_j + s Q_j`, linear in the excitation scale `s` (P: the free response
//! of the present state, Q: the response to the planned excitation), so each
//! step admits an interval of `s` (a line through a disc) and the largest
//! admissible `s` in `[0, 1]` is their intersection's top, in closed form.

use nalgebra::{RealField, Vector2};

use crate::math::lit;

/// Largest horizon, steps.
pub const MAX_HORIZON: usize = 64;
/// Largest tail, steps.
pub const MAX_TAIL: usize = 160;

/// Acceleration of the capture reference that brings a dropped excitation
/// reference `(theta_ref, omega_ref)` back to the LOS, critically damped at
/// `ws` rad/s, rad/s^2. Fed forward, the body follows it closely even though
/// the feedback loop is slow: resetting the reference instead would leave
/// the 0.4 rad/s loop to absorb the excitation's rate (up to about 10
/// nrad/s), which overshoots the cone.
pub fn capture_accel<T: RealField + Copy>(theta_ref: T, omega_ref: T, ws: T) -> T {
    -(ws * ws * theta_ref) - lit::<T>(2.0) * ws * omega_ref
}

/// Closed-loop model of one cone axis (pitch or yaw) for the prediction.
#[derive(Debug, Clone, Copy)]
pub struct AxisModel<T: RealField + Copy> {
    /// Estimated angle, rad.
    pub theta: T,
    /// Estimated rate, rad/s.
    pub omega: T,
    /// Reference angle, rad.
    pub theta_ref: T,
    /// Reference rate, rad/s.
    pub omega_ref: T,
    /// Proportional gain, 1/s^2.
    pub kp: T,
    /// Derivative gain, 1/s.
    pub kd: T,
}

#[derive(Debug, Clone, Copy)]
struct St<T> {
    th: T,
    w: T,
    thr: T,
    wr: T,
}

impl<T: RealField + Copy> St<T> {
    /// One step of the capture reference (critically damped at `ws`), fed
    /// forward like an excitation: linear in the state, so P and Q still
    /// superpose.
    fn step_capture(&mut self, kp: T, kd: T, ws: T, dt: T) {
        let a = capture_accel(self.thr, self.wr, ws);
        self.step(kp, kd, a, dt);
    }

    fn step(&mut self, kp: T, kd: T, a_exc: T, dt: T) {
        let h = dt * dt * lit::<T>(0.5);
        let u = a_exc - kp * (self.th - self.thr) - kd * (self.w - self.wr);
        self.th += self.w * dt + u * h;
        self.w += u * dt;
        self.thr += self.wr * dt + a_exc * h;
        self.wr += a_exc * dt;
    }
}

/// Result of one MPC evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcDecision<T> {
    /// Chosen excitation scale in `[0, 1]` (0 when stopped).
    pub scale: T,
    /// `theta_max` minus the largest predicted tilt at the chosen scale, rad.
    pub predicted_margin_rad: T,
    /// No admissible scale existed: excitation stops and the reference is
    /// captured back to the LOS (`predicted_margin_rad` is then that of the
    /// capture).
    pub stopped: bool,
}

/// Evaluate the guard. `alpha_exc[j]` = planned unscaled excitation
/// accelerations `(pitch, yaw)` for the next `horizon` steps (rad/s^2),
/// `rho` = admissible radius (`theta_max` minus the noise margin).
pub fn guard<T: RealField + Copy>(
    axes: &[AxisModel<T>; 2],
    alpha_exc: &[Vector2<T>],
    tail_steps: usize,
    dt: T,
    capture_rad_s: T,
    rho: T,
    theta_max: T,
) -> MpcDecision<T> {
    let run = |axes: &[AxisModel<T>; 2], with_plan: bool| -> (T, T, T) {
        // Returns (lo, hi, worst tilt at s = 0) for this start, or an empty
        // interval; evaluated twice (plan, then stopped).
        let mut p = axes.map(|a| St {
            th: a.theta,
            w: a.omega,
            thr: a.theta_ref,
            wr: a.omega_ref,
        });
        let z = T::zero();
        let mut q = [St {
            th: z,
            w: z,
            thr: z,
            wr: z,
        }; 2];
        let (mut lo, mut hi) = (z, T::one());
        let mut worst_p = z;
        let mut check = |p: &[St<T>; 2], q: &[St<T>; 2], lo: &mut T, hi: &mut T| {
            let pv = Vector2::new(p[0].th, p[1].th) / rho;
            let qv = Vector2::new(q[0].th, q[1].th) / rho;
            worst_p = worst_p.max(pv.norm());
            let (l, h) = disc_interval(&pv, &qv);
            *lo = lo.max(l);
            *hi = hi.min(h);
        };
        if with_plan {
            for a in alpha_exc.iter().take(MAX_HORIZON) {
                for (k, ax) in axes.iter().enumerate() {
                    if let (Some(ps), Some(qs), Some(ak)) = (p.get_mut(k), q.get_mut(k), a.get(k)) {
                        ps.step(ax.kp, ax.kd, z, dt);
                        qs.step(ax.kp, ax.kd, *ak, dt);
                    }
                }
                check(&p, &q, &mut lo, &mut hi);
            }
        }
        for _ in 0..tail_steps.min(MAX_TAIL) {
            for (k, ax) in axes.iter().enumerate() {
                if let (Some(ps), Some(qs)) = (p.get_mut(k), q.get_mut(k)) {
                    ps.step_capture(ax.kp, ax.kd, capture_rad_s, dt);
                    qs.step_capture(ax.kp, ax.kd, capture_rad_s, dt);
                }
            }
            check(&p, &q, &mut lo, &mut hi);
        }
        (lo, hi, worst_p)
    };
    let margin_at = |axes: &[AxisModel<T>; 2], s: T, with_plan: bool| -> T {
        // Worst predicted tilt at scale s (re-run: cheap, and keeps the
        // published margin independent of the interval arithmetic).
        let mut st = axes.map(|a| St {
            th: a.theta,
            w: a.omega,
            thr: a.theta_ref,
            wr: a.omega_ref,
        });
        let mut worst = Vector2::new(st[0].th, st[1].th).norm();
        if with_plan {
            for a in alpha_exc.iter().take(MAX_HORIZON) {
                for (k, ax) in axes.iter().enumerate() {
                    if let (Some(ps), Some(ak)) = (st.get_mut(k), a.get(k)) {
                        ps.step(ax.kp, ax.kd, *ak * s, dt);
                    }
                }
                worst = worst.max(Vector2::new(st[0].th, st[1].th).norm());
            }
        }
        for _ in 0..tail_steps.min(MAX_TAIL) {
            for (k, ax) in axes.iter().enumerate() {
                if let Some(ps) = st.get_mut(k) {
                    ps.step_capture(ax.kp, ax.kd, capture_rad_s, dt);
                }
            }
            worst = worst.max(Vector2::new(st[0].th, st[1].th).norm());
        }
        theta_max - worst
    };
    let (lo, hi, _) = run(axes, true);
    if lo <= hi && hi >= T::zero() && lo <= T::one() {
        let s = hi.min(T::one());
        return MpcDecision {
            scale: s,
            predicted_margin_rad: margin_at(axes, s, true),
            stopped: false,
        };
    }
    MpcDecision {
        scale: T::zero(),
        predicted_margin_rad: margin_at(axes, T::zero(), false),
        stopped: true,
    }
}

/// The interval of `s` with `|p + s q| <= 1` (`p`, `q` already divided by
/// the radius); an empty set is returned with `lo > hi`.
fn disc_interval<T: RealField + Copy>(p: &Vector2<T>, q: &Vector2<T>) -> (T, T) {
    let big = lit::<T>(1e30);
    let a = q.norm_squared();
    let b = p.dot(q);
    let c = p.norm_squared() - T::one();
    let tiny = T::default_epsilon() * T::default_epsilon();
    if a <= tiny {
        return if c <= T::zero() {
            (-big, big)
        } else {
            (big, -big)
        };
    }
    let disc = b * b - a * c;
    if disc < T::zero() {
        return (big, -big);
    }
    let r = disc.sqrt();
    // Stable roots: avoid the cancellation of -b +- r.
    let t = if b >= T::zero() { -(b + r) } else { -b + r };
    let (s1, s2) = if t == T::zero() {
        (T::zero(), T::zero())
    } else {
        (t / a, c / t)
    };
    (s1.min(s2), s1.max(s2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_from_rest_is_radius_over_free_peak() {
        // From rest on the reference, tracking error stays zero, so the
        // predicted pitch is s times the ZOH double integral of the plan and
        // the largest admissible s is rho / max_j |theta_j| (no tail).
        let a = 3e-8_f64;
        let w = 2.0 * core::f64::consts::PI / 1.7;
        let plan: [Vector2<f64>; 30] =
            core::array::from_fn(|j| Vector2::new(a * (w * (j as f64 + 0.5) * 0.1).cos(), 0.0));
        let (mut th, mut om, mut peak) = (0.0_f64, 0.0_f64, 0.0_f64);
        for p in plan.iter() {
            th += om * 0.1 + 0.5 * p.x * 0.01;
            om += p.x * 0.1;
            peak = peak.max(th.abs());
        }
        let axis = AxisModel {
            theta: 0.0,
            omega: 0.0,
            theta_ref: 0.0,
            omega_ref: 0.0,
            kp: 0.16,
            kd: 0.56,
        };
        let rho = 0.25 * peak;
        let d = guard(&[axis, axis], &plan, 0, 0.1, 3.0, rho, 2.0 * rho);
        assert!(!d.stopped);
        assert!(
            (d.scale - rho / peak).abs() < 1e-9,
            "{} vs {}",
            d.scale,
            rho / peak
        );
        assert!((d.predicted_margin_rad - rho).abs() < 1e-6 * rho);
        // Already outside with no way back inside the horizon: stop.
        let out = AxisModel {
            theta: 3.0 * rho,
            ..axis
        };
        let d = guard(&[out, axis], &plan, 0, 0.1, 3.0, rho, 2.0 * rho);
        assert!(d.stopped && d.scale == 0.0);
    }

    #[test]
    fn disc_interval_matches_brute_force() {
        let p = Vector2::new(0.3_f64, -0.2);
        let q = Vector2::new(0.5_f64, 0.4);
        let (lo, hi) = disc_interval(&p, &q);
        for i in 0..=4000 {
            let s = -4.0 + 8.0 * f64::from(i) / 4000.0;
            let inside = (p + q * s).norm() <= 1.0;
            let claimed = s >= lo && s <= hi;
            assert!(inside == claimed || (s - lo).abs() < 1e-9 || (s - hi).abs() < 1e-9);
        }
    }
}
