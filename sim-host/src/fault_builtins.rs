//! The built-in fault scenarios that name a spacecraft other than the
//! primary, or a fault of more than one part: what each flies and on which
//! designed maneuver (`crate::scenario` builds them on it). Kept apart from
//! the scenario module so that its file stays within the house's size.

use crate::truth::faults::{FaultKind, FaultSpec, Sensor, Spacecraft};

/// Commands lost in a row in `fault-commands-lost`: the issue's "at least
/// 10 consecutive lost commands".
pub const COMMANDS_LOST: u32 = 10;

/// One built-in: its name, the designed maneuver it is flown on, what it
/// says it is and its faults.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultBuiltin {
    /// Scenario name.
    pub name: &'static str,
    /// The designed built-in it is flown on (`optimal`, `optimal-triangle`).
    pub base: &'static str,
    /// Its description.
    pub description: String,
    /// Its `[[truth.faults]]`.
    pub faults: Vec<FaultSpec>,
}

fn fault(
    kind: FaultKind,
    spacecraft: Spacecraft,
    start_s: f64,
    duration_s: Option<f64>,
) -> FaultSpec {
    FaultSpec {
        kind,
        spacecraft,
        start_s,
        duration_s,
    }
}

/// The four built-ins: a stuck thruster on the secondary, a fault on the
/// tertiary of a triangle, `COMMANDS_LOST` commands lost in a row, the tilt
/// sensor and the star tracker out together. `start_s` is when the faults
/// start (the other built-ins' time) and `dt_s` the control step of
/// `optimal`, so that the command loss is a whole number of steps.
pub fn fault_builtins(start_s: f64, dt_s: f64) -> Vec<FaultBuiltin> {
    // The secondary's fault is the one the issue flew as a user would: off
    // the other built-ins' time, on a thruster other than 0.
    let secondary_s = 1234.5;
    let lost_s = f64::from(COMMANDS_LOST) * dt_s;
    let both_s = 30.0;
    vec![
        FaultBuiltin {
            name: "fault-secondary-stuck-off",
            base: "optimal",
            description: format!(
                "optimal with the secondary's thruster 5 stuck off from {secondary_s} s (the spacecraft that holds its pointing)"
            ),
            faults: vec![fault(
                FaultKind::ThrusterStuckOff { thruster: 5 },
                Spacecraft::Secondary,
                secondary_s,
                None,
            )],
        },
        FaultBuiltin {
            name: "fault-tertiary-stuck-on",
            base: "optimal-triangle",
            description: format!(
                "optimal-triangle with the tertiary's thruster 0 stuck on at its maximum from {start_s} s"
            ),
            faults: vec![fault(
                FaultKind::ThrusterStuckOn { thruster: 0 },
                Spacecraft::Tertiary,
                start_s,
                None,
            )],
        },
        FaultBuiltin {
            name: "fault-commands-lost",
            base: "optimal",
            description: format!(
                "optimal with {COMMANDS_LOST} of the primary's commands lost in a row from {start_s} s ({lost_s} s of replies lost, the sensor frames still delivered)"
            ),
            faults: vec![fault(
                FaultKind::CommandLoss,
                Spacecraft::Primary,
                start_s,
                Some(lost_s),
            )],
        },
        FaultBuiltin {
            name: "fault-tilt-star-dropout",
            base: "optimal",
            description: format!(
                "optimal with the primary's tilt sensor and star tracker out together for {both_s} s from {start_s} s"
            ),
            faults: [Sensor::Tilt, Sensor::Star]
                .into_iter()
                .map(|sensor| {
                    fault(
                        FaultKind::SensorDropout { sensor },
                        Spacecraft::Primary,
                        start_s,
                        Some(both_s),
                    )
                })
                .collect(),
        },
    ]
}
