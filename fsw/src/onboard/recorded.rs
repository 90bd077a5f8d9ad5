//! Estimation-only mode ([`Onboard::estimation_only`]): the onboard loop
//! on recorded telemetry, the estimator fed with the commands that flew.

use super::{
    flew_over_step, missed_steps_between, Applied, Onboard, OnboardError, Replies, MAX_THRUSTERS,
};
use nalgebra::RealField;
use protocol::{command_flags, health, CommandFrame, Mode, SensorFrame};

impl<T: RealField + Copy> Onboard<T> {
    /// Estimation-only: the estimator on the step a recorded sensor frame
    /// closes, as [`Onboard::sense`] runs it; what flies over the step it
    /// opens is the command frame that follows (nothing, until it comes).
    pub(super) fn sense_recorded(&mut self, s: &SensorFrame) -> Result<Replies, OnboardError> {
        let a = self.active.as_mut().ok_or(OnboardError::NotConfigured)?;
        if a.last_seq.is_some_and(|q| s.seq <= q) {
            return Err(OnboardError::StaleSequence);
        }
        if a.last_t_ns.is_some_and(|t| s.t_ns <= t) {
            return Err(OnboardError::TimeNotIncreasing);
        }
        let t_s = s.t_ns as f64 * 1e-9;
        let missed = a
            .last_t_ns
            .map(|t| missed_steps_between::<T>(t, s.t_ns, a.dt_s));
        let flew = flew_over_step(a, &s.flown, missed);
        a.last_t_ns = Some(s.t_ns);
        a.last_seq = Some(s.seq);
        if protocol::validate::sensor_frame_in_range(s) {
            Self::run_estimator(a, s, t_s, flew);
        } else {
            a.sticky_health |= health::INPUT_REJECTED;
        }
        a.applied_alt = if missed == Some(0) {
            a.applied_next
        } else {
            None
        };
        a.applied = Some(Applied::NOTHING);
        a.applied_next = None;
        a.command_due = true;
        Ok(Replies::default())
    }

    /// Estimation-only: the recorded command that answered the sensor
    /// frame just taken flies over the step it opened (its wrench summed
    /// as the allocation sums it, [`crate::maneuver::Maneuver::commanded_wrench`]); its
    /// mode and flags carry the health bits the maneuver would have set;
    /// the estimate frame follows when due, as in flight.
    pub(super) fn take_command(&mut self, c: &CommandFrame) -> Result<Replies, OnboardError> {
        let a = self.active.as_mut().ok_or(OnboardError::NotConfigured)?;
        if !a.command_due || a.last_seq != Some(c.seq) {
            return Err(OnboardError::CommandOutOfStep);
        }
        a.command_due = false;
        let recorded = |t: &[f64]| {
            let mut thrust_n = [0.0; MAX_THRUSTERS];
            for (o, f) in thrust_n.iter_mut().zip(t) {
                *o = *f;
            }
            let (force_n, torque_nm, n_firing) = a.maneuver.commanded_wrench(&thrust_n);
            Applied::of(thrust_n, torque_nm, force_n, n_firing)
        };
        let applied = recorded(&c.thrust_n);
        let next = (!c.next_thrust_n.is_empty()).then(|| recorded(&c.next_thrust_n));
        a.applied = Some(applied);
        a.applied_next = next;
        if c.mode == Mode::ExcitationStopped {
            a.sticky_health |= health::EXCITATION_STOPPED;
        }
        if c.flags & command_flags::INPUT_REJECTED != 0 {
            a.sticky_health |= health::INPUT_REJECTED;
        }
        if c.flags & command_flags::FAULT_FOLLOWS != 0 {
            a.sticky_health |= health::FAULT_DETECTED;
        }
        let estimate = Self::due_estimate(a, c.seq, c.t_ns, c.excitation_scale);
        Ok(Replies {
            command: None,
            estimate,
            fault: None,
        })
    }
}
