//! Accelerometer spikes (`fault-accel-spikes`: 1% of samples carry a
//! 50-sigma spike on each axis). The seed below is the one run in 64 of
//! `comcal montecarlo --scenario fault-accel-spikes --runs 64 --seed 2026`
//! (run 57) where, before the lock-out recovery, a spike among the first
//! samples put the accelerometer bias tens of sigmas off: the gate then
//! rejected 99.96% of samples and the estimate stayed at its prior (error
//! 178/140/49 um, sigma 7071 um).

use sim_host::scenario::Scenario;
use sim_host::sil::{run, RunOptions};

const LOCKOUT_SEED: u64 = 2_004_309_925_842_225_776;

#[test]
fn a_spike_among_the_first_samples_no_longer_locks_the_accelerometer_model_out() {
    let s = Scenario::load("fault-accel-spikes");
    assert!(s.is_ok(), "{:?}", s.as_ref().err());
    let Ok(mut s) = s else { return };
    s.seed = LOCKOUT_SEED;
    let r = run(&s, &RunOptions::default());
    assert!(r.is_ok(), "{:?}", r.as_ref().err());
    let Ok(r) = r else { return };
    let m = &r.summary;
    assert!(m.status.is_ok(), "{:?}", m.status);
    assert!(
        m.fsw_health_seen.iter().any(|f| f == "accel_reopened"),
        "the recovery must have acted (and said so): {:?}",
        m.fsw_health_seen
    );
    assert!(
        m.gate_rejection_fraction < 0.05,
        "gated {:.4} of samples: about the 3% spiked is expected",
        m.gate_rejection_fraction
    );
    for k in 0..3 {
        assert!(
            m.sigma_um[k] < 20.0,
            "sigma {:?} um: the filter learnt again",
            m.sigma_um
        );
        assert!(
            m.error_um[k].abs() < 3.0 * m.sigma_um[k],
            "error {:?} um against sigma {:?} um",
            m.error_um,
            m.sigma_um
        );
    }
}
