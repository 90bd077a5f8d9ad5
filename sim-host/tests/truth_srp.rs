//! Solar radiation pressure against closed-form flat-plate answers.

use nalgebra::Vector3;
use sim_host::truth::srp::{self, Facet, Optics};

fn plate() -> Facet {
    Facet {
        area_m2: 3.0,
        normal: Vector3::z(),
        centroid_m: Vector3::new(0.0, 0.0, 0.5),
    }
}

const P: f64 = 1371.0 / 299_792_458.0;

#[test]
fn absorbing_plate_is_pushed_along_the_light_by_p_a_cos() {
    let black = Optics {
        ca: 1.0,
        cs: 0.0,
        cd: 0.0,
        ct: 0.0,
    };
    let alpha: f64 = 0.6;
    let s = Vector3::new(alpha.sin(), 0.0, alpha.cos());
    let f = srp::facet_force_n(P, &plate(), &black, &s);
    let want = -s * (P * 3.0 * alpha.cos());
    assert!((f - want).norm() < 1e-15 * want.norm());
}

#[test]
fn mirror_plate_is_pushed_along_the_normal_by_two_p_a_cos_squared() {
    let mirror = Optics {
        ca: 0.0,
        cs: 1.0,
        cd: 0.0,
        ct: 0.0,
    };
    let alpha: f64 = 0.9;
    let s = Vector3::new(0.0, alpha.sin(), alpha.cos());
    let f = srp::facet_force_n(P, &plate(), &mirror, &s);
    let want = -Vector3::z() * (2.0 * P * 3.0 * alpha.cos().powi(2));
    assert!((f - want).norm() < 1e-15 * want.norm());
}

#[test]
fn lambertian_plate_at_normal_incidence_gets_one_and_two_thirds() {
    let white = Optics {
        ca: 0.0,
        cs: 0.0,
        cd: 1.0,
        ct: 0.0,
    };
    let f = srp::facet_force_n(P, &plate(), &white, &Vector3::z());
    let want = -Vector3::z() * (P * 3.0 * (1.0 + 2.0 / 3.0));
    assert!((f - want).norm() < 1e-15 * want.norm());
}

#[test]
fn unlit_plate_feels_nothing_and_pressure_is_phi_over_c() {
    let f = srp::facet_force_n(P, &plate(), &Optics::default(), &(-Vector3::z()));
    assert!(f.norm() == 0.0);
    let grazing = srp::facet_force_n(P, &plate(), &Optics::default(), &Vector3::x());
    assert!(grazing.norm() == 0.0);
    assert!((srp::solar_pressure_n_m2(1371.0) - 4.573e-6).abs() < 1e-9);
}

#[test]
fn box_with_uniform_optics_has_no_torque_about_its_centre() {
    // For a box, A_k h_k is the same for every face (half the volume), so the
    // SRP torque about the centre cancels: torque about the true COM is then
    // exactly -d x F.
    let facets = srp::box_facets(2.0, 2.0, 1.0);
    let s = Vector3::new(0.8, 0.5, 0.33).normalize();
    let (f0, t0) = srp::srp_force_torque(P, &facets, &Optics::default(), &s, &Vector3::zeros());
    assert!(t0.norm() < 1e-15 * f0.norm());
    let d = Vector3::new(2e-4, -1e-4, 3e-4);
    let (f1, t1) = srp::srp_force_torque(P, &facets, &Optics::default(), &s, &d);
    assert!((f1 - f0).norm() == 0.0);
    assert!((t1 + d.cross(&f1)).norm() < 1e-12 * t1.norm());
    // Only three faces are lit: the force is the projected-area absorber
    // term plus normal terms, larger than P times the smallest face.
    assert!(f1.norm() > P * 2.0);
}
