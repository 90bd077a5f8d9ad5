//! Rigid-body truth against conservation laws and an analytic response.

#![allow(clippy::panic)] // test failures report through panic

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use sim_host::truth::attitude::{self, AttitudeState, RigidBody};

fn paper_body_full() -> RigidBody {
    // The paper's diagonal inertia with products of inertia added, so the
    // full-matrix path is exercised.
    let j = Matrix3::new(1020.0, 12.0, -7.0, 12.0, 1823.0, 5.0, -7.0, 5.0, 1018.0);
    let Some(b) = RigidBody::new(j) else {
        panic!("inertia rejected")
    };
    b
}

#[test]

fn torque_free_conserves_energy_and_momentum() {
    let body = paper_body_full();
    let mut st = AttitudeState {
        q_bn: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        omega_rad_s: Vector3::new(1.0e-3, -2.0e-3, 1.5e-3),
    };
    let e0 = attitude::kinetic_energy_j(&body, &st);
    let h0 = attitude::angular_momentum_inertial(&body, &st);
    let dt = 0.1;
    let mut worst_e = 0.0_f64;
    let mut worst_h = 0.0_f64;
    for k in 0..100_000 {
        st = attitude::rk4_step(&body, &st, k as f64 * dt, dt, |_, _, _| Vector3::zeros());
        if k % 1000 == 999 {
            let e = attitude::kinetic_energy_j(&body, &st);
            let h = attitude::angular_momentum_inertial(&body, &st);
            worst_e = worst_e.max(((e - e0) / e0).abs());
            worst_h = worst_h.max((h - h0).norm() / h0.norm());
        }
    }
    // The body really tumbled (the test is not trivially static).
    assert!(attitude::rotation_angle_rad(&UnitQuaternion::identity(), &st.q_bn) > 0.1);
    assert!(worst_e < 1e-12, "energy drift {worst_e:e}");
    assert!(worst_h < 1e-12, "momentum drift {worst_h:e}");
}

#[test]

fn cosine_torque_matches_analytic_response() {
    // Torque evaluated continuously at the RK4 stages (not held), step
    // 0.01 s. About a principal axis from rest there is no gyroscopic
    // coupling, so theta = a / Omega^2 (1 - cos Omega t), a = tau0 / J_yy.
    let Some(body) = RigidBody::new(Matrix3::from_diagonal(&Vector3::new(
        1020.0, 1823.0, 1018.0,
    ))) else {
        panic!("inertia rejected")
    };
    let tau0 = 2e-4;
    let omega = 2.0 * std::f64::consts::PI / 16.0;
    let a = tau0 / 1823.0;
    let q0 = UnitQuaternion::identity();
    let mut st = AttitudeState {
        q_bn: q0,
        omega_rad_s: Vector3::zeros(),
    };
    let dt = 0.01;
    let amp = 2.0 * a / (omega * omega);
    let mut worst = 0.0_f64;
    for k in 0..16_000 {
        let t = k as f64 * dt;
        st = attitude::rk4_step(&body, &st, t, dt, |ts, _, _| {
            Vector3::new(0.0, tau0 * (omega * ts).cos(), 0.0)
        });
        let t1 = t + dt;
        let theta = a / (omega * omega) * (1.0 - (omega * t1).cos());
        // Signed angle about Y from the quaternion.
        let got = 2.0 * st.q_bn.j.atan2(st.q_bn.w);
        worst = worst.max((got - theta).abs() / amp);
        assert!(st.q_bn.i.abs() < 1e-18 && st.q_bn.k.abs() < 1e-18);
    }
    assert!(worst < 1e-6, "relative error {worst:e}");
}

#[test]
fn relative_attitude_is_the_body_to_body_rotation() {
    let qi = UnitQuaternion::from_euler_angles(0.1, 0.7, -0.4);
    let qj = UnitQuaternion::from_euler_angles(-1.2, 0.3, 2.0);
    let qij = attitude::relative_attitude(&qi, &qj);
    // C_ji = C_bn_i^T C_bn_j (rotation matrices built independently).
    let cji = qi.to_rotation_matrix().matrix().transpose() * qj.to_rotation_matrix().matrix();
    assert!((qij.to_rotation_matrix().matrix() - cji).norm() < 1e-14);
    // eq. 19: a common inertial rate gives zero relative rate.
    let w_inertial = Vector3::new(1e-3, -2e-3, 5e-4);
    let wi = qi.inverse_transform_vector(&w_inertial);
    let wj = qj.inverse_transform_vector(&w_inertial);
    assert!(
        attitude::relative_angular_velocity(&qi, &qj, &wi, &wj).norm() < 1e-15 * w_inertial.norm()
    );
}

#[test]
fn relative_attitude_rate_matches_eq_12() {
    // Finite-difference the relative attitude of two spinning bodies and
    // compare with q_ij_dot = 1/2 q_ij (x) omega_ij as the paper's eq. 12
    // reads in the body-to-inertial convention.
    let qi = UnitQuaternion::from_euler_angles(0.1, 0.7, -0.4);
    let qj = UnitQuaternion::from_euler_angles(-1.2, 0.3, 2.0);
    let wi = Vector3::new(1e-2, -2e-2, 3e-2);
    let wj = Vector3::new(-2e-2, 1e-2, 2e-2);
    let h = 1e-4;
    let adv = |q: &UnitQuaternion<f64>, w: &Vector3<f64>, t: f64| {
        q * UnitQuaternion::from_scaled_axis(w * t)
    };
    let qp = attitude::relative_attitude(&adv(&qi, &wi, h), &adv(&qj, &wj, h));
    let qm = attitude::relative_attitude(&adv(&qi, &wi, -h), &adv(&qj, &wj, -h));
    let fd = (qp.into_inner() - qm.into_inner()) / (2.0 * h);
    let q = attitude::relative_attitude(&qi, &qj);
    // conj(q_i) (x) q_j: its rate is 1/2 (q_ij (x) w_j - w_i (x) q_ij), i.e.
    // -1/2 [w_ij] (x) q_ij with w_ij = w_i - C_ji w_j.
    let wij = attitude::relative_angular_velocity(&qi, &qj, &wi, &wj);
    let model = nalgebra::Quaternion::from_parts(0.0, -wij) * q.into_inner() * 0.5;
    assert!((fd - model).norm() < 1e-9, "{:e}", (fd - model).norm());
}
