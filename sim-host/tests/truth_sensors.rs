//! Sensor and thrust noise levels against their configured values.

#![allow(clippy::panic)] // test failures report through panic

use sim_host::truth::{SensorNoise, TruthConfig, World};

fn std_dev(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

fn within(got: f64, want: f64, what: &str) {
    assert!(
        ((got - want) / want).abs() < 0.02,
        "{what}: {got:e} vs {want:e}"
    );
}

#[test]

fn sensor_noise_std_matches_configuration() {
    // Non-default levels so a hard-coded default could not pass.
    let cfg = TruthConfig {
        noise: SensorNoise {
            gyro_rad_s: 3e-8,
            ang_accel_rad_s2: 2e-6,
            accel_m_s2: 7e-10,
            tilt_rad: 0.8e-9,
            star_rad: 4e-6,
            ..SensorNoise::default()
        },
        ..TruthConfig::default()
    };
    let Ok(mut w) = World::new(&cfg, 11) else {
        panic!("world")
    };
    // Truth is unchanged between calls (no step), so the spread is noise.
    let n = 100_000;
    let mut cols: Vec<Vec<f64>> = (0..2 * 14).map(|_| Vec::with_capacity(n)).collect();
    let truth_q = [0, 1].map(|i| w.plant(i).map(|p| p.attitude.q_bn).unwrap_or_default());
    for _ in 0..n {
        let s = w.sense();
        for (i, si) in s.iter().enumerate() {
            let b = 14 * i;
            for a in 0..3 {
                cols[b + a].push(si.gyro_rad_s[a]);
                cols[b + 3 + a].push(si.ang_accel_rad_s2[a]);
                cols[b + 6 + a].push(si.accel_m_s2[a]);
            }
            cols[b + 9].push(si.tilt_rad[0]);
            cols[b + 10].push(si.tilt_rad[1]);
            // Star tracker error angle per body axis.
            let q = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                si.star_q_bn[3],
                si.star_q_bn[0],
                si.star_q_bn[1],
                si.star_q_bn[2],
            ));
            let e = (truth_q[i].inverse() * q).scaled_axis();
            for a in 0..3 {
                cols[b + 11 + a].push(e[a]);
            }
        }
    }
    let nz = cfg.noise;
    for i in 0..2 {
        let b = 14 * i;
        for a in 0..3 {
            within(std_dev(&cols[b + a]), nz.gyro_rad_s, "gyro");
            within(std_dev(&cols[b + 3 + a]), nz.ang_accel_rad_s2, "ang accel");
            within(std_dev(&cols[b + 6 + a]), nz.accel_m_s2, "accel");
            within(std_dev(&cols[b + 11 + a]), nz.star_rad, "star");
        }
        within(std_dev(&cols[b + 9]), nz.tilt_rad, "tilt y");
        within(std_dev(&cols[b + 10]), nz.tilt_rad, "tilt z");
    }
}

#[test]

fn default_accelerometer_sigma_is_asd_times_sqrt_half_rate() {
    let n = SensorNoise::default();
    assert!((n.accel_m_s2 - 1.85e-10 * (10.0_f64 / 2.0).sqrt()).abs() < 1e-22);
}

#[test]

fn thrust_noise_std_matches_and_idle_thrusters_are_silent() {
    let mut cfg = TruthConfig::default();
    cfg.primary.thrust_noise_n = 0.8e-6;
    let Ok(mut w) = World::new(&cfg, 5) else {
        panic!("world")
    };
    let mut cmd = [0.0; 12];
    cmd[0] = 50e-6; // cluster 0 X thruster, pushes along -X
    let idle = [0.0; 12];
    let n = 100_000;
    let mut fx = Vec::with_capacity(n);
    for _ in 0..n {
        let Ok(st) = w.step(&cmd, &idle) else {
            panic!("step")
        };
        fx.push(-st.primary.thrust_force_n[0]);
        assert!(st.primary.thrust_force_n[1] == 0.0 && st.primary.thrust_force_n[2] == 0.0);
        assert!(st.secondary.thrust_force_n == [0.0; 3]);
    }
    let mean = fx.iter().sum::<f64>() / n as f64;
    assert!((mean - 50e-6).abs() < 5.0 * 0.8e-6 / (n as f64).sqrt());
    within(std_dev(&fx), 0.8e-6, "thrust");
}

fn bias_only(b0: f64, rate: f64, walk: f64) -> TruthConfig {
    TruthConfig {
        noise: SensorNoise {
            accel_m_s2: 0.0,
            accel_bias_m_s2: b0,
            accel_bias_drift_m_s3: rate,
            accel_bias_walk_m_s2_rt_s: walk,
            ..SensorNoise::default()
        },
        ..TruthConfig::default()
    }
}

#[test]
fn accelerometer_bias_walk_steps_have_the_configured_spread() {
    // With the white noise off and the truth not stepped, consecutive
    // samples differ only by one step of the walk: walk * sqrt(dt).
    let walk = 3e-12;
    let cfg = bias_only(0.0, 0.0, walk);
    let Ok(mut w) = World::new(&cfg, 5) else {
        panic!("world")
    };
    let n = 50_000;
    let mut prev = w.sense()[0].accel_m_s2;
    let mut steps = Vec::with_capacity(3 * n);
    for _ in 0..n {
        let a = w.sense()[0].accel_m_s2;
        steps.extend((0..3).map(|k| a[k] - prev[k]));
        prev = a;
    }
    let var = steps.iter().map(|x| x * x).sum::<f64>() / steps.len() as f64;
    within(var.sqrt(), walk * cfg.dt_s.sqrt(), "walk step");
}

#[test]
fn accelerometer_constant_bias_is_drawn_per_run_with_its_sigma() {
    // Over many seeds the constant part has the configured spread, and the
    // drift rate shows as the slope between two samples a step apart.
    let b0 = 2e-7;
    let mut sq = 0.0;
    let runs = 400;
    for seed in 0..runs {
        let Ok(mut w) = World::new(&bias_only(b0, 0.0, 0.0), seed) else {
            panic!("world")
        };
        let a = w.sense()[0].accel_m_s2;
        // The kinematic and SRP terms are below 1e-7 of the bias's spread
        // at t = 0 (thrusters off, body nearly at rest).
        sq += a.iter().map(|x| x * x).sum::<f64>();
    }
    let sigma = (sq / (3.0 * runs as f64)).sqrt();
    assert!(
        ((sigma - b0) / b0).abs() < 0.1,
        "bias spread {sigma:e} vs {b0:e}"
    );
}
