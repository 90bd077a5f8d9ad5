//! Thruster layout and eq. 23 against hand-derived geometry.

use nalgebra::Vector3;
use sim_host::truth::thrusters::{self, default_layout};

#[test]
fn default_layout_geometry_is_as_specified() {
    let l = default_layout();
    assert_eq!(l.len(), 12);
    for (k, t) in l.iter().enumerate() {
        let r = Vector3::from(t.r_m);
        assert!((r.norm() - 1.5).abs() < 1e-15, "k {k}");
        assert!((Vector3::from(t.dir).norm() - 1.0).abs() < 1e-15);
        // Pushes inward: the force points back towards the body centre.
        assert!(Vector3::from(t.dir).dot(&r) < 0.0);
        assert!((t.max_n - 100e-6).abs() < 1e-18);
    }
    // +tau_x from the Z thrusters of clusters 2 and 3 (docs/design.md, "Thrusters").
    let f = [(8, 1.0), (11, 1.0)];
    let (force, tau) = net(&f);
    assert!(force.norm() < 1e-15);
    assert!((tau - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-15);
}

fn net(f: &[(usize, f64)]) -> (Vector3<f64>, Vector3<f64>) {
    let l = default_layout();
    let mut force = Vector3::zeros();
    let mut tau = Vector3::zeros();
    for &(k, mag) in f {
        let fk = Vector3::from(l[k].dir) * mag;
        force += fk;
        tau += Vector3::from(l[k].r_m).cross(&fk);
    }
    (force, tau)
}

#[test]
fn every_axis_and_sign_has_a_pure_couple_and_a_pure_force_pair() {
    let l = default_layout();
    let mut couples = [false; 6];
    let mut forces = [false; 6];
    for a in 0..l.len() {
        for b in a + 1..l.len() {
            let (f, t) = net(&[(a, 1.0), (b, 1.0)]);
            for axis in 0..3 {
                for (si, sign) in [1.0, -1.0].into_iter().enumerate() {
                    let mut e = Vector3::zeros();
                    e[axis] = 2.0 * sign;
                    if f.norm() < 1e-15 && (t - e).norm() < 1e-15 {
                        couples[2 * axis + si] = true;
                    }
                    if t.norm() < 1e-15 && (f - e).norm() < 1e-15 {
                        forces[2 * axis + si] = true;
                    }
                }
            }
        }
    }
    assert_eq!(couples, [true; 6], "pure couples (1 m arm, two thrusters)");
    assert_eq!(forces, [true; 6], "pure forces (two thrusters)");
}

#[test]
fn torque_about_true_com_is_nominal_plus_d_cross_f_and_clamps_are_counted() {
    let l = default_layout();
    let d = Vector3::new(2e-4, -3e-4, 1e-4);
    let mut cmd = [0.0; 12];
    cmd[0] = 40e-6;
    cmd[4] = 250e-6; // above max: clamped to 100 uN
    cmd[7] = -5e-6; // below 0: clamped to off
    cmd[10] = 10e-6;
    let mut rng = sim_host::rng::stream(1, "test");
    let out = thrusters::apply(&l, &cmd, &d, 0.0, &mut rng);
    assert_eq!(out.clamped, 2);
    let applied = [(0, 40e-6), (4, 100e-6), (10, 10e-6)];
    let (f, tau_nom) = net(&applied);
    assert!((out.force_n - f).norm() < 1e-14 * f.norm());
    // eq. 23 with the physical moment: sum (r - d) x F = tau_nominal - d x F.
    assert!((out.torque_nm - (tau_nom - d.cross(&f))).norm() < 1e-14 * out.torque_nm.norm());
}
