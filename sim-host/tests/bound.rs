//! The host-side Cramer-Rao bound against the flight software: on the
//! paper scenario the flight software's accelerometer model is the
//! efficient estimator of the same linear model, so its reported sigma
//! must sit at the bound computed independently from the truth; and the
//! bound recorded in the log is the one replay reports.

use sim_host::replay::replay_bytes;
use sim_host::scenario::{paper, Scenario};
use sim_host::sil::{run, RunOptions, RunResult, RunSummary};

/// The paper scenario cut to 10 minutes: its three excitations are all on
/// by 40 s, so the comparison holds as it does over the full hour.
fn ten_minutes() -> Scenario {
    let mut s = paper();
    s.duration_s = 600.0;
    s
}

fn run_ok(s: &Scenario, opts: &RunOptions) -> RunResult {
    match run(s, opts) {
        Ok(r) if r.summary.status.is_ok() => r,
        Ok(r) => unreachable!("run not ok: {}", r.summary.status),
        Err(e) => unreachable!("{e}"),
    }
}

/// Each axis's flight-software sigma within 15% of the bound.
fn assert_sigma_at_bound(r: &RunSummary) {
    for k in 0..3 {
        let ratio = r.sigma_um[k] / r.bound_um[k];
        assert!(
            (ratio - 1.0).abs() < 0.15,
            "axis {k}: sigma {} um, bound {} um",
            r.sigma_um[k],
            r.bound_um[k]
        );
    }
}

#[test]
fn the_paper_scenario_sigma_sits_at_the_bound() {
    let r = run_ok(&ten_minutes(), &RunOptions::default()).summary;
    assert_sigma_at_bound(&r);
    let rms = (r.bound_um.iter().map(|b| b * b).sum::<f64>() / 3.0).sqrt();
    assert!((r.bound_rms_um - rms).abs() <= 1e-12 * rms, "{r:?}");
}

#[test]
fn the_bound_follows_the_executed_maneuver() {
    // `omega_dot x l` sees l_x only through pitch and yaw. Without the yaw
    // excitation l_x is left to the small pitch swing, so its bound
    // widens; the flight software's sigma follows it there too.
    let base = run_ok(&ten_minutes(), &RunOptions::default()).summary;
    let mut s = ten_minutes();
    s.onboard.excitation[2].amplitude = 0.0;
    let no_yaw = run_ok(&s, &RunOptions::default()).summary;
    assert!(
        no_yaw.bound_um[0] > 1.5 * base.bound_um[0],
        "without yaw {:?}, with {:?}",
        no_yaw.bound_um,
        base.bound_um
    );
    assert_sigma_at_bound(&no_yaw);
}

#[test]
fn the_recorded_bound_is_the_one_replay_reports() {
    let mut s = paper();
    s.duration_s = 30.0;
    let log = std::env::temp_dir().join(format!("comcal-bound-{}.tlm", std::process::id()));
    let r = run_ok(
        &s,
        &RunOptions {
            log: Some(log.clone()),
            ..RunOptions::default()
        },
    );
    let bytes = std::fs::read(&log).unwrap_or_default();
    let _ = std::fs::remove_file(&log);
    let Ok(rep) = replay_bytes(&bytes) else {
        unreachable!("the log replays")
    };
    assert!(rep.verified(), "{:?}", rep.problems);
    assert!(r.summary.bound_rms_um > 0.0);
    assert_eq!(rep.summary.bound_um, r.summary.bound_um);
    assert_eq!(rep.summary.bound_rms_um, r.summary.bound_rms_um);
}

/// The net-force channel alone, cut to 600 s (the force along X only):
/// the attitude-response model is the efficient estimator of the tilts
/// under `F_net x d`, so its sigma of `d_y` and `d_z` sits at the bound's
/// attitude-response channel, which the accelerometer channel (no
/// rotation flown) barely moves. `d_x` is not seen by a force along X:
/// its bound stays far above the others (the flight software's 1 cm prior
/// holds its sigma below the bound's diffuse one there).
#[test]
fn the_net_force_channel_sigma_sits_at_the_fused_bound() {
    let Ok(mut s) = sim_host::scenario::text::builtin("net-force") else {
        unreachable!("net-force is a built-in")
    };
    s.duration_s = 600.0;
    let r = run_ok(&s, &RunOptions::default()).summary;
    let pairs = r.dynamics_model.sigma_um.into_iter().zip(r.bound_um);
    for (k, (sigma, bound)) in pairs.enumerate().skip(1) {
        assert!(
            (sigma / bound - 1.0).abs() < 0.15,
            "axis {k}: attitude-response sigma {sigma} um, bound {bound} um"
        );
    }
    assert!(
        r.bound_um[0] > 10.0 * r.bound_um[1].max(r.bound_um[2]),
        "{:?}",
        r.bound_um
    );
}
