//! What the header's faults allow the recorded frames to show: a damaged,
//! lost, repeated or held-back request only where one of the primary's
//! `link_noise` faults was active with a nonzero chance of it, a second
//! config frame only after a restart (see the replayer). A fault that can
//! show nothing (every chance 0, or after the log's end) relaxes nothing:
//! the log is checked as if the fault were absent, and the report names it.

use crate::truth::faults::{FaultKind, FaultSpec, Spacecraft};

/// What a noisy link can do to a request on its way to the flight
/// software (the log records replies before the link, so never to them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Effect {
    /// A frame lost: a gap in the sensor numbering.
    Loss,
    /// Bits flipped: a frame that does not decode.
    Flip,
    /// A frame duplicated or held back: a sensor number again or out of
    /// turn.
    Repeat,
}

#[derive(Debug, Clone, Copy)]
struct Window {
    start_s: f64,
    end_s: f64,
    loss: bool,
    flip: bool,
    repeat: bool,
}

/// The primary's `link_noise` faults as windows of possible effects.
#[derive(Debug, Clone, Default)]
pub(super) struct LinkNoise {
    windows: Vec<Window>,
    /// Slack at each end of a window, s: a frame held back comes out with
    /// the next burst, a step later.
    slack_s: f64,
}

impl LinkNoise {
    /// The windows of `faults` on the primary with a nonzero chance of
    /// some effect; `dt_s` the control step.
    pub(super) fn of(faults: &[FaultSpec], dt_s: f64) -> Self {
        let windows = faults
            .iter()
            .filter(|f| f.spacecraft == Spacecraft::Primary)
            .filter_map(|f| match f.kind {
                FaultKind::LinkNoise {
                    loss,
                    bit_flip_per_byte,
                    duplicate,
                    reorder,
                } => Some(Window {
                    start_s: f.start_s,
                    end_s: f.end_s().unwrap_or(f64::INFINITY),
                    loss: loss > 0.0,
                    flip: bit_flip_per_byte > 0.0,
                    repeat: duplicate > 0.0 || reorder > 0.0,
                }),
                _ => None,
            })
            .filter(|w| w.loss || w.flip || w.repeat)
            .collect();
        Self {
            windows,
            slack_s: 2.0 * dt_s,
        }
    }

    /// Whether the link can do anything at all.
    pub(super) fn any(&self) -> bool {
        !self.windows.is_empty()
    }

    /// Whether `effect` was possible at some time in `from_s ..= to_s`.
    pub(super) fn allows(&self, effect: Effect, from_s: f64, to_s: f64) -> bool {
        self.windows.iter().any(|w| {
            let can = match effect {
                Effect::Loss => w.loss,
                Effect::Flip => w.flip,
                Effect::Repeat => w.repeat,
            };
            can && w.start_s - self.slack_s <= to_s && from_s <= w.end_s + self.slack_s
        })
    }
}

/// The primary's faults of the header that act on its link and that no
/// log of `duration_s` can show: a `link_noise` whose chances are all 0,
/// an `fsw_restart` at or after the end. Described for the report.
pub(super) fn inert_faults(faults: &[FaultSpec], duration_s: f64) -> Vec<String> {
    faults
        .iter()
        .filter(|f| f.spacecraft == Spacecraft::Primary)
        .filter_map(|f| match f.kind {
            FaultKind::LinkNoise {
                loss,
                bit_flip_per_byte,
                duplicate,
                reorder,
            } if [loss, bit_flip_per_byte, duplicate, reorder]
                .iter()
                .all(|p| *p == 0.0) =>
            {
                Some(format!(
                    "link_noise from {:.1} s with every chance 0 (checked as a perfect link)",
                    f.start_s
                ))
            }
            FaultKind::LinkNoise { .. } if f.start_s >= duration_s => Some(format!(
                "link_noise from {:.1} s, after the run's end at {duration_s:.1} s (checked as a perfect link)",
                f.start_s
            )),
            FaultKind::FswRestart if f.start_s >= duration_s => Some(format!(
                "fsw_restart at {} s, after the run's end at {duration_s:.1} s",
                f.start_s
            )),
            _ => None,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(loss: f64, start_s: f64, duration_s: Option<f64>) -> FaultSpec {
        FaultSpec {
            kind: FaultKind::LinkNoise {
                loss,
                bit_flip_per_byte: 0.0,
                duplicate: 0.0,
                reorder: 0.0,
            },
            spacecraft: Spacecraft::Primary,
            start_s,
            duration_s,
        }
    }

    #[test]
    fn effects_only_inside_windows_with_a_chance() {
        let n = LinkNoise::of(&[noise(0.1, 10.0, Some(5.0))], 0.1);
        assert!(n.any());
        assert!(n.allows(Effect::Loss, 12.0, 12.1));
        assert!(!n.allows(Effect::Flip, 12.0, 12.1));
        assert!(!n.allows(Effect::Loss, 1.0, 9.0));
        assert!(!n.allows(Effect::Loss, 16.0, 20.0));
        let zero = [noise(0.0, 0.0, None)];
        assert!(!LinkNoise::of(&zero, 0.1).any());
        assert_eq!(inert_faults(&zero, 60.0).len(), 1);
        assert!(inert_faults(&[noise(0.1, 0.0, None)], 60.0).is_empty());
    }
}
