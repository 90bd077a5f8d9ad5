//! Faults in flight: a thruster stuck on, stuck off or noisy, and sensor
//! dropouts, flown by the truth (`truth::faults`) against the flight
//! software, which must find the fault from the net force, stop exciting,
//! fly without the failed thruster and say what it found and when.
//!
//! The built-in fault scenarios start their faults at 1800 s of a 3600 s
//! run; these tests fly the same faults at 200 s of a 400 s run, inside
//! the same designed maneuver, to keep the suite short.

use protocol::{command_flags, decode, CommandFrame, Frame, Mode};
use sim_host::link::{FswLink, InProcess};
use sim_host::scenario::Scenario;
use sim_host::sil::{run, run_with, RunOptions, RunSummary, SimError};
use sim_host::truth::faults::FaultSpec;

const START_S: f64 = 200.0;
const DURATION_S: f64 = 400.0;
/// Flown after a thruster fault's start, s.
const AFTER_FAULT_S: f64 = 200.0;
const THETA_MAX_NRAD: f64 = 10.0;

/// The flight software in this process, with every command it sent kept.
struct Recording {
    inner: InProcess,
    commands: Vec<CommandFrame>,
}

impl FswLink for Recording {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        let start = reply.len();
        self.inner.exchange(request, reply)?;
        let new = reply.get(start..).unwrap_or(&[]);
        for frame in new.split_inclusive(|b| *b == 0) {
            if let Ok(Frame::Command(c)) = decode(frame) {
                self.commands.push(c);
            }
        }
        Ok(())
    }

    fn restart(&mut self) -> Result<(), SimError> {
        self.inner.restart()
    }
}

/// The built-in `name` with its faults moved to start at [`START_S`] and
/// the run cut to `duration_s`.
fn shortened(name: &str, duration_s: f64) -> Scenario {
    shortened_at(name, START_S, duration_s)
}

/// The built-in `name` with its faults moved to start at `start_s` and the
/// run cut to `duration_s`.
fn shortened_at(name: &str, start_s: f64, duration_s: f64) -> Scenario {
    let s = Scenario::load(name);
    assert!(s.is_ok(), "{:?}", s.as_ref().err());
    let Ok(mut s) = s else { unreachable!() };
    let first = s
        .truth
        .faults
        .iter()
        .map(|f| f.start_s)
        .fold(f64::INFINITY, f64::min);
    s.truth.faults = s
        .truth
        .faults
        .iter()
        .map(|f| FaultSpec {
            start_s: f.start_s - first + start_s,
            ..*f
        })
        .collect();
    s.duration_s = duration_s;
    s
}

/// Run with every command recorded, on both links; the links after it.
fn run_recording(s: &Scenario) -> (RunSummary, [Recording; 2]) {
    let mut links = [0, 1].map(|_| Recording {
        inner: InProcess::new(s.onboard.float),
        commands: Vec::new(),
    });
    let r = run_with(s, &RunOptions::default(), &mut links);
    assert!(r.is_ok(), "{:?}", r.as_ref().err());
    let Ok(r) = r else { unreachable!() };
    assert!(r.summary.status.is_ok(), "{:?}", r.summary.status);
    (r.summary, links)
}

/// Run with the primary's commands recorded.
fn run_recorded(s: &Scenario) -> (RunSummary, Vec<CommandFrame>) {
    let (summary, [primary, _]) = run_recording(s);
    (summary, primary.commands)
}

fn t_s(c: &CommandFrame) -> f64 {
    c.t_ns as f64 * 1e-9
}

/// What every thruster fault flown at `start_s` must give: one report, of
/// `kind` (and of thruster 0 when `thruster` says so), showing within 5 s
/// of the start, detected within 0.5 s of showing and isolated within a
/// second more; from the detection on no excitation and the fault flag on
/// every command; from the isolation on the failed thruster never
/// commanded; no beam over the limit before the fault, and none more than
/// [`RECOVER_S`] after the isolation.
fn check_thruster_fault(name: &str, kind: &str, thruster: Option<u8>, start_s: f64) {
    let s = shortened_at(name, start_s, start_s + AFTER_FAULT_S);
    let (m, commands) = run_recorded(&s);
    assert_eq!(m.faults.injected.len(), 1, "{:?}", m.faults);
    assert_eq!(m.faults.detected.len(), 1, "one report: {:?}", m.faults);
    let d = &m.faults.detected[0];
    assert_eq!(
        (d.spacecraft.as_str(), d.kind.as_str(), d.thruster),
        ("primary", kind, thruster)
    );
    // A stuck thruster shows only once its command differs from what it
    // gives (stuck on: below its maximum; stuck off: above zero), which in
    // the designed maneuver is within seconds; from then on three samples.
    assert!(d.onset_s >= start_s && d.onset_s - start_s <= 5.0, "{d:?}");
    assert!(d.detected_s - d.onset_s <= 0.5, "{d:?}");
    assert!(
        d.isolated_s >= d.detected_s && d.isolated_s - d.detected_s <= 1.0,
        "{d:?}"
    );
    let before: Vec<&CommandFrame> = commands.iter().filter(|c| t_s(c) < start_s).collect();
    assert!(
        before.iter().any(|c| c.mode == Mode::Calibrate),
        "the maneuver was exciting before the fault"
    );
    assert!(before
        .iter()
        .all(|c| c.flags & command_flags::FAULT_HOLD == 0));
    for c in commands.iter().filter(|c| t_s(c) >= d.detected_s - 1e-6) {
        assert_eq!(c.mode, Mode::ExcitationStopped, "at {} s", t_s(c));
        assert!(c.flags & command_flags::FAULT_HOLD != 0, "at {} s", t_s(c));
        assert_eq!(c.excitation_scale, 0.0, "at {} s", t_s(c));
    }
    if let Some(k) = thruster {
        for c in commands.iter().filter(|c| t_s(c) >= d.isolated_s - 1e-6) {
            assert_eq!(
                c.thrust_n.get(usize::from(k)).copied(),
                Some(0.0),
                "failed thruster commanded at {} s",
                t_s(c)
            );
        }
    }
    let over = m.samples_over_limit > 0;
    assert_eq!(
        over,
        m.max_tilt_nrad.primary.max(m.max_tilt_nrad.secondary) > THETA_MAX_NRAD
    );
    assert!(m.over_limit_s.secondary.is_none(), "{:?}", m.over_limit_s);
    if let Some([first, last]) = m.over_limit_s.primary {
        assert!(
            first >= start_s,
            "over the limit before the fault: {first} s"
        );
        assert!(
            last <= d.isolated_s + RECOVER_S,
            "still over the limit at {last} s, isolated at {} s",
            d.isolated_s
        );
    }
}

/// Back inside the cone within this long after the isolation, s.
const RECOVER_S: f64 = 5.0;

#[test]
fn a_stuck_on_thruster_is_found_named_and_flown_without() {
    for start_s in [START_S, 1800.0] {
        check_thruster_fault(
            "fault-thruster-stuck-on",
            "thruster_stuck_on",
            Some(0),
            start_s,
        );
    }
}

#[test]
fn a_stuck_off_thruster_is_found_named_and_flown_without() {
    for start_s in [START_S, 1800.0] {
        check_thruster_fault(
            "fault-thruster-stuck-off",
            "thruster_stuck_off",
            Some(0),
            start_s,
        );
    }
}

#[test]
fn a_noise_burst_stops_the_excitation_within_the_burst_and_keeps_the_cone() {
    let s = shortened("fault-thrust-noise-burst", DURATION_S);
    let (m, commands) = run_recorded(&s);
    assert_eq!(m.faults.detected.len(), 1, "{:?}", m.faults);
    let d = &m.faults.detected[0];
    assert_eq!((d.kind.as_str(), d.thruster), ("thrust_noise", None));
    assert!(
        d.detected_s >= START_S && d.detected_s < START_S + 60.0,
        "{d:?}"
    );
    assert!(commands
        .iter()
        .filter(|c| t_s(c) >= d.detected_s - 1e-6)
        .all(|c| c.mode == Mode::ExcitationStopped));
    assert_eq!(m.samples_over_limit, 0, "{:?}", m.max_tilt_nrad);
}

#[test]
fn sensor_dropouts_pause_the_excitation_and_cost_the_estimate_little() {
    // Gyro, accelerometer, tilt and star tracker 100 s apart.
    let s = shortened("fault-sensor-dropouts", START_S + 400.0);
    let (m, commands) = run_recorded(&s);
    assert!(m.faults.detected.is_empty(), "{:?}", m.faults.detected);
    assert_eq!(m.samples_over_limit, 0, "{:?}", m.max_tilt_nrad);
    // The tilt sensor at +200 s for 10 s: the excitation pauses over the
    // dropout and the settling after it (the pitch and yaw loops have no
    // measurement), and comes back after.
    let (from, to) = (START_S + 200.0, START_S + 210.0);
    // The last sample without tilt is one step before the dropout ends.
    let settled = to - s.truth.dt_s + fsw::RESUME_SETTLE_S;
    let during: Vec<&CommandFrame> = commands
        .iter()
        .filter(|c| t_s(c) >= from + 0.05 && t_s(c) < settled - 0.05)
        .collect();
    assert!(!during.is_empty());
    assert!(
        during.iter().all(|c| c.mode == Mode::ExcitationStopped),
        "excitation during the dropout {from}-{to} s or its settling: {:?}",
        during
            .iter()
            .filter(|c| c.mode != Mode::ExcitationStopped)
            .map(|c| (t_s(c), c.mode, c.flags))
            .take(5)
            .collect::<Vec<_>>()
    );
    assert!(
        commands
            .iter()
            .any(|c| t_s(c) > settled && t_s(c) < settled + 60.0 && c.mode == Mode::Calibrate),
        "the excitation did not come back after {settled} s"
    );
    let mut nominal = s.clone();
    nominal.truth.faults.clear();
    let n = run(&nominal, &RunOptions::default());
    assert!(n.is_ok(), "{:?}", n.as_ref().err());
    let Ok(n) = n else { return };
    for k in 0..3 {
        assert!(
            m.sigma_um[k] <= 1.1 * n.summary.sigma_um[k],
            "sigma {:?} um against {:?} um without the dropouts",
            m.sigma_um,
            n.summary.sigma_um
        );
    }
}

#[test]
fn nominal_runs_report_no_fault() {
    // The designed maneuver, its glitching accelerometer, and thrusters
    // misaligned and mis-scaled as far as the built-ins go.
    for name in [
        "optimal",
        "glitches",
        "dual-channel-misaligned",
        "net-force",
    ] {
        let s = Scenario::load(name);
        assert!(s.is_ok(), "{:?}", s.as_ref().err());
        let Ok(mut s) = s else { return };
        s.duration_s = DURATION_S;
        let r = run(&s, &RunOptions::default());
        assert!(r.is_ok(), "{name}: {:?}", r.as_ref().err());
        let Ok(r) = r else { return };
        assert!(
            r.summary.faults.detected.is_empty(),
            "{name}: false alarm {:?}",
            r.summary.faults.detected
        );
        assert!(!r
            .summary
            .fsw_health_seen
            .iter()
            .any(|f| f == "fault_detected"));
    }
}

#[test]
fn a_bad_link_is_counted_and_costs_the_estimate_little() {
    // Both links, both ways, from the start: 1% lost, 1e-4 bit flips per
    // byte, 0.5% duplicated, 0.5% overtaken.
    let s = shortened_at("fault-link-noise", 0.0, DURATION_S);
    let mut nominal = s.clone();
    nominal.truth.faults.clear();
    let (r, mut links) = run_recording(&s);
    let (n, _) = run_recorded(&nominal);
    // The flight software's side: every corrupted sensor burst fails its
    // CRC or its framing there and is counted, and so is every repeated
    // sensor frame (refused as stale).
    for (name, link, side) in [
        ("primary", &links[0], &r.link.primary),
        ("secondary", &links[1], &r.link.secondary),
    ] {
        let c = link.inner.counters();
        let up = &side.link.up;
        assert!(
            f64::from(c.decode_errors) >= 0.9 * up.corrupted as f64,
            "{name}: {c:?} for {up:?}"
        );
        // A duplicate's second copy is stale (refused), or both copies
        // were corrupted (undecodable).
        assert!(
            u64::from(c.refused) + u64::from(c.decode_errors) >= up.duplicated + up.corrupted,
            "{name}: {c:?} for {up:?}"
        );
        assert!(c.refused > 0, "{name}: {c:?}");
    }
    let commands = std::mem::take(&mut links[0].commands);
    // The flight software answered every sensor frame it took once, in
    // order: never a duplicate, never one overtaken on the link.
    assert!(
        commands.windows(2).all(|w| w[1].seq > w[0].seq),
        "a command answers a stale sensor frame"
    );
    for (name, side) in [
        ("primary", &r.link.primary),
        ("secondary", &r.link.secondary),
    ] {
        let (up, down) = (&side.link.up, &side.link.down);
        // 4,000 bursts each way: every kind of fault happened.
        for (what, k) in [
            ("up lost", up.lost),
            ("up corrupted", up.corrupted),
            ("up duplicated", up.duplicated),
            ("up overtaken", up.reordered),
            ("down lost", down.lost),
            ("down corrupted", down.corrupted),
            ("down duplicated", down.duplicated),
            ("down overtaken", down.reordered),
        ] {
            assert!(k > 0, "{name}: no {what} burst in {up:?} {down:?}");
        }
        // Each corrupted reply fails its CRC or its framing and is
        // counted; none is taken.
        assert!(
            side.replies_undecodable as f64 >= 0.9 * down.corrupted as f64,
            "{name}: {} undecodable replies for {} corrupted bursts",
            side.replies_undecodable,
            down.corrupted
        );
        // A duplicated or overtaken reply brings a command already
        // applied, or one for a past step: never applied.
        assert!(
            side.commands_ignored >= down.duplicated,
            "{name}: {} commands ignored for {} duplicated replies",
            side.commands_ignored,
            down.duplicated
        );
        // A step whose command was lost flew the plan the command before
        // gave for it.
        assert!(side.steps_on_next > 0, "{name}: {side:?}");
    }
    // The estimate: its spread within the price of a fault, 1.6
    // times the nominal one (the excitation pauses after every brake or
    // hold), its error within 3 sigma (the Monte Carlo figures are in
    // docs/faults.md).
    for k in 0..3 {
        assert!(
            r.sigma_um[k] <= 1.6 * n.sigma_um[k],
            "axis {k}: sigma {} um over a bad link, {} um nominal",
            r.sigma_um[k],
            n.sigma_um[k]
        );
        assert!(
            r.error_um[k].abs() <= 3.0 * r.sigma_um[k],
            "{:?}",
            r.error_um
        );
    }
    assert!(
        r.max_tilt_nrad.secondary <= THETA_MAX_NRAD,
        "{:?}",
        r.max_tilt_nrad
    );
}

#[test]
fn a_restarted_flight_software_asks_for_its_configuration_holds_then_resumes() {
    let s = shortened_at("fault-fsw-restart", START_S, DURATION_S);
    let (r, commands) = run_recorded(&s);
    assert_eq!(r.link.primary.restarts_s, vec![START_S]);
    // It asked at once (its first answer), and got it before the next
    // sensor frame.
    let asked: Vec<&CommandFrame> = commands
        .iter()
        .filter(|c| c.flags & command_flags::CONFIG_NEEDED != 0)
        .collect();
    assert_eq!(asked.len(), 1, "{asked:?}");
    assert!(asked
        .iter()
        .all(|c| c.mode == Mode::Idle && c.thrust_n.is_empty()));
    assert!((t_s(asked[0]) - START_S).abs() < 1e-6);
    assert_eq!(r.link.primary.configs_resent_s.len(), 1);
    assert!((r.link.primary.configs_resent_s[0] - (START_S + 0.1)).abs() < 1e-6);
    // Safe first: the plan's channels open again at least 20 s later, so
    // the thrust right after the restart is the hold's, a fraction of the
    // excitation's.
    let mean_thrust = |from: f64, to: f64| {
        let picked: Vec<f64> = commands
            .iter()
            .filter(|c| (from..to).contains(&t_s(c)))
            .map(|c| c.thrust_n.iter().sum::<f64>())
            .collect();
        picked.iter().sum::<f64>() / picked.len().max(1) as f64
    };
    let holding = mean_thrust(START_S + 0.15, START_S + 19.0);
    let before = mean_thrust(START_S - 50.0, START_S - 1.0);
    let resumed = mean_thrust(START_S + 60.0, DURATION_S);
    assert!(
        holding < 0.2 * before,
        "hold {holding} N, before {before} N"
    );
    assert!(
        resumed > 0.5 * before,
        "resumed {resumed} N, before {before} N"
    );
    // Both beams stay inside the cone throughout.
    assert!(
        r.max_tilt_nrad.primary <= THETA_MAX_NRAD,
        "{:?}",
        r.max_tilt_nrad
    );
    assert!(
        r.max_tilt_nrad.secondary <= THETA_MAX_NRAD,
        "{:?}",
        r.max_tilt_nrad
    );
    // The estimate restarted with the flight software: it comes from the
    // samples after the restart alone, and is consistent with the truth.
    for k in 0..3 {
        assert!(
            r.error_um[k].abs() <= 3.0 * r.sigma_um[k],
            "{:?}",
            r.error_um
        );
    }
}

#[test]
fn link_faults_and_restarts_are_refused_under_qemu_before_anything_runs() {
    for name in ["fault-link-noise", "fault-fsw-restart"] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_comcal"))
            .args(["run", "--scenario", name, "--fsw", "qemu", "--quiet"])
            .args(["--firmware", "/nonexistent/firmware.elf"])
            .output();
        let Ok(o) = o else {
            unreachable!("cannot start comcal")
        };
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {stderr}");
        assert!(
            stderr.contains("needs the in-process flight software"),
            "{name}: {stderr}"
        );
        assert!(o.stdout.is_empty(), "{name}: a result printed");
    }
}
