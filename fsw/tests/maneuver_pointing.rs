//! The pointing cone of eqs. 13-15: the sound evaluation of the quadratic
//! form against an independent angle test (rotated vectors, atan2), near the
//! 10 nrad boundary, in f64 and in f32.

use fsw::{
    beam_angle_rad, beam_tilt_from_sensors_rad, pointing_matrix_eq15, quadratic_form_eq15,
    tilt_within_cone,
};
use nalgebra::{Quaternion, Unit, UnitQuaternion, Vector3, Vector4};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

const THETA_MAX: f64 = 10e-9;

/// Independent angle between `a` and `b` (f64).
fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// A random attitude whose beam (+X) is tilted by `tilt` from +X, with a
/// random tilt azimuth and a random roll up to 1 mrad about the beam.
fn attitude(rng: &mut Pcg64, tilt: f64) -> UnitQuaternion<f64> {
    let psi = rng.random_range(0.0..core::f64::consts::TAU);
    let roll = rng.random_range(-1e-3..1e-3);
    let axis = Unit::new_normalize(Vector3::new(0.0, psi.cos(), psi.sin()));
    UnitQuaternion::from_axis_angle(&axis, tilt)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll)
}

/// A tilt near the boundary, at least 1e-4 theta_max away from it.
fn near_boundary_tilt(rng: &mut Pcg64) -> f64 {
    loop {
        let t = THETA_MAX * rng.random_range(0.9..1.1);
        if (t - THETA_MAX).abs() > 1e-4 * THETA_MAX {
            return t;
        }
    }
}

#[test]
fn quadratic_form_agrees_with_angle_test_f64_and_f32() {
    let mut rng = Pcg64::seed_from_u64(0x5eed_0005);
    let x = Vector3::x();
    let s2 = 2.0 * (0.5 * THETA_MAX).sin().powi(2);
    let (mut inside, mut outside) = (0, 0);
    for _ in 0..100_000 {
        let tilt = near_boundary_tilt(&mut rng);
        let uq = attitude(&mut rng, tilt);
        // Non-unit scaling: eq. 15 is homogeneous of degree 2.
        let k = rng.random_range(0.5..2.0);
        let q = uq.quaternion() * k;
        let beam = uq.transform_vector(&x);
        let ang = angle(&x, &beam);
        // Expected q^T M q = |q|^2 (cos(ang) - cos(theta_max)), written sound.
        let expected = k * k * (s2 - 2.0 * (0.5 * ang).sin().powi(2));
        let inside_ref = ang <= THETA_MAX;
        if inside_ref {
            inside += 1;
        } else {
            outside += 1;
        }
        let qf = quadratic_form_eq15(&q, &x, &x, THETA_MAX);
        assert!(qf.is_some());
        let qf = qf.unwrap_or(f64::NAN);
        assert!(
            (qf - expected).abs() <= 1e-6 * THETA_MAX * THETA_MAX * k * k,
            "{qf} vs {expected}"
        );
        assert_eq!(qf >= 0.0, inside_ref, "f64 sign at tilt {tilt}");

        let q32 = Quaternion::new(q.w as f32, q.i as f32, q.j as f32, q.k as f32);
        let x32 = Vector3::<f32>::x();
        let qf32 = quadratic_form_eq15(&q32, &x32, &x32, THETA_MAX as f32).unwrap_or(f32::NAN);
        assert!(
            (f64::from(qf32) - expected).abs() <= 1e-4 * THETA_MAX * THETA_MAX * k * k,
            "f32 {qf32} vs {expected}"
        );
        assert_eq!(qf32 >= 0.0, inside_ref, "f32 sign at tilt {tilt}");
    }
    // Both sides of the boundary were exercised.
    assert!(inside > 40_000 && outside > 40_000, "{inside} {outside}");
}

#[test]
fn quadratic_form_general_x_y_f64() {
    // Arbitrary (large) relative attitude, LOS x in inertial axes, beam y in
    // body axes: x is R(q) y tilted by a small known angle.
    let mut rng = Pcg64::seed_from_u64(0x5eed_0015);
    for _ in 0..20_000 {
        let axis = Unit::new_normalize(Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ));
        let uq = UnitQuaternion::from_axis_angle(&axis, rng.random_range(-3.0..3.0));
        let y = Unit::new_normalize(Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ))
        .into_inner();
        let yp = uq.transform_vector(&y);
        let perp = Unit::new_normalize(yp.cross(&Vector3::new(0.3, -0.7, 0.2)));
        let tilt = near_boundary_tilt(&mut rng);
        let x = UnitQuaternion::from_axis_angle(&perp, tilt).transform_vector(&yp);
        let ang = angle(&x, &yp);
        let qf = quadratic_form_eq15(uq.quaternion(), &x, &y, THETA_MAX).unwrap_or(f64::NAN);
        assert_eq!(qf >= 0.0, ang <= THETA_MAX, "tilt {tilt} angle {ang}");
        let beam = beam_angle_rad(uq.quaternion(), &x, &y).unwrap_or(f64::NAN);
        assert!((beam - ang).abs() < 1e-6 * THETA_MAX, "{beam} vs {ang}");
    }
}

#[test]
fn explicit_boundary_checks_f32_and_f64() {
    for (tilt, inside) in [(9.9e-9, true), (10.1e-9, false)] {
        for axis in [Vector3::y_axis(), Vector3::z_axis()] {
            let uq = UnitQuaternion::from_axis_angle(&axis, tilt)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 2e-4);
            let q = *uq.quaternion();
            let qf = quadratic_form_eq15(&q, &Vector3::x(), &Vector3::x(), THETA_MAX)
                .unwrap_or(f64::NAN);
            assert_eq!(qf >= 0.0, inside, "f64 {tilt}");
            let q32 = Quaternion::new(q.w as f32, q.i as f32, q.j as f32, q.k as f32);
            let x32 = Vector3::<f32>::x();
            let qf32 = quadratic_form_eq15(&q32, &x32, &x32, 10e-9_f32).unwrap_or(f32::NAN);
            assert_eq!(qf32 >= 0.0, inside, "f32 {tilt}");
            let b32 = beam_angle_rad(&q32, &x32, &x32).unwrap_or(f32::NAN);
            assert!((f64::from(b32) - tilt).abs() < 1e-6 * tilt, "{b32}");
        }
        // Tilt sensors: the same angle split over Y and Z.
        let (ty, tz) = (tilt * 0.6, tilt * 0.8);
        assert_eq!(tilt_within_cone(ty, tz, THETA_MAX), inside);
        assert_eq!(tilt_within_cone(ty as f32, tz as f32, 10e-9_f32), inside);
        let b = beam_tilt_from_sensors_rad(ty as f32, tz as f32);
        assert!((f64::from(b) - tilt).abs() < 1e-6 * tilt);
    }
}

#[test]
fn printed_matrix_cannot_resolve_the_cone_in_f64() {
    // Why the sound form exists: with cos(10 nrad) == 1.0 in f64, q^T M q
    // with M as written calls a 9.9 nrad tilt (inside) outside.
    assert_eq!(THETA_MAX.cos(), 1.0);
    let uq = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 9.9e-9);
    let q = uq.quaternion();
    let m = pointing_matrix_eq15(&Vector3::x(), &Vector3::x(), THETA_MAX);
    let v = Vector4::new(q.i, q.j, q.k, q.w);
    let naive = (v.transpose() * m * v)[(0, 0)];
    assert!(naive < 0.0, "{naive}");
    let sound = quadratic_form_eq15(q, &Vector3::x(), &Vector3::x(), THETA_MAX).unwrap_or(f64::NAN);
    assert!(sound > 0.0, "{sound}");
}
