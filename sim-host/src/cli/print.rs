//! The printed summaries of a run and of a Monte Carlo campaign.

use super::stdout::StdoutError;
use crate::montecarlo::{FaultStats, McStats};
use crate::scenario::Scenario;
use crate::sil::RunSummary;
use protocol::units::{NRAD_PER_RAD, UN_PER_N};

pub(crate) fn v3(v: [f64; 3]) -> String {
    format!("[{:>8.2}, {:>8.2}, {:>8.2}]", v[0], v[1], v[2])
}

/// The human-readable summary.
pub fn print_summary(r: &RunSummary, s: &Scenario) -> Result<(), StdoutError> {
    println!(
        "scenario {}  seed {}  fsw {}",
        r.scenario, r.seed, r.fsw_float
    );
    println!("  {}", s.description);
    print_estimate(r, s)?;
    print_pointing(r, s)?;
    print_faults(r)?;
    print_link(r)?;
    print_traffic(r)?;
    Ok(())
}

/// Each model's estimate and sigma and the samples the gate took (`run`
/// and `estimate` print the same lines).
pub(super) fn print_models(r: &RunSummary) -> Result<(), StdoutError> {
    println!(
        "  accelerometer model  estimate {}  1-sigma {}",
        v3(r.accel_model.estimate_um),
        v3(r.accel_model.sigma_um)
    );
    println!(
        "  dynamics model       estimate {}  1-sigma {}",
        v3(r.dynamics_model.estimate_um),
        v3(r.dynamics_model.sigma_um)
    );
    println!(
        "  accelerometer samples accepted {}, outliers rejected {} (accel) {} (dynamics)",
        r.updates_accel, r.outliers_accel, r.outliers_dyn
    );
    Ok(())
}

/// The COM estimate: fused, truth, error, sigma, bound, each model, the
/// samples the gate took, and a warning when the innovations stopped
/// fitting.
fn print_estimate(r: &RunSummary, s: &Scenario) -> Result<(), StdoutError> {
    println!("COM offset (body X, Y, Z), um:");
    println!("  fused estimate   {}", v3(r.estimate_um));
    println!("  truth            {}", v3(r.truth_um));
    println!("  error            {}", v3(r.error_um));
    println!("  1-sigma          {}", v3(r.sigma_um));
    print_bound(r)?;
    println!("  RMS error        {:.2} um", r.rms_error_um);
    print_models(r)?;
    if !r.innovations_fit {
        println!(
            "  WARNING: the filter's innovations stopped fitting: {:.1}% of the samples rejected over one window (gate significance {:.1}%); the estimate and its sigma are suspect",
            100.0 * r.max_window_rejection_fraction,
            100.0 * s.onboard.outlier_significance
        );
    }
    Ok(())
}

/// The pointing: tilts against the limit, per beam and link in a triangle,
/// and the smallest predicted margin.
fn print_pointing(r: &RunSummary, s: &Scenario) -> Result<(), StdoutError> {
    println!(
        "pointing (limit {:.1} nrad):",
        s.onboard.theta_max_rad * NRAD_PER_RAD
    );
    println!(
        "  max beam tilt    primary {:.2} nrad, secondary {:.2} nrad; samples over limit {}",
        r.max_tilt_nrad.primary, r.max_tilt_nrad.secondary, r.samples_over_limit
    );
    for (name, span) in [
        ("primary", r.over_limit_s.primary),
        ("secondary", r.over_limit_s.secondary),
    ] {
        if let Some([first, last]) = span {
            println!("  {name} beam over the limit first at {first:.1} s, last at {last:.1} s");
        }
    }
    if r.beams.len() > 2 {
        for b in &r.beams {
            let mark = if b.beam == r.worst_beam {
                "  (worst)"
            } else {
                ""
            };
            println!(
                "  beam {:<5} max tilt {:8.2} nrad, samples over limit {}{mark}",
                b.beam, b.max_tilt_nrad, b.samples_over_limit
            );
        }
        for l in &r.links_relative {
            println!(
                "  link {:<5} max relative beam angle {:.2} nrad",
                l.link, l.max_relative_nrad
            );
        }
    } else {
        println!(
            "  max relative beam angle (x^T y') {:.2} nrad",
            r.max_relative_nrad
        );
    }
    println!(
        "  smallest predicted margin {:.2} nrad, mean excitation scale {:.3}",
        r.min_margin_nrad, r.mean_excitation_scale
    );
    Ok(())
}

/// Frames, thruster saturation, rejections by reason, and the timing.
fn print_traffic(r: &RunSummary) -> Result<(), StdoutError> {
    println!(
        "frames: sent {}, received {}, rejected {}; secondary link rejected {}",
        r.frames_sent, r.frames_received, r.frames_rejected, r.secondary_frames_rejected
    );
    println!(
        "thrusters: {} commands saturated (wrench scaled by the allocator), {} clamped by the truth",
        r.saturated_commands, r.clamped_commands
    );
    for (why, n) in &r.rejected_by_reason {
        println!("  rejected {n}: {why}");
    }
    println!(
        "time: {:.1} s simulated in {:.2} s wall, ratio {:.0}",
        r.sim_s, r.wall_s, r.sim_wall_ratio
    );
    Ok(())
}

/// Faults flown and reported, when there are any.
fn print_faults(r: &RunSummary) -> Result<(), StdoutError> {
    if r.faults.is_empty() {
        return Ok(());
    }
    println!("faults:");
    for f in &r.faults.injected {
        let what = match (f.thruster, &f.sensor) {
            (Some(k), _) => format!(" thruster {k}"),
            (None, Some(sensor)) => format!(" {sensor}"),
            (None, None) => String::new(),
        };
        let until = f
            .end_s
            .map_or("the end".to_string(), |e| format!("{e:.1} s"));
        println!(
            "  flown     {} {}{what} from {:.1} s to {until}",
            f.spacecraft, f.kind, f.start_s
        );
    }
    for d in &r.faults.detected {
        let what = d
            .thruster
            .map_or(String::new(), |k| format!(" thruster {k}"));
        let size = if d.kind == "thrust_noise" {
            format!("noise statistic {:.2} (1 nominal)", d.magnitude)
        } else {
            format!("force step {:.1} uN", d.magnitude * UN_PER_N)
        };
        // Only the primary excites; a holding spacecraft has nothing to stop.
        let stopped = if d.spacecraft == "primary" {
            " (excitation stopped)"
        } else {
            ""
        };
        println!(
            "  reported  {} {}{what}: onset {:.1} s, detected {:.1} s{stopped}, isolated {:.1} s, {size}",
            d.spacecraft, d.kind, d.onset_s, d.detected_s, d.isolated_s
        );
    }
    if r.faults.detected.is_empty() {
        println!("  reported  none");
    }
    Ok(())
}

/// What each link did, when anything happened on one.
fn print_link(r: &RunSummary) -> Result<(), StdoutError> {
    if r.link.is_quiet() {
        return Ok(());
    }
    println!("link (bursts: one per step and direction):");
    for (name, side) in [
        ("primary", &r.link.primary),
        ("secondary", &r.link.secondary),
    ] {
        let (up, down) = (&side.link.up, &side.link.down);
        if up.bursts > 0 && (up.lost + up.corrupted + up.duplicated + up.reordered) > 0 {
            println!(
                "  {name} up    {} bursts: {} lost, {} corrupted, {} duplicated, {} overtaken",
                up.bursts, up.lost, up.corrupted, up.duplicated, up.reordered
            );
            println!(
                "  {name} down  {} bursts: {} lost, {} corrupted, {} duplicated, {} overtaken",
                down.bursts, down.lost, down.corrupted, down.duplicated, down.reordered
            );
        }
        if side.commands_ignored
            + side.steps_on_next
            + side.steps_on_hold
            + side.steps_without_thrust
            > 0
        {
            println!(
                "  {name} commands: {} ignored (duplicate or late), {} steps flown on the plan sent the step before, {} on the brake or hold of the last one taken, {} with no thrust",
                side.commands_ignored, side.steps_on_next, side.steps_on_hold, side.steps_without_thrust
            );
        }
        for t in &side.restarts_s {
            println!("  {name} flight software restarted at {t:.1} s");
        }
        for t in &side.configs_resent_s {
            println!("  {name} configuration sent again at {t:.1} s (asked for)");
        }
    }
    Ok(())
}

/// The truth-side bound beside the flight software's sigma; a summary
/// without one (replayed from a log whose footer is missing or older than
/// the bound) says so rather than print zeros as a bound.
fn print_bound(r: &RunSummary) -> Result<(), StdoutError> {
    if r.bound_rms_um > 0.0 {
        println!(
            "  CR bound         {} um, RMS {:.2} um (from the truth)",
            v3(r.bound_um),
            r.bound_rms_um
        );
    } else {
        println!("  CR bound         not recorded in this log");
    }
    Ok(())
}

/// Failed runs `print_stats` lists before "and N more".
const FAILED_LISTED: usize = 20;

pub(crate) fn print_stats(st: &McStats) -> Result<(), StdoutError> {
    println!(
        "Monte Carlo: scenario {}, campaign seed {}, {} runs ({} ok, {} failed)",
        st.scenario, st.seed, st.runs, st.runs_ok, st.runs_failed
    );
    print_failed_runs(st)?;
    let Some(e) = &st.errors else {
        println!("  no run produced a valid estimate: no statistics");
        return Ok(());
    };
    println!("  statistics over the {} ok runs:", st.runs_ok);
    println!("  mean error         {} um", v3(e.mean_error_um));
    println!("  RMS error per axis {} um", v3(e.rms_error_axis_um));
    println!("  mean 1-sigma       {} um", v3(e.mean_sigma_um));
    println!("  mean CR bound      {} um", v3(e.mean_bound_um));
    println!(
        "  RMS error          {:.2} um (CR bound {:.2} um)",
        e.rms_error_um, e.bound_rms_um
    );
    println!(
        "  within 3 sigma on every axis: {} of {} ok runs",
        e.runs_within_3_sigma, st.runs_ok
    );
    println!(
        "  worst beam tilt    primary {:.2} nrad, secondary {:.2} nrad",
        e.max_tilt_nrad.primary, e.max_tilt_nrad.secondary
    );
    print_beam_report(&e.beams)?;
    println!("  frames rejected    {}", e.frames_rejected);
    print_fault_stats(&e.faults)?;
    for (name, m) in [
        ("accelerometer model", &e.accel_model),
        ("dynamics model     ", &e.dynamics_model),
    ] {
        println!(
            "  {name} alone: RMS error {} um ({:.2} um), mean 1-sigma {} um, {} of {} within 3 sigma",
            v3(m.rms_error_axis_um),
            m.rms_error_um,
            v3(m.mean_sigma_um),
            m.runs_within_3_sigma,
            st.runs_ok
        );
    }
    Ok(())
}

/// The pointing report, one line a beam: worst tilt, its 99.9th
/// percentile over every sample, the guard's smallest predicted margin
/// (the primary's beams), runs and samples over the limit. A figure not
/// computed says so.
fn print_beam_report(beams: &[crate::montecarlo::BeamStats]) -> Result<(), StdoutError> {
    let nrad = |x: Option<f64>, what: &str| x.map_or(what.to_string(), |v| format!("{v:.2} nrad"));
    for b in beams {
        println!(
            "  beam {:<5} worst {:.2} nrad, 99.9% of samples {} ({} samples, 0.01 nrad bins), guard margin min {}, over the limit in {} runs ({} samples)",
            b.beam,
            b.max_tilt_nrad,
            nrad(b.p999_tilt_nrad, "not recorded"),
            b.samples,
            nrad(b.min_guard_margin_nrad, "none (no guard on this beam)"),
            b.runs_over_limit,
            b.samples_over_limit
        );
    }
    Ok(())
}

/// The failed runs, not in the statistics: counted by status and the
/// first [`FAILED_LISTED`] listed.
fn print_failed_runs(st: &McStats) -> Result<(), StdoutError> {
    if st.runs_failed == 0 {
        return Ok(());
    }
    let by: Vec<String> = st
        .failed_by_status
        .iter()
        .map(|(name, n)| format!("{n} {name}"))
        .collect();
    println!("  failed runs, not in the statistics: {}", by.join(", "));
    for f in st.failed_runs.iter().take(FAILED_LISTED) {
        println!(
            "    run {:>4} seed {:>20}: {}: {}",
            f.index,
            f.seed,
            f.status.name(),
            f.status
        );
    }
    if st.failed_runs.len() > FAILED_LISTED {
        println!("    and {} more", st.failed_runs.len() - FAILED_LISTED);
    }
    Ok(())
}

/// The faults over the ok runs, when any was flown or reported.
fn print_fault_stats(f: &FaultStats) -> Result<(), StdoutError> {
    if f.is_empty() {
        return Ok(());
    }
    let kinds: Vec<String> = f
        .detected_by_kind
        .iter()
        .map(|(k, n)| format!("{n} {k}"))
        .collect();
    println!(
        "  faults: flown in {} runs, reported in {} ({}); {} reported before any was flown",
        f.runs_injected,
        f.runs_detected,
        if kinds.is_empty() {
            "none".to_string()
        } else {
            kinds.join(", ")
        },
        f.false_alarms
    );
    if f.runs_detected > 0 {
        println!(
            "  detection after the fault started: mean {:.2} s, worst {:.2} s",
            f.mean_latency_s, f.max_latency_s
        );
    }
    println!(
        "  runs with a beam over the limit {}, samples over it {}",
        f.runs_over_limit, f.samples_over_limit
    );
    Ok(())
}
