//! Driving the MPC guard ([`mpc`]): the plan over the horizon kept from
//! step to step, the loops' models, the decision, and the excitation it
//! lets through.

use nalgebra::{RealField, Vector2, Vector3};

pub(super) mod misallocation;

use super::control::AxisLoop;
use super::mpc::{self, AxisModel, MAX_HORIZON};
use super::tube::TUBE_STEPS;
use crate::math::lit;
use crate::time::Instant;

/// The guard's state.
#[derive(Debug, Clone)]
pub(super) struct Guard<T: RealField + Copy> {
    pub(super) theta_max: T,
    pub(super) rho: T,
    /// `1 / (rho - b_j)` per predicted step: the tube (`tube.rs`); `None`
    /// with it off, every step then within `rho`.
    pub(super) inv_radius: Option<[T; TUBE_STEPS]>,
    /// Capture bandwidth of pitch and yaw, rad/s: the configured one, or
    /// less where the thrusters cannot give it (`setup::capture_rates`).
    pub(super) capture: [T; 2],
    /// The same for roll, used with a second telescope only.
    pub(super) capture_roll: T,
    pub(super) horizon: usize,
    pub(super) tail: usize,
    pub(super) mpc_enabled: bool,
    /// Hold pointing only: nothing to guard.
    pub(super) hold_only: bool,
    /// Control step, s.
    pub(super) dt_s: f64,
    /// The same step as an [`Instant`] (its nanoseconds for the f32
    /// build's sample times).
    pub(super) dt: Instant,
    /// The second telescope's `cos a`, `sin a` (`None`: one telescope).
    pub(super) beam2_f64: Option<(f64, f64)>,
    pub(super) plan_cache: PlanCache<T>,
    /// The allocation's knowledge taken off the radii
    /// (`guard/misallocation.rs`); `None` with thrusters known well
    /// enough.
    pub(super) misalloc: Option<misallocation::Misallocation<T>>,
}

/// The planned pitch/yaw excitation over the horizon, kept from step to
/// step: the plan is a pure function of time, and consecutive steps share
/// all but one of its samples, so a step evaluates one new sample (three
/// waveforms) instead of `horizon` of them. A memo, not state: whatever it
/// holds, the plan it yields is the one recomputed from scratch (up to the
/// rounding of `t + j dt` against `t_prev + (j + 1) dt`).
#[derive(Debug, Clone)]
pub(super) struct PlanCache<T: RealField + Copy> {
    /// Sample `j` (at `t + j dt`) lives at `ring[(head + j) % horizon]`.
    pub(super) ring: [Vector2<T>; MAX_HORIZON],
    /// The roll samples alike, kept with a second telescope only (roll is
    /// not guarded with one).
    pub(super) roll_ring: [T; MAX_HORIZON],
    pub(super) head: usize,
    /// Step time the ring was built for.
    pub(super) t: Option<Instant>,
}

impl<T: RealField + Copy> PlanCache<T> {
    /// An empty cache (built at the first guarded step).
    pub(super) fn empty() -> Self {
        Self {
            ring: [Vector2::zeros(); MAX_HORIZON],
            roll_ring: [T::zero(); MAX_HORIZON],
            head: 0,
            t: None,
        }
    }
}

impl<T: RealField + Copy> Guard<T> {
    /// The plan moved in time (a late start, a step flown with nothing):
    /// the cache is rebuilt at the next guarded step.
    pub(super) fn forget_plan(&mut self) {
        self.plan_cache.t = None;
    }

    /// The planned pitch/yaw excitation of the step the cache was last
    /// brought to, in time order: `first` (the sample applied this step),
    /// then the ring from sample 1 on.
    pub(super) fn cached_plan(
        &self,
        first: Vector2<T>,
        horizon: usize,
    ) -> impl Iterator<Item = Vector2<T>> + '_ {
        let ring = self.plan_cache.ring.get(..horizon).unwrap_or(&[]);
        let (older, newer) = ring.split_at(self.plan_cache.head.min(ring.len()));
        core::iter::once(first)
            .chain(newer.iter().chain(older.iter()).skip(1).copied())
            .take(horizon)
    }

    /// [`Guard::cached_plan`] for roll (kept with a second telescope
    /// only).
    pub(super) fn cached_roll_plan(
        &self,
        first: T,
        horizon: usize,
    ) -> impl Iterator<Item = T> + '_ {
        let ring = self.plan_cache.roll_ring.get(..horizon).unwrap_or(&[]);
        let (older, newer) = ring.split_at(self.plan_cache.head.min(ring.len()));
        core::iter::once(first)
            .chain(newer.iter().chain(older.iter()).skip(1).copied())
            .take(horizon)
    }

    /// Bring the plan cache to the step at `t`: shift by one sample when
    /// `t` is the previous step plus `dt` (to 1e-6 dt), else rebuild.
    /// `alpha` is the excitation acceleration held over the step starting
    /// at a time, rad/s^2 (the maneuver's plan as flown). The sample times
    /// `t + j dt` are [`Instant::after`]'s: integer nanoseconds in f32.
    pub(super) fn refresh_plan(&mut self, t: Instant, alpha: &impl Fn(Instant) -> Vector3<T>) {
        let h = self.horizon.min(MAX_HORIZON);
        if h == 0 {
            return;
        }
        let dt = self.dt;
        let next = self.plan_cache.t.is_some_and(|tp| t.follows::<T>(tp, dt));
        // `h` is at most MAX_HORIZON, so the conversions cannot fail.
        let steps = |j: usize| u32::try_from(j).unwrap_or(0);
        if next {
            // The slot of the old sample 0 takes the new last sample.
            let slot = self.plan_cache.head;
            let a = alpha(t.after::<T>(dt, steps(h - 1)));
            if let Some(r) = self.plan_cache.ring.get_mut(slot) {
                *r = Vector2::new(a.y, a.z);
            }
            if self.beam2_f64.is_some() || self.misalloc.is_some() {
                if let Some(r) = self.plan_cache.roll_ring.get_mut(slot) {
                    *r = a.x;
                }
            }
            self.plan_cache.head = if slot + 1 >= h { 0 } else { slot + 1 };
        } else {
            for j in 0..h {
                let a = alpha(t.after::<T>(dt, steps(j)));
                if let Some(r) = self.plan_cache.ring.get_mut(j) {
                    *r = Vector2::new(a.y, a.z);
                }
                if let Some(r) = self.plan_cache.roll_ring.get_mut(j) {
                    *r = a.x;
                }
            }
            self.plan_cache.head = 0;
        }
        self.plan_cache.t = Some(t);
    }

    /// The second telescope for the guard, in `T`.
    pub(super) fn beam2(&self) -> Option<mpc::Beam2<T>> {
        self.beam2_f64.map(|(c, s)| mpc::Beam2 {
            cos_a: lit(c),
            sin_a: lit(s),
        })
    }

    /// The MPC's excitation scale for pitch and yaw. Holding pointing has
    /// nothing to guard: the scale is zero, and the guard is not run. What
    /// it would add is a predicted margin (no command depends on it: the
    /// only one it could change is the capture after a stop, which from the
    /// references a hold never moves off zero is zero too) that only an
    /// estimate frame carries, and a hold sends none; it cost the holding
    /// spacecraft as much as the calibrating one every step.
    pub(super) fn decision(
        &mut self,
        next: &[AxisLoop<T>; 3],
        alpha_exc: &Vector3<T>,
        t: Instant,
        alpha: &impl Fn(Instant) -> Vector3<T>,
    ) -> mpc::MpcDecision<T> {
        let full = if self.hold_only { T::zero() } else { T::one() };
        let mut decision = mpc::MpcDecision {
            scale: full,
            axis_scale: [full; 2],
            roll_scale: full,
            predicted_margin_rad: T::zero(),
            stopped: false,
        };
        if let (Some(beam2), true) = (self.beam2(), self.guarded()) {
            self.refresh_plan(t, alpha);
            self.allocation_radii(next, alpha_exc);
            let model = axis_models(next);
            let plan = self
                .cached_plan(Vector2::new(alpha_exc.y, alpha_exc.z), self.horizon)
                .zip(self.cached_roll_plan(alpha_exc.x, self.horizon))
                .map(|(pyz, px)| Vector3::new(px, pyz.x, pyz.y));
            let [cy, cz] = self.capture;
            return guard_two_beams(
                beam2,
                &model,
                plan,
                self.tail,
                lit(self.dt_s),
                [self.capture_roll, cy, cz],
                self.tube(),
                self.theta_max,
            );
        }
        if self.mpc_enabled && !self.hold_only {
            self.refresh_plan(t, alpha);
            self.allocation_radii(next, alpha_exc);
            let model = pitch_yaw_models(next);
            // Sample 0 is the excitation applied this step; the rest come
            // from the ring in time order.
            let plan = self.cached_plan(Vector2::new(alpha_exc.y, alpha_exc.z), self.horizon);
            decision = mpc::guard_iter(
                mpc::OneBeam,
                &model,
                plan,
                self.tail,
                lit(self.dt_s),
                self.capture,
                self.tube(),
                self.theta_max,
            );
        }
        decision
    }

    /// The radii the guard keeps the predicted steps in: the tube's (or
    /// `rho`), less the allocation's term where it is on.
    fn tube(&self) -> mpc::Tube<'_, T> {
        let inv_radius = match (&self.misalloc, &self.inv_radius) {
            (Some(m), _) => m.inv.as_slice(),
            (None, Some(t)) => t.as_slice(),
            (None, None) => &[],
        };
        mpc::Tube {
            rho: self.rho,
            inv_radius,
        }
    }

    /// This step's radii with the allocation's term
    /// ([`misallocation::Misallocation::radii`]), from the plan as cached
    /// (`alpha_exc` its first sample).
    fn allocation_radii(&mut self, next: &[AxisLoop<T>; 3], alpha_exc: &Vector3<T>) {
        let Some(mut m) = self.misalloc.take() else {
            return;
        };
        let plan = self
            .cached_plan(Vector2::new(alpha_exc.y, alpha_exc.z), self.horizon)
            .zip(self.cached_roll_plan(alpha_exc.x, self.horizon))
            .map(|(pyz, px)| Vector3::new(px, pyz.x, pyz.y));
        let (z, o) = (T::zero(), T::one());
        let mut beams = [[z, o, o]; 2];
        let count = match self.beam2_f64 {
            Some((c, s)) => {
                if let Some(b) = beams.get_mut(1) {
                    *b = [-lit::<T>(s), lit(c), o];
                }
                2
            }
            None => 1,
        };
        let gains = next.each_ref().map(|a| (a.kp, a.kd));
        let (rho, table) = (self.rho, self.inv_radius.as_ref());
        let base = |j: usize| {
            table
                .and_then(|t| t.get(j).or(t.last()))
                .map_or(rho, |inv| T::one() / *inv)
        };
        m.radii(
            plan,
            gains,
            lit(self.dt_s),
            beams.get(..count).unwrap_or(&[]),
            base,
        );
        self.misalloc = Some(m);
    }

    /// Whether a guard ran this step (see [`Guard::decision`]).
    pub(super) fn guarded(&self) -> bool {
        self.mpc_enabled && !self.hold_only
    }

    /// The excitation fed forward and driving the references: pitch and
    /// yaw at the MPC's scale, or the capture back to the LOS once it found
    /// no admissible scale; with one telescope roll is outside the cone and
    /// keeps its full excitation (none when holding), with two it tilts the
    /// second beam and is scaled and captured like the others.
    pub(super) fn excitation(
        &self,
        next: &[AxisLoop<T>; 3],
        alpha_exc: &Vector3<T>,
        decision: &mpc::MpcDecision<T>,
        roll_paused: bool,
    ) -> Vector3<T> {
        let [sy, sz] = decision.axis_scale;
        let roll_scale = if self.hold_only || roll_paused {
            T::zero()
        } else {
            T::one()
        };
        let (ey, ez) = if decision.stopped {
            (
                next[1].capture_accel(self.capture[0]),
                next[2].capture_accel(self.capture[1]),
            )
        } else {
            (alpha_exc.y * sy, alpha_exc.z * sz)
        };
        let ex = match self.beam2_f64 {
            None => alpha_exc.x * roll_scale,
            Some(_) if self.hold_only => T::zero(),
            Some(_) if decision.stopped => next[0].capture_accel(self.capture_roll),
            Some(_) => alpha_exc.x * decision.roll_scale,
        };
        Vector3::new(ex, ey, ez)
    }

    /// The MPC decision of the step at `t` and the excitation it lets
    /// through; a pause (not holding) stops the excitation whatever the
    /// guard found, but for roll's with `roll_on` ([`roll_flies`]).
    pub(super) fn step(
        &mut self,
        next: &[AxisLoop<T>; 3],
        pause: bool,
        roll_on: bool,
        t: Instant,
        alpha: &impl Fn(Instant) -> Vector3<T>,
    ) -> (mpc::MpcDecision<T>, Vector3<T>) {
        let alpha_exc = paused_alpha(self.hold_only, pause, roll_on, || alpha(t));
        let mut decision = self.decision(next, &alpha_exc, t, alpha);
        if pause && !self.hold_only {
            decision.stopped = true;
            decision.scale = T::zero();
            decision.axis_scale = [T::zero(); 2];
            decision.roll_scale = T::zero();
        }
        let exc = self.excitation(next, &alpha_exc, &decision, pause && !roll_on);
        if let Some(m) = self.misalloc.as_mut() {
            m.note_flown(&exc);
        }
        (decision, exc)
    }
}

/// Whether roll's excitation flies through a pause of the others: with one
/// telescope roll is outside the cone and measured by the star tracker,
/// so a pause of the tilt (not a stop) leaves it running. Stopped
/// instead, roll's reference kept the rate the excitation had given it:
/// 2e-7 rad/s after a tilt dropout of `optimal`, rolling the body 0.4 mrad
/// by the end of the run, and turning the line of sight's rate into pitch
/// (`orbit rate x roll rate`, 4e-12 rad/s^2) while the tilt was out.
pub(super) fn roll_flies(
    hold_only: bool,
    two_telescopes: bool,
    sensor_pause: bool,
    stopped: bool,
) -> bool {
    !hold_only && !two_telescopes && sensor_pause && !stopped
}

/// The excitation acceleration a step flies (`alpha`: the plan's): none
/// holding or paused, but for roll's with `roll_on`.
pub(super) fn paused_alpha<T: RealField + Copy>(
    hold_only: bool,
    pause: bool,
    roll_on: bool,
    alpha: impl FnOnce() -> Vector3<T>,
) -> Vector3<T> {
    if hold_only {
        Vector3::zeros()
    } else if !pause {
        alpha()
    } else if roll_on {
        Vector3::new(alpha().x, T::zero(), T::zero())
    } else {
        Vector3::zeros()
    }
}

/// The MPC predicts from a loop as it stands after this step's
/// measurement update, so that its prediction starts where the
/// controller does.
fn axis_model<T: RealField + Copy>(a: &AxisLoop<T>) -> AxisModel<T> {
    AxisModel {
        theta: a.theta,
        omega: a.omega,
        theta_ref: a.theta_ref,
        omega_ref: a.omega_ref,
        kp: a.kp,
        kd: a.kd,
    }
}

/// [`pitch_yaw_models`] with roll first, for two telescopes.
fn axis_models<T: RealField + Copy>(next: &[AxisLoop<T>; 3]) -> [AxisModel<T>; 3] {
    next.each_ref().map(axis_model)
}

/// Pitch and yaw's models, for one telescope.
fn pitch_yaw_models<T: RealField + Copy>(next: &[AxisLoop<T>; 3]) -> [AxisModel<T>; 2] {
    let [_, pitch, yaw] = next;
    [axis_model(pitch), axis_model(yaw)]
}

/// The guard over two beams, out of line (as it was before the guard was
/// one for both): its prediction buffer then stays out of the frame of a
/// one-telescope step, which does not run it.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn guard_two_beams<T: RealField + Copy, I: IntoIterator<Item = Vector3<T>>>(
    beam2: mpc::Beam2<T>,
    axes: &[AxisModel<T>; 3],
    plan: I,
    tail_steps: usize,
    dt: T,
    capture_rad_s: [T; 3],
    tube: mpc::Tube<'_, T>,
    theta_max: T,
) -> mpc::MpcDecision<T> {
    mpc::guard_iter(
        beam2,
        axes,
        plan,
        tail_steps,
        dt,
        capture_rad_s,
        tube,
        theta_max,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maneuver::{
        Channel, ExcitationPlan, Maneuver, ManeuverConfig, ManeuverError, Waveform,
    };

    /// Three cosines with incommensurate periods, switched on at
    /// different times; steps in sequence, then a time jump (rebuild).
    /// Each cached sample against the plan sampled afresh at `t + j dt`,
    /// within `rel` of it.
    fn check_cache<T: RealField + Copy>(rel: f64) -> Result<(), ManeuverError> {
        let cos = |amplitude: f64, period_s: f64, start_s: f64| Channel {
            waveform: Waveform::Cosine,
            amplitude,
            period_s,
            start_s,
            ..Channel::OFF
        };
        let mut plan = ExcitationPlan::NONE;
        plan.torque = [
            cos(2e-4, 16.0, 0.0),
            cos(1e-4, 1.7, 0.35),
            cos(8e-5, 1.27, 2.0),
        ];
        let mut m = Maneuver::<T>::new(&ManeuverConfig::paper(plan))?;
        let h = m.guard.horizon;
        // The plan alone, from a copy: the guard's cache is what changes.
        let flown = m.clone();
        let alpha = |t: Instant| flown.excitation_alpha(t);
        assert!(h > 2);
        let times = (0..200)
            .map(|k| f64::from(k) * 0.1)
            .chain([50.0, 50.1, 50.2]);
        for t_s in times {
            let t = Instant::from_s(t_s);
            m.guard.refresh_plan(t, &alpha);
            let a0 = alpha(t);
            let got: heapless::Vec<Vector2<T>, MAX_HORIZON> =
                m.guard.cached_plan(Vector2::new(a0.y, a0.z), h).collect();
            assert_eq!(got.len(), h);
            for (j, g) in got.iter().enumerate() {
                let a = alpha(Instant::from_s(t_s + 0.1 * j as f64));
                let (gy, gz) = (crate::math::to_f64(g.x), crate::math::to_f64(g.y));
                let (wy, wz) = (crate::math::to_f64(a.y), crate::math::to_f64(a.z));
                let err = ((gy - wy).powi(2) + (gz - wz).powi(2)).sqrt();
                let norm = (wy * wy + wz * wz).sqrt();
                assert!(
                    err <= rel * norm + 1e-30,
                    "t {t_s} j {j}: {gy} {gz} vs {wy} {wz}"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn cached_plan_is_the_plan_recomputed_from_scratch() -> Result<(), ManeuverError> {
        check_cache::<f64>(1e-9)
    }

    /// In f32 the sample times are whole nanoseconds, and `t + j dt` in
    /// integers is the time `t + j dt` read afresh: the same sample, bit
    /// for bit.
    #[test]
    fn cached_plan_in_f32_is_the_plan_recomputed_bit_for_bit() -> Result<(), ManeuverError> {
        check_cache::<f32>(0.0)
    }
}
