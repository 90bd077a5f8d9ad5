//! Cross-crate integration tests live in `tests/tests/`; this library holds
//! only helpers they share.

use protocol::{decode, Frame, Mode};

/// What one batch of a flight software's replies held.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ReplyCount {
    /// Command frames.
    pub commands: usize,
    /// Commands not idle that fire at least one thruster.
    pub active_with_thrust: usize,
    /// Estimate frames.
    pub estimates: usize,
}

/// Check a flight software's reply bytes against what it must never send,
/// whatever it was sent: every frame decodes and is a command, an
/// estimate or a fault report (its size finite); a command names every thruster of the configuration in force
/// (`max_n`, its limits) or none, and each thrust is finite and within
/// `[0, max_n]`, and so does its plan for the step after; the excitation scale, and every estimate, sigma and
/// pointing margin of an estimate frame, is finite.
pub fn check_replies(replies: &[u8], max_n: &[f64]) -> Result<ReplyCount, String> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let mut n = ReplyCount::default();
    for frame in replies.split_inclusive(|b| *b == 0) {
        match decode(frame) {
            Ok(Frame::Command(c)) => {
                n.commands += 1;
                if !c.excitation_scale.is_finite() {
                    return Err(format!("excitation scale {}", c.excitation_scale));
                }
                // The command, the one for the step after should the next
                // be lost, and the brake and hold should more be: any flies.
                let single = |l: &[f32]| l.iter().map(|f| f64::from(*f)).collect::<Vec<f64>>();
                let (brake, hold) = (single(&c.brake_thrust_n), single(&c.hold_thrust_n));
                for (what, thrusts) in [
                    ("", &c.thrust_n[..]),
                    (" for the step after", &c.next_thrust_n[..]),
                    (" to brake", &brake[..]),
                    (" to hold", &hold[..]),
                ] {
                    if !thrusts.is_empty() && thrusts.len() != max_n.len() {
                        return Err(format!(
                            "{} thrusts{what} for {} thrusters",
                            thrusts.len(),
                            max_n.len()
                        ));
                    }
                    for (k, (f, max)) in thrusts.iter().zip(max_n).enumerate() {
                        if !(f.is_finite() && *f >= 0.0 && *f <= *max) {
                            return Err(format!("thruster {k} commanded {f} N{what}, max {max} N"));
                        }
                    }
                }
                if c.mode != Mode::Idle && c.thrust_n.iter().any(|f| *f > 0.0) {
                    n.active_with_thrust += 1;
                }
            }
            Ok(Frame::Estimate(e)) => {
                n.estimates += 1;
                let ok = [e.accel, e.dynamics, e.fused]
                    .iter()
                    .all(|m| finite(&m.d_m) && finite(&m.sigma_m))
                    && e.pointing_margin_rad.is_finite()
                    && e.excitation_scale.is_finite();
                if !ok {
                    return Err(format!("estimate not finite: {e:?}"));
                }
            }
            Ok(Frame::Fault(f)) => {
                if !f.magnitude.is_finite() {
                    return Err(format!("fault report not finite: {f:?}"));
                }
            }
            Ok(other) => return Err(format!("unexpected reply {:?}", other.kind())),
            Err(err) => return Err(format!("a reply does not decode: {err:?}")),
        }
    }
    Ok(n)
}
