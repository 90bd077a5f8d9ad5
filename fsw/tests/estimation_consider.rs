//! The thruster-knowledge consider covariance: on synthetic data whose
//! thrusters carry errors drawn at the configured 1-sigma, the reported
//! sigma covers the error it leaves (and without it, it does not).
#![allow(clippy::unwrap_used)]

use fsw::{Estimator, EstimatorConfig, EstimatorInput};
use nalgebra::Vector3;
use protocol::MAX_THRUSTERS;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

const MASS_KG: f64 = 600.0;
const J_YY: f64 = 1823.0;
const THRUST_N: f64 = 1e-4;
const SIGMA_ACC: f64 = 4e-10;
const DT_S: f64 = 0.1;
const STEPS: usize = 2000;
const SIGMA_DIR_RAD: f64 = 1e-4;
const SIGMA_SCALE: f64 = 1e-4;

/// Two pitch couples of Z thrusters on a 1 m arm along X: 0 and 1 give
/// -tau_y, 2 and 3 give +tau_y, no net force.
const R_M: [[f64; 3]; 4] = [
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
];
const DIRS: [[f64; 3]; 4] = [
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
    [0.0, 0.0, -1.0],
    [0.0, 0.0, 1.0],
];

fn config(knowledge: bool) -> EstimatorConfig {
    let mut dirs = [[0.0; 3]; MAX_THRUSTERS];
    dirs[..4].copy_from_slice(&DIRS);
    let (sd, ss) = if knowledge {
        (SIGMA_DIR_RAD, SIGMA_SCALE)
    } else {
        (0.0, 0.0)
    };
    EstimatorConfig {
        inertia_kg_m2: [[1020.0, 0.0, 0.0], [0.0, J_YY, 0.0], [0.0, 0.0, 1018.0]],
        mass_kg: MASS_KG,
        sigma_accel_m_s2: SIGMA_ACC,
        thrust_noise_n: 0.0,
        gate_significance: None,
        process_noise_bias_m2_s5: 0.0,
        thruster_dirs: dirs,
        n_thrusters: 4,
        thruster_misalignment_known_rad: sd,
        thruster_scale_known: ss,
        ..EstimatorConfig::default()
    }
}

/// One thruster's error: two perpendicular direction components and a
/// scale along the direction, as the consider model assumes.
fn draw_error(rng: &mut Pcg64, dir: [f64; 3]) -> Vector3<f64> {
    let d = Vector3::from(dir);
    let e1 = Vector3::x();
    let e2 = d.cross(&e1);
    let g = |rng: &mut Pcg64| -> f64 { rng.sample(StandardNormal) };
    e1 * (SIGMA_DIR_RAD * g(rng)) + e2 * (SIGMA_DIR_RAD * g(rng)) + d * (SIGMA_SCALE * g(rng))
}

/// One synthetic run: a 2 s square pitch couple, the accelerometer reading
/// `omega_dot x l + omega x (omega x l) + sum_j f_j eps_j / m + bias +
/// noise`; both estimators see the same data. Returns the x and z errors
/// over the reported sigmas (with, without the consider covariance).
fn trial(seed: u64) -> ([f64; 2], [f64; 2]) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let eps: Vec<Vector3<f64>> = DIRS.iter().map(|d| draw_error(&mut rng, *d)).collect();
    let l = Vector3::new(-2e-4, -2e-4, -2e-4);
    let bias = Vector3::new(1e-7, -5e-8, 2e-8);
    let mut with = Estimator::<f64>::new(&config(true)).unwrap();
    let mut without = Estimator::<f64>::new(&config(false)).unwrap();
    let mut omega = Vector3::<f64>::zeros();
    for k in 1..=STEPS {
        let t = k as f64 * DT_S;
        // The square starts a quarter period in, so the rate has no mean.
        let phase = ((t - DT_S) / 2.0 + 0.25).rem_euclid(1.0);
        let plus = phase < 0.5;
        let mut thrust = [0.0; MAX_THRUSTERS];
        let pair = if plus { [2, 3] } else { [0, 1] };
        for j in pair {
            thrust[j] = THRUST_N;
        }
        let mut torque = Vector3::zeros();
        let mut err_force = Vector3::zeros();
        for j in 0..4 {
            let f = Vector3::from(DIRS[j]) * thrust[j];
            torque += Vector3::from(R_M[j]).cross(&f);
            err_force += eps[j] * thrust[j];
        }
        let omega_dot = Vector3::new(0.0, torque.y / J_YY, 0.0);
        let omega_start = omega;
        omega += omega_dot * DT_S;
        let w_mid = (omega_start + omega) * 0.5;
        let noise = Vector3::from_fn(|_, _| SIGMA_ACC * rng.sample::<f64, _>(StandardNormal));
        let a = omega_dot.cross(&l)
            + w_mid.cross(&w_mid.cross(&l))
            + err_force / MASS_KG
            + bias
            + noise;
        let input = EstimatorInput {
            t_s: t,
            gyro_rad_s: omega.into(),
            ang_accel_rad_s2: omega_dot.into(),
            accel_m_s2: a.into(),
            torque_cmd_nm: torque.into(),
            force_cmd_n: [0.0; 3],
            n_firing: 2,
            firing_axes: [0.0, 0.0, 2.0],
            thrust_n: thrust,
            tilt_rad: [0.0; 2],
            tilt_valid: false,
            roll_rad: None,
            valid: true,
        };
        with.step(&input).unwrap();
        without.step(&input).unwrap();
    }
    let ratio = |e: &Estimator<f64>| {
        let s = e.estimate().accel;
        let d_true = -l;
        [0, 2].map(|i| (s.d_m[i] - d_true[i]) / s.sigma_m[i])
    };
    let (a, b) = (ratio(&with), ratio(&without));
    ([a[0], a[1]], [b[0], b[1]])
}

#[test]
fn the_consider_sigma_covers_the_thrusters_errors_and_the_filters_alone_does_not() {
    let n = 200;
    let mut ms_with = [0.0; 2];
    let mut ms_without = [0.0; 2];
    for seed in 0..n {
        let (w, wo) = trial(seed);
        for i in 0..2 {
            ms_with[i] += w[i] * w[i] / n as f64;
            ms_without[i] += wo[i] * wo[i] / n as f64;
        }
    }
    let rms_with = ms_with.map(f64::sqrt);
    let rms_without = ms_without.map(f64::sqrt);
    eprintln!("error/sigma RMS (x, z): with {rms_with:?}, without {rms_without:?}");
    // 200 trials: the RMS of a unit normal is within about 10% (2 sigma).
    for i in 0..2 {
        assert!(
            (0.85..1.15).contains(&rms_with[i]),
            "axis {i}: error/sigma RMS {} with the consider covariance",
            rms_with[i]
        );
        assert!(
            rms_without[i] > 1.5,
            "axis {i}: error/sigma RMS {} without it: the thruster errors should show",
            rms_without[i]
        );
    }
}

#[test]
fn an_exact_catalogue_computes_nothing_and_a_bad_knowledge_is_refused() {
    let e = Estimator::<f64>::new(&config(false)).unwrap();
    assert!(e.estimate().accel.sigma_m.iter().all(|s| s.is_finite()));
    for bad in [-1e-3, f64::NAN, f64::INFINITY] {
        let cfg = EstimatorConfig {
            thruster_misalignment_known_rad: bad,
            ..config(true)
        };
        assert!(Estimator::<f64>::new(&cfg).is_err(), "{bad}");
    }
    let cfg = EstimatorConfig {
        n_thrusters: MAX_THRUSTERS + 1,
        ..config(true)
    };
    assert!(Estimator::<f64>::new(&cfg).is_err());
}
