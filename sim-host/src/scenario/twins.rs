//! The 1e-5 twins of the designed built-ins: each designed maneuver with
//! every spacecraft's thrusters drawn and known at 1e-5 rad and 1e-5 of
//! scale, the thruster knowledge `dual-channel` flies with, so that a
//! design and the dual channel compare like with like. `scenario.rs`
//! builds them (`twins`) from these pieces, which name only the truth and
//! the onboard tuning so that this module does not import its parent.

use crate::truth::TruthConfig;
use protocol::OnboardTuning;

/// Thruster misalignment (rad, 1-sigma) and scale error (1-sigma) of a
/// twin, drawn by the truth and known so onboard: `dual-channel`'s level.
pub const TWIN_THRUSTER_ERROR: f64 = 1e-5;

/// The suffix a twin's name adds to its design's.
pub const TWIN_SUFFIX: &str = "-1e-5";

/// The twin's name.
pub fn name(design: &str) -> String {
    format!("{design}{TWIN_SUFFIX}")
}

/// The twin's description, which names its design.
pub fn description(design: &str) -> String {
    format!(
        "`{design}` with every spacecraft's thrusters misaligned by 1e-5 rad and scaled by 1e-5 (1-sigma) and known so: dual-channel's thruster knowledge, to compare like with like"
    )
}

/// Every spacecraft's thrusters drawn at the twin's level, and the flight
/// software told so; nothing else is touched.
pub fn thrusters_at_twin_level(truth: &mut TruthConfig, onboard: &mut OnboardTuning) {
    for sc in [&mut truth.primary, &mut truth.secondary]
        .into_iter()
        .chain(truth.tertiary.as_mut())
    {
        sc.thruster_misalignment_rad = TWIN_THRUSTER_ERROR;
        sc.thruster_scale_sigma = TWIN_THRUSTER_ERROR;
    }
    onboard.thruster_misalignment_known_rad = TWIN_THRUSTER_ERROR;
    onboard.thruster_scale_known = TWIN_THRUSTER_ERROR;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{builtins, Scenario};

    /// Undoing the thruster fields (and the name) must give the design
    /// back byte for byte: any other field the derivation touched shows.
    #[test]
    fn each_twin_differs_from_its_design_only_in_the_thrusters() {
        let all = builtins();
        let find = |name: &str| all.iter().find(|s| s.name == name).cloned();
        for base in [
            "optimal",
            "optimal-0.8un",
            "optimal-1.5un",
            "optimal-triangle",
        ] {
            let name = name(base);
            let (design, twin) = (find(base), find(&name));
            assert!(
                design.is_some() && twin.is_some(),
                "{base} or {name} missing"
            );
            let (Some(design), Some(mut t)) = (design, twin) else {
                continue;
            };
            for sc in [&t.truth.primary, &t.truth.secondary]
                .into_iter()
                .chain(t.truth.tertiary.as_ref())
            {
                assert_eq!(sc.thruster_misalignment_rad, TWIN_THRUSTER_ERROR, "{name}");
                assert_eq!(sc.thruster_scale_sigma, TWIN_THRUSTER_ERROR, "{name}");
            }
            assert_eq!(
                t.onboard.thruster_misalignment_known_rad,
                TWIN_THRUSTER_ERROR
            );
            assert_eq!(t.onboard.thruster_scale_known, TWIN_THRUSTER_ERROR);
            assert!(t.description.starts_with(&format!("`{base}`")), "{name}");
            t.name = design.name.clone();
            t.description = design.description.clone();
            let truth = &mut t.truth;
            let undo = [
                (&mut truth.primary, &design.truth.primary),
                (&mut truth.secondary, &design.truth.secondary),
            ];
            for (sc, orig) in undo {
                sc.thruster_misalignment_rad = orig.thruster_misalignment_rad;
                sc.thruster_scale_sigma = orig.thruster_scale_sigma;
            }
            if let (Some(sc), Some(orig)) = (truth.tertiary.as_mut(), &design.truth.tertiary) {
                sc.thruster_misalignment_rad = orig.thruster_misalignment_rad;
                sc.thruster_scale_sigma = orig.thruster_scale_sigma;
            }
            t.onboard.thruster_misalignment_known_rad =
                design.onboard.thruster_misalignment_known_rad;
            t.onboard.thruster_scale_known = design.onboard.thruster_scale_known;
            let toml = |s: &Scenario| s.to_toml_every_key().ok();
            let undone = toml(&t);
            assert!(undone.is_some(), "{name} writes as TOML");
            assert_eq!(undone, toml(&design), "{name} differs beyond its thrusters");
        }
    }
}
