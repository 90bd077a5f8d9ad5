//! The attitude-response model against a rigid body integrated here, with
//! the torque about the true COM and the thrust noise drawn thruster by
//! thruster: its estimate of `d` must be consistent with its sigma over
//! seeds, and its sigma must sit just above the information a perfect
//! torque measurement would give (the thrust noise is the only limit the
//! model may not beat, and the tilt noise must cost little on top).
#![allow(clippy::unwrap_used)]

use fsw::{AttitudeResponse, AttitudeResponseConfig};
use nalgebra::{Matrix3, RealField, SMatrix, Vector3};
use protocol::MAX_THRUSTERS;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

const DT_S: f64 = 0.1;
const STEPS: usize = 6000;
const THRUST_NOISE_N: f64 = 3e-7;
const SIGMA_TILT_RAD: f64 = 5e-10;
const FORCE_N: f64 = 2e-4;

/// Six thrusters at the corners of a 2 m x 2 m x 1 m box, all firing.
fn layout() -> ([[f64; 3]; MAX_THRUSTERS], [[f64; 3]; MAX_THRUSTERS], usize) {
    let mut pos = [[0.0; 3]; MAX_THRUSTERS];
    let mut dir = [[0.0; 3]; MAX_THRUSTERS];
    let list = [
        ([1.0, 1.0, 0.5], [-1.0, 0.0, 0.0]),
        ([1.0, -1.0, -0.5], [0.0, 1.0, 0.0]),
        ([-1.0, 1.0, -0.5], [0.0, 0.0, 1.0]),
        ([-1.0, -1.0, 0.5], [1.0, 0.0, 0.0]),
        ([1.0, 1.0, -0.5], [0.0, -1.0, 0.0]),
        ([-1.0, -1.0, -0.5], [0.0, 0.0, -1.0]),
    ];
    for (k, (r, u)) in list.iter().enumerate() {
        pos[k] = *r;
        dir[k] = *u;
    }
    (pos, dir, list.len())
}

fn config() -> AttitudeResponseConfig {
    let (pos, dir, n) = layout();
    let j = Matrix3::from_diagonal(&Vector3::new(1020.0, 1823.0, 1018.0));
    let j_inv = j.try_inverse().unwrap();
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for c in 0..3 {
            inv[i][c] = j_inv[(i, c)];
        }
    }
    AttitudeResponseConfig {
        inertia_inv: inv,
        n_thrusters: n,
        thrust_noise_n: THRUST_NOISE_N,
        sigma_tilt_rad: SIGMA_TILT_RAD,
        disturbance_walk_rad_s3_rt_s: 1e-17,
        prior_sigma_d_m: 1e-2,
        thruster_dir: dir,
        thruster_pos_m: pos,
        misalignment_known_rad: 0.0,
        scale_known: 0.0,
        beam2_azimuth_rad: None,
    }
}

/// Each thruster's torque arm `r x u`, the truth's own.
fn torque_arms() -> Vec<Vector3<f64>> {
    let (pos, dir, n) = layout();
    (0..n)
        .map(|k| Vector3::from(pos[k]).cross(&Vector3::from(dir[k])))
        .collect()
}

/// Net force: a 60 s square wave along X for the first half, along Y for
/// the second.
fn force(k: usize) -> Vector3<f64> {
    let t = k as f64 * DT_S;
    let s = if ((t / 30.0) as u64).is_multiple_of(2) {
        FORCE_N
    } else {
        -FORCE_N
    };
    if k < STEPS / 2 {
        Vector3::new(s, 0.0, 0.0)
    } else {
        Vector3::new(0.0, s, 0.0)
    }
}

/// A commanded torque the model is told (as the attitude loop's would be).
fn torque_cmd(k: usize) -> Vector3<f64> {
    let t = k as f64 * DT_S;
    Vector3::new(
        1e-5 * (0.3 * t).sin(),
        2e-7 * (0.7 * t).cos(),
        -3e-7 * (0.5 * t).sin(),
    )
}

struct Run {
    err_um: Vector3<f64>,
    sigma_um: Vector3<f64>,
    cov_um2: Matrix3<f64>,
}

/// Fly one seed: pitch and yaw of a body whose angular acceleration is
/// `J^-1 (tau_cmd + F x d + tau_noise) + b` (held over each step, so the
/// integration below is exact), measured by the tilt sensors.
fn fly<T: RealField + Copy>(seed: u64, d_m: Vector3<f64>) -> Run {
    let cfg = config();
    let (_, _, n) = layout();
    let arms = torque_arms();
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
    let j_inv = Matrix3::from_fn(|i, c| cfg.inertia_inv[i][c]);
    let b_rad_s2 = Vector3::new(0.0, 2.2e-10, -1.5e-10);
    let mut theta = Vector3::new(0.0, 3e-9, -2e-9);
    let mut omega = Vector3::zeros();
    let mut thrust = [0.0; MAX_THRUSTERS];
    for f in thrust.iter_mut().take(n) {
        *f = 5e-5;
    }
    let mut m = AttitudeResponse::<T>::new(&cfg).unwrap();
    let tilt = |th: &Vector3<f64>, g: &mut dyn FnMut() -> f64| {
        [th.y + SIGMA_TILT_RAD * g(), th.z + SIGMA_TILT_RAD * g()]
    };
    m.update(&tilt(&theta, &mut g), None).unwrap();
    for k in 0..STEPS {
        let f = force(k);
        let tau = torque_cmd(k);
        let mut tau_noise = Vector3::zeros();
        for a in &arms {
            tau_noise += a * (THRUST_NOISE_N * g());
        }
        let alpha = j_inv * (tau + f.cross(&d_m) + tau_noise) + b_rad_s2;
        theta += omega * DT_S + alpha * (0.5 * DT_S * DT_S);
        omega += alpha * DT_S;
        let tau_t = Vector3::new(
            nalgebra::convert(tau.x),
            nalgebra::convert(tau.y),
            nalgebra::convert(tau.z),
        );
        let f_t = Vector3::new(
            nalgebra::convert(f.x),
            nalgebra::convert(f.y),
            nalgebra::convert(f.z),
        );
        m.propagate(DT_S, &tau_t, &f_t, &thrust).unwrap();
        m.update(&tilt(&theta, &mut g), None).unwrap();
    }
    let (d, p) = m.d_m();
    let d = Vector3::from_fn(|i, _| nalgebra::try_convert::<T, f64>(d[i]).unwrap());
    let p = Matrix3::from_fn(|i, c| nalgebra::try_convert::<T, f64>(p[(i, c)]).unwrap());
    Run {
        err_um: (d - d_m) * 1e6,
        sigma_um: Vector3::from_fn(|i, _| p[(i, i)].sqrt() * 1e6),
        cov_um2: p * 1e12,
    }
}

/// The Cramer-Rao bound of `d` if every step's angular acceleration were
/// measured exactly up to the thrust noise (plus an unknown constant
/// disturbance per axis): a linear regression on pitch and yaw.
fn torque_information_bound_um() -> Vector3<f64> {
    let cfg = config();
    let j_inv = Matrix3::from_fn(|i, c| cfg.inertia_inv[i][c]);
    let mut sig_tau = Matrix3::zeros();
    for v in torque_arms() {
        sig_tau += v * v.transpose() * (THRUST_NOISE_N * THRUST_NOISE_N);
    }
    let sig_alpha = j_inv * sig_tau * j_inv.transpose();
    let r = SMatrix::<f64, 2, 2>::from_fn(|i, c| sig_alpha[(i + 1, c + 1)]);
    let r_inv = r.try_inverse().unwrap();
    // Parameters: d (um), b_y, b_z (rad/s^2).
    let mut info = SMatrix::<f64, 5, 5>::zeros();
    for k in 0..STEPS {
        let c = j_inv * fsw::skew(&force(k)) * 1e-6;
        let mut h = SMatrix::<f64, 2, 5>::zeros();
        for a in 0..2 {
            for i in 0..3 {
                h[(a, i)] = c[(a + 1, i)];
            }
            h[(a, 3 + a)] = 1.0;
        }
        info += h.transpose() * r_inv * h;
    }
    let cov = info.try_inverse().unwrap();
    Vector3::from_fn(|i, _| cov[(i, i)].sqrt())
}

#[test]
fn estimate_is_consistent_and_near_the_thrust_noise_bound() {
    let d = Vector3::new(2e-4, -1.5e-4, 1e-4);
    let bound = torque_information_bound_um();
    let runs = 24;
    let mut nees = 0.0;
    let mut within = 0;
    let mut sigma = Vector3::zeros();
    for seed in 0..runs {
        let r = fly::<f64>(seed, d);
        let e = r.err_um;
        nees += (e.transpose() * r.cov_um2.try_inverse().unwrap() * e)[(0, 0)];
        if (0..3).all(|i| e[i].abs() <= 3.0 * r.sigma_um[i]) {
            within += 1;
        }
        sigma = r.sigma_um;
    }
    let nees = nees / runs as f64;
    println!("bound {bound:?} um, sigma {sigma:?} um, mean NEES {nees:.2}, within 3 sigma {within}/{runs}");
    for i in 0..3 {
        // Sigma is a covariance the filter computes from the same
        // information, so it may not beat the bound; the tilt's own noise
        // and the disturbance states should cost it little.
        assert!(
            sigma[i] >= 0.99 * bound[i],
            "axis {i}: sigma {} below the bound {}",
            sigma[i],
            bound[i]
        );
        assert!(
            sigma[i] <= 1.3 * bound[i],
            "axis {i}: sigma {} far above the bound {}",
            sigma[i],
            bound[i]
        );
    }
    // Mean NEES of 24 runs of a 3-dof chi-square: 3 +- 0.5 (1-sigma).
    assert!((1.5..=4.5).contains(&nees), "mean NEES {nees}");
    assert!(within >= 21, "{within} of {runs} within 3 sigma");
}

#[test]
fn f32_follows_f64() {
    let d = Vector3::new(2e-4, -1.5e-4, 1e-4);
    let a = fly::<f64>(7, d);
    let b = fly::<f32>(7, d);
    println!(
        "f64 err {:?} sigma {:?}; f32 err {:?} sigma {:?}",
        a.err_um, a.sigma_um, b.err_um, b.sigma_um
    );
    for i in 0..3 {
        assert!((a.sigma_um[i] - b.sigma_um[i]).abs() <= 0.05 * a.sigma_um[i]);
        assert!((a.err_um[i] - b.err_um[i]).abs() <= 0.2 * a.sigma_um[i]);
    }
}

#[test]
fn a_force_free_run_learns_nothing_of_d() {
    let cfg = config();
    let mut m = AttitudeResponse::<f64>::new(&cfg).unwrap();
    let thrust = [5e-5; MAX_THRUSTERS];
    for k in 0..600 {
        let tau = torque_cmd(k);
        m.propagate(DT_S, &tau, &Vector3::zeros(), &thrust).unwrap();
        m.update(&[0.0, 0.0], None).unwrap();
    }
    let (_, p) = m.d_m();
    for i in 0..3 {
        assert!(
            (p[(i, i)].sqrt() - 1e-2).abs() < 1e-6,
            "axis {i}: {}",
            p[(i, i)].sqrt()
        );
    }
}

/// The fusion leaves out a model whose innovations do not fit its own
/// covariance: here tilt samples five times noisier than configured.
#[test]
fn fusion_leaves_out_an_inconsistent_dynamics_model() {
    use fsw::{
        estimator_health as health, DynOmegaDotSource, Estimator, EstimatorConfig, EstimatorInput,
    };
    for (tilt_scale, excluded) in [(1.0, false), (5.0, true)] {
        let cfg = EstimatorConfig {
            dyn_omega_dot_source: DynOmegaDotSource::AttitudeResponse,
            ..EstimatorConfig::default()
        };
        let mut e = Estimator::<f64>::new(&cfg).unwrap();
        let mut rng = Pcg64::seed_from_u64(11);
        let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
        for k in 1..=2000 {
            let sa = cfg.sigma_accel_m_s2;
            let st = cfg.sigma_tilt_rad * tilt_scale;
            let input = EstimatorInput {
                t_s: k as f64 * DT_S,
                gyro_rad_s: [0.0; 3],
                ang_accel_rad_s2: [0.0; 3],
                accel_m_s2: [sa * g(), sa * g(), sa * g()],
                torque_cmd_nm: [0.0; 3],
                force_cmd_n: [0.0; 3],
                n_firing: 0,
                firing_axes: [0.0; 3],
                thrust_n: [0.0; MAX_THRUSTERS],
                tilt_rad: [st * g(), st * g()],
                tilt_valid: true,
                roll_rad: None,
                valid: true,
            };
            e.step(&input).unwrap();
        }
        let s = e.estimate();
        assert_eq!(
            s.health & health::FUSION_EXCLUDED != 0,
            excluded,
            "tilt x{tilt_scale}"
        );
        if excluded {
            assert_eq!(s.fused.d_m, s.accel.d_m);
            assert_eq!(s.fused.sigma_m, s.accel.sigma_m);
        }
    }
}
