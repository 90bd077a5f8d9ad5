//! Paper table 1: cosine bounded, sine drifts, square worst.

#![allow(clippy::panic)] // test failures report through panic

use nalgebra::{Matrix3, Vector3};
use sim_host::truth::attitude::RigidBody;
use sim_host::truth::table1::{self, Sampling, Wave};
use sim_host::truth::thrusters::default_layout;

#[test]

fn table1_ordering_and_cosine_bound() {
    let Some(body) = RigidBody::new(Matrix3::from_diagonal(&Vector3::new(
        1020.0, 1823.0, 1018.0,
    ))) else {
        panic!()
    };
    let layout = default_layout();
    let d = Vector3::new(2e-4, 2e-4, 2e-4);
    let run = |w, s| table1::max_rotation_rad(&body, &layout, &d, w, s, 16.0, 0.1, 160.0);
    let omega = 2.0 * std::f64::consts::PI / 16.0;
    let a = 2.0 * 100e-6 * 1.0 / 1823.0;
    let bound = 2.0 * a / (omega * omega);
    let cos_mid = run(Wave::Cosine, Sampling::StepMidpoint);
    let sin_mid = run(Wave::Sine, Sampling::StepMidpoint);
    let sq = run(Wave::Square, Sampling::StepStart);
    // Cosine reaches but does not exceed 2 a / Omega^2 (ZOH of a
    // midpoint-sampled cosine: sinc(Omega dt / 2) = 1 - 6e-5 of it).
    assert!(cos_mid <= bound * (1.0 + 1e-4), "{cos_mid:e} vs {bound:e}");
    assert!(cos_mid >= bound * 0.99);
    // Sine drifts: theta = a/Omega t - a/Omega^2 sin(Omega t), at 160 s about
    // a/Omega * 160.
    let sine_drift = a / omega * 160.0;
    assert!(
        (sin_mid - sine_drift).abs() < 0.01 * sine_drift,
        "{sin_mid:e} vs {sine_drift:e}"
    );
    // Square: a T^2 / 4 per period, ten periods.
    let square = 10.0 * a * 16.0 * 16.0 / 4.0;
    assert!((sq - square).abs() < 0.01 * square, "{sq:e} vs {square:e}");
    assert!(cos_mid < sin_mid && sin_mid < sq);
    // Sampled at the step start, the hold lags half a step and the cosine
    // picks up a sine component sin(Omega dt / 2) that drifts past the bound.
    let cos_start = run(Wave::Cosine, Sampling::StepStart);
    assert!(cos_start > bound * 1.2);
}
