//! Orbit and gravity truth against analytic answers.

#![allow(clippy::panic)] // test failures report through panic

use nalgebra::Vector3;
use sim_host::truth::gravity::{self, GravityModel};
use sim_host::truth::orbit::{self, OrbitState};

#[test]

fn point_mass_circular_orbit_closes_after_one_period() {
    let Ok(g) = GravityModel::egm96(0) else {
        panic!("model")
    };
    let mu = g.gm_m3_s2();
    let r = 1.0e8;
    let s0 = orbit::circular_state(mu, r, 74.5_f64.to_radians(), 3.69, 0.4);
    let period = 2.0 * std::f64::consts::PI * (r * r * r / mu).sqrt();
    let n = 100_000;
    let dt = period / n as f64;
    let mut s = s0;
    for k in 0..n {
        s = orbit::rk4_step(&s, k as f64 * dt, dt, |_, x| g.acceleration_ecef(x));
    }
    let err = (s.r_m - s0.r_m).norm() / r;
    let verr = (s.v_m_s - s0.v_m_s).norm() / s0.v_m_s.norm();
    assert!(
        err < 1e-9 && verr < 1e-9,
        "position {err:e}, velocity {verr:e}"
    );
    // Halfway it is on the far side (the orbit really went round).
    let mut h = s0;
    for k in 0..n / 2 {
        h = orbit::rk4_step(&h, k as f64 * dt, dt, |_, x| g.acceleration_ecef(x));
    }
    assert!(((h.r_m + s0.r_m).norm() / r) < 1e-9);
}

#[test]

fn harmonic_acceleration_is_the_gradient_of_the_potential() {
    let Ok(g) = GravityModel::egm96(8) else {
        panic!("model")
    };
    for (r, h) in [(7.0e6, 1.0), (2.0e7, 5.0), (1.0e8, 50.0)] {
        for dir in [
            Vector3::new(0.3, -0.5, 0.8),
            Vector3::new(-0.9, 0.1, -0.2),
            Vector3::new(0.01, 0.02, 1.0),
            Vector3::new(1.0, 0.0, 0.0),
        ] {
            let p = dir.normalize() * r;
            let a = g.acceleration_nonspherical_ecef(&p);
            let mut fd = Vector3::zeros();
            for i in 0..3 {
                let mut e = Vector3::zeros();
                e[i] = h;
                fd[i] = (g.potential_nonspherical_ecef(&(p + e))
                    - g.potential_nonspherical_ecef(&(p - e)))
                    / (2.0 * h);
            }
            let rel = (a - fd).norm() / a.norm();
            assert!(rel < 1e-6, "r {r}: rel {rel:e}");
            // The perturbation is the expected size: J2-dominated, order
            // 1e-3 (Re/r)^2 of the central term.
            let central = g.gm_m3_s2() / (r * r);
            let ratio = a.norm() / central;
            let re = gravity::EGM96_RADIUS_M / r;
            assert!(
                ratio > 1e-4 * re * re && ratio < 1e-2 * re * re,
                "ratio {ratio:e}"
            );
        }
        // The full field is the gradient of the full potential as well.
        let p = Vector3::new(0.2, 0.7, -0.4).normalize() * r;
        let a = g.acceleration_ecef(&p);
        assert!(((a + p * (g.gm_m3_s2() / (r * r * r))).norm() / a.norm()) < 1e-2);
    }
}

#[test]

fn point_mass_term_is_newtonian() {
    let Ok(g) = GravityModel::egm96(0) else {
        panic!("model")
    };
    let p = Vector3::new(3.0e7, -4.0e7, 1.2e7);
    let r = p.norm();
    let want = -p * (gravity::EGM96_GM_M3_S2 / (r * r * r));
    assert!((g.acceleration_ecef(&p) - want).norm() / want.norm() < 1e-15);
    assert!(
        (g.potential_ecef(&p) - gravity::EGM96_GM_M3_S2 / r).abs() / (gravity::EGM96_GM_M3_S2 / r)
            < 1e-15
    );
}

#[test]

fn j2_nodal_drift_matches_the_analytic_rate() {
    let c20 = gravity::EGM96_NORMALIZED[0].2;
    let Ok(g) = GravityModel::from_normalized(
        gravity::EGM96_GM_M3_S2,
        gravity::EGM96_RADIUS_M,
        2,
        &[(2, 0, c20, 0.0)],
    ) else {
        panic!("model")
    };
    let mu = g.gm_m3_s2();
    let a = 7.0e6;
    let inc = 50.0_f64.to_radians();
    let mut s: OrbitState = orbit::circular_state(mu, a, inc, 0.3, 0.0);
    let j2 = -(5.0_f64).sqrt() * c20;
    let n = (mu / (a * a * a)).sqrt();
    let re = gravity::EGM96_RADIUS_M;
    let rate = -1.5 * n * j2 * (re / a).powi(2) * inc.cos();
    // Least-squares slope of the unwrapped node over five days.
    let dt = 10.0;
    let steps = 43_200;
    let (mut sx, mut sy, mut sxx, mut sxy, mut m) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut prev = orbit::raan_rad(&s);
    let mut unwrapped = prev;
    for k in 0..=steps {
        if k > 0 {
            s = orbit::rk4_step(&s, (k - 1) as f64 * dt, dt, |t, x| g.acceleration_eci(x, t));
            let om = orbit::raan_rad(&s);
            let mut d = om - prev;
            d -= (d / (2.0 * std::f64::consts::PI)).round() * 2.0 * std::f64::consts::PI;
            unwrapped += d;
            prev = om;
        }
        let t = k as f64 * dt;
        sx += t;
        sy += unwrapped;
        sxx += t * t;
        sxy += t * unwrapped;
        m += 1.0;
    }
    let slope = (m * sxy - sx * sy) / (m * sxx - sx * sx);
    let rel = (slope - rate).abs() / rate.abs();
    assert!(rel < 0.01, "slope {slope:e} analytic {rate:e} rel {rel:e}");
}

#[test]
fn gravity_gradient_torque_vanishes_on_principal_axes_and_matches_closed_form() {
    let j = nalgebra::Matrix3::from_diagonal(&Vector3::new(1020.0, 1823.0, 1018.0));
    let mu = gravity::EGM96_GM_M3_S2;
    let r = 1.0e8;
    assert!(gravity::gravity_gradient_torque_nm(mu, &(Vector3::x() * r), &j).norm() == 0.0);
    // r_hat in the X-Y plane at angle phi: tau_z = 3 mu/r^3 (Jyy - Jxx) sin phi cos phi.
    let phi: f64 = 0.5;
    let p = Vector3::new(phi.cos(), phi.sin(), 0.0) * r;
    let tau = gravity::gravity_gradient_torque_nm(mu, &p, &j);
    let want = 3.0 * mu / r.powi(3) * (1823.0 - 1020.0) * phi.sin() * phi.cos();
    assert!(
        (tau.z - want).abs() < 1e-12 * want.abs() && tau.x.abs() < 1e-25 && tau.y.abs() < 1e-25
    );
}
