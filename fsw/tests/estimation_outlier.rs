//! The Mahalanobis outlier test (eqs. 55-57) and the fusion (eqs. 53-54)
//! against independent answers.
#![allow(clippy::unwrap_used)]

use fsw::chi2_critical;
use fsw::{fuse_covariance, fuse_fixed};
use fsw::{OutlierFilter, OutlierVerdict};
use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

fn gauss3(rng: &mut Pcg64) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// 10-sigma outliers (1%) in correlated Gaussian results are rejected at
/// least 99% of the time at significance 0.01, with at most 2% false
/// rejections; every rejection is counted.
#[test]
fn rejects_ten_sigma_outliers() {
    let mut rng = Pcg64::seed_from_u64(11);
    let l = Matrix3::new(2e-5, 0.0, 0.0, 1e-5, 3e-5, 0.0, -5e-6, 4e-6, 1e-5);
    let mean = Vector3::new(2e-4, 2e-4, 2e-4);
    let mut f = OutlierFilter::<f64>::new(chi2_critical(0.01, 3).unwrap(), 256, 64);
    let (mut n_out, mut rej_out, mut n_clean, mut rej_clean) = (0, 0, 0, 0);
    for _ in 0..30_000 {
        let outlier = rng.random::<f64>() < 0.01;
        let mut c = mean + l * gauss3(&mut rng);
        if outlier {
            c += l * gauss3(&mut rng).normalize() * 10.0;
        }
        let v = f.test(&c).unwrap();
        if matches!(v, OutlierVerdict::WarmUp) {
            continue;
        }
        let rejected = matches!(v, OutlierVerdict::Rejected(_));
        if outlier {
            n_out += 1;
            rej_out += usize::from(rejected);
        } else {
            n_clean += 1;
            rej_clean += usize::from(rejected);
        }
    }
    let hit = rej_out as f64 / n_out as f64;
    let false_rate = rej_clean as f64 / n_clean as f64;
    println!("outlier test: {rej_out}/{n_out} rejected ({hit:.4}), false {false_rate:.4}");
    assert!(hit >= 0.99);
    assert!(false_rate <= 0.02);
    assert_eq!(f.rejected() as usize, rej_out + rej_clean);
    assert!(f.len() <= 256);
}

#[test]
fn non_finite_result_is_an_error() {
    let mut f = OutlierFilter::<f32>::new(11.3, 16, 4);
    assert!(f.test(&Vector3::new(f32::NAN, 0.0, 0.0)).is_err());
    assert_eq!(f.errors(), 1);
    assert!(f.is_empty());
}

/// Matrix fusion equals the information form computed directly.
#[test]
fn covariance_fusion_is_information_weighted() {
    let a = Matrix3::new(2.0, 0.3, 0.0, 0.3, 1.0, 0.2, 0.0, 0.2, 3.0);
    let b = Matrix3::new(0.5, -0.1, 0.05, -0.1, 4.0, 0.0, 0.05, 0.0, 0.7);
    let x1 = Vector3::new(1.0, 2.0, 3.0);
    let x2 = Vector3::new(1.5, 1.0, 2.0);
    let (x, p) = fuse_covariance(&x1, &a, &x2, &b).unwrap();
    let ai = a.try_inverse().unwrap();
    let bi = b.try_inverse().unwrap();
    let p_ref = (ai + bi).try_inverse().unwrap();
    let x_ref = p_ref * (ai * x1 + bi * x2);
    assert!((x - x_ref).norm() < 1e-12 * x_ref.norm());
    assert!((p - p_ref).norm() < 1e-12 * p_ref.norm());
}

/// Fixed weights are eq. 54: (x1 s2^2 + x2 s1^2) / (s1^2 + s2^2).
#[test]
fn fixed_fusion_is_eq_54() {
    let x1 = Vector3::<f64>::new(1e-4, 2e-4, 3e-4);
    let x2 = Vector3::new(5e-4, -2e-4, 0.0);
    let p = Matrix3::identity() * 1e-10;
    let (x, _): (Vector3<f64>, _) = fuse_fixed(&x1, &p, &x2, &p, 1e-6, 1e-5).unwrap();
    for i in 0..3 {
        let want: f64 = (x1[i] * 1e-10 + x2[i] * 1e-12) / (1e-12 + 1e-10);
        assert!((x[i] - want).abs() < 1e-15);
    }
}
