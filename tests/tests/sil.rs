//! Software-in-the-loop: the full truth driving the flight software through
//! encoded frames.

use sim_host::replay::replay_bytes;
use sim_host::scenario::{paper, Scenario};
use sim_host::sil::{run, RunOptions, RunSummary};
use sim_host::telemetry::{LOG_MAGIC, LOG_VERSION};

/// A file in a directory of its own, removed when dropped (a failing test
/// unwinds through the drop too).
struct TempFile(std::path::PathBuf, std::path::PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tmp(name: &str) -> TempFile {
    let dir = std::env::temp_dir().join(format!("comcal-sil-{}-{name}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let file = dir.join(name);
    TempFile(dir, file)
}

fn short(duration_s: f64) -> Scenario {
    let mut s = paper();
    s.duration_s = duration_s;
    s
}

fn logged(s: &Scenario, name: &str) -> (RunSummary, Vec<u8>) {
    let guard = tmp(name);
    let path = guard.1.clone();
    let opts = RunOptions {
        log: Some(path.clone()),
        ..RunOptions::default()
    };
    let Ok(r) = run(s, &opts) else {
        unreachable!("run failed")
    };
    let bytes = std::fs::read(&path).unwrap_or_default();
    (r.summary, bytes)
}

/// Everything but the wall-clock figures.
fn without_timing(mut s: RunSummary) -> RunSummary {
    s.wall_s = 0.0;
    s.sim_wall_ratio = 0.0;
    s
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let s = short(30.0);
    let (a, la) = logged(&s, "a.tlm");
    let (b, lb) = logged(&s, "b.tlm");
    assert!(la.len() > 10_000);
    assert!(la == lb, "same seed must give the same telemetry bytes");
    assert_eq!(without_timing(a), without_timing(b));
    let mut s2 = s.clone();
    s2.seed += 1;
    let (_, lc) = logged(&s2, "c.tlm");
    assert!(la != lc, "another seed must give other noise");
}

#[test]
fn replay_is_bit_identical_and_reports_the_same_summary() {
    let s = short(60.0);
    let (summary, bytes) = logged(&s, "r.tlm");
    let Ok(rep) = replay_bytes(&bytes) else {
        unreachable!("replay failed")
    };
    assert_eq!(rep.mismatches, 0);
    // 600 commands and 60 estimates.
    assert_eq!(rep.compared, 660);
    assert!(rep.damage.is_empty() && !rep.footer_missing);
    assert_eq!(without_timing(rep.summary), without_timing(summary));
}

#[test]
fn damaged_and_truncated_logs_are_reported_frame_by_frame() {
    let s = short(20.0);
    let (_, bytes) = logged(&s, "d.tlm");
    let mut damaged = bytes.clone();
    // Corrupt three places well inside the frame section.
    for at in [bytes.len() / 4, bytes.len() / 2, 3 * bytes.len() / 4] {
        damaged[at] ^= 0x5a;
    }
    let Ok(rep) = replay_bytes(&damaged) else {
        unreachable!("a damaged frame section must not fail the replay")
    };
    assert!(!rep.damage.is_empty(), "damage must be reported");
    assert!(
        rep.damage.len() <= 6,
        "only the damaged frames: {:?}",
        rep.damage
    );
    assert!(
        rep.frames_replayed > 150,
        "the rest replays: {}",
        rep.frames_replayed
    );
    assert!(rep.summary.frames_rejected >= rep.damage.len() as u64);

    let cut = &bytes[..bytes.len() * 2 / 3];
    let Ok(rep) = replay_bytes(cut) else {
        unreachable!("a truncated log must not fail the replay")
    };
    assert!(rep.footer_missing);
    assert_eq!(rep.mismatches, 0);

    assert!(replay_bytes(b"not a log").is_err());
    let mut wrong_version = LOG_MAGIC.to_vec();
    wrong_version.push(LOG_VERSION + 1);
    assert!(replay_bytes(&wrong_version).is_err());
}

/// Issue 5: 4000 s of the paper scenario at 0.3 uN thrust noise keeps the
/// true beam tilt of both spacecraft at or below 10 nrad at every sample.
#[test]
fn paper_scenario_4000_s_stays_inside_the_cone() {
    let mut s = paper();
    s.duration_s = 4000.0;
    assert_eq!(s.truth.primary.thrust_noise_n, 0.3e-6);
    let Ok(r) = run(&s, &RunOptions::default()) else {
        unreachable!("run failed")
    };
    let m = &r.summary;
    println!(
        "4000 s: max tilt primary {:.2} nrad, secondary {:.2} nrad, relative {:.2} nrad, mean excitation scale {:.3}",
        m.max_tilt_nrad.primary, m.max_tilt_nrad.secondary, m.max_relative_nrad, m.mean_excitation_scale
    );
    assert_eq!(m.samples_over_limit, 0);
    assert!(m.max_tilt_nrad.primary <= 10.0);
    assert!(m.max_tilt_nrad.secondary <= 10.0);
    assert_eq!(m.frames_rejected, 0);
    assert!(
        m.mean_excitation_scale > 0.3,
        "the MPC must not simply switch the excitation off"
    );
}

/// The guard's tube is a switch (`onboard.guard_tube`, docs/guard.md).
/// The paper's guard binds from about 100 s; off, it binds at the fixed
/// radius `theta_max - mpc_margin`, so its smallest predicted margin is the
/// 1.5 nrad margin itself, to rounding (the arithmetic before the tube).
/// On, each step's radius is less the tube's bound (1.49 nrad at the first
/// step to 2.02 at the last for these spacecraft, floored at the margin), so
/// the margin it binds at is larger, and never beyond the largest bound.
#[test]
fn guard_tube_switch_moves_the_guards_radius_and_off_keeps_the_fixed_one() {
    let off = short(130.0);
    assert!(!off.onboard.guard_tube, "the tube is off by default");
    let margin_nrad = off.onboard.mpc_margin_rad * 1e9;
    let mut on = off.clone();
    on.onboard.guard_tube = true;
    let fly = |s: &Scenario| match run(s, &RunOptions::default()) {
        Ok(r) => r.summary,
        Err(e) => unreachable!("run failed: {e}"),
    };
    let (a, b) = (fly(&off), fly(&on));
    println!(
        "tube off: min margin {} nrad, mean scale {:.4}; on: {} nrad, {:.4}",
        a.min_margin_nrad, a.mean_excitation_scale, b.min_margin_nrad, b.mean_excitation_scale
    );
    assert!(a.mean_excitation_scale < 1.0, "the guard must bind");
    assert!(
        (a.min_margin_nrad - margin_nrad).abs() < 1e-12,
        "off: {} nrad, not the fixed {margin_nrad} nrad",
        a.min_margin_nrad
    );
    assert!(
        b.min_margin_nrad > margin_nrad + 0.1 && b.min_margin_nrad < 2.1,
        "on: {} nrad",
        b.min_margin_nrad
    );
    assert_eq!(a.samples_over_limit + b.samples_over_limit, 0);
}

/// Issue 5, table 1 with the MPC on, in the full loop: each waveform stays
/// inside the cone; how much excitation each keeps is printed.
#[test]
fn table1_waveforms_stay_inside_the_cone_with_mpc() {
    for name in ["table1-cosine", "table1-sine", "table1-square"] {
        let Ok(mut s) = Scenario::load(name) else {
            unreachable!("{name} is built in")
        };
        s.duration_s = 300.0;
        let Ok(r) = run(&s, &RunOptions::default()) else {
            unreachable!("run failed")
        };
        let m = &r.summary;
        println!(
            "{name}: max tilt {:.2} nrad, mean excitation scale {:.4}",
            m.max_tilt_nrad.primary, m.mean_excitation_scale
        );
        assert_eq!(m.samples_over_limit, 0, "{name}");
        assert!(m.max_tilt_nrad.primary <= 10.0, "{name}");
    }
}

/// The estimate and its reported sigma are honest over seeds: every axis
/// within 4 reported sigma of the truth, and the normalised error squared
/// averaged over runs and axes near 1 (its 99.9% band for 24 terms).
#[test]
fn estimates_are_consistent_with_their_sigma_over_seeds() {
    let mut nees = 0.0;
    let mut terms = 0.0;
    for seed in 1..=8u64 {
        let mut s = paper();
        s.duration_s = 1800.0;
        s.seed = seed;
        let Ok(r) = run(&s, &RunOptions::default()) else {
            unreachable!("run failed")
        };
        let m = &r.summary;
        for i in 0..3 {
            let z = m.error_um[i] / m.sigma_um[i];
            assert!(
                z.abs() < 4.0,
                "seed {seed} axis {i}: error {} um, sigma {} um",
                m.error_um[i],
                m.sigma_um[i]
            );
            nees += z * z;
            terms += 1.0;
        }
    }
    let mean = nees / terms;
    println!("mean normalised error squared over 8 seeds x 3 axes: {mean:.2}");
    // chi2(24)/24: 99.9% band about [0.36, 2.2].
    assert!(
        mean > 0.25 && mean < 2.3,
        "sigma inconsistent with the errors: {mean}"
    );
}

/// Figure 13's claim, with real outliers: accelerometer glitches in 1
/// sample of 1000 (1000 sigma here, so that one seed decides) are rejected
/// by the innovation gate, which leaves the estimate consistent with its
/// sigma; without the gate they pull it outside. The threshold is the 99.9%
/// quantile of chi-square with 3 degrees of freedom (16.27).
#[test]
fn outlier_removal_rejects_glitches() {
    let Ok(mut s) = Scenario::load("glitches") else {
        unreachable!("built in")
    };
    s.duration_s = 1800.0;
    s.truth.noise.accel_glitch_m_s2 = 1000.0 * s.truth.noise.accel_m_s2;
    let Ok(with) = run(&s, &RunOptions::default()) else {
        unreachable!("run failed")
    };
    s.onboard.outlier_significance = 0.0;
    let Ok(without) = run(&s, &RunOptions::default()) else {
        unreachable!("run failed")
    };
    let nees = |m: &RunSummary| {
        (0..3)
            .map(|i| (m.error_um[i] / m.sigma_um[i]).powi(2))
            .sum::<f64>()
    };
    let (w, wo) = (&with.summary, &without.summary);
    println!(
        "glitches: with removal RMS {:.1} um, NEES {:.2} ({} rejected); without RMS {:.1} um, NEES {:.1}",
        w.rms_error_um,
        nees(w),
        w.outliers_accel,
        wo.rms_error_um,
        nees(wo)
    );
    // About 18 glitches are expected in 18,000 samples.
    assert!(
        w.outliers_accel >= 10,
        "too few rejected: {}",
        w.outliers_accel
    );
    assert!(
        nees(w) < 16.27,
        "with removal the estimate must match its sigma"
    );
    assert_eq!(wo.outliers_accel, 0);
    assert!(nees(wo) > 16.27, "without removal the glitches must show");
}

/// A run over a noisy link records what crossed the flight software's side
/// of it, frames damaged on the link included; one across a restart records
/// the configuration sent again. Both replay bit for bit and are certified;
/// the log's own seal still catches an edit of such a log.
#[test]
fn logs_over_a_noisy_link_and_across_a_restart_replay_bit_identically() {
    let Ok(mut noisy) = Scenario::load("fault-link-noise") else {
        unreachable!("built-in")
    };
    noisy.duration_s = 300.0;
    let (summary, bytes) = logged(&noisy, "noisy.tlm");
    let Ok(rep) = replay_bytes(&bytes) else {
        unreachable!("replay failed")
    };
    assert!(rep.verified(), "{:?}", rep.problems);
    assert_eq!(rep.mismatches, 0);
    assert!(rep.link_damaged_frames > 0, "no frame damaged on the link");
    assert!(rep.compared > 2_500, "{}", rep.compared);
    assert_eq!(
        rep.summary.estimate_um, summary.estimate_um,
        "the replayed estimate is the run's"
    );
    let mut edited = bytes.clone();
    let at = bytes.len() / 2;
    edited[at] ^= 0x10;
    let Ok(rep) = replay_bytes(&edited) else {
        unreachable!("an edited frame section must not fail the replay")
    };
    assert!(!rep.verified(), "an edited log certified");

    let Ok(mut restarted) = Scenario::load("fault-fsw-restart") else {
        unreachable!("built-in")
    };
    for f in &mut restarted.truth.faults {
        f.start_s = 100.0;
    }
    restarted.duration_s = 200.0;
    let (summary, bytes) = logged(&restarted, "restart.tlm");
    assert_eq!(summary.link.primary.restarts_s, vec![100.0]);
    let Ok(rep) = replay_bytes(&bytes) else {
        unreachable!("replay failed")
    };
    assert!(rep.verified(), "{:?}", rep.problems);
    assert_eq!(
        rep.summary.estimate_um, summary.estimate_um,
        "the replayed estimate is the run's"
    );
}
