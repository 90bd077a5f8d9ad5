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
//!
//! With a second telescope roll tilts its beam, and the guard ([`guard_iter`]
//! over [`Beam2`]) predicts roll as well and asks every step to be inside
//! both beams' discs; one telescope ([`OneBeam`]) computes what it always
//! did.

use nalgebra::{RealField, SVector, Vector2};

use crate::math::lit;

/// Largest horizon, steps.
pub const MAX_HORIZON: usize = protocol::MAX_MPC_HORIZON_STEPS as usize;
/// Largest tail, steps.
pub const MAX_TAIL: usize = protocol::validate::MAX_MPC_TAIL_STEPS as usize;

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

/// Result of one MPC evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcDecision<T> {
    /// Chosen excitation scale in `[0, 1]` (0 when stopped): the smaller of
    /// the two axis scales.
    pub scale: T,
    /// The scale of the pitch and of the yaw excitation: the joint scale,
    /// then each axis raised as far as the cone allows with the other held
    /// (so an axis that does not threaten the cone keeps its excitation).
    pub axis_scale: [T; 2],
    /// The scale of the roll excitation: 1 with one telescope (roll does
    /// not tilt its beam, so it is not guarded), and with a second one
    /// found like the others, since roll tilts the second beam by `sin a`
    /// times itself ([`Beam2`]).
    pub roll_scale: T,
    /// `theta_max` minus the largest predicted tilt at the chosen scale, rad.
    pub predicted_margin_rad: T,
    /// No admissible scale existed: excitation stops and the reference is
    /// captured back to the LOS (`predicted_margin_rad` is then that of the
    /// capture).
    pub stopped: bool,
}

/// Steps of one prediction (horizon plus tail), at most.
pub const MAX_STEPS: usize = MAX_HORIZON + MAX_TAIL;

/// One-step transition `[x, v] -> [x + v dt + u h, v + u dt]` of a double
/// integrator under the feedback `u = -k0 x - k1 v` (ZOH, `h = dt^2 / 2`).
#[derive(Debug, Clone, Copy)]
struct Loop2<T> {
    a11: T,
    a12: T,
    a21: T,
    a22: T,
}

impl<T: RealField + Copy> Loop2<T> {
    fn new(k0: T, k1: T, dt: T) -> Self {
        let h = dt * dt * lit::<T>(0.5);
        Self {
            a11: T::one() - k0 * h,
            a12: dt - k1 * h,
            a21: -(k0 * dt),
            a22: T::one() - k1 * dt,
        }
    }

    fn apply(&self, x: &mut T, v: &mut T) {
        let (x0, v0) = (*x, *v);
        *x = self.a11 * x0 + self.a12 * v0;
        *v = self.a21 * x0 + self.a22 * v0;
    }
}

/// The prediction of one axis split the way the loop is built: the
/// tracking error `e = theta - theta_ref` obeys the closed loop alone,
/// whatever the fed-forward acceleration is (the law cancels it: `u - a =
/// -kp e - kd e_dot`), and the reference is a free double integrator of the
/// planned excitation over the horizon, then the capture loop (also a
/// `Loop2`, gains `ws^2`, `2 ws`) over the tail. So the free response P is
/// `e` (closed loop from the present error) plus the reference coasting at
/// its present rate, and the excitation response Q is the reference alone
/// driven from rest; both are a few multiply-adds per step.
#[derive(Debug, Clone, Copy)]
struct AxisPrediction<T> {
    err: Loop2<T>,
    cap: Loop2<T>,
    e: T,
    e_dot: T,
    p_ref: T,
    p_ref_dot: T,
    q_ref: T,
    q_ref_dot: T,
}

impl<T: RealField + Copy> AxisPrediction<T> {
    fn new(a: &AxisModel<T>, dt: T, ws: T) -> Self {
        let z = T::zero();
        Self {
            err: Loop2::new(a.kp, a.kd, dt),
            cap: Loop2::new(ws * ws, lit::<T>(2.0) * ws, dt),
            e: a.theta - a.theta_ref,
            e_dot: a.omega - a.omega_ref,
            p_ref: a.theta_ref,
            p_ref_dot: a.omega_ref,
            q_ref: z,
            q_ref_dot: z,
        }
    }

    /// A horizon step with the planned (unscaled) excitation `a_exc`;
    /// returns the predicted `(P, Q)` angle.
    fn plan_step(&mut self, a_exc: T, dt: T, h: T) -> (T, T) {
        self.err.apply(&mut self.e, &mut self.e_dot);
        self.p_ref += self.p_ref_dot * dt;
        self.q_ref += self.q_ref_dot * dt + a_exc * h;
        self.q_ref_dot += a_exc * dt;
        (self.p_ref + self.e, self.q_ref)
    }

    /// A tail step (reference captured back to the LOS).
    fn tail_step(&mut self) -> (T, T) {
        self.err.apply(&mut self.e, &mut self.e_dot);
        self.cap.apply(&mut self.p_ref, &mut self.p_ref_dot);
        self.cap.apply(&mut self.q_ref, &mut self.q_ref_dot);
        (self.p_ref + self.e, self.q_ref)
    }
}

/// One predicted step as the quadratic `|p + s q|^2` (radius-normalised):
/// `a = |q|^2`, `b = p . q`, `pp = |p|^2`. Only the components are kept
/// (the three coefficients are recomputed, the same products each time):
/// the guard keeps one per predicted step, up to 224 of them, and on the
/// target that buffer was the deepest stack frame of a control step.
#[derive(Debug, Clone, Copy)]
pub struct Quad<T> {
    p: [T; 2],
    q: [T; 2],
}

impl<T: RealField + Copy> Quad<T> {
    fn new(py: T, pz: T, qy: T, qz: T) -> Self {
        Self {
            p: [py, pz],
            q: [qy, qz],
        }
    }

    /// `|q|^2`.
    fn a(&self) -> T {
        let [qy, qz] = self.q;
        qy * qy + qz * qz
    }

    /// `p . q`.
    fn b(&self) -> T {
        let ([py, pz], [qy, qz]) = (self.p, self.q);
        py * qy + pz * qz
    }

    /// `|p|^2`.
    fn pp(&self) -> T {
        let [py, pz] = self.p;
        py * py + pz * pz
    }

    /// `|p + s q|^2`.
    fn at(&self, s: T) -> T {
        (self.a() * s + self.b() * lit::<T>(2.0)) * s + self.pp()
    }

    /// `|p + (s_y q_y, s_z q_z)|^2`.
    fn at_axes(&self, s: &[T; 2]) -> T {
        let y = self.p[0] + s[0] * self.q[0];
        let z = self.p[1] + s[1] * self.q[1];
        y * y + z * z
    }
}

/// The beams the guard keeps inside the cone: one telescope
/// ([`OneBeam`]: pitch and yaw guarded, `N = 2`) or two ([`Beam2`]: roll,
/// pitch and yaw, `N = 3`). The guard's search is written once
/// ([`guard_iter`], `raise_axis`, `refine_axes`); what a predicted step
/// keeps and how its tilts are evaluated is the beams' own, so that one
/// telescope computes exactly what it did, at its cost, with its smaller
/// buffer.
pub trait Beams<T: RealField + Copy, const N: usize>: Copy {
    /// One predicted step, radius-normalised.
    type Step: Copy;
    /// One beam's tilt at a step as a line in the scale of one axis, the
    /// others held.
    type Line: Copy;
    /// The lines of a step, one per beam.
    type Lines: IntoIterator<Item = Self::Line>;
    /// Each beam's disc of a step with the value of its squared tilt at
    /// `s = 1`.
    type Discs: IntoIterator<Item = (T, Quad<T>)>;
    /// The scale of roll when the guard stops.
    const STOPPED_ROLL_SCALE_ONE: bool;
    /// Whether the refinement recomputes the worst tilt when fewer than
    /// two axes are excited (nothing was raised): one telescope keeps the
    /// joint scale's, which an axis that moves nothing does not change.
    const RESCORE_UNRAISED: bool;

    /// The step from each axis' predicted `(P, Q)` angle.
    fn step(&self, pq: [(T, T); N], inv_rho: T) -> Self::Step;
    /// Its discs at `s = 1` ([`Beams::Discs`]).
    fn discs_at_one(&self, step: &Self::Step) -> Self::Discs;
    /// Whether a step inside every disc at `s = 1` is outside one at the
    /// joint scale `s` (then the intersection is empty), and its largest
    /// squared tilt at `s`.
    fn check(&self, step: &Self::Step, s: T) -> (bool, T);
    /// The largest squared tilt at the per-axis scales `s`.
    fn worst_at(&self, step: &Self::Step, s: &[T; N]) -> T;
    /// Each axis' excitation response (its largest absolute value over the
    /// steps ranks the axes).
    fn responses(step: &Self::Step) -> [T; N];
    /// The lines in the scale of axis `k` with the others held at `s`
    /// (`None`: no such axis).
    fn lines(&self, step: &Self::Step, s: &[T; N], k: usize) -> Option<Self::Lines>;
    /// The line at `s_k = 1` is inside the disc (a NaN is not).
    fn inside_at_one(line: &Self::Line) -> bool;
    /// The interval of `s_k` the line admits.
    fn line_interval(line: &Self::Line) -> (T, T);
    /// The largest tilt of the beams at the angles `theta` (no scale), rad.
    fn tilt(&self, theta: [T; N]) -> T;
    /// The decision's scales from the per-axis ones: the smallest, pitch
    /// and yaw's, and roll's.
    fn scales(s: [T; N]) -> (T, [T; 2], T);
}

/// One telescope: pitch and yaw tilt its beam; roll does not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OneBeam;

/// One telescope's line in the scale of axis `k`: `p_k + s_k q_k` with
/// the other axis' tilt `other` held.
#[derive(Debug, Clone, Copy)]
pub struct Line1<T> {
    pk: T,
    qk: T,
    other: T,
}

impl<T: RealField + Copy> Beams<T, 2> for OneBeam {
    type Step = Quad<T>;
    type Line = Line1<T>;
    type Lines = [Line1<T>; 1];
    type Discs = [(T, Quad<T>); 1];
    const STOPPED_ROLL_SCALE_ONE: bool = true;
    const RESCORE_UNRAISED: bool = false;

    fn step(&self, [(p1, q1), (p2, q2)]: [(T, T); 2], inv_rho: T) -> Quad<T> {
        Quad::new(p1 * inv_rho, p2 * inv_rho, q1 * inv_rho, q2 * inv_rho)
    }

    fn discs_at_one(&self, q: &Quad<T>) -> [(T, Quad<T>); 1] {
        [(q.at(T::one()), *q)]
    }

    fn check(&self, q: &Quad<T>, s: T) -> (bool, T) {
        let one = T::one();
        let v = q.at(s);
        (q.at(one) <= one && v > one, v)
    }

    fn worst_at(&self, q: &Quad<T>, s: &[T; 2]) -> T {
        q.at_axes(s)
    }

    fn responses(q: &Quad<T>) -> [T; 2] {
        q.q
    }

    fn lines(&self, q: &Quad<T>, s: &[T; 2], k: usize) -> Option<[Line1<T>; 1]> {
        let ([p0, p1], [q0, q1], [s0, s1]) = (q.p, q.q, *s);
        let ((pk, qk), (po, qo, so)) = match k {
            0 => ((p0, q0), (p1, q1, s1)),
            1 => ((p1, q1), (p0, q0, s0)),
            _ => return None,
        };
        Some([Line1 {
            pk,
            qk,
            other: po + so * qo,
        }])
    }

    // A step inside the disc at s_k = 1 holds every scale from the
    // present one (admissible for all steps) to 1, as its admissible set
    // is an interval: it cannot lower `hi`, so only the steps outside at
    // 1 are solved (a root and two divisions each), as in the joint
    // scale's first pass.
    fn inside_at_one(l: &Line1<T>) -> bool {
        let at_one = l.pk + l.qk;
        at_one * at_one + l.other * l.other - T::one() <= T::zero()
    }

    fn line_interval(l: &Line1<T>) -> (T, T) {
        let c = l.pk * l.pk + l.other * l.other - T::one();
        disc_interval_quad(l.qk * l.qk, l.pk * l.qk, c)
    }

    fn tilt(&self, [y, z]: [T; 2]) -> T {
        Vector2::new(y, z).norm()
    }

    fn scales([sy, sz]: [T; 2]) -> (T, [T; 2], T) {
        (sy.min(sz), [sy, sz], T::one())
    }
}

/// Raise the scale of axis `k` from `s[k]` as far as every step allows
/// with the other axes held: for each step and beam a line through the
/// disc in that axis' scale alone. `s` stays admissible (it is a point of
/// every interval); the answer is never below it.
fn raise_axis<T: RealField + Copy, const N: usize, B: Beams<T, N>>(
    beams: &B,
    steps: &[B::Step],
    s: &mut [T; N],
    k: usize,
) {
    let (mut lo, mut hi) = (T::zero(), T::one());
    for st in steps.iter() {
        let Some(lines) = beams.lines(st, s, k) else {
            return;
        };
        for line in lines {
            if B::inside_at_one(&line) {
                continue;
            }
            let (l, u) = B::line_interval(&line);
            lo = lo.max(l);
            hi = hi.min(u);
        }
    }
    if let Some(sk) = s.get_mut(k) {
        if lo <= hi && hi > *sk {
            *sk = hi;
        }
    }
}

// The one-beam guard with no capture tail in front, for the tests' cases.
#[cfg(test)]
/// Evaluate the guard for one telescope. `alpha_exc[j]` = planned
/// unscaled excitation accelerations `(pitch, yaw)` for the next `horizon`
/// steps (rad/s^2), `rho` = admissible radius (`theta_max` minus the noise
/// margin).
pub fn guard<T: RealField + Copy>(
    axes: &[AxisModel<T>; 2],
    alpha_exc: &[Vector2<T>],
    tail_steps: usize,
    dt: T,
    capture_rad_s: T,
    rho: T,
    theta_max: T,
) -> MpcDecision<T> {
    guard_iter(
        OneBeam,
        axes,
        alpha_exc.iter().copied(),
        tail_steps,
        dt,
        [capture_rad_s; 2],
        Tube {
            rho,
            inv_radius: &[],
        },
        theta_max,
    )
}

/// The radius the guard keeps each predicted step in: `rho` less the
/// tube's bound at that step (`tube.rs`), as its inverse per step
/// (`inv_radius[j]` for step `j + 1`, the last held past the end); an
/// empty table keeps every step within `rho`.
#[derive(Debug, Clone, Copy)]
pub struct Tube<'a, T> {
    /// The radius with no tube, rad (`theta_max` less the fixed margin).
    pub rho: T,
    /// `1 / (rho - bound_j)` per predicted step, 1/rad.
    pub inv_radius: &'a [T],
}

impl<T: RealField + Copy> Tube<'_, T> {
    /// The inverse radius of predicted step `j` (from 0).
    fn inv(&self, j: usize, inv_rho: T) -> T {
        self.inv_radius
            .get(j)
            .or(self.inv_radius.last())
            .copied()
            .unwrap_or(inv_rho)
    }

    /// The radius of predicted step `j` (from 0), rad: `rho` itself with no
    /// table, not `1 / (1 / rho)`, so that the guard with no tube reports
    /// the very margin it did before the tube.
    fn radius(&self, j: usize, inv_rho: T) -> T {
        if self.inv_radius.is_empty() {
            self.rho
        } else {
            T::one() / self.inv(j, inv_rho)
        }
    }
}

/// The guard with the plan as an iterator (at most [`MAX_HORIZON`] items
/// are used), so that a caller can feed it from a ring buffer; `axes`,
/// `capture_rad_s` and the plan's items are per guarded axis (pitch and
/// yaw with one telescope; roll, pitch and yaw with two, [`Beam2`]).
///
/// Every predicted step `j` admits, per beam, the interval of `s` where
/// `|P_j + s Q_j| <= rho` (convex in `s`); the answer is the top of their
/// intersection with `[0, 1]`, or a stop when it is empty. Instead of
/// solving all of them (a square root and two divisions each), the steps
/// are first tested at `s = 1` (a few multiply-adds each) and only the
/// violated ones are solved, which sets `s* <= 1`. Every other step
/// contains 1 in its interval; at `s*` it is either inside (then `s*` is
/// admissible for all steps, and the largest such: it is the top of a
/// superset's intersection) or outside, which for an interval holding 1
/// means its lower end is above `s*`, so the full intersection is empty and
/// the guard stops. Both are exactly what intersecting all the intervals
/// gives, so the guarantee (every predicted step inside the disc of radius
/// `rho`) is unchanged.
///
/// When the joint scale is below 1 and more than one axis is excited,
/// each excited axis is then raised on its own ([`raise_axis`], the less
/// excited first), so that the cut falls on the axis that threatens the
/// cone (with two telescopes, a roll couple that would tilt the second
/// beam is cut, not the pitch and yaw excitation). `capture_rad_s` is the
/// capture the thrusters can actually give.
#[allow(clippy::too_many_arguments)]
pub fn guard_iter<T, const N: usize, B, I>(
    beams: B,
    axes: &[AxisModel<T>; N],
    alpha_exc: I,
    tail_steps: usize,
    dt: T,
    capture_rad_s: [T; N],
    tube: Tube<'_, T>,
    theta_max: T,
) -> MpcDecision<T>
where
    T: RealField + Copy,
    B: Beams<T, N>,
    I: IntoIterator<Item = SVector<T, N>>,
{
    let inv_rho = T::one() / tube.rho;
    let h = dt * dt * lit::<T>(0.5);
    let new_predictions = || {
        let mut k = 0;
        axes.each_ref().map(|a| {
            let ws = capture_rad_s.get(k).copied().unwrap_or(T::zero());
            k += 1;
            AxisPrediction::new(a, dt, ws)
        })
    };
    let mut pred = new_predictions();
    let mut steps: heapless::Vec<B::Step, MAX_STEPS> = heapless::Vec::new();
    let one = T::one();
    let (mut lo, mut hi) = (T::zero(), one);
    // Each step is tested at s = 1 as it is predicted (the test's own
    // dependency chain then overlaps the prediction's). The largest |p +
    // q|^2 is kept for the common case where no step is violated at s = 1:
    // then s* is 1 and a second pass would only recompute these values. It
    // is kept with `>`, which is `max` here: it starts at zero and `v` is
    // never -0.0 (a sum of squares), and a NaN `v` is skipped by both.
    let (mut violated, mut worst_at_one) = (false, (T::zero(), 0usize));
    // With no tube every step has `inv_rho`, decided here once rather than
    // by a table lookup per predicted step.
    let untubed = tube.inv_radius.is_empty();
    let mut push = |pq: [(T, T); N]| {
        let j = steps.len();
        let inv = if untubed {
            inv_rho
        } else {
            tube.inv(j, inv_rho)
        };
        let st = beams.step(pq, inv);
        for (v, d) in beams.discs_at_one(&st) {
            if v > worst_at_one.0 {
                worst_at_one = (v, j);
            }
            if v > one {
                violated = true;
                let (l, u) = disc_interval_quad(d.a(), d.b(), d.pp() - one);
                lo = lo.max(l);
                hi = hi.min(u);
            }
        }
        // Capacity is MAX_HORIZON + MAX_TAIL and both loops are capped.
        let _ = steps.push(st);
    };
    let zero_pq = [(T::zero(), T::zero()); N];
    for a in alpha_exc.into_iter().take(MAX_HORIZON) {
        let mut pq = zero_pq;
        for ((o, p), ak) in pq.iter_mut().zip(pred.iter_mut()).zip(a.iter()) {
            *o = p.plan_step(*ak, dt, h);
        }
        push(pq);
    }
    for _ in 0..tail_steps.min(MAX_TAIL) {
        let mut pq = zero_pq;
        for (o, p) in pq.iter_mut().zip(pred.iter_mut()) {
            *o = p.tail_step();
        }
        push(pq);
    }
    let theta0 = beams.tilt(axes.map(|a| a.theta));
    let mut feasible = lo <= hi;
    let s = hi;
    // The largest normalised squared tilt and the step it is at (whose
    // radius turns it back into radians).
    let mut worst2 = (T::zero(), 0usize);
    if !violated {
        worst2 = worst_at_one;
    } else if feasible {
        // A disc inside at 1 and outside at s* has its interval above s*.
        for (j, st) in steps.iter().enumerate() {
            let (crosses, v) = beams.check(st, s);
            if crosses {
                feasible = false;
                break;
            }
            if v > worst2.0 {
                worst2 = (v, j);
            }
        }
    }
    if feasible {
        let mut axis_scale = [s; N];
        if s < one {
            refine_axes(&beams, &steps, &mut axis_scale, &mut worst2);
        }
        let (scale, axis_scale, roll_scale) = B::scales(axis_scale);
        let (w2, j) = worst2;
        let radius = tube.radius(j, inv_rho);
        return MpcDecision {
            scale,
            axis_scale,
            roll_scale,
            predicted_margin_rad: theta_max - theta0.max(radius * w2.max(T::zero()).sqrt()),
            stopped: false,
        };
    }
    // Stopped: the margin is that of capturing from the present state.
    let mut pred = new_predictions();
    let mut worst = theta0;
    for _ in 0..tail_steps.min(MAX_TAIL) {
        let mut p = [T::zero(); N];
        for (o, ap) in p.iter_mut().zip(pred.iter_mut()) {
            (*o, _) = ap.tail_step();
        }
        worst = worst.max(beams.tilt(p));
    }
    MpcDecision {
        scale: T::zero(),
        axis_scale: [T::zero(); 2],
        roll_scale: if B::STOPPED_ROLL_SCALE_ONE {
            one
        } else {
            T::zero()
        },
        predicted_margin_rad: theta_max - worst,
        stopped: true,
    }
}

/// The per-axis refinement of an admissible joint scale (see
/// [`guard_iter`]): the axes with no planned excitation take scale 1 at
/// once (they move nothing); the excited ones, when more than one, are
/// raised in turn, the least excited (by its largest normalised
/// excitation response) first. `worst2` becomes the largest normalised
/// squared tilt at the refined scales.
fn refine_axes<T: RealField + Copy, const N: usize, B: Beams<T, N>>(
    beams: &B,
    steps: &[B::Step],
    s: &mut [T; N],
    worst2: &mut (T, usize),
) {
    let mut peak = [T::zero(); N];
    for st in steps.iter() {
        for (pk, r) in peak.iter_mut().zip(B::responses(st).iter()) {
            *pk = pk.max(r.abs());
        }
    }
    let mut excited = 0usize;
    for (sk, pk) in s.iter_mut().zip(peak.iter()) {
        if *pk == T::zero() {
            *sk = T::one();
        } else {
            excited += 1;
        }
    }
    if excited >= 2 {
        for k in ascending(&peak) {
            if peak.get(k).is_some_and(|p| *p != T::zero()) {
                raise_axis(beams, steps, s, k);
            }
        }
    } else if !B::RESCORE_UNRAISED {
        return;
    }
    *worst2 = steps.iter().enumerate().fold((T::zero(), 0), |w, (j, st)| {
        let v = beams.worst_at(st, s);
        if v > w.0 {
            (v, j)
        } else {
            w
        }
    });
}

/// The indices of `key` in ascending order of their values, ties in index
/// order (an insertion sort: a few elements, no allocation, no panic).
fn ascending<T: RealField + Copy, const N: usize>(key: &[T; N]) -> [usize; N] {
    let mut order = [0usize; N];
    for (i, o) in order.iter_mut().enumerate() {
        *o = i;
    }
    let value = |k: usize| key.get(k).copied().unwrap_or(T::zero());
    for i in 1..N {
        let mut j = i;
        while j > 0 {
            let (a, b) = (
                order.get(j - 1).copied().unwrap_or(0),
                order.get(j).copied().unwrap_or(0),
            );
            if value(b) < value(a) {
                order.swap(j - 1, j);
                j -= 1;
            } else {
                break;
            }
        }
    }
    order
}

/// The second telescope's line of sight in the body X-Y plane, at `a`
/// from +X about +Z: a small rotation `theta` tilts it by `(-sin a
/// theta_x + cos a theta_y, theta_z)` about its own y and z axes. As the
/// guard's [`Beams`], every predicted step must be inside both discs,
/// beam 1 `(theta_y, theta_z)` and beam 2, each of radius `rho`; each
/// component is linear in `s`, so each disc admits an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Beam2<T> {
    /// `cos a`.
    pub cos_a: T,
    /// `sin a`.
    pub sin_a: T,
}

/// One predicted step for two beams, radius-normalised: the free response
/// `p` and the excitation response `q` of pitch and yaw (the first beam's
/// tilt, as in [`Quad`]), the second beam's free tilt about its y axis
/// `p2 = -sin a p_x + cos a p_y` and roll's share of its excitation
/// response `rx = -sin a q_x` (its pitch share, `cos a q_y`, is recomputed):
/// six numbers a step, not eight, as one beam's four-number buffer was
/// already the deepest stack frame of a control step on the target.
#[derive(Debug, Clone, Copy)]
pub struct Quad3<T> {
    p: [T; 2],
    q: [T; 2],
    p2: T,
    rx: T,
}

impl<T: RealField + Copy> Quad3<T> {
    /// Both beams' squared normalised tilt at the per-axis scales `s`
    /// (roll, pitch, yaw).
    fn at_axes(&self, s: &[T; 3], cos_a: T) -> (T, T) {
        let [sx, sy, sz] = *s;
        let qy = sy * self.q[0];
        let y = self.p[0] + qy;
        let z = self.p[1] + sz * self.q[1];
        let y2 = self.p2 + cos_a * qy + sx * self.rx;
        (y * y + z * z, y2 * y2 + z * z)
    }

    /// Both beams' tilt as lines in the scale of axis `k` (0 roll, 1
    /// pitch, 2 yaw) with the other two held at `s`: per beam `(y0, dy,
    /// z0, dz)` with the tilt `(y0 + s_k dy, z0 + s_k dz)`.
    fn lines(&self, s: &[T; 3], k: usize, cos_a: T) -> [[T; 4]; 2] {
        let z = T::zero();
        let [sx, sy, sz] = *s;
        let (sx, sy, sz) = (
            if k == 0 { z } else { sx },
            if k == 1 { z } else { sy },
            if k == 2 { z } else { sz },
        );
        let (qy, qz) = (self.q[0], self.q[1]);
        let dy = if k == 1 { qy } else { z };
        let dz = if k == 2 { qz } else { z };
        let dy2 = match k {
            0 => self.rx,
            1 => cos_a * qy,
            _ => z,
        };
        let y0 = self.p[0] + sy * qy;
        let z0 = self.p[1] + sz * qz;
        let y20 = self.p2 + cos_a * sy * qy + sx * self.rx;
        [[y0, dy, z0, dz], [y20, dy2, z0, dz]]
    }
}

impl<T: RealField + Copy> Beams<T, 3> for Beam2<T> {
    type Step = Quad3<T>;
    type Line = [T; 4];
    type Lines = [[T; 4]; 2];
    type Discs = [(T, Quad<T>); 2];
    const STOPPED_ROLL_SCALE_ONE: bool = false;
    const RESCORE_UNRAISED: bool = true;

    fn step(&self, [(px, qx), (py, qy), (pz, qz)]: [(T, T); 3], inv_rho: T) -> Quad3<T> {
        let Beam2 { cos_a, sin_a } = *self;
        let (px, py, pz) = (px * inv_rho, py * inv_rho, pz * inv_rho);
        let (qx, qy, qz) = (qx * inv_rho, qy * inv_rho, qz * inv_rho);
        Quad3 {
            p: [py, pz],
            q: [qy, qz],
            p2: cos_a * py - sin_a * px,
            rx: -(sin_a * qx),
        }
    }

    fn discs_at_one(&self, q: &Quad3<T>) -> [(T, Quad<T>); 2] {
        let ([py, pz], [qy, qz]) = (q.p, q.q);
        let q2y = self.cos_a * qy + q.rx;
        [([py, pz], [qy, qz]), ([q.p2, pz], [q2y, qz])].map(|(p, qq)| {
            let (y, z) = (p[0] + qq[0], p[1] + qq[1]);
            (y * y + z * z, Quad { p, q: qq })
        })
    }

    fn check(&self, q: &Quad3<T>, s: T) -> (bool, T) {
        let one = T::one();
        let (o1, o2) = q.at_axes(&[one; 3], self.cos_a);
        let (v1, v2) = q.at_axes(&[s; 3], self.cos_a);
        (
            (o1 <= one && v1 > one) || (o2 <= one && v2 > one),
            v1.max(v2),
        )
    }

    fn worst_at(&self, q: &Quad3<T>, s: &[T; 3]) -> T {
        let (v1, v2) = q.at_axes(s, self.cos_a);
        v1.max(v2)
    }

    fn responses(q: &Quad3<T>) -> [T; 3] {
        [q.rx, q.q[0], q.q[1]]
    }

    fn lines(&self, q: &Quad3<T>, s: &[T; 3], k: usize) -> Option<[[T; 4]; 2]> {
        Some(q.lines(s, k, self.cos_a))
    }

    // Inside at s_k = 1: the interval holds [s_k, 1] already.
    fn inside_at_one(&[y0, dy, z0, dz]: &[T; 4]) -> bool {
        let (y1, z1) = (y0 + dy, z0 + dz);
        y1 * y1 + z1 * z1 - T::one() <= T::zero()
    }

    fn line_interval(&[y0, dy, z0, dz]: &[T; 4]) -> (T, T) {
        disc_interval_quad(
            dy * dy + dz * dz,
            y0 * dy + z0 * dz,
            y0 * y0 + z0 * z0 - T::one(),
        )
    }

    fn tilt(&self, [x, y, z]: [T; 3]) -> T {
        let Beam2 { cos_a, sin_a } = *self;
        Vector2::new(y, z)
            .norm()
            .max(Vector2::new(cos_a * y - sin_a * x, z).norm())
    }

    fn scales([sx, sy, sz]: [T; 3]) -> (T, [T; 2], T) {
        (sx.min(sy).min(sz), [sy, sz], sx)
    }
}

/// The interval of `s` with `a s^2 + 2 b s + c <= 0` (`a = |q|^2`, `b =
/// p . q`, `c = |p|^2 - 1`); an empty set is returned with `lo > hi`.
fn disc_interval_quad<T: RealField + Copy>(a: T, b: T, c: T) -> (T, T) {
    let big = lit::<T>(1e30);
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
    use nalgebra::Vector3;

    /// The interval of `s` with `|p + s q| <= 1` (`p`, `q` already divided by
    /// the radius); an empty set is returned with `lo > hi`.
    fn disc_interval<T: RealField + Copy>(p: &Vector2<T>, q: &Vector2<T>) -> (T, T) {
        disc_interval_quad(q.norm_squared(), p.dot(q), p.norm_squared() - T::one())
    }

    /// A 1.7 s cosine of 3e-8 rad/s^2 on pitch over 30 steps of 0.1 s.
    fn cosine_plan() -> [Vector2<f64>; 30] {
        let a = 3e-8_f64;
        let w = 2.0 * core::f64::consts::PI / 1.7;
        core::array::from_fn(|j| Vector2::new(a * (w * (j as f64 + 0.5) * 0.1).cos(), 0.0))
    }

    /// An axis at rest on its reference.
    fn at_rest() -> AxisModel<f64> {
        AxisModel {
            theta: 0.0,
            omega: 0.0,
            theta_ref: 0.0,
            omega_ref: 0.0,
            kp: 0.16,
            kd: 0.56,
        }
    }

    /// `|theta_j|` of the plan's pitch flown open loop from rest (its ZOH
    /// double integral), the path the guard predicts with no tracking error.
    fn free_path(plan: &[Vector2<f64>; 30]) -> [f64; 30] {
        let mut path = [0.0_f64; 30];
        let (mut th, mut om) = (0.0_f64, 0.0_f64);
        for (p, x) in plan.iter().zip(path.iter_mut()) {
            th += om * 0.1 + 0.5 * p.x * 0.01;
            om += p.x * 0.1;
            *x = th.abs();
        }
        path
    }

    #[test]
    fn scale_from_rest_is_radius_over_free_peak() {
        // From rest on the reference, tracking error stays zero, so the
        // predicted pitch is s times the ZOH double integral of the plan and
        // the largest admissible s is rho / max_j |theta_j| (no tail).
        let plan = cosine_plan();
        let peak = free_path(&plan).iter().copied().fold(0.0, f64::max);
        let axis = at_rest();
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

    /// Direct simulation of the full closed-loop state (angle, rate,
    /// reference angle, reference rate per axis) under the planned
    /// accelerations (already scaled), the way the controller runs it, then
    /// `tail` steps of capture at `ws` per axis: the worst of `tilt` over
    /// the horizon and the tail (the present sample excluded).
    fn simulated_worst_of<const N: usize>(
        axes: &[AxisModel<f64>; N],
        plan: impl Iterator<Item = [f64; N]>,
        tail: usize,
        ws: [f64; N],
        tilt: impl Fn(&[[f64; 4]; N]) -> f64,
    ) -> f64 {
        let dt = 0.1;
        let h = 0.5 * dt * dt;
        let mut st = axes.map(|a| [a.theta, a.omega, a.theta_ref, a.omega_ref]);
        let mut worst = 0.0_f64;
        let mut step = |st: &mut [[f64; 4]; N], acc: [Option<f64>; N]| {
            for (((x, ax), a_plan), w) in st.iter_mut().zip(axes.iter()).zip(acc).zip(ws) {
                let [th, om, thr, wr] = *x;
                let a = a_plan.unwrap_or(-(w * w * thr) - 2.0 * w * wr);
                let u = a - ax.kp * (th - thr) - ax.kd * (om - wr);
                *x = [
                    th + om * dt + u * h,
                    om + u * dt,
                    thr + wr * dt + a * h,
                    wr + a * dt,
                ];
            }
            worst = worst.max(tilt(st));
        };
        for a in plan {
            step(&mut st, a.map(Some));
        }
        for _ in 0..tail {
            step(&mut st, [None; N]);
        }
        worst
    }

    /// [`simulated_worst_of`] for pitch and yaw at the per-axis scales `s`:
    /// the one beam's tilt.
    fn simulated_worst(
        axes: &[AxisModel<f64>; 2],
        plan: &[Vector2<f64>],
        tail: usize,
        s: [f64; 2],
        ws: f64,
    ) -> f64 {
        let plan = plan.iter().map(|a| [a.x * s[0], a.y * s[1]]);
        simulated_worst_of(axes, plan, tail, [ws; 2], |st| {
            Vector2::new(st[0][0], st[1][0]).norm()
        })
    }

    #[test]
    fn guard_scale_is_the_largest_admissible_by_direct_simulation() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let rho = 8e-9;
        let (mut scaled, mut stops, mut raised) = (0, 0, 0);
        for _ in 0..300 {
            let mut u = |scale: f64| scale * (2.0 * rng.random::<f64>() - 1.0);
            let mut axis = || AxisModel {
                theta: u(6e-9),
                omega: u(3e-9),
                theta_ref: u(6e-9),
                omega_ref: u(1e-8),
                kp: 0.16,
                kd: 0.56,
            };
            let axes = [axis(), axis()];
            let (amp_y, amp_z) = (u(4e-7), u(4e-7));
            let (wy, wz) = (3.7 + u(1.0), 4.9 + u(1.0));
            let plan: [Vector2<f64>; 30] = core::array::from_fn(|j| {
                let t = (j as f64 + 0.5) * 0.1;
                Vector2::new(amp_y * (wy * t).cos(), amp_z * (wz * t).sin())
            });
            let d = guard(&axes, &plan, 100, 0.1, 3.0, rho, 10e-9);
            if d.stopped {
                stops += 1;
                // No scale in [0, 1] is admissible.
                for i in 0..=200 {
                    let s = f64::from(i) / 200.0;
                    assert!(simulated_worst(&axes, &plan, 100, [s; 2], 3.0) > rho * (1.0 - 1e-9));
                }
                continue;
            }
            scaled += usize::from(d.scale < 1.0);
            let s = d.axis_scale;
            assert_eq!(d.scale, s[0].min(s[1]));
            let worst = simulated_worst(&axes, &plan, 100, s, 3.0);
            assert!(worst <= rho * (1.0 + 1e-9), "{worst} at {s:?}");
            let w0 = Vector2::new(axes[0].theta, axes[1].theta).norm();
            assert!((d.predicted_margin_rad - (10e-9 - worst.max(w0))).abs() < 1e-15);
            // The axis raised last is as high as the cone lets it go with
            // the other held (one pass of coordinate ascent: the first may
            // have room again), and the pair is never below the joint scale.
            let maximal = (0..2).any(|k| {
                let mut up = s;
                let (Some(u), Some(sk)) = (up.get_mut(k), s.get(k)) else {
                    return false;
                };
                *u = (sk + 1e-6).min(1.0);
                *sk < 1.0 && simulated_worst(&axes, &plan, 100, up, 3.0) > rho
            });
            assert!(d.scale == 1.0 || maximal, "{s:?}");
            let joint = (0..=2000)
                .map(|i| f64::from(i) / 2000.0)
                .filter(|x| simulated_worst(&axes, &plan, 100, [*x; 2], 3.0) <= rho)
                .fold(0.0, f64::max);
            assert!(
                s[0] >= joint - 1e-3 && s[1] >= joint - 1e-3,
                "{s:?} vs joint {joint}"
            );
            raised += usize::from(s[0] != s[1]);
        }
        // Every branch was exercised.
        assert!(
            scaled > 10 && stops > 10 && raised > 5,
            "{scaled} {stops} {raised}"
        );
    }

    /// [`simulated_worst_of`] for three axes (roll, pitch, yaw): the worst
    /// tilt of either beam over the horizon and the tail at the per-axis
    /// scales `s`, the second beam at `(cos a, sin a, 0)`.
    fn simulated_worst3(
        axes: &[AxisModel<f64>; 3],
        plan: &[Vector3<f64>],
        tail: usize,
        s: [f64; 3],
        ws: [f64; 3],
        b: Beam2<f64>,
    ) -> f64 {
        let plan = plan.iter().map(|a| [a.x * s[0], a.y * s[1], a.z * s[2]]);
        simulated_worst_of(axes, plan, tail, ws, |st| {
            let (tx, ty, tz) = (st[0][0], st[1][0], st[2][0]);
            let beam1 = Vector2::new(ty, tz).norm();
            let beam2 = Vector2::new(-b.sin_a * tx + b.cos_a * ty, tz).norm();
            beam1.max(beam2)
        })
    }

    #[test]
    fn two_beam_guard_is_the_largest_admissible_by_direct_simulation() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let rho = 8e-9;
        let ws = [2.0, 3.0, 3.0];
        let (mut scaled, mut stops, mut raised, mut roll_cut) = (0, 0, 0, 0);
        for trial in 0..300 {
            let mut u = |scale: f64| scale * (2.0 * rng.random::<f64>() - 1.0);
            let a = if trial % 2 == 0 { 1.0 } else { -1.0 } * (0.3 + 0.7 * u(1.0).abs()) * 2.0;
            let b = Beam2 {
                cos_a: a.cos(),
                sin_a: a.sin(),
            };
            let mut axis = || AxisModel {
                theta: u(3e-9),
                omega: u(2e-9),
                theta_ref: u(3e-9),
                omega_ref: u(5e-9),
                kp: 0.16,
                kd: 0.56,
            };
            let axes = [axis(), axis(), axis()];
            let (amp_x, amp_y, amp_z) = (u(4e-7), u(4e-7), u(4e-7));
            let (wx, wy, wz) = (2.0 + u(1.0), 3.7 + u(1.0), 4.9 + u(1.0));
            let plan: [Vector3<f64>; 30] = core::array::from_fn(|j| {
                let t = (j as f64 + 0.5) * 0.1;
                Vector3::new(
                    amp_x * (wx * t).sin(),
                    amp_y * (wy * t).cos(),
                    amp_z * (wz * t).sin(),
                )
            });
            let tube = Tube {
                rho,
                inv_radius: &[],
            };
            let d = guard_iter(b, &axes, plan, 100, 0.1, ws, tube, 10e-9);
            let sim = |s: [f64; 3]| simulated_worst3(&axes, &plan, 100, s, ws, b);
            if d.stopped {
                stops += 1;
                for i in 0..=200 {
                    let s = f64::from(i) / 200.0;
                    assert!(sim([s; 3]) > rho * (1.0 - 1e-9));
                }
                continue;
            }
            let s = [d.roll_scale, d.axis_scale[0], d.axis_scale[1]];
            scaled += usize::from(d.scale < 1.0);
            assert_eq!(d.scale, s[0].min(s[1]).min(s[2]));
            let worst = sim(s);
            assert!(worst <= rho * (1.0 + 1e-9), "{worst} at {s:?}");
            let w0 = Vector2::new(axes[1].theta, axes[2].theta).norm().max(
                Vector2::new(
                    -b.sin_a * axes[0].theta + b.cos_a * axes[1].theta,
                    axes[2].theta,
                )
                .norm(),
            );
            assert!(
                (d.predicted_margin_rad - (10e-9 - worst.max(w0))).abs() < 1e-15,
                "{} vs {}",
                d.predicted_margin_rad,
                10e-9 - worst.max(w0)
            );
            // The axis raised last is as high as both discs let it go.
            let maximal = (0..3).any(|k| {
                let mut up = s;
                let (Some(u), Some(sk)) = (up.get_mut(k), s.get(k)) else {
                    return false;
                };
                *u = (sk + 1e-6).min(1.0);
                *sk < 1.0 && sim(up) > rho
            });
            assert!(d.scale == 1.0 || maximal, "{s:?}");
            let joint = (0..=2000)
                .map(|i| f64::from(i) / 2000.0)
                .filter(|x| sim([*x; 3]) <= rho)
                .fold(0.0, f64::max);
            assert!(
                s.iter().all(|v| *v >= joint - 1e-3),
                "{s:?} vs joint {joint}"
            );
            raised += usize::from(s[0] != s[1] || s[1] != s[2]);
            roll_cut += usize::from(s[0] < 1.0 && s[0] < s[1].min(s[2]));
        }
        assert!(
            scaled > 50 && stops > 30 && raised > 30 && roll_cut > 10,
            "{scaled} {stops} {raised} {roll_cut}"
        );
    }

    #[test]
    fn two_beam_guard_without_roll_is_the_one_beam_guard() {
        // With roll at rest and unexcited, beam 2 reads (cos a theta_y,
        // theta_z), never more than beam 1: both guards must agree.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
        let rest = at_rest();
        let b = Beam2 {
            cos_a: 0.5,
            sin_a: 0.75_f64.sqrt(),
        };
        for _ in 0..100 {
            let mut u = |scale: f64| scale * (2.0 * rng.random::<f64>() - 1.0);
            let mut axis = || AxisModel {
                theta: u(5e-9),
                omega: u(3e-9),
                theta_ref: u(5e-9),
                omega_ref: u(1e-8),
                ..rest
            };
            let (ay, az) = (axis(), axis());
            let (amp_y, amp_z) = (u(4e-7), u(4e-7));
            let plan: [Vector2<f64>; 30] = core::array::from_fn(|j| {
                let t = (j as f64 + 0.5) * 0.1;
                Vector2::new(amp_y * (3.7 * t).cos(), amp_z * (4.9 * t).sin())
            });
            let tube = Tube {
                rho: 8e-9,
                inv_radius: &[],
            };
            let one = guard_iter(OneBeam, &[ay, az], plan, 100, 0.1, [3.0; 2], tube, 10e-9);
            let two = guard_iter(
                b,
                &[rest, ay, az],
                plan.map(|p| Vector3::new(0.0, p.x, p.y)),
                100,
                0.1,
                [3.0; 3],
                tube,
                10e-9,
            );
            assert_eq!(one.stopped, two.stopped);
            assert_eq!(two.roll_scale, if one.stopped { 0.0 } else { 1.0 });
            for (x, y) in one.axis_scale.iter().zip(two.axis_scale.iter()) {
                assert!((x - y).abs() < 1e-9, "{one:?} vs {two:?}");
            }
            assert!((one.predicted_margin_rad - two.predicted_margin_rad).abs() < 1e-17);
        }
    }

    #[test]
    fn guard_refuses_a_plan_whose_tube_leaves_the_cone() {
        // From rest a plan whose path peaks at 0.9 rho is flown at full
        // scale with no tube; with a tube growing to 0.3 rho the path plus
        // the bound must stay within rho at every step, so the scale drops
        // to what direct simulation says keeps `|theta_j| <= rho - b_j`.
        let plan = cosine_plan();
        let axis = at_rest();
        let path = free_path(&plan);
        let peak = path.iter().copied().fold(0.0, f64::max);
        let rho = peak / 0.9;
        let bound: [f64; 30] = core::array::from_fn(|j| 0.3 * rho * (j as f64 + 1.0) / 30.0);
        let inv: [f64; 30] = bound.map(|b| 1.0 / (rho - b));
        let free = Tube {
            rho,
            inv_radius: &[],
        };
        let with = Tube {
            rho,
            inv_radius: &inv,
        };
        let axes = [axis, axis];
        let open = guard_iter(OneBeam, &axes, plan, 0, 0.1, [3.0; 2], free, 2.0 * rho);
        assert!(!open.stopped && open.scale == 1.0);
        let d = guard_iter(OneBeam, &axes, plan, 0, 0.1, [3.0; 2], with, 2.0 * rho);
        assert!(!d.stopped && d.axis_scale[0] < 0.9, "{d:?}");
        // The largest scale with every step inside its own radius.
        let want = path
            .iter()
            .zip(bound.iter())
            .filter(|(x, _)| **x > 0.0)
            .map(|(x, b)| (rho - b) / x)
            .fold(1.0, f64::min);
        assert!((d.axis_scale[0] - want).abs() < 1e-9, "{d:?} vs {want}");
        // A present tilt already at the edge of a tube that leaves no room
        // stops the excitation.
        let tight = [1.0 / (1e-6 * rho); 30];
        let full = Tube {
            rho,
            inv_radius: &tight,
        };
        let near = AxisModel {
            theta: 0.5 * rho,
            ..axis
        };
        let d = guard_iter(
            OneBeam,
            &[near, axis],
            plan,
            0,
            0.1,
            [3.0; 2],
            full,
            2.0 * rho,
        );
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
