//! World API: validation, determinism, CSV, the accelerometer model.

#![allow(clippy::panic)] // test failures report through panic

use nalgebra::Vector3;
use sim_host::truth::{write_truth_csv_header, TruthConfig, TruthError, World};

#[test]
fn bad_configurations_are_typed_errors() {
    let c = TruthConfig {
        dt_s: 0.0,
        ..TruthConfig::default()
    };
    assert_eq!(World::new(&c, 0).err(), Some(TruthError::BadStep));
    let mut c = TruthConfig::default();
    c.primary.inertia_kg_m2[0][0] = -1.0;
    assert_eq!(
        World::new(&c, 0).err(),
        Some(TruthError::BadInertia("primary"))
    );
    let mut c = TruthConfig::default();
    c.secondary.mass_kg = f64::NAN;
    assert_eq!(
        World::new(&c, 0).err(),
        Some(TruthError::BadMass("secondary"))
    );
    let mut c = TruthConfig::default();
    c.primary.thrusters[3].dir = [1.0, 1.0, 0.0];
    assert_eq!(
        World::new(&c, 0).err(),
        Some(TruthError::BadThruster("primary"))
    );
    let mut c = TruthConfig::default();
    c.orbit.sh_degree = 9;
    assert_eq!(World::new(&c, 0).err(), Some(TruthError::BadOrbit));
    let mut c = TruthConfig::default();
    c.srp.optics.ca = 0.9;
    assert_eq!(World::new(&c, 0).err(), Some(TruthError::BadSrp));
    let mut c = TruthConfig::default();
    c.noise.gyro_rad_s = -1.0;
    assert_eq!(World::new(&c, 0).err(), Some(TruthError::BadNoise));
}

#[test]

fn bad_commands_are_typed_errors() {
    let Ok(mut w) = World::new(&TruthConfig::default(), 0) else {
        panic!()
    };
    let z = [0.0; 12];
    assert_eq!(
        w.step(&z[..11], &z).err(),
        Some(TruthError::ThrustLength {
            expected: 12,
            got: 11
        })
    );
    let mut bad = z;
    bad[2] = f64::NAN;
    assert_eq!(w.step(&z, &bad).err(), Some(TruthError::NonFiniteCommand));
    assert!(w.t_s() == 0.0);
}

#[test]

fn same_seed_same_run_different_seed_different_noise() {
    let run = |seed| {
        let Ok(mut w) = World::new(&TruthConfig::default(), seed) else {
            panic!()
        };
        let mut cmd = [0.0; 12];
        cmd[2] = 30e-6;
        cmd[8] = 30e-6;
        let mut out = Vec::new();
        for _ in 0..50 {
            let s = w.sense();
            out.push(s[0].gyro_rad_s[1]);
            let Ok(_) = w.step(&cmd, &[0.0; 12]) else {
                panic!()
            };
        }
        out.push(w.plant(0).map(|p| p.attitude.omega_rad_s.y).unwrap_or(0.0));
        out
    };
    assert_eq!(run(42), run(42));
    assert_ne!(run(42), run(43));
}

#[test]

fn csv_has_the_issue_columns_and_one_value_per_column() {
    let mut h = Vec::new();
    let Ok(()) = write_truth_csv_header(&mut h) else {
        panic!()
    };
    let header = String::from_utf8(h).unwrap_or_default();
    let cols: Vec<&str> = header.trim().split(',').collect();
    let want = "t_s,q1,q2,q3,q4,wx,wy,wz,tau_x,tau_y,tau_z,f_x,f_y,f_z,tilt_nrad,\
s_q1,s_q2,s_q3,s_q4,s_wx,s_wy,s_wz,s_tau_x,s_tau_y,s_tau_z,s_f_x,s_f_y,s_f_z,s_tilt_nrad,\
x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,s_x_m,s_y_m,s_z_m,s_vx_m_s,s_vy_m_s,s_vz_m_s";
    assert_eq!(header.trim(), want);
    let Ok(mut w) = World::new(&TruthConfig::default(), 1) else {
        panic!()
    };
    let Ok(_) = w.step(&[0.0; 12], &[0.0; 12]) else {
        panic!()
    };
    let mut r = Vec::new();
    let Ok(()) = w.truth_row().write_csv(&mut r) else {
        panic!()
    };
    let row = String::from_utf8(r).unwrap_or_default();
    let vals: Vec<f64> = row
        .trim()
        .split(',')
        .filter_map(|v| v.parse().ok())
        .collect();
    assert_eq!(vals.len(), cols.len());
    assert!((vals[0] - 0.1).abs() < 1e-15);
}

#[test]

fn accelerometer_sees_thrust_over_mass_and_the_com_lever_arm() {
    // Noise and disturbances off; a pure +tau_y couple then a pure -X force.
    let mut c = TruthConfig {
        noise: sim_host::truth::SensorNoise {
            gyro_rad_s: 0.0,
            ang_accel_rad_s2: 0.0,
            accel_m_s2: 0.0,
            tilt_rad: 0.0,
            star_rad: 0.0,
            accel_glitch_rate: 0.0,
            accel_glitch_m_s2: 0.0,
            accel_bias_m_s2: 0.0,
            accel_bias_drift_m_s3: 0.0,
            accel_bias_walk_m_s2_rt_s: 0.0,
        },
        gravity_gradient_torque: false,
        ..TruthConfig::default()
    };
    c.primary.thrust_noise_n = 0.0;
    c.srp.enabled = false;
    let Ok(mut w) = World::new(&c, 0) else {
        panic!()
    };
    let mut cmd = [0.0; 12];
    cmd[2] = 100e-6;
    cmd[8] = 100e-6; // +tau_y = 2e-4 N m
    let Ok(st) = w.step(&cmd, &[0.0; 12]) else {
        panic!()
    };
    let s = w.sense();
    let d = Vector3::from(c.primary.com_offset_m);
    let tau = Vector3::from(st.primary.thrust_torque_nm);
    // eq. 23 with zero net force: the couple is not changed by d.
    assert!(
        (tau - Vector3::new(0.0, 2e-4, 0.0)).norm() < 1e-18,
        "{tau:?}"
    );
    // The averaged angular acceleration is tau / J_yy up to the gyroscopic
    // coupling with the LOS rate (omega_z = 2e-5 rad/s): (J_yy - J_zz)
    // omega_y omega_z / J_xx is about 2e-6 of it after one step.
    let wd = Vector3::from(s[0].ang_accel_rad_s2);
    let want = Vector3::new(0.0, 2e-4 / 1823.0, 0.0);
    assert!((wd - want).norm() < 1e-5 * want.norm());
    // Accelerometer: omega_dot x l with l = -d, plus tiny centripetal and
    // gravity-gradient terms (< 1e-12 m/s^2).
    let a = Vector3::from(s[0].accel_m_s2);
    let l = -d;
    assert!(
        (a - want.cross(&l)).norm() < 1e-12,
        "{:e}",
        (a - want.cross(&l)).norm()
    );
    // A pure force: X thrusters of clusters 2 and 3 push +X with 2 x 50 uN.
    let mut cmd = [0.0; 12];
    cmd[6] = 50e-6;
    cmd[9] = 50e-6;
    let Ok(st) = w.step(&cmd, &[0.0; 12]) else {
        panic!()
    };
    let f = Vector3::from(st.primary.thrust_force_n);
    assert!((f - Vector3::new(100e-6, 0.0, 0.0)).norm() < 1e-18);
    // Torque about the true COM is the moment of F about it, (0 - d) x F,
    // for a nominally pure force (eq. 23).
    let tau = Vector3::from(st.primary.thrust_torque_nm);
    assert!((tau + d.cross(&f)).norm() < 1e-19, "{tau:?}");
    let s = w.sense();
    let a = Vector3::from(s[0].accel_m_s2);
    assert!((a.x - 100e-6 / 600.0).abs() < 1e-12);
}

#[test]
// TOML (the scenario format); serde_json without its float_roundtrip
// feature loses the last bit of some floats.
fn config_round_trips_through_serde_and_default_is_the_paper_scenario() {
    let c = TruthConfig::default();
    let Ok(text) = toml::to_string(&c) else {
        panic!("serialise")
    };
    let Ok(back) = toml::from_str::<TruthConfig>(&text) else {
        panic!("deserialise")
    };
    assert_eq!(back, c);
    assert_eq!(c.primary.inertia_kg_m2[1][1], 1823.0);
    assert_eq!(c.primary.mass_kg, 600.0);
    assert_eq!(c.primary.com_offset_m, [200e-6; 3]);
    assert_eq!(c.primary.thrust_noise_n, 0.3e-6);
    assert_eq!(c.orbit.radius_m, 1.0e8);
    assert_eq!(c.orbit.sh_degree, 8);
    assert!((c.orbit.separation_rad - 120f64.to_radians()).abs() < 1e-15);
    assert_eq!(c.dt_s, 0.1);
}

#[test]
fn initial_rate_is_the_line_of_sight_rate() {
    let Ok(w) = World::new(&TruthConfig::default(), 0) else {
        panic!()
    };
    let (Some(a), Some(b)) = (w.plant(0), w.plant(1)) else {
        panic!()
    };
    // LOS inertial rate from the two orbits: (los x los_dot) / |los|^2.
    let los = b.orbit.r_m - a.orbit.r_m;
    let los_dot = b.orbit.v_m_s - a.orbit.v_m_s;
    let rate_i = los.cross(&los_dot) / los.norm_squared();
    for p in [a, b] {
        let body_rate_i = p.attitude.q_bn * p.attitude.omega_rad_s;
        assert!((body_rate_i - rate_i).norm() < 1e-12 * rate_i.norm());
    }
}
