//! The attitude-response model with roll (two telescopes, the triangle's
//! primary) against a rigid body integrated here on all three axes, the
//! torque about the true COM and the thrust noise drawn thruster by
//! thruster, roll read from two tilt sensors 60 deg apart as the flight
//! software reads it. A net force along Y shows `d_z`, and along Z `d_y`,
//! only on roll (pitch and yaw see `d_x` alone), so with one telescope
//! those two stay at their prior and with two they must come down to the
//! information a perfect three-axis torque measurement gives, with an
//! estimate consistent with its sigma.
#![allow(clippy::unwrap_used)]

use fsw::{roll_from_tilts_rad, AttitudeResponseConfig, PairResponse, TriangleResponse};
use nalgebra::{Matrix3, SMatrix, Vector3};
use protocol::MAX_THRUSTERS;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

const DT_S: f64 = 0.1;
const STEPS: usize = 6000;
const THRUST_NOISE_N: f64 = 3e-7;
const SIGMA_TILT_RAD: f64 = 5e-10;
const FORCE_N: f64 = 2e-4;
const PRIOR_SIGMA_D_M: f64 = 1e-2;
const AZIMUTH_RAD: f64 = core::f64::consts::FRAC_PI_3;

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

fn config(beam2_azimuth_rad: Option<f64>) -> AttitudeResponseConfig {
    let (pos, dir, n) = layout();
    let j = Matrix3::new(1020.0, 0.0, 0.0, 0.0, 1823.0, 0.0, 0.0, 0.0, 1018.0);
    let ji = j.try_inverse().unwrap();
    AttitudeResponseConfig {
        inertia_inv: [
            [ji[(0, 0)], ji[(0, 1)], ji[(0, 2)]],
            [ji[(1, 0)], ji[(1, 1)], ji[(1, 2)]],
            [ji[(2, 0)], ji[(2, 1)], ji[(2, 2)]],
        ],
        n_thrusters: n,
        thrust_noise_n: THRUST_NOISE_N,
        sigma_tilt_rad: SIGMA_TILT_RAD,
        disturbance_walk_rad_s3_rt_s: 1e-17,
        prior_sigma_d_m: PRIOR_SIGMA_D_M,
        thruster_dir: dir,
        thruster_pos_m: pos,
        misalignment_known_rad: 0.0,
        scale_known: 0.0,
        beam2_azimuth_rad,
    }
}

/// Net force: a 60 s square wave along Y for the first half, along Z for
/// the second.
fn force(k: usize) -> Vector3<f64> {
    let t = k as f64 * DT_S;
    let s = if ((t / 30.0) as u64).is_multiple_of(2) {
        FORCE_N
    } else {
        -FORCE_N
    };
    if k < STEPS / 2 {
        Vector3::new(0.0, s, 0.0)
    } else {
        Vector3::new(0.0, 0.0, s)
    }
}

/// A commanded torque the model is told (as the attitude loop's would be).
fn torque_cmd(k: usize) -> Vector3<f64> {
    let t = k as f64 * DT_S;
    Vector3::new(
        4e-7 * (0.9 * t).cos(),
        2e-7 * (0.7 * t).cos(),
        -3e-7 * (0.5 * t).sin(),
    )
}

struct Run {
    err_um: Vector3<f64>,
    sigma_um: Vector3<f64>,
    cov_um2: Matrix3<f64>,
}

/// The model under test: one telescope or two.
enum Model {
    Pair(Box<PairResponse<f64>>),
    Triangle(Box<TriangleResponse<f64>>),
}

/// Fly one seed: a body whose angular acceleration is `J^-1 (tau_cmd + F x
/// d + tau_noise) + b` on all three axes (held over each step, so the
/// integration is exact), the first beam's tilt `(theta_y, theta_z)` and
/// the second's `-sin a theta_x + cos a theta_y`, each with its own noise.
fn fly(seed: u64, d_m: Vector3<f64>, two_beams: bool) -> Run {
    let (pos, dir, n) = layout();
    let arms: Vec<Vector3<f64>> = (0..n)
        .map(|k| Vector3::from(pos[k]).cross(&Vector3::from(dir[k])))
        .collect();
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut g = || -> f64 { StandardNormal.sample(&mut rng) };
    let cfg = config(two_beams.then_some(AZIMUTH_RAD));
    let j_inv = Matrix3::from_fn(|i, c| cfg.inertia_inv[i][c]);
    let b_rad_s2 = Vector3::new(1.1e-10, 2.2e-10, -1.5e-10);
    let mut theta = Vector3::new(-4e-9, 3e-9, -2e-9);
    let mut omega = Vector3::zeros();
    let mut thrust = [0.0; MAX_THRUSTERS];
    for f in thrust.iter_mut().take(n) {
        *f = 5e-5;
    }
    let mut m = if two_beams {
        Model::Triangle(Box::new(TriangleResponse::new(&cfg).unwrap()))
    } else {
        Model::Pair(Box::new(PairResponse::new(&cfg).unwrap()))
    };
    let (c, s) = (AZIMUTH_RAD.cos(), AZIMUTH_RAD.sin());
    let sense = |m: &mut Model, th: &Vector3<f64>, g: &mut dyn FnMut() -> f64| {
        let tilt = [th.y + SIGMA_TILT_RAD * g(), th.z + SIGMA_TILT_RAD * g()];
        let tilt2_y = -s * th.x + c * th.y + SIGMA_TILT_RAD * g();
        match m {
            Model::Pair(p) => p.update(&tilt, None).unwrap(),
            Model::Triangle(t) => t
                .update_with_roll(&tilt, roll_from_tilts_rad(tilt[0], tilt2_y, c, s), None)
                .unwrap(),
        };
    };
    sense(&mut m, &theta, &mut g);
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
        match &mut m {
            Model::Pair(p) => p.propagate(DT_S, &tau, &f, &thrust).unwrap(),
            Model::Triangle(t) => t.propagate(DT_S, &tau, &f, &thrust).unwrap(),
        }
        sense(&mut m, &theta, &mut g);
    }
    let (d, p) = match &m {
        Model::Pair(p) => p.d_m(),
        Model::Triangle(t) => t.d_m(),
    };
    Run {
        err_um: (d - d_m) * 1e6,
        sigma_um: Vector3::from_fn(|i, _| p[(i, i)].sqrt() * 1e6),
        cov_um2: p * 1e12,
    }
}

/// The Cramer-Rao bound of `d` (um) if every step's angular acceleration
/// were measured exactly on all three axes up to the thrust noise (plus an
/// unknown constant disturbance per axis).
fn torque_information_bound_um() -> Vector3<f64> {
    let cfg = config(Some(AZIMUTH_RAD));
    let (pos, dir, n) = layout();
    let j_inv = Matrix3::from_fn(|i, c| cfg.inertia_inv[i][c]);
    let mut sig_tau = Matrix3::zeros();
    for k in 0..n {
        let v = Vector3::from(pos[k]).cross(&Vector3::from(dir[k]));
        sig_tau += v * v.transpose() * (THRUST_NOISE_N * THRUST_NOISE_N);
    }
    let r_inv = (j_inv * sig_tau * j_inv.transpose()).try_inverse().unwrap();
    // Parameters: d (um), b (rad/s^2).
    let mut info = SMatrix::<f64, 6, 6>::zeros();
    for k in 0..STEPS {
        let c = j_inv * fsw::skew(&force(k)) * 1e-6;
        let mut h = SMatrix::<f64, 3, 6>::zeros();
        for a in 0..3 {
            for i in 0..3 {
                h[(a, i)] = c[(a, i)];
            }
            h[(a, 3 + a)] = 1.0;
        }
        info += h.transpose() * r_inv * h;
    }
    let cov = info.try_inverse().unwrap();
    Vector3::from_fn(|i, _| cov[(i, i)].sqrt())
}

#[test]
fn roll_brings_d_y_and_d_z_to_the_three_axis_torque_bound() {
    let d = Vector3::new(2e-4, -1.5e-4, 1e-4);
    let bound = torque_information_bound_um();
    let runs = 24;
    let (mut nees, mut within, mut sigma) = (0.0, 0, Vector3::zeros());
    for seed in 0..runs {
        let r = fly(seed, d, true);
        let e = r.err_um;
        nees += (e.transpose() * r.cov_um2.try_inverse().unwrap() * e)[(0, 0)];
        if (0..3).all(|i| e[i].abs() <= 3.0 * r.sigma_um[i]) {
            within += 1;
        }
        sigma = r.sigma_um;
    }
    let nees = nees / runs as f64;
    let pair = fly(0, d, false).sigma_um;
    println!(
        "bound {bound:?} um, two beams sigma {sigma:?} um, one beam {pair:?} um, \
         mean NEES {nees:.2}, within 3 sigma {within}/{runs}"
    );
    for i in 0..3 {
        assert!(
            sigma[i] >= 0.99 * bound[i],
            "axis {i}: {sigma:?} vs {bound:?}"
        );
        assert!(
            sigma[i] <= 1.3 * bound[i],
            "axis {i}: {sigma:?} vs {bound:?}"
        );
    }
    // One beam: d_y and d_z are seen on no axis it models (they keep the
    // prior); d_x, seen on pitch and yaw, is no better than with roll.
    for i in 1..3 {
        assert!(pair[i] > 0.99 * PRIOR_SIGMA_D_M * 1e6, "{pair:?}");
    }
    assert!(pair[0] >= 0.999 * sigma[0], "{pair:?} vs {sigma:?}");
    // Mean NEES of 24 runs of a 3-dof chi-square: 3 +- 0.5 (1-sigma).
    assert!((1.5..=4.5).contains(&nees), "mean NEES {nees}");
    assert!(within >= 21, "{within} of {runs} within 3 sigma");
}

#[test]
fn a_model_refuses_the_wrong_number_of_telescopes() {
    assert!(PairResponse::<f64>::new(&config(Some(AZIMUTH_RAD))).is_err());
    assert!(TriangleResponse::<f64>::new(&config(None)).is_err());
    assert!(TriangleResponse::<f64>::new(&config(Some(0.0))).is_err());
}
