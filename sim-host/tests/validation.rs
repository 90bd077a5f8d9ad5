//! One validation before anything is simulated, and a run that says when it
//! has no result: one test per cause.

mod common;
use common::{comcal, stderr};

use protocol::Frame;
use sim_host::scenario::{paper, Scenario, ScenarioError};
use sim_host::sil::{simulate, FswLink, InProcess, RunOptions, SimError};
use sim_host::status::RunStatus;

/// The table path a validation error names, or the error's text.
fn invalid_path(s: &Scenario) -> String {
    match s.validate() {
        Err(ScenarioError::Invalid { path, .. }) => path,
        other => format!("not Invalid: {other:?}"),
    }
}

fn with(f: impl FnOnce(&mut Scenario)) -> Scenario {
    let mut s = paper();
    f(&mut s);
    s
}

#[test]
fn the_paper_scenario_passes() {
    assert!(paper().validate().is_ok(), "{:?}", paper().validate());
}

#[test]
fn negative_mpc_margin_is_named() {
    let s = with(|s| s.onboard.mpc_margin_rad = -1e-9);
    assert_eq!(invalid_path(&s), "onboard.mpc_margin_rad");
}

#[test]
fn nan_mpc_margin_is_named() {
    let s = with(|s| s.onboard.mpc_margin_rad = f64::NAN);
    assert_eq!(invalid_path(&s), "onboard.mpc_margin_rad");
}

#[test]
fn horizon_beyond_the_flight_buffers_is_named() {
    let s = with(|s| s.onboard.mpc_horizon_steps = 200);
    assert_eq!(invalid_path(&s), "onboard.mpc_horizon_steps");
}

#[test]
fn zero_bandwidth_is_named() {
    let s = with(|s| s.onboard.control_bandwidth_rad_s = 0.0);
    assert_eq!(invalid_path(&s), "onboard.control_bandwidth_rad_s");
}

#[test]
fn zero_prior_sigma_is_named() {
    let s = with(|s| s.onboard.prior_sigma_d_m = 0.0);
    assert_eq!(invalid_path(&s), "onboard.prior_sigma_d_m");
}

#[test]
fn thruster_knowledge_out_of_range_is_named() {
    let s = with(|s| s.onboard.thruster_misalignment_known_rad = 0.2);
    assert_eq!(invalid_path(&s), "onboard.thruster_misalignment_known_rad");
    let s = with(|s| s.onboard.thruster_scale_known = -1e-6);
    assert_eq!(invalid_path(&s), "onboard.thruster_scale_known");
    let s = with(|s| s.onboard.thruster_scale_known = f64::INFINITY);
    assert_eq!(invalid_path(&s), "onboard.thruster_scale_known");
}

#[test]
fn outlier_significance_of_two_is_named() {
    let s = with(|s| s.onboard.outlier_significance = 2.0);
    assert_eq!(invalid_path(&s), "onboard.outlier_significance");
}

#[test]
fn one_thruster_is_named() {
    let s = with(|s| s.truth.primary.thrusters.truncate(1));
    assert_eq!(invalid_path(&s), "truth.primary.thrusters");
}

#[test]
fn zero_max_thrust_is_named_with_its_index() {
    let s = with(|s| {
        for t in &mut s.truth.primary.thrusters {
            t.max_n = 0.0;
        }
    });
    assert_eq!(invalid_path(&s), "truth.primary.thrusters[0].max_n");
}

#[test]
fn nan_thruster_direction_is_named_with_its_index() {
    let s = with(|s| s.truth.secondary.thrusters[3].dir = [f64::NAN, 0.0, 1.0]);
    assert_eq!(invalid_path(&s), "truth.secondary.thrusters[3].dir");
}

#[test]
fn a_layout_that_cannot_turn_both_ways_is_refused_by_the_flight_software() {
    // Keep only the thrusters that push along +X: no torque about X at all.
    let s = with(|s| {
        let keep: Vec<_> = s
            .truth
            .primary
            .thrusters
            .iter()
            .copied()
            .filter(|t| t.dir[0] > 0.5)
            .collect();
        s.truth.primary.thrusters = keep;
    });
    assert!(s.truth.primary.thrusters.len() >= 2);
    match s.validate() {
        Err(ScenarioError::Refused { spacecraft, reason }) => {
            assert_eq!(spacecraft, "primary");
            assert!(reason.to_string().contains("thrusters"), "{reason}");
        }
        other => unreachable!("expected the flight software to refuse: {other:?}"),
    }
}

#[test]
fn absurd_thrust_noise_is_named() {
    let s = with(|s| s.truth.primary.thrust_noise_n = 1e3);
    assert_eq!(invalid_path(&s), "truth.primary.thrust_noise_n");
}

#[test]
fn thruster_error_sigmas_out_of_range_are_named() {
    let s = with(|s| s.truth.secondary.thruster_misalignment_rad = 0.1);
    assert_eq!(
        invalid_path(&s),
        "truth.secondary.thruster_misalignment_rad"
    );
    let s = with(|s| s.truth.primary.thruster_scale_sigma = f64::NAN);
    assert_eq!(invalid_path(&s), "truth.primary.thruster_scale_sigma");
    let s = with(|s| {
        s.truth.primary.thruster_misalignment_rad = 1e-3;
        s.truth.primary.thruster_scale_sigma = 1e-2;
    });
    assert!(s.validate().is_ok(), "{:?}", s.validate());
}

#[test]
fn never_estimating_is_named() {
    let s = with(|s| s.onboard.estimate_every_steps = 0);
    assert_eq!(invalid_path(&s), "onboard.estimate_every_steps");
}

#[test]
fn a_run_too_short_for_one_estimate_is_named() {
    let s = with(|s| s.duration_s = 0.05);
    assert_eq!(invalid_path(&s), "duration_s");
}

#[test]
fn a_step_longer_than_the_run_is_named() {
    let s = with(|s| s.truth.dt_s = 10.0);
    assert_eq!(invalid_path(&s), "truth.dt_s");
}

#[test]
fn a_one_second_step_is_named() {
    let s = with(|s| s.truth.dt_s = 1.0);
    assert_eq!(invalid_path(&s), "truth.dt_s");
}

#[test]
fn a_sub_nanosecond_step_is_named_not_hung() {
    let s = with(|s| s.truth.dt_s = 4e-10);
    assert_eq!(invalid_path(&s), "truth.dt_s");
}

#[test]
fn a_kilometre_com_offset_is_named() {
    let s = with(|s| s.truth.primary.com_offset_m = [1e3, 0.0, 0.0]);
    assert_eq!(invalid_path(&s), "truth.primary.com_offset_m");
}

#[test]
fn an_inertia_violating_the_triangle_inequality_is_named() {
    let s = with(|s| {
        s.truth.primary.inertia_kg_m2 = [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 500.0]]
    });
    assert_eq!(invalid_path(&s), "truth.primary.inertia_kg_m2");
}

#[test]
fn excitation_ending_before_zero_is_named() {
    let s = with(|s| s.onboard.excitation_end_s = -1.0);
    assert_eq!(invalid_path(&s), "onboard.excitation_end_s");
}

#[test]
fn a_bad_excitation_channel_is_named_with_its_index() {
    let s = with(|s| s.onboard.excitation[2].period_s = 0.0);
    assert_eq!(invalid_path(&s), "onboard.excitation[2].period_s");
}

#[test]
fn unknown_keys_in_nested_tables_are_refused() {
    let text = match paper().to_toml() {
        Ok(t) => t,
        Err(e) => unreachable!("{e}"),
    };
    for (key, typo) in [
        ("accel_glitch_rate =", "accel_glitch_rat ="),
        ("sh_degree =", "sh_degree_ ="),
        ("irradiance_w_m2 =", "irradiance_w_m ="),
        ("max_n =", "max_newtons ="),
        ("ramp_s =", "ramp ="),
    ] {
        assert!(text.contains(key), "{key} not in the TOML");
        let bad = text.replacen(key, typo, 1);
        match Scenario::from_toml(&bad) {
            Err(ScenarioError::Parse(e)) => {
                let typo_key = typo.trim_end_matches(" =");
                assert!(e.to_string().contains(typo_key), "{e}");
            }
            other => unreachable!("{typo}: expected a parse error, got {other:?}"),
        }
    }
}

#[test]
fn a_refused_scenario_exits_2_and_names_the_field() {
    let o = comcal(&["run", "--offset-um=1e300,0,0", "--duration", "5", "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("truth.primary.com_offset_m"),
        "{}",
        stderr(&o)
    );
    assert!(o.stdout.is_empty(), "nothing may be printed as a result");
}

#[test]
fn excitation_stops_at_its_end_even_before_its_start() {
    // A channel whose start lies after the excitation's end never runs.
    let mut s = with(|s| {
        s.duration_s = 30.0;
        s.onboard.excitation_end_s = 10.0;
    });
    s.onboard.excitation[0].start_s = 20.0;
    let frame = match sim_host::truth::World::new(&s.truth, s.seed) {
        Ok(w) => s.config_frame(protocol::Role::Primary, &w),
        Err(e) => unreachable!("{e}"),
    };
    let m = match frame
        .map_err(|e| e.to_string())
        .map(|f| fsw::maneuver_config(&f))
    {
        Ok(m) => m,
        Err(e) => unreachable!("{e}"),
    };
    let roll = m.plan.torque[0];
    for t in [0.0, 15.0, 20.0, 25.0, 29.9] {
        assert_eq!(roll.value(t), 0.0, "t = {t}");
    }
}

/// Passes config and sensor frames through, but answers nothing.
struct Mute;

impl FswLink for Mute {
    fn exchange(&mut self, _request: &[u8], _reply: &mut Vec<u8>) -> Result<(), SimError> {
        Ok(())
    }
}

/// The in-process flight software, but its configuration frame is lost.
struct LostConfig(InProcess);

impl FswLink for LostConfig {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        let copy = request.to_vec();
        if let Ok(Frame::Config(_)) = protocol::decode(&copy) {
            return Ok(());
        }
        self.0.exchange(request, reply)
    }
}

fn short() -> Scenario {
    with(|s| s.duration_s = 5.0)
}

#[test]
fn a_run_without_any_estimate_says_so() {
    let s = short();
    let mut links = [Mute, Mute];
    let r = simulate(&s, &RunOptions::default(), &mut links);
    match r.map(|r| r.summary.status) {
        Ok(RunStatus::NoEstimate(_)) => {}
        other => unreachable!("expected no estimate: {other:?}"),
    }
}

#[test]
fn a_flight_software_that_never_took_its_configuration_is_reported() {
    let s = short();
    let f = s.onboard.float;
    let mut links = [LostConfig(InProcess::new(f)), LostConfig(InProcess::new(f))];
    match simulate(&s, &RunOptions::default(), &mut links).map(|r| r.summary.status) {
        Ok(RunStatus::ConfigRefused(why)) => assert!(why.contains("primary"), "{why}"),
        other => unreachable!("expected a refused configuration: {other:?}"),
    }
}

#[test]
fn a_truth_that_goes_non_finite_stops_the_run_and_says_where() {
    // Only reachable with the validation bypassed: an offset of 1e300 m.
    let s = with(|s| {
        s.duration_s = 5.0;
        s.truth.primary.com_offset_m = [1e300, 0.0, 0.0];
    });
    assert!(s.validate().is_err());
    let f = s.onboard.float;
    let mut links = [InProcess::new(f), InProcess::new(f)];
    match simulate(&s, &RunOptions::default(), &mut links).map(|r| r.summary.status) {
        Ok(RunStatus::TruthNonFinite(why)) => assert!(why.contains("t ="), "{why}"),
        other => unreachable!("expected a non-finite truth: {other:?}"),
    }
}

#[test]
fn the_json_summary_carries_status_and_health() {
    let o = comcal(&["run", "--duration", "5", "--json", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    assert_eq!(v["status"], "ok");
    assert!(v["fsw_health_flags"].is_array(), "{v}");
    assert!(v["fsw_health"].is_u64(), "{v}");
}

#[test]
fn a_frame_asking_for_another_float_type_is_refused() {
    let s = paper();
    let frame = match sim_host::truth::World::new(&s.truth, s.seed) {
        Ok(w) => s.config_frame(protocol::Role::Primary, &w),
        Err(e) => unreachable!("{e}"),
    };
    let Ok(mut frame) = frame else {
        unreachable!("config frame")
    };
    frame.tuning.float = protocol::FloatType::F32;
    let r = fsw::Onboard::<f64>::new().handle(&Frame::Config(frame.clone()));
    assert!(
        matches!(r, Err(fsw::OnboardError::BadConfig(w)) if w.contains("float")),
        "{r:?}"
    );
    assert!(fsw::Onboard::<f32>::new()
        .handle(&Frame::Config(frame))
        .is_ok());
}

/// A configuration that validation refuses leaves the one in force running
/// (the flight software answers the next sensor frame as before); one that
/// passes replaces it.
#[test]
fn a_refused_configuration_leaves_the_one_in_force() {
    let s = paper();
    let (frame, sensor) = match sim_host::truth::World::new(&s.truth, s.seed) {
        Ok(mut w) => (s.config_frame(protocol::Role::Primary, &w), w.sense()[0]),
        Err(e) => unreachable!("{e}"),
    };
    let Ok(frame) = frame else {
        unreachable!("config frame")
    };
    let mut fsw = fsw::Onboard::<f64>::new();
    assert!(fsw.handle(&Frame::Config(frame.clone())).is_ok());
    let mut bad = frame.clone();
    bad.tuning.mpc_margin_rad = f64::NAN;
    let refused = fsw.handle(&Frame::Config(bad));
    assert!(
        matches!(refused, Err(fsw::OnboardError::Config(_))),
        "{refused:?}"
    );
    let answered = fsw.handle(&Frame::Sensor(sensor));
    match answered {
        Ok(r) => assert!(
            r.command.is_some_and(
                |c| c.mode != protocol::Mode::Idle && c.thrust_n.len() == frame.thrusters.len()
            ),
            "the configuration in force answers"
        ),
        Err(e) => unreachable!("the configuration in force was dropped: {e}"),
    }
}

/// The in-process flight software, checking that a command says an
/// estimate follows exactly when one does.
struct FlagCheck(InProcess, std::rc::Rc<std::cell::Cell<(u32, u32)>>);

impl FswLink for FlagCheck {
    fn exchange(&mut self, request: &[u8], reply: &mut Vec<u8>) -> Result<(), SimError> {
        let start = reply.len();
        self.0.exchange(request, reply)?;
        let frames: Vec<Frame> = reply[start..]
            .split(|&b| b == 0)
            .filter(|f| !f.is_empty())
            .filter_map(|f| protocol::decode(f).ok())
            .collect();
        let (mut flagged, mut mismatched) = self.1.get();
        if let Some(Frame::Command(c)) = frames.first() {
            let says = c.flags & protocol::command_flags::ESTIMATE_FOLLOWS != 0;
            let does = matches!(frames.get(1), Some(Frame::Estimate(_)));
            flagged += u32::from(says);
            mismatched += u32::from(says != does);
        }
        self.1.set((flagged, mismatched));
        Ok(())
    }
}

#[test]
fn a_command_says_when_an_estimate_follows_it() {
    let s = short();
    let seen = std::rc::Rc::new(std::cell::Cell::new((0, 0)));
    let f = s.onboard.float;
    let mut links = [
        FlagCheck(InProcess::new(f), seen.clone()),
        FlagCheck(
            InProcess::new(f),
            std::rc::Rc::new(std::cell::Cell::new((0, 0))),
        ),
    ];
    let r = simulate(&s, &RunOptions::default(), &mut links);
    assert!(r.is_ok());
    let (flagged, mismatched) = seen.get();
    // 5 s at 10 Hz, an estimate every 10 steps.
    assert_eq!(flagged, 5);
    assert_eq!(mismatched, 0);
}

fn builtin(name: &str) -> Scenario {
    match Scenario::load(name) {
        Ok(s) => s,
        Err(e) => unreachable!("built-in {name}: {e}"),
    }
}

/// A window of the designed scenario, to break one field at a time.
fn with_window(f: impl FnOnce(&mut protocol::ExcitationWindow)) -> Scenario {
    let mut s = builtin("optimal");
    if let Some(w) = s.onboard.windows.get_mut(1) {
        f(w);
    }
    s
}

#[test]
fn the_designed_scenarios_pass() {
    for name in ["optimal", "optimal-0.8un", "optimal-1.5un"] {
        let s = builtin(name);
        assert!(s.validate().is_ok(), "{name}: {:?}", s.validate());
    }
}

#[test]
fn a_window_closing_before_it_opens_is_named_with_its_index() {
    let s = with_window(|w| w.stop_s = w.start_s - 1.0);
    assert_eq!(invalid_path(&s), "onboard.windows[1].stop_s");
}

#[test]
fn a_window_too_short_for_its_ramps_is_named() {
    let s = with_window(|w| {
        w.stop_s = w.start_s + 2.0 * f64::from(w.ramp_periods) * w.period_s * 0.99;
    });
    assert_eq!(invalid_path(&s), "onboard.windows[1].stop_s");
}

#[test]
fn a_negative_noise_weight_is_named() {
    let s = with_window(|w| w.noise_weights[2] = -1.0);
    assert_eq!(invalid_path(&s), "onboard.windows[1].noise_weights");
}

#[test]
fn a_window_period_below_two_steps_is_named() {
    let s = with_window(|w| w.period_s = 0.15);
    assert_eq!(invalid_path(&s), "onboard.windows[1].period_s");
}

#[test]
fn a_non_finite_window_amplitude_is_named() {
    let s = with_window(|w| w.amplitude = f64::INFINITY);
    assert_eq!(invalid_path(&s), "onboard.windows[1].amplitude");
}

#[test]
fn seven_windows_do_not_parse() {
    // The wire holds at most six: a seventh is refused when the file is
    // read, naming the limit, before anything runs.
    let s = builtin("optimal");
    let Ok(mut text) = s.to_toml() else {
        unreachable!("the built-in writes as TOML")
    };
    let Some(one) = text
        .find("[[onboard.windows]]")
        .map(|i| text[i..].to_string())
    else {
        unreachable!("the built-in has windows")
    };
    let block = one
        .match_indices("[[onboard.windows]]")
        .nth(1)
        .map(|(j, _)| one[..j].to_string())
        .unwrap_or(one.clone());
    for _ in 0..(7 - s.onboard.windows.len()) {
        text.push('\n');
        text.push_str(&block);
    }
    assert!(Scenario::from_toml(&text).is_err());
}
