//! The estimator's entry point: input validation, the dynamics model under
//! a net force, the health flags, and the corrected eq. 34.
#![allow(clippy::unwrap_used)]

use fsw::min_norm_offset;
use fsw::rotation_regressor;
use fsw::{
    estimator_health as health, DynOmegaDotSource, Estimator, EstimatorConfig, EstimatorError,
    EstimatorInput, FusionWeights,
};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

fn quiet_input(t_s: f64) -> EstimatorInput {
    EstimatorInput {
        t_s,
        gyro_rad_s: [1e-7, -2e-8, 3e-8],
        ang_accel_rad_s2: [1e-7, 0.0, 0.0],
        accel_m_s2: [1e-9, -2e-9, 5e-10],
        torque_cmd_nm: [1e-4, 0.0, 0.0],
        force_cmd_n: [0.0; 3],
        n_firing: 6,
        firing_axes: [6.0; 3],
        thrust_n: [0.0; protocol::MAX_THRUSTERS],
        tilt_rad: [0.0; 2],
        tilt_valid: false,
        roll_rad: None,
        valid: true,
    }
}

#[test]
fn non_finite_input_is_an_error_and_changes_nothing() {
    for f32_path in [false, true] {
        let cfg = EstimatorConfig::default();
        let mut e64 = Estimator::<f64>::new(&cfg).unwrap();
        let mut e32 = Estimator::<f32>::new(&cfg).unwrap();
        for k in 1..=20 {
            assert!(e64.step(&quiet_input(k as f64 * 0.1)).is_ok());
            assert!(e32.step(&quiet_input(k as f64 * 0.1).in_float()).is_ok());
        }
        let before64 = e64.estimate();
        let before32 = e32.estimate();
        let t = 2.1;
        let bad_values = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        for bad in bad_values {
            let mut cases = Vec::new();
            for i in 0..3 {
                let mut a = quiet_input(t);
                a.gyro_rad_s[i] = bad;
                cases.push(a);
                let mut a = quiet_input(t);
                a.ang_accel_rad_s2[i] = bad;
                cases.push(a);
                let mut a = quiet_input(t);
                a.accel_m_s2[i] = bad;
                cases.push(a);
                let mut a = quiet_input(t);
                a.torque_cmd_nm[i] = bad;
                cases.push(a);
                let mut a = quiet_input(t);
                a.force_cmd_n[i] = bad;
                cases.push(a);
            }
            let mut a = quiet_input(t);
            a.t_s = bad;
            cases.push(a);
            for c in &cases {
                if f32_path {
                    assert_eq!(e32.step(&c.in_float()), Err(EstimatorError::NonFiniteInput));
                } else {
                    assert_eq!(e64.step(c), Err(EstimatorError::NonFiniteInput));
                }
            }
        }
        // A time that does not increase is refused too.
        assert_eq!(
            e64.step(&quiet_input(2.0)),
            Err(EstimatorError::NonIncreasingTime)
        );
        assert_eq!(e64.estimate(), before64);
        assert_eq!(e32.estimate(), before32);
        // And the estimator still works afterwards.
        assert!(e64.step(&quiet_input(t)).is_ok());
        assert_eq!(e64.estimate().frames, before64.frames + 1);
    }
}

#[test]
fn invalid_frame_is_skipped_and_counted() {
    let mut e = Estimator::<f64>::new(&EstimatorConfig::default()).unwrap();
    assert!(e.step(&quiet_input(0.1)).is_ok());
    let mut bad = quiet_input(0.2);
    bad.valid = false;
    assert!(e.step(&bad).is_ok());
    let s = e.estimate();
    assert_eq!((s.frames, s.invalid_frames), (1, 1));
    assert_ne!(s.health & health::INVALID_FRAME, 0);
    assert_eq!(s.accel.accepted, 1);
}

#[test]
fn bad_config_is_refused() {
    let mut cfg = EstimatorConfig {
        mass_kg: -1.0,
        ..EstimatorConfig::default()
    };
    assert!(matches!(
        Estimator::<f64>::new(&cfg),
        Err(EstimatorError::InvalidConfig(_))
    ));
    cfg.mass_kg = 600.0;
    cfg.inertia_kg_m2 = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
    assert_eq!(
        Estimator::<f64>::new(&cfg).err(),
        Some(EstimatorError::InvalidInertia)
    );
    cfg.inertia_kg_m2 = EstimatorConfig::default().inertia_kg_m2;
    cfg.gate_significance = Some(1.5);
    assert!(matches!(
        Estimator::<f64>::new(&cfg),
        Err(EstimatorError::Chi2(_))
    ));
    cfg.gate_significance = Some(0.01);
    cfg.fusion = FusionWeights::Fixed {
        s1_m: 0.0,
        s2_m: 1e-5,
    };
    assert!(matches!(
        Estimator::<f64>::new(&cfg),
        Err(EstimatorError::InvalidConfig(_))
    ));
}

/// eq. 34 as it should read: A l = omega_dot x l + omega x (omega x l), with
/// the diagonal -(w_y^2 + w_z^2), ... (the paper prints it without the sign).
#[test]
fn rotation_regressor_is_the_two_cross_products() {
    let w = Vector3::<f64>::new(0.3, -0.7, 1.1);
    let wd = Vector3::<f64>::new(-0.2, 0.5, 0.9);
    let l = Vector3::<f64>::new(1.5, -0.4, 2.0);
    let a = rotation_regressor(&w, &wd);
    let direct = wd.cross(&l) + w.cross(&w.cross(&l));
    assert!((a * l - direct).norm() < 1e-14);
    assert!((a[(0, 0)] + (w.y * w.y + w.z * w.z)).abs() < 1e-15);
    assert!((a[(0, 1)] - (w.x * w.y - wd.z)).abs() < 1e-15);
    assert!((a[(1, 0)] - (w.x * w.y + wd.z)).abs() < 1e-15);
}

/// eq. 52's per-sample reading: the minimum-norm d with F x d = y.
#[test]
fn min_norm_offset_solves_the_cross_product() {
    let d = Vector3::new(2e-4, -1e-4, 3e-4);
    let f = Vector3::new(1e-4, 5e-5, -2e-5);
    let y = f.cross(&d);
    let d_mn = min_norm_offset(&f, &y).unwrap();
    assert!((f.cross(&d_mn) - y).norm() < 1e-12 * y.norm());
    // It differs from d exactly by the unobservable component along F.
    let along = d - d_mn;
    assert!(along.cross(&f).norm() < 1e-12 * along.norm() * f.norm());
    assert!(min_norm_offset(&Vector3::zeros(), &y).is_none());
}

/// The dynamics model recovers d under a rotating net force when the
/// angular-acceleration noise is small enough to see F x d, and reports a
/// consistent 1-sigma; with pure couples it flags the lack of information.
#[test]
fn dynamics_model_needs_a_net_force() {
    for source in [
        DynOmegaDotSource::AngularAccelOutput,
        DynOmegaDotSource::GyroDifference,
    ] {
        dynamics_model_with_net_force(source);
    }
    // Pure couples: no net force, no information, flagged.
    let mut e = Estimator::<f64>::new(&EstimatorConfig::default()).unwrap();
    for k in 1..=100 {
        assert!(e.step(&quiet_input(k as f64 * 0.1)).is_ok());
    }
    let s = e.estimate();
    assert_ne!(s.health & health::DYN_NO_NET_FORCE, 0);
    assert_ne!(s.health & health::DYN_WEAK_INFORMATION, 0);
    assert_eq!(s.dynamics.accepted, 0);
    assert!((s.dynamics.sigma_m[0] - EstimatorConfig::default().initial_sigma_d_m).abs() < 1e-12);
}

/// Under a rotating net force, with sensor noise small enough to see
/// F x d, the dynamics model recovers d within its reported 1-sigma.
fn dynamics_model_with_net_force(source: DynOmegaDotSource) {
    let sigma_wd = 1e-13;
    let sigma_gyro = 1e-15;
    let cfg = EstimatorConfig {
        sigma_ang_accel_rad_s2: sigma_wd,
        sigma_gyro_rad_s: sigma_gyro,
        thrust_noise_n: 1e-12,
        dyn_omega_dot_source: source,
        ..EstimatorConfig::default()
    };
    let j = Matrix3::from_fn(|i, k| cfg.inertia_kg_m2[i][k]);
    let j_inv = j.try_inverse().unwrap();
    let d = Vector3::new(200e-6, -150e-6, 250e-6);
    let mut rng = Pcg64::seed_from_u64(5);
    let mut n = move || -> f64 { rng.sample(StandardNormal) };
    let mut e = Estimator::<f64>::new(&cfg).unwrap();
    let mut w = Vector3::zeros();
    for k in 1..=3000 {
        let t = k as f64 * 0.1;
        let f = Vector3::new((0.05 * t).cos(), (0.05 * t).sin(), (0.031 * t).cos()) * 1e-4;
        let tau_cmd = Vector3::new(1e-5 * (0.4 * t).cos(), 0.0, 0.0);
        // Torque about the true COM (eq. 23): tau_cmd - d x F. The rate is
        // tiny, so a first-order step of Euler's equation is the truth here.
        // Physical lever-arm order: tau = sum (r - d) x F = tau_nom - d x F.
        let tau = tau_cmd - d.cross(&f);
        let wd = j_inv * (tau - w.cross(&(j * w)));
        w += wd * 0.1;
        let inp = EstimatorInput {
            t_s: t,
            gyro_rad_s: (w + Vector3::new(n(), n(), n()) * sigma_gyro).into(),
            ang_accel_rad_s2: (wd + Vector3::new(n(), n(), n()) * sigma_wd).into(),
            accel_m_s2: (f / 600.0).into(),
            torque_cmd_nm: tau_cmd.into(),
            force_cmd_n: f.into(),
            n_firing: 3,
            firing_axes: [3.0; 3],
            thrust_n: [0.0; protocol::MAX_THRUSTERS],
            tilt_rad: [0.0; 2],
            tilt_valid: false,
            roll_rad: None,
            valid: true,
        };
        assert!(e.step(&inp).is_ok());
    }
    let s = e.estimate();
    assert_eq!(s.health & health::DYN_NO_NET_FORCE, 0);
    assert_eq!(s.health & health::DYN_WEAK_INFORMATION, 0);
    for i in 0..3 {
        let z = (s.dynamics.d_m[i] - d[i]) / s.dynamics.sigma_m[i];
        println!(
            "dyn {source:?} axis {i}: d_um {:.3} sigma_um {:.4} z {z:.2}",
            s.dynamics.d_m[i] * 1e6,
            s.dynamics.sigma_m[i] * 1e6
        );
        assert!(z.abs() < 4.0, "axis {i}: {z} sigma");
        assert!(s.dynamics.sigma_m[i] < 10e-6);
    }
}
