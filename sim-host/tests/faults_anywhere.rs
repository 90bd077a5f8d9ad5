//! Faults on any spacecraft of the constellation: a tertiary fault flies
//! on the tertiary of a triangle and is refused, by its field, in a pair;
//! a `command_loss` loses exactly the commands of its window and what
//! flies over them is the rule of a lost command.

mod common;
use common::{run_refused, TempDir};

use sim_host::scenario::Scenario;
use sim_host::sil::{run, RunOptions, RunSummary};
use sim_host::truth::faults::{FaultKind, FaultSpec, Spacecraft};

fn load(name: &str) -> Scenario {
    let s = Scenario::load(name);
    assert!(s.is_ok(), "{:?}", s.as_ref().err());
    let Ok(s) = s else { unreachable!() };
    s
}

fn flown(s: &Scenario) -> RunSummary {
    let r = run(s, &RunOptions::default());
    assert!(r.is_ok(), "{:?}", r.as_ref().err());
    let Ok(r) = r else { unreachable!() };
    assert!(r.summary.status.is_ok(), "{:?}", r.summary.status);
    r.summary
}

fn stuck_on(spacecraft: Spacecraft, thruster: usize, start_s: f64) -> FaultSpec {
    FaultSpec {
        kind: FaultKind::ThrusterStuckOn { thruster },
        spacecraft,
        start_s,
        duration_s: None,
    }
}

/// `comcal run` on `s` written to a file: exit 2, the message containing
/// every one of `needles`, nothing flown.
fn assert_refused(test: &str, s: &Scenario, needles: &[&str]) {
    let dir = TempDir::new(&format!("anywhere-{test}"));
    let text = s.to_toml();
    assert!(text.is_ok(), "{:?}", text.as_ref().err());
    let Ok(text) = text else { unreachable!() };
    let file = dir.join("s.toml");
    assert!(std::fs::write(&file, text).is_ok());
    let file = file.to_string_lossy().into_owned();
    run_refused(test, &file, needles);
}

#[test]
fn a_tertiary_fault_in_a_pair_is_refused_by_its_field() {
    let mut s = load("optimal");
    s.truth.faults = vec![
        stuck_on(Spacecraft::Primary, 0, 1.0),
        stuck_on(Spacecraft::Tertiary, 0, 1.0),
    ];
    assert_refused(
        "pair",
        &s,
        &[
            "truth.faults[1].spacecraft",
            "a pair has no tertiary",
            "tertiary",
        ],
    );
}

#[test]
fn a_tertiary_thruster_out_of_its_layout_is_refused() {
    let mut s = load("optimal-triangle");
    let n = s.truth.spacecraft(2).map_or(0, |c| c.thrusters.len());
    assert!(n > 0);
    s.truth.faults = vec![stuck_on(Spacecraft::Tertiary, n, 1.0)];
    assert_refused(
        "layout",
        &s,
        &["truth.faults[0].thruster", &format!("0 to {}", n - 1)],
    );
}

/// The tertiary's stuck thruster is flown by the tertiary's truth and
/// found by the tertiary's flight software, named as its own; the same run
/// without it reports nothing, and the pair's beams before the onset are
/// the same to the bit (the fault shifts no other noise stream).
#[test]
fn a_stuck_thruster_on_the_tertiary_is_flown_there_and_found_there() {
    let mut s = load("optimal-triangle");
    let start_s = 100.0;
    s.duration_s = start_s + 5.0;
    s.truth.faults = vec![stuck_on(Spacecraft::Tertiary, 0, start_s)];
    let m = flown(&s);
    assert_eq!(m.faults.injected.len(), 1);
    assert_eq!(m.faults.injected[0].spacecraft, "tertiary");
    assert!(!m.faults.detected.is_empty(), "{:?}", m.faults);
    for d in &m.faults.detected {
        assert_eq!(d.spacecraft, "tertiary", "{d:?}");
        assert_eq!(d.kind, "thruster_stuck_on", "{d:?}");
        assert_eq!(d.thruster, Some(0), "{d:?}");
        assert!(
            d.detected_s >= start_s && d.detected_s <= start_s + 2.0,
            "{d:?}"
        );
    }
    let mut nominal = s.clone();
    nominal.truth.faults.clear();
    let n = flown(&nominal);
    assert!(n.faults.detected.is_empty(), "{:?}", n.faults);
    // Only the beams the tertiary sends see its thrust first: the others
    // (A->B, B->A) see it only through the relative geometry, later.
    let mut before = s.clone();
    before.duration_s = start_s;
    let mut before_nominal = before.clone();
    before_nominal.truth.faults.clear();
    assert_eq!(flown(&before).beams, flown(&before_nominal).beams);
}

/// Ten replies lost in a row from `start_s`: the link counts ten lost
/// down and none up, and over the ten steps the first flies the last
/// command's plan for it and the nine after its brake and hold, none
/// with nothing (the rule of a lost command, docs/design.md, "When a frame
/// is lost").
#[test]
fn ten_commands_lost_in_a_row_are_lost_and_flown_by_the_rule() {
    let mut s = load("fault-commands-lost");
    let start_s = 100.0;
    s.duration_s = start_s + 20.0;
    for f in &mut s.truth.faults {
        assert_eq!(f.kind, FaultKind::CommandLoss);
        f.start_s = start_s;
    }
    let m = flown(&s);
    let p = &m.link.primary;
    assert_eq!((p.link.down.lost, p.link.up.lost), (10, 0), "{p:?}");
    assert_eq!(
        (p.steps_on_next, p.steps_on_hold, p.steps_without_thrust),
        (1, 9, 0),
        "{p:?}"
    );
    assert!(
        m.link.secondary.link.down.lost == 0,
        "{:?}",
        m.link.secondary
    );
}

/// Commands lost for longer than a command's fallback covers: the first
/// step flies the last command's plan for it, the next
/// `protocol::FALLBACK_STEPS - 1` its brake and hold, and the rest zero
/// thrust; over 3 s of it (30 lost, the brake and hold flying) the beam
/// stays inside the cone (with nothing after the first, as before the
/// fallback, it went to 28 nrad).
#[test]
fn commands_lost_past_the_fallback_fly_it_then_nothing_and_30_keep_the_cone() {
    let mut s = load("fault-commands-lost");
    let start_s = 100.0;
    s.duration_s = start_s + 20.0;
    let lost = |s: &mut Scenario, duration_s: f64| {
        for f in &mut s.truth.faults {
            f.start_s = start_s;
            f.duration_s = Some(duration_s);
        }
    };
    let cover = u64::from(protocol::FALLBACK_STEPS);
    lost(&mut s, 6.0);
    let m = flown(&s);
    let p = &m.link.primary;
    assert_eq!(p.link.down.lost, 60, "{p:?}");
    assert_eq!(
        (p.steps_on_next, p.steps_on_hold, p.steps_without_thrust),
        (1, cover - 1, 60 - cover),
        "{p:?}"
    );
    lost(&mut s, 3.0);
    let m = flown(&s);
    assert_eq!(m.link.primary.steps_on_hold, 29, "{:?}", m.link.primary);
    assert!(
        m.max_tilt_nrad.primary < 10.0 && m.samples_over_limit == 0,
        "{:?}",
        m.max_tilt_nrad
    );
}
