//! The accelerometer's bias walks; a filter that does not allow for it
//! stops fitting its innovations, and the summary says so.

use sim_host::scenario::{paper, Scenario};
use sim_host::sil::{run, RunOptions, RunSummary};

/// A 20-minute run whose truth bias walks 100 times faster than the
/// default, so that minutes show what a day shows at the default.
fn walking(onboard_walk: f64) -> Scenario {
    let mut s = paper();
    s.duration_s = 1200.0;
    s.truth.noise.accel_bias_walk_m_s2_rt_s = 1e-10;
    s.onboard.accel_bias_walk_m_s2_rt_s = onboard_walk;
    s
}

fn summary(s: &Scenario) -> RunSummary {
    match run(s, &RunOptions::default()) {
        Ok(r) => r.summary,
        Err(e) => unreachable!("{e}"),
    }
}

#[test]
fn a_filter_without_bias_process_noise_is_flagged_as_misfit() {
    let r = summary(&walking(0.0));
    assert!(!r.innovations_fit, "{:?}", r.max_window_rejection_fraction);
    assert!(r.max_window_rejection_fraction > 0.05);
}

#[test]
fn a_filter_with_matching_process_noise_fits_and_gates_near_its_significance() {
    let s = walking(1e-10);
    let r = summary(&s);
    assert!(r.innovations_fit, "{:?}", r.max_window_rejection_fraction);
    let sig = s.onboard.outlier_significance;
    assert!(
        r.gate_rejection_fraction < 2.0 * sig && r.gate_rejection_fraction > 0.25 * sig,
        "rejected {} against a significance of {sig}",
        r.gate_rejection_fraction
    );
    for k in 0..3 {
        assert!(
            r.error_um[k].abs() < 4.0 * r.sigma_um[k],
            "axis {k}: error {} um, sigma {} um",
            r.error_um[k],
            r.sigma_um[k]
        );
    }
}
