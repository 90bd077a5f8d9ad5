//! The replies' frames: the command (with its fallback should the
//! commands after it be lost) and the fault report.

use crate::maneuver::{ManeuverOutput, NextCommand, MAX_THRUSTERS};
use protocol::{CommandFrame, FaultFrame, Mode, Role, SensorFrame};

/// The wire carries only the thrusters of the layout, and the mode says
/// whether the calibration is still on (a secondary only ever holds).
pub(super) fn command_frame(
    s: &SensorFrame,
    role: Role,
    out: &ManeuverOutput,
    excitation_scale: f64,
    flags: u8,
) -> CommandFrame {
    let mode = match (role, out.excitation_stopped) {
        (Role::Secondary, _) => Mode::Hold,
        (Role::Primary, true) => Mode::ExcitationStopped,
        (Role::Primary, false) => Mode::Calibrate,
    };
    let n = usize::from(out.n_thrusters).min(MAX_THRUSTERS);
    let layout = |t: &[f64; MAX_THRUSTERS]| {
        heapless::Vec::from_slice(t.get(..n).unwrap_or(&[])).unwrap_or_default()
    };
    let thrust_n = layout(&out.thrust_n);
    let next_thrust_n = out
        .next
        .as_ref()
        .map(|c: &NextCommand| layout(&c.thrust_n))
        .unwrap_or_default();
    let single = |t: &[f32; MAX_THRUSTERS]| {
        heapless::Vec::from_slice(t.get(..n).unwrap_or(&[])).unwrap_or_default()
    };
    let [brake_thrust_n, hold_thrust_n] = out
        .fallback_thrust_n
        .as_ref()
        .map(|[b, h]| [single(b), single(h)])
        .unwrap_or_default();
    CommandFrame {
        seq: s.seq,
        t_ns: s.t_ns,
        mode,
        thrust_n,
        next_thrust_n,
        brake_thrust_n,
        hold_thrust_n,
        excitation_scale,
        flags,
    }
}

/// The wire's report of a fault isolated at the step of sensor frame `s`.
pub(super) fn fault_frame(s: &SensorFrame, d: &crate::maneuver::fdir::Detection) -> FaultFrame {
    FaultFrame {
        seq: s.seq,
        t_ns: s.t_ns,
        onset_t_ns: seconds_to_ns(d.onset_t_s),
        detected_t_ns: seconds_to_ns(d.detected_t_s),
        kind: d.kind,
        thruster: d.thruster.unwrap_or(u8::MAX),
        magnitude: d.magnitude,
    }
}

/// Non-negative seconds to whole nanoseconds (saturating; NaN gives 0).
fn seconds_to_ns(t_s: f64) -> u64 {
    let ns = libm::round(t_s * 1e9);
    if ns >= u64::MAX as f64 {
        u64::MAX
    } else if ns > 0.0 {
        ns as u64
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use crate::maneuver::single_not_above;

    #[test]
    fn single_precision_never_rounds_a_thrust_above_itself() {
        // Thrusts up to a thruster's 1e-4 N maximum, some of which the
        // nearest f32 would put above themselves.
        let mut rounded_up = 0;
        for k in 0..=1000 {
            let f = 1.0e-4 * f64::from(k) / 1000.0;
            rounded_up += usize::from(f64::from(f as f32) > f);
            let x = single_not_above(f);
            assert!(f64::from(x) <= f, "{f} {x}");
            // The largest such: the next f32 up is above it.
            assert!(f64::from(f32::from_bits(x.to_bits() + 1)) > f, "{f} {x}");
        }
        assert!(rounded_up > 100, "{rounded_up}");
        assert_eq!(single_not_above(0.0), 0.0);
    }
}
