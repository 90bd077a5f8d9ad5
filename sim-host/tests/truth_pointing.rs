//! Beam tilt truth: roll about the LOS is invisible, pitch/yaw tilt.

#![allow(clippy::panic)] // test failures report through panic

use nalgebra::{UnitQuaternion, Vector3};
use sim_host::truth::pointing;
use sim_host::truth::{TruthConfig, World};

#[test]
fn rotation_about_los_leaves_tilt_zero_and_ten_nrad_about_y_gives_ten() {
    let los = Vector3::new(0.3, -0.8, 0.52);
    // A body frame with +X on the LOS.
    let q_aligned = UnitQuaternion::rotation_between(&Vector3::x(), &los).unwrap_or_default();
    let t0 = pointing::beam_tilt(&q_aligned, &los);
    assert!(t0.total_rad < 1e-15);
    for roll in [1e-3, 0.5, 2.0] {
        let q = q_aligned * UnitQuaternion::from_scaled_axis(Vector3::x() * roll);
        let t = pointing::beam_tilt(&q, &los);
        assert!(t.total_rad < 1e-15 && t.about_y_rad.abs() < 1e-15 && t.about_z_rad.abs() < 1e-15);
    }
    let q = q_aligned * UnitQuaternion::from_scaled_axis(Vector3::y() * 10e-9);
    let t = pointing::beam_tilt(&q, &los);
    assert!((t.about_y_rad - 10e-9).abs() < 1e-15, "{:e}", t.about_y_rad);
    assert!(t.about_z_rad.abs() < 1e-15);
    assert!((t.total_rad - 10e-9).abs() < 1e-15);
    let q = q_aligned * UnitQuaternion::from_scaled_axis(Vector3::z() * -7e-9);
    let t = pointing::beam_tilt(&q, &los);
    assert!((t.about_z_rad + 7e-9).abs() < 1e-15 && t.about_y_rad.abs() < 1e-15);
}

#[test]

fn world_starts_pointed_and_relative_measure_sees_ten_nrad() {
    let Ok(w) = World::new(&TruthConfig::default(), 3) else {
        panic!("world")
    };
    let p = w.pointing();
    assert!(p.primary.total_rad < 1e-12 && p.secondary.total_rad < 1e-12);
    assert!(p.relative_rad < 1e-12);
    let q = w.plant(0).map(|s| s.attitude.q_bn).unwrap_or_default();
    let q2 = w.plant(1).map(|s| s.attitude.q_bn).unwrap_or_default();
    let tilted = q * UnitQuaternion::from_scaled_axis(Vector3::y() * 10e-9);
    let rel = pointing::relative_pointing_angle_rad(&tilted, &q2);
    assert!((rel - 10e-9).abs() < 1e-13, "{rel:e}");
    // Body +Z is the orbit normal and the secondary's +X points back.
    let z = q * Vector3::z();
    let Some(o) = w.plant(0).map(|s| s.orbit) else {
        panic!()
    };
    let h = o.r_m.cross(&o.v_m_s).normalize();
    assert!((z - h).norm() < 1e-12);
    assert!((q * Vector3::x() + q2 * Vector3::x()).norm() < 1e-12);
}
