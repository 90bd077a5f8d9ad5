//! The attitude observers: the measurements they take (roll from the star
//! tracker or the two tilts, pitch and yaw from the tilt), the pause a
//! tilt dropout starts, and the history kept to run them again once a
//! thruster fault is isolated.

use nalgebra::{Matrix3, RealField, Vector2, Vector3};

use super::allocation::Allocator;
use super::control::{self, AxisLoop};
use super::fdir;
use super::interface::ManeuverInput;
use crate::math::lit;

/// How long the excitation stays paused after the tilt sensor is back, s:
/// the pitch and yaw observers ran open loop through the dropout and need
/// a few of their time constants to settle before the MPC can trust their
/// prediction again (resuming at once took the beam to 11.8 nrad after a
/// 10 s dropout).
pub const RESUME_SETTLE_S: f64 = 5.0;

/// Samples of observer history kept for the replay after an isolation:
/// enough to reach back to the onset of the slowest isolation.
pub(super) const HISTORY: usize = fdir::MAX_ISOLATE_SAMPLES as usize + 2;

/// What the observers took from a sample.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sensed<T: RealField + Copy> {
    /// The sample's angles (roll, pitch tilt, yaw tilt), rad, and whether
    /// the observers used them (roll's sensor, tilt).
    pub(super) meas_rad: Vector3<T>,
    pub(super) valid: [bool; 2],
    /// Pitch and yaw innovations (zero without a tilt sample), rad.
    pub(super) innovation: Vector2<T>,
    /// Until when the excitation is paused, s.
    pub(super) paused_until_s: Option<f64>,
}

/// The observers' state besides the loops themselves.
#[derive(Debug, Clone)]
pub(super) struct Observers<T: RealField + Copy> {
    /// The excitation is paused until then (a tilt dropout), s.
    pub(super) paused_until_s: Option<f64>,
    /// The last [`HISTORY`] samples, oldest overwritten first.
    pub(super) history: [ObserverStep<T>; HISTORY],
    pub(super) history_head: usize,
    /// Control step, s.
    pub(super) dt_s: f64,
    /// The second telescope's `cos a`, `sin a` (`None`: one telescope):
    /// with it roll is measured by the two tilts.
    pub(super) beam2_f64: Option<(f64, f64)>,
}

/// What the attitude observers did at one sample, kept so that once a
/// thruster fault is isolated they can be run again from its onset with
/// the fault's torque in the model: until then they had propagated
/// without it, and the rate they lag by is what carries the beam out.
#[derive(Debug, Clone, Copy)]
pub(super) struct ObserverStep<T: RealField + Copy> {
    /// Sample time, s.
    pub(super) t_s: f64,
    /// The sample's angles (roll, pitch tilt, yaw tilt), rad, and whether
    /// the observers used them (star tracker, tilt).
    pub(super) meas_rad: Vector3<T>,
    pub(super) valid: [bool; 2],
    /// The fault monitor's force departure at the sample, N.
    pub(super) departure_n: Vector3<T>,
    /// Angle, rate and disturbance per axis after the sample's update.
    pub(super) state: [[T; 3]; 3],
    /// Acceleration applied over the step that starts here, rad/s^2.
    pub(super) applied_rad_s2: Vector3<T>,
}

impl<T: RealField + Copy> ObserverStep<T> {
    /// The step at `t_s`: what the observers took from its sample, the
    /// monitor's departure at it, their state after it (`next`) and the
    /// acceleration `applied_rad_s2` over the step it starts.
    pub(super) fn new(
        t_s: f64,
        sensed: &Sensed<T>,
        monitor: &fdir::ThrusterMonitor<T>,
        next: &[AxisLoop<T>; 3],
        applied_rad_s2: Vector3<T>,
    ) -> Self {
        Self {
            t_s,
            meas_rad: sensed.meas_rad,
            valid: sensed.valid,
            departure_n: monitor.last_departure_n(),
            state: next.map(|a| [a.theta, a.omega, a.bias]),
            applied_rad_s2,
        }
    }

    pub(super) fn empty() -> Self {
        Self {
            t_s: f64::NAN,
            meas_rad: Vector3::zeros(),
            valid: [false; 2],
            departure_n: Vector3::zeros(),
            state: [[T::zero(); 3]; 3],
            applied_rad_s2: Vector3::zeros(),
        }
    }
}

/// Roll is observed by its sensor (the star tracker, or with a second
/// telescope the two tilts: [`Observers::roll_measurement`]), pitch and
/// yaw by the beam tilt (far finer, and what the cone is about).
/// Each only with its sensor valid. Returns the pitch and yaw
/// innovations (the fault monitor's torque evidence; zero without a
/// tilt sample).
fn update_observers<T: RealField + Copy>(
    next: &mut [AxisLoop<T>; 3],
    roll: T,
    roll_valid: bool,
    input: &ManeuverInput,
) -> Vector2<T> {
    let [ax, ay, az] = next;
    let [tilt_y, tilt_z] = input.tilt_rad;
    if roll_valid {
        ax.update(roll);
    }
    if input.valid {
        Vector2::new(ay.update(lit(tilt_y)), az.update(lit(tilt_z)))
    } else {
        Vector2::zeros()
    }
}

impl<T: RealField + Copy> Observers<T> {
    /// No history, no pause, for control step `dt_s` and the second
    /// telescope `beam2_f64` (`cos a`, `sin a`), if any.
    pub(super) fn new(dt_s: f64, beam2_f64: Option<(f64, f64)>) -> Self {
        Self {
            paused_until_s: None,
            history: [ObserverStep::empty(); HISTORY],
            history_head: 0,
            dt_s,
            beam2_f64,
        }
    }

    /// Roll and whether it was measured this sample: the star tracker's
    /// (`star_roll`) with one telescope; with two, from the tilts
    /// ([`control::roll_from_tilts_rad`]), valid only when both are: a tilt dropout
    /// propagates roll open loop as it does pitch and yaw, rather than fall
    /// back to a sensor ten thousand times noisier at a bandwidth designed
    /// for nrad.
    pub(super) fn roll_measurement(&self, star_roll: T, input: &ManeuverInput) -> (T, bool) {
        match self.beam2_f64 {
            None => (star_roll, input.star_valid),
            Some((cos_a, sin_a)) => (
                lit(control::roll_from_tilts_rad(
                    input.tilt_rad[0],
                    input.tilt2_rad[0],
                    cos_a,
                    sin_a,
                )),
                input.valid && input.tilt2_valid,
            ),
        }
    }

    /// Both beams' tilt samples valid (the second only counts when there
    /// is one): without them the excitation pauses.
    pub(super) fn tilts_valid(&self, input: &ManeuverInput) -> bool {
        input.valid && (self.beam2_f64.is_none() || input.tilt2_valid)
    }

    pub(super) fn record(&mut self, step: ObserverStep<T>) {
        if let Some(slot) = self.history.get_mut(self.history_head) {
            *slot = step;
        }
        self.history_head = (self.history_head + 1) % HISTORY;
    }

    /// Run the observers again from the sample before the fault's onset to
    /// this one (`sensed`, `departure_n`), with the torque of the
    /// isolated thruster in each step's applied acceleration: the force
    /// the monitor saw over the step along the thruster's direction, times
    /// its torque arm (from `alloc`, the layout before the fault, and
    /// `j_inv`, the inverse inertia). Only the angle, rate and disturbance
    /// states change (the references follow the excitation, which the
    /// fault did not touch). Nothing happens when the history does not
    /// reach back far enough, or the fault names no thruster.
    pub(super) fn replay(
        &self,
        next: &mut [AxisLoop<T>; 3],
        d: &fdir::Detection,
        sensed: &Sensed<T>,
        departure_n: &Vector3<T>,
        alloc: &Allocator<T>,
        j_inv: &Matrix3<T>,
    ) {
        let (meas_rad, valid) = (&sensed.meas_rad, sensed.valid);
        let Some((u, tau)) = d.thruster.and_then(|k| alloc.unit_wrench(usize::from(k))) else {
            return;
        };
        let fault_alpha = |departure: &Vector3<T>| *j_inv * tau * departure.dot(&u);
        // The sample before the onset, oldest first from there.
        let half = 0.5 * self.dt_s;
        let Some(start) = (0..HISTORY).find(|&i| {
            let j = (self.history_head + i) % HISTORY;
            self.history
                .get(j)
                .is_some_and(|h| (h.t_s - (d.onset_t_s - self.dt_s)).abs() < half)
        }) else {
            return;
        };
        let entry = |i: usize| self.history.get((self.history_head + i) % HISTORY);
        let Some(first) = entry(start) else {
            return;
        };
        let mut axes = *next;
        for (ax, st) in axes.iter_mut().zip(first.state.iter()) {
            [ax.theta, ax.omega, ax.bias] = *st;
        }
        let mut prev = *first;
        for i in start + 1..=HISTORY {
            // The samples after the start, then this one.
            let (meas, valid, departure) = match entry(i).filter(|_| i < HISTORY) {
                Some(h) => (h.meas_rad, h.valid, h.departure_n),
                None => (*meas_rad, valid, *departure_n),
            };
            let alpha = prev.applied_rad_s2 + fault_alpha(&departure);
            let [roll_valid, tilt_valid] = valid;
            for ((k, ax), (a, m)) in axes
                .iter_mut()
                .enumerate()
                .zip(alpha.iter().zip(meas.iter()))
            {
                ax.propagate(*a, T::zero());
                let used = if k == 0 { roll_valid } else { tilt_valid };
                if used {
                    ax.update(*m);
                }
            }
            match entry(i).filter(|_| i < HISTORY) {
                Some(h) => prev = *h,
                None => break,
            }
        }
        for (n, ax) in next.iter_mut().zip(axes.iter()) {
            n.theta = ax.theta;
            n.omega = ax.omega;
            n.bias = ax.bias;
        }
    }

    /// The observers' part of a step: take the sample's measurements into
    /// `next`, and find whether the excitation is to pause.
    pub(super) fn observe(
        &self,
        next: &mut [AxisLoop<T>; 3],
        star_roll: T,
        input: &ManeuverInput,
    ) -> Sensed<T> {
        let (roll, roll_valid) = self.roll_measurement(star_roll, input);
        let innovation = update_observers(next, roll, roll_valid, input);
        let paused_until_s = if self.tilts_valid(input) {
            self.paused_until_s
        } else {
            Some(input.t_s + RESUME_SETTLE_S)
        };
        let [tilt_y, tilt_z] = input.tilt_rad;
        Sensed {
            meas_rad: Vector3::new(roll, lit(tilt_y), lit(tilt_z)),
            valid: [roll_valid, input.valid],
            innovation,
            paused_until_s,
        }
    }
}
