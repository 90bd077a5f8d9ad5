//! The accelerometer model against an independent simulation of the paper
//! scenario: rigid-body dynamics integrated with RK4 under zero-order-hold
//! cosine torques, integrating sensors averaged over each step, a linear
//! drift, accelerometer and thrust noise as in docs/design.md, "Sensors".
#![allow(clippy::unwrap_used)]

use fsw::chi2_critical;
use fsw::{Estimator, EstimatorConfig, EstimatorInput, FusionWeights, OmegaDotSource};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

const DT_S: f64 = 0.1;
const MASS_KG: f64 = 600.0;
const N_FIRING: u8 = 6;
const SIGMA_ACC: f64 = 1.85e-10 * 2.236_067_977_499_79; // ASD * sqrt(fs/2)
const THRUST_NOISE_N: f64 = 0.3e-6;
const SIGMA_ANG_ACC: f64 = 1e-6;
const SIGMA_GYRO: f64 = 1e-8;
const D_TRUE_M: [f64; 3] = [200e-6, 200e-6, 200e-6];

fn inertia() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1020.0, 1823.0, 1018.0))
}

/// Commanded torque at time t: roll 2e-4 N m cosine at 16 s, pitch and yaw
/// cosines at 1.70 s and 1.27 s sized for 5 nrad peak (tau = J theta w^2).
fn torque_cmd(t: f64) -> Vector3<f64> {
    let j = inertia();
    let two_pi = 2.0 * std::f64::consts::PI;
    let (wr, wp, wy) = (two_pi / 16.0, two_pi / 1.70, two_pi / 1.27);
    let theta = 5e-9;
    Vector3::new(
        2e-4 * (wr * t).cos(),
        j[(1, 1)] * theta * wp * wp * (wp * t).cos(),
        j[(2, 2)] * theta * wy * wy * (wy * t).cos(),
    )
}

fn omega_dot(
    j: &Matrix3<f64>,
    j_inv: &Matrix3<f64>,
    w: &Vector3<f64>,
    tau: &Vector3<f64>,
) -> Vector3<f64> {
    j_inv * (tau - w.cross(&(j * w)))
}

/// What the accelerometer sees of the rotation: omega_dot x l + omega x (omega x l).
fn kinematic_accel(w: &Vector3<f64>, wd: &Vector3<f64>, l: &Vector3<f64>) -> Vector3<f64> {
    wd.cross(l) + w.cross(&w.cross(l))
}

struct Scenario {
    inputs: Vec<EstimatorInput>,
    d_true: Vector3<f64>,
}

fn simulate(seed: u64, duration_s: f64) -> Scenario {
    simulate_with(seed, duration_s, 1.0)
}

/// `axis_fraction`: share of each firing thruster's noise variance on each
/// body axis (1.0 is the estimator's default, conservative model).
fn simulate_with(seed: u64, duration_s: f64, axis_fraction: f64) -> Scenario {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut n = move || -> f64 { rng.sample(StandardNormal) };
    let j = inertia();
    let j_inv = j.try_inverse().unwrap();
    let d = Vector3::from(D_TRUE_M);
    let l = -d;
    let alpha = Vector3::new(2e-13, -1e-13, 5e-14); // m/s^3
    let beta = Vector3::new(3.8e-8, -1.2e-8, 5e-9); // m/s^2
    let sigma_thr_axis = (f64::from(N_FIRING) * axis_fraction).sqrt() * THRUST_NOISE_N / MASS_KG;
    let sub = 10;
    let h = DT_S / f64::from(sub);
    let steps = (duration_s / DT_S).round() as usize;
    let mut w = Vector3::zeros();
    let mut inputs = Vec::with_capacity(steps);
    for k in 1..=steps {
        let t0 = (k - 1) as f64 * DT_S;
        let t1 = k as f64 * DT_S;
        let tau = torque_cmd(t0); // zero-order hold over [t0, t1]
        let mut acc_sum = Vector3::zeros();
        let mut wd_sum = Vector3::zeros();
        for _ in 0..sub {
            // RK4 on omega; Simpson average of the kinematic acceleration.
            let f = |w: &Vector3<f64>| omega_dot(&j, &j_inv, w, &tau);
            let k1 = f(&w);
            let k2 = f(&(w + k1 * (h / 2.0)));
            let k3 = f(&(w + k2 * (h / 2.0)));
            let k4 = f(&(w + k3 * h));
            let w_mid = w + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 12.0) - (k4 - k1) * (h / 48.0);
            let w_end = w + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            let (wd0, wdm, wd1) = (f(&w), f(&w_mid), f(&w_end));
            acc_sum += (kinematic_accel(&w, &wd0, &l)
                + kinematic_accel(&w_mid, &wdm, &l) * 4.0
                + kinematic_accel(&w_end, &wd1, &l))
                / 6.0;
            wd_sum += (wd0 + wdm * 4.0 + wd1) / 6.0;
            w = w_end;
        }
        let acc_avg = acc_sum / f64::from(sub);
        let wd_avg = wd_sum / f64::from(sub);
        let noise = |s: f64, n: &mut dyn FnMut() -> f64| Vector3::new(n() * s, n() * s, n() * s);
        let accel = acc_avg
            + alpha * (t1 - DT_S / 2.0)
            + beta
            + noise(SIGMA_ACC, &mut n)
            + noise(sigma_thr_axis, &mut n);
        let ang = wd_avg + noise(SIGMA_ANG_ACC, &mut n);
        let gyro = w + noise(SIGMA_GYRO, &mut n);
        inputs.push(EstimatorInput {
            t_s: t1,
            gyro_rad_s: gyro.into(),
            ang_accel_rad_s2: ang.into(),
            accel_m_s2: accel.into(),
            torque_cmd_nm: tau.into(),
            force_cmd_n: [0.0; 3],
            n_firing: N_FIRING,
            firing_axes: [f64::from(N_FIRING); 3],
            thrust_n: [0.0; protocol::MAX_THRUSTERS],
            tilt_rad: [0.0; 2],
            tilt_valid: false,
            roll_rad: None,
            valid: true,
        });
    }
    Scenario { inputs, d_true: d }
}

fn config() -> EstimatorConfig {
    EstimatorConfig {
        mass_kg: MASS_KG,
        sigma_accel_m_s2: SIGMA_ACC,
        thrust_noise_n: THRUST_NOISE_N,
        sigma_ang_accel_rad_s2: SIGMA_ANG_ACC,
        sigma_gyro_rad_s: SIGMA_GYRO,
        ..EstimatorConfig::default()
    }
}

fn run<T: nalgebra::RealField + Copy>(
    cfg: &EstimatorConfig,
    sc: &Scenario,
) -> fsw::EstimateSummary {
    let mut est = Estimator::<T>::new(cfg).unwrap();
    for inp in &sc.inputs {
        assert!(est.step(&inp.in_float::<T>()).is_ok());
    }
    est.estimate()
}

/// Squared Mahalanobis distance of the estimate error under its reported covariance.
fn nees(e: &fsw::ModelEstimate, truth: &Vector3<f64>) -> f64 {
    let err = Vector3::from(e.d_m) - truth;
    let p = Matrix3::from_fn(|i, j| e.cov_m2[i][j]);
    let p_inv = p.try_inverse().unwrap();
    (err.transpose() * p_inv * err)[(0, 0)]
}

const SEEDS: u64 = 100;
const DURATION_S: f64 = 600.0;

#[test]
fn recovers_l_within_3_sigma_and_nees_is_consistent_f64() {
    let cfg = config();
    // "Within 3 sigma" in 3-D: NEES below the chi-square(3) quantile of the
    // 1-D 3-sigma probability 0.9973.
    let three_sigma = chi2_critical(1.0 - 0.997_300_203_936_74, 3).unwrap();
    let mut inside = 0;
    let mut nees_sum = 0.0;
    let mut sig = [0.0; 3];
    for seed in 0..SEEDS {
        let sc = simulate(seed, DURATION_S);
        let s = run::<f64>(&cfg, &sc);
        let q = nees(&s.accel, &sc.d_true);
        if q < three_sigma {
            inside += 1;
        }
        nees_sum += q;
        sig = s.accel.sigma_m;
        assert_eq!(s.accel.errors, 0);
    }
    let mean = nees_sum / SEEDS as f64;
    // Sum of SEEDS NEES values is chi-square with 3 SEEDS dof when consistent.
    let k = 3 * SEEDS as u32;
    let lo = chi2_critical(0.975, k).unwrap() / SEEDS as f64;
    let hi = chi2_critical(0.025, k).unwrap() / SEEDS as f64;
    println!("inside 3 sigma: {inside}/{SEEDS}; mean NEES {mean:.3} band [{lo:.3}, {hi:.3}]; sigma_um {:?}", sig.map(|s| s * 1e6));
    assert!(inside >= 99, "{inside}/{SEEDS} inside 3 sigma");
    assert!(
        mean > lo && mean < hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
}

#[test]
fn f32_matches_f64_and_truth() {
    let cfg = config();
    let three_sigma = chi2_critical(1.0 - 0.997_300_203_936_74, 3).unwrap();
    for seed in 1000..1010 {
        let sc = simulate(seed, DURATION_S);
        let s64 = run::<f64>(&cfg, &sc);
        let s32 = run::<f32>(&cfg, &sc);
        let q = nees(&s32.accel, &sc.d_true);
        assert!(q < three_sigma, "seed {seed}: f32 NEES {q}");
        for i in 0..3 {
            let diff = (s32.accel.d_m[i] - s64.accel.d_m[i]).abs() / s64.accel.sigma_m[i];
            let sig_rel = (s32.accel.sigma_m[i] / s64.accel.sigma_m[i] - 1.0).abs();
            if seed == 1000 {
                println!("axis {i}: |f32 - f64| = {diff:.2e} sigma, sigma rel diff {sig_rel:.2e}");
            }
            assert!(
                diff < 0.05,
                "seed {seed} axis {i}: f32 differs from f64 by {diff} sigma"
            );
            assert!(sig_rel < 1e-2);
        }
    }
}

/// docs/paper.md, "Accelerometer model": a regressor built from the measured angular acceleration
/// (1e-6 rad/s^2 noise) shrinks the estimate to 1-2% of the truth
/// (errors-in-variables). Measure the shrink factor per axis over paper-length
/// runs, with its standard error over the seeds.
#[test]
fn measured_omega_dot_shrinks_the_estimate() {
    let cfg = EstimatorConfig {
        omega_dot_source: OmegaDotSource::Measured,
        ..config()
    };
    let seeds = 6;
    let mut r = vec![[0.0; 3]; seeds];
    let mut z_max: f64 = 0.0;
    for (seed, ri) in r.iter_mut().enumerate() {
        let sc = simulate(500 + seed as u64, 3600.0);
        let s = run::<f64>(&cfg, &sc);
        for (i, rv) in ri.iter_mut().enumerate() {
            *rv = s.accel.d_m[i] / sc.d_true[i];
            z_max = z_max.max(((s.accel.d_m[i] - sc.d_true[i]) / s.accel.sigma_m[i]).abs());
        }
    }
    let mut mean = [0.0; 3];
    let mut se = [0.0; 3];
    for i in 0..3 {
        mean[i] = r.iter().map(|v| v[i]).sum::<f64>() / seeds as f64;
        let var = r.iter().map(|v| (v[i] - mean[i]).powi(2)).sum::<f64>() / (seeds as f64 - 1.0);
        se[i] = (var / seeds as f64).sqrt();
    }
    println!(
        "measured omega_dot, 3600 s: estimate / truth per axis {mean:.4?} +- {se:.4?} (standard error over {seeds} seeds); max |error| / reported sigma {z_max:.1}"
    );
    // The shrink is there (below 10% of the truth on every axis, SPEC says
    // 1-2%) and the reported sigma does not cover the error.
    assert!(mean.iter().all(|m| m.abs() < 0.1), "{mean:?}");
    assert!(z_max > 3.0);
}

/// One paper-length run (3600 s) in both precisions: the figures to quote.
#[test]
fn paper_length_run_f32_and_f64() {
    let cfg = config();
    let three_sigma = chi2_critical(1.0 - 0.997_300_203_936_74, 3).unwrap();
    let sc = simulate(4242, 3600.0);
    for (name, s) in [
        ("f64", run::<f64>(&cfg, &sc)),
        ("f32", run::<f32>(&cfg, &sc)),
    ] {
        println!(
            "{name} 3600 s: d_um {:.1?} sigma_um {:.1?} (truth 200 each); gate rejections {} of {}",
            s.accel.d_m.map(|v| v * 1e6),
            s.accel.sigma_m.map(|v| v * 1e6),
            s.accel.rejected_gate,
            s.frames
        );
        assert!(nees(&s.accel, &sc.d_true) < three_sigma);
        assert_eq!(s.accel.errors, 0);
    }
}

/// The default layout fires two thrusters per torque axis, each pushing
/// along one body axis: per axis the thrust-noise variance is 2 sigma^2, a
/// third of the conservative 6 sigma^2. The figure to set beside docs/paper.md's
/// Cramer-Rao numbers.
#[test]
fn paper_length_run_with_per_axis_thrust_noise() {
    let cfg = EstimatorConfig {
        thrust_noise_axis_fraction: 1.0 / 3.0,
        ..config()
    };
    let three_sigma = chi2_critical(1.0 - 0.997_300_203_936_74, 3).unwrap();
    let sc = simulate_with(4243, 3600.0, 1.0 / 3.0);
    let s = run::<f64>(&cfg, &sc);
    println!(
        "per-axis thrust noise, 3600 s: d_um {:.1?} sigma_um {:.1?}",
        s.accel.d_m.map(|v| v * 1e6),
        s.accel.sigma_m.map(|v| v * 1e6)
    );
    assert!(nees(&s.accel, &sc.d_true) < three_sigma);
}

/// The paper-literal pipeline (measured omega_dot in the regressor,
/// per-sample inversions, outlier rejection, H = I preprocessing, fixed
/// weights s1 = 1e-6, s2 = 1e-5) runs in both precisions without a failure
/// and reports what it gives.
#[test]
fn paper_literal_pipeline_runs() {
    let cfg = EstimatorConfig {
        omega_dot_source: OmegaDotSource::Measured,
        per_sample_inversion: true,
        fusion: FusionWeights::Fixed {
            s1_m: 1e-6,
            s2_m: 1e-5,
        },
        ..config()
    };
    let sc = simulate(99, DURATION_S);
    for (name, s) in [
        ("f64", run::<f64>(&cfg, &sc)),
        ("f32", run::<f32>(&cfg, &sc)),
    ] {
        let inv = &s.accel_inversion;
        println!(
            "paper-literal {name}: fused d_um {:?}; inversion accepted {} outliers {} singular {}; dynamics inversion accepted {} (no net force)",
            s.fused.d_m.map(|v| v * 1e6),
            inv.accepted,
            inv.rejected_outlier,
            inv.errors,
            s.dynamics_inversion.accepted
        );
        assert_eq!(inv.accepted + inv.rejected_outlier + inv.errors, s.frames);
        assert!(s.fused.d_m.iter().all(|v| v.is_finite()));
        assert_eq!(s.dynamics_inversion.accepted, 0);
    }
}

/// The paper's per-sample inversion X1 = A^-1 a_rota (eq. 50): A is rank 2
/// plus a tiny centripetal part, so each sample's inversion is dominated by
/// noise amplified by 1/sigma_min(A). Measure what the H = I preprocessing
/// then gives, next to the recursive filter on the same data.
#[test]
fn per_sample_inversion_runs_and_its_error_is_measured() {
    let cfg = EstimatorConfig {
        per_sample_inversion: true,
        ..config()
    };
    let sc = simulate(77, DURATION_S);
    let s = run::<f64>(&cfg, &sc);
    let inv = &s.accel_inversion;
    let err_inv = Vector3::from(inv.d_m) - sc.d_true;
    let err_rec = Vector3::from(s.accel.d_m) - sc.d_true;
    let n = sc.inputs.len() as u32;
    println!(
        "per-sample inversion: d_um {:?} (truth 200 each), accepted {}, outliers {}, errors (singular A) {}; recursive d_um {:?} sigma_um {:?}",
        inv.d_m.map(|v| v * 1e6),
        inv.accepted,
        inv.rejected_outlier,
        inv.errors,
        s.accel.d_m.map(|v| v * 1e6),
        s.accel.sigma_m.map(|v| v * 1e6)
    );
    // Every sample is accounted for: used, rejected as outlier, or a counted error.
    assert_eq!(inv.accepted + inv.rejected_outlier + inv.errors, n);
    assert!(inv.d_m.iter().all(|v| v.is_finite()));
    // The inversion path is far worse than the recursive filter on the same data.
    assert!(err_inv.norm() > 3.0 * err_rec.norm().max(3.0 * s.accel.sigma_m[0]));
}
