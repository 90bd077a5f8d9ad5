//! The constant-state Kalman filter against independent answers: batch
//! least squares, positive definiteness over 1e6 f32 updates, gate
//! statistics, and untouched state on error.
#![allow(clippy::unwrap_used)]

use fsw::chi2_critical;
use fsw::{ConstantKf, KfError};
use nalgebra::{Cholesky, SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

fn gauss(rng: &mut Pcg64) -> f64 {
    rng.sample(StandardNormal)
}

/// The KF on a constant state with prior (x0, P0) is the batch weighted
/// least-squares solution of the prior plus all measurements:
/// x = (P0^-1 + sum H^T R^-1 H)^-1 (P0^-1 x0 + sum H^T R^-1 z).
#[test]
fn equals_batch_least_squares_f64() {
    const N: usize = 5;
    const M: usize = 2;
    let mut rng = Pcg64::seed_from_u64(1);
    let x_true = SVector::<f64, N>::from_fn(|_, _| gauss(&mut rng));
    let x0 = SVector::<f64, N>::from_fn(|i, _| 0.1 * i as f64);
    let p0 = SMatrix::<f64, N, N>::from_diagonal(&SVector::from_fn(|i, _| 4.0 + i as f64));
    let mut kf = ConstantKf::new(x0, p0).unwrap();
    let p0_inv = p0.try_inverse().unwrap();
    let mut info = p0_inv;
    let mut rhs = p0_inv * x0;
    for _ in 0..300 {
        let h = SMatrix::<f64, M, N>::from_fn(|_, _| gauss(&mut rng));
        let lr = SMatrix::<f64, M, M>::new(0.3, 0.0, 0.1, 0.5);
        let r = lr * lr.transpose();
        let v = lr * SVector::<f64, M>::from_fn(|_, _| gauss(&mut rng));
        let z = h * x_true + v;
        let rep = kf.update(&z, &h, &r, None).unwrap();
        assert!(rep.accepted && rep.test_ratio.is_none());
        let r_inv = r.try_inverse().unwrap();
        info += h.transpose() * r_inv * h;
        rhs += h.transpose() * r_inv * z;
    }
    let p_batch = info.try_inverse().unwrap();
    let x_batch = p_batch * rhs;
    let dx = (kf.state() - x_batch).norm() / x_batch.norm();
    let dp = (kf.covariance() - p_batch).norm() / p_batch.norm();
    println!("KF vs batch LS: state rel {dx:.2e}, covariance rel {dp:.2e}");
    assert!(dx < 1e-9, "{dx}");
    assert!(dp < 1e-9, "{dp}");
}

/// 1e6 updates in f32 with the accelerometer model's shape (9 states,
/// H = [A, t I, I] in its internal units) keep P symmetric and positive
/// definite, and no update fails.
#[test]
fn f32_million_updates_stay_symmetric_positive_definite() {
    let mut rng = Pcg64::seed_from_u64(2);
    let mut diag = SVector::<f32, 9>::zeros();
    for (i, v) in diag.iter_mut().enumerate() {
        *v = match i {
            0..=2 => 1e8, // (1e4 um)^2
            3..=5 => 1e8,
            _ => 1e8,
        };
    }
    let mut kf =
        ConstantKf::<f32, 9>::new(SVector::zeros(), SMatrix::from_diagonal(&diag)).unwrap();
    let x_true = SVector::<f32, 9>::from_fn(|i, _| {
        [-200.0, -200.0, -200.0, 2.0, -1.0, 0.5, 380.0, -120.0, 50.0][i]
    });
    let r = SMatrix::<f32, 3, 3>::identity() * 17.0;
    let sr = 17.0_f64.sqrt();
    let two_pi = 2.0 * std::f64::consts::PI;
    let n = 1_000_000;
    for k in 0..n {
        let t = k as f64 * 0.1;
        // A = [omega_dot x] * 1e4 with the scenario's omega_dot.
        let wd = [
            1.96e-7 * (two_pi * t / 16.0).cos(),
            6.8e-8 * (two_pi * t / 1.70).cos(),
            1.22e-7 * (two_pi * t / 1.27).cos(),
        ]
        .map(|v| v * 1e4);
        let a =
            SMatrix::<f64, 3, 3>::new(0.0, -wd[2], wd[1], wd[2], 0.0, -wd[0], -wd[1], wd[0], 0.0);
        let t_ks = t / 1e3;
        let mut h = SMatrix::<f32, 3, 9>::zeros();
        for i in 0..3 {
            for j in 0..3 {
                h[(i, j)] = a[(i, j)] as f32;
            }
            h[(i, 3 + i)] = t_ks as f32;
            h[(i, 6 + i)] = 1.0;
        }
        let noise = SVector::<f32, 3>::from_fn(|_, _| (sr * gauss(&mut rng)) as f32);
        let z = h * x_true + noise;
        let res = kf.update(&z, &h, &r, None);
        assert!(res.is_ok(), "update {k} failed: {res:?}");
        if k % 100_000 == 0 || k == n - 1 {
            let p = kf.covariance();
            assert_eq!(*p, p.transpose(), "P not symmetric at {k}");
            assert!(
                Cholesky::new(*p).is_some(),
                "P not positive definite at {k}"
            );
        }
    }
    let p = kf.covariance();
    assert!(p.diagonal().iter().all(|v| *v > 0.0));
    let c = kf.counters();
    assert_eq!((c.accepted, c.errors), (n as u32, 0));
    // The estimate agrees with the truth within 4 sigma on each state.
    for i in 0..9 {
        let e = (kf.state()[i] - x_true[i]).abs() / p[(i, i)].sqrt();
        assert!(e < 4.0, "state {i}: {e} sigma");
    }
}

/// Injected 10-sigma outliers (1%) are rejected by the innovation gate at
/// significance 0.01 at least 99% of the time, with at most 2% false
/// rejections of clean measurements.
#[test]
fn gate_rejects_ten_sigma_outliers() {
    let mut rng = Pcg64::seed_from_u64(3);
    let gate = chi2_critical(0.01, 3).unwrap();
    let x_true = SVector::<f64, 4>::new(1.0, -2.0, 0.5, 3.0);
    let mut kf =
        ConstantKf::new(SVector::zeros(), SMatrix::<f64, 4, 4>::identity() * 100.0).unwrap();
    let lr = SMatrix::<f64, 3, 3>::new(1.0, 0.0, 0.0, 0.4, 0.8, 0.0, -0.2, 0.3, 0.5);
    let r = lr * lr.transpose();
    let (mut n_out, mut rej_out, mut n_clean, mut rej_clean) = (0, 0, 0, 0);
    let mut rej_all = 0;
    for k in 0..40_000 {
        let h = SMatrix::<f64, 3, 4>::from_fn(|_, _| gauss(&mut rng));
        let mut v = lr * SVector::<f64, 3>::from_fn(|_, _| gauss(&mut rng));
        let outlier = k > 200 && rng.random::<f64>() < 0.01;
        if outlier {
            // 10 sigma along a random direction of the whitened innovation.
            let u = SVector::<f64, 3>::from_fn(|_, _| gauss(&mut rng)).normalize();
            v += lr * u * 10.0;
        }
        let before = *kf.state();
        let rep = kf.update(&(h * x_true + v), &h, &r, Some(gate)).unwrap();
        rej_all += usize::from(!rep.accepted);
        if !rep.accepted {
            assert_eq!(*kf.state(), before, "a gated update changed the state");
            assert!(rep.test_ratio.unwrap() > 1.0);
        }
        if k > 200 {
            if outlier {
                n_out += 1;
                rej_out += usize::from(!rep.accepted);
            } else {
                n_clean += 1;
                rej_clean += usize::from(!rep.accepted);
            }
        }
    }
    let hit = rej_out as f64 / n_out as f64;
    let false_rate = rej_clean as f64 / n_clean as f64;
    println!(
        "gate: {rej_out}/{n_out} outliers rejected ({hit:.4}), false rejections {false_rate:.4}"
    );
    assert!(hit >= 0.99);
    assert!(false_rate <= 0.02);
    assert_eq!(kf.counters().rejected_gate as usize, rej_all);
}

#[test]
fn errors_leave_state_unchanged() {
    let mut kf =
        ConstantKf::new(SVector::<f64, 3>::new(1.0, 2.0, 3.0), SMatrix::identity()).unwrap();
    let x = *kf.state();
    let p = *kf.covariance();
    let h = SMatrix::<f64, 3, 3>::identity();
    let r = SMatrix::<f64, 3, 3>::identity();
    let z_nan = SVector::<f64, 3>::new(f64::NAN, 0.0, 0.0);
    assert_eq!(
        kf.update(&z_nan, &h, &r, None),
        Err(KfError::NonFiniteInput)
    );
    let z_inf = SVector::<f64, 3>::new(0.0, f64::INFINITY, 0.0);
    assert_eq!(
        kf.update(&z_inf, &h, &r, None),
        Err(KfError::NonFiniteInput)
    );
    // S = H P H^T + R with H = 0 and R = -I is not positive definite.
    let zero_h = SMatrix::<f64, 3, 3>::zeros();
    let bad_r = -SMatrix::<f64, 3, 3>::identity();
    assert_eq!(
        kf.update(&SVector::zeros(), &zero_h, &bad_r, None),
        Err(KfError::SingularInnovation)
    );
    assert_eq!(
        kf.predict(&(SMatrix::identity() * f64::NAN)),
        Err(KfError::NonFiniteInput)
    );
    assert_eq!(
        kf.predict(&(-SMatrix::identity() * 2.0)),
        Err(KfError::NotPositiveDefinite)
    );
    assert_eq!(*kf.state(), x);
    assert_eq!(*kf.covariance(), p);
    assert_eq!(kf.counters().errors, 5);
    assert!(ConstantKf::<f64, 2>::new(SVector::zeros(), -SMatrix::identity()).is_err());
}

#[test]
fn reopened_states_forget_their_covariance_and_keep_the_rest() {
    // A correlated, positive definite covariance over four states.
    let a = SMatrix::<f64, 4, 4>::from_fn(|i, j| 1.0 / (1.0 + i as f64 + j as f64));
    let p0 = a * a.transpose() + SMatrix::<f64, 4, 4>::identity() * 0.1;
    let x0 = SVector::<f64, 4>::new(1.0, 2.0, 3.0, 4.0);
    let kf = ConstantKf::new(x0, p0);
    assert!(kf.is_ok());
    let Ok(mut kf) = kf else { return };
    kf.reopen_states(2, &[9.0, 16.0]);
    let p = *kf.covariance();
    assert_eq!(*kf.state(), x0, "the estimate is kept");
    for i in 0..4 {
        for j in 0..4 {
            let expected = match (i, j) {
                (2, 2) => 9.0,
                (3, 3) => 16.0,
                _ if i >= 2 || j >= 2 => 0.0,
                _ => p0[(i, j)],
            };
            assert_eq!(p[(i, j)], expected, "P[{i},{j}]");
        }
    }
    assert!(Cholesky::new(p).is_some(), "still positive definite");
    // Out of range: nothing happens, no panic.
    kf.reopen_states(3, &[1.0, 1.0, 1.0]);
    assert_eq!(kf.covariance()[(3, 3)], 1.0);
    assert_eq!(kf.covariance()[(2, 2)], 9.0);
}
