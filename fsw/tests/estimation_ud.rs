//! The UD (Bierman-Thornton) filter against independent answers: the
//! scalar case in closed form, the Joseph-form filter on the same data in
//! f64, `Phi P Phi^T + G Q G^T` formed directly, and f32 against f64.
#![allow(clippy::unwrap_used)]

use fsw::{ud_covariance, ud_factor, ConstantKf, KfError, UdKf};
use nalgebra::{SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

fn gauss(rng: &mut Pcg64) -> f64 {
    rng.sample(StandardNormal)
}

fn spd<const N: usize>(rng: &mut Pcg64, scale: f64) -> SMatrix<f64, N, N> {
    let a = SMatrix::<f64, N, N>::from_fn(|_, _| gauss(rng));
    (a * a.transpose() + SMatrix::identity() * 0.1) * scale
}

/// Largest entry of `a - b` relative to the largest entry of `b`.
fn rel<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn factor_reproduces_p_with_unit_upper_u_and_positive_d() {
    let mut rng = Pcg64::seed_from_u64(3);
    let p = spd::<9>(&mut rng, 2.5);
    let (u, d) = ud_factor(&p).unwrap();
    for i in 0..9 {
        assert_eq!(u[(i, i)], 1.0);
        for j in 0..i {
            assert_eq!(u[(i, j)], 0.0);
        }
        assert!(d[i] > 0.0);
    }
    assert!(rel(&ud_covariance(&u, &d), &p) < 1e-14);
    let mut not_pd = p;
    not_pd[(4, 4)] = -1.0;
    assert_eq!(ud_factor(&not_pd).err(), Some(KfError::NotPositiveDefinite));
}

/// One state, one measurement: `p' = p r / (p + r)`, `x' = x + p (z - x) /
/// (p + r)`, NIS `(z - x)^2 / (p + r)`.
#[test]
fn scalar_update_is_the_closed_form() {
    let (p, r, x0, z) = (4.0, 0.25, 1.0, 2.5);
    let mut kf = UdKf::<f64, 1>::new(SVector::from([x0]), &SMatrix::from([[p]])).unwrap();
    let rep = kf
        .update(
            &SVector::from([z]),
            &SMatrix::from([[1.0]]),
            &SMatrix::from([[r]]),
            None,
        )
        .unwrap();
    assert!((kf.covariance()[(0, 0)] - p * r / (p + r)).abs() < 1e-15);
    assert!((kf.state()[0] - (x0 + p * (z - x0) / (p + r))).abs() < 1e-15);
    assert!((rep.nis - (z - x0) * (z - x0) / (p + r)).abs() < 1e-15);
}

/// 400 steps of a 9-state filter with 3-component measurements (half with
/// a correlated `R`) and diagonal process noise, fed identically to the
/// Joseph-form filter: states, covariances and NIS agree to rounding, and
/// the gate rejects the same updates.
#[test]
fn agrees_with_the_joseph_form_in_f64() {
    const N: usize = 9;
    const M: usize = 3;
    let mut rng = Pcg64::seed_from_u64(11);
    let x0 = SVector::<f64, N>::from_fn(|i, _| 0.2 * i as f64);
    let p0 = spd::<N>(&mut rng, 3.0);
    let mut joseph = ConstantKf::new(x0, p0).unwrap();
    let mut ud = UdKf::new(x0, &p0).unwrap();
    let x_true = SVector::<f64, N>::from_fn(|_, _| gauss(&mut rng));
    let (mut rejected, mut worst_x, mut worst_p, mut worst_nis) = (0, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..400 {
        let h = SMatrix::<f64, M, N>::from_fn(|_, _| gauss(&mut rng));
        let r = if k % 2 == 0 {
            SMatrix::<f64, M, M>::from_diagonal(&SVector::from([0.04, 0.09, 0.01]))
        } else {
            spd::<M>(&mut rng, 0.05)
        };
        let noise = r.cholesky().unwrap().l() * SVector::<f64, M>::from_fn(|_, _| gauss(&mut rng));
        // Every 37th measurement an outlier the gate must refuse.
        let outlier = if k % 37 == 36 { 50.0 } else { 0.0 };
        let z = h * x_true + noise + SVector::repeat(outlier);
        let gate = Some(16.27);
        let a = joseph.update(&z, &h, &r, gate).unwrap();
        let b = ud.update(&z, &h, &r, gate).unwrap();
        assert_eq!(a.accepted, b.accepted, "step {k}");
        rejected += usize::from(!b.accepted);
        worst_nis = worst_nis.max((a.nis - b.nis).abs() / a.nis);
        let q = SVector::<f64, N>::from_fn(|i, _| 1e-4 * (i + 1) as f64);
        joseph.predict_diagonal(&q).unwrap();
        ud.predict_diagonal(&q).unwrap();
        worst_x = worst_x.max(rel(ud.state(), joseph.state()));
        worst_p = worst_p.max(rel(&ud.covariance(), joseph.covariance()));
    }
    assert!(rejected >= 10, "{rejected} outliers refused");
    assert!(worst_x < 1e-11, "state {worst_x:e}");
    assert!(worst_p < 1e-11, "covariance {worst_p:e}");
    assert!(worst_nis < 1e-11, "NIS {worst_nis:e}");
    assert_eq!(ud.counters().rejected_gate, joseph.counters().rejected_gate);
}

/// Thornton's update of a moving state against `Phi P Phi^T + G Q G^T`
/// formed directly, with a `G` that maps 2 noise inputs onto 4 states.
#[test]
fn thornton_equals_the_direct_prediction() {
    let mut rng = Pcg64::seed_from_u64(5);
    let p0 = spd::<4>(&mut rng, 1.0);
    let x0 = SVector::<f64, 4>::from_fn(|_, _| gauss(&mut rng));
    let dt = 0.1;
    let phi = SMatrix::<f64, 4, 4>::from_row_slice(&[
        1.0, dt, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, dt, 0.0, 0.0, 0.0, 1.0,
    ]);
    let g = SMatrix::<f64, 4, 2>::from_row_slice(&[
        dt * dt / 2.0,
        0.0,
        dt,
        0.0,
        0.0,
        dt * dt / 2.0,
        0.0,
        dt,
    ]);
    let q = SVector::<f64, 2>::from([0.3, 0.7]);
    let w = SVector::<f64, 4>::from([0.01, 0.0, -0.02, 0.0]);
    let mut ud = UdKf::new(x0, &p0).unwrap();
    let mut p = p0;
    let mut x = x0;
    for _ in 0..100 {
        ud.propagate(&phi, &w, &g, &q).unwrap();
        p = phi * p * phi.transpose() + g * SMatrix::from_diagonal(&q) * g.transpose();
        x = phi * x + w;
    }
    assert!(rel(&ud.covariance(), &p) < 1e-12);
    assert!(rel(ud.state(), &x) < 1e-12);
}

/// What the factors exist for: in f32, a covariance whose variances span
/// 1e10 (a well-known state beside an unknown one, as the accelerometer
/// bias beside the offset) stays positive over 100,000 updates, its sigmas
/// agree with the same filter's in f64 within 1%, and its state within 1%
/// of sigma plus what the f32 state itself cannot hold: each update rounds
/// `x_i` by up to half an ulp, and with the gain falling as `1/k` the
/// rounding of update `j` survives to update `k` as `j / k`, so the walk's
/// RMS is `ulp(x_i) / 2 sqrt(k / 3)`, allowed at 3 of it.
#[test]
fn f32_stays_positive_and_follows_f64() {
    const N: usize = 3;
    let mut rng = Pcg64::seed_from_u64(17);
    let p0 = SMatrix::<f64, N, N>::from_diagonal(&SVector::from([1e4, 1.0, 1e-6]));
    let x0 = SVector::<f64, N>::zeros();
    let mut f64_kf = UdKf::new(x0, &p0).unwrap();
    let mut f32_kf = UdKf::<f32, N>::new(x0.cast(), &p0.cast()).unwrap();
    let x_true = SVector::<f64, N>::from([30.0, -1.0, 2e-3]);
    for k in 0..100_000 {
        let t = k as f64 * 1e-3;
        let h = SMatrix::<f64, 1, N>::from_row_slice(&[t.sin(), 1.0, 1e3 * t.cos()]);
        let r = SMatrix::<f64, 1, 1>::from([[1e-2]]);
        let z = h * x_true + SVector::from([0.1 * gauss(&mut rng)]);
        f64_kf.update(&z, &h, &r, None).unwrap();
        f32_kf
            .update(&z.cast(), &h.cast(), &r.cast(), None)
            .unwrap();
        assert!(f32_kf.factors().1.iter().all(|d| *d > 0.0), "step {k}");
    }
    let p = f64_kf.covariance();
    let p32 = f32_kf.covariance();
    let updates = 100_000f64;
    for i in 0..N {
        let sigma = p[(i, i)].sqrt();
        let sigma32 = f64::from(p32[(i, i)]).sqrt();
        assert!(
            (sigma32 - sigma).abs() < 0.01 * sigma,
            "sigma {i}: {sigma32:e} against {sigma:e}"
        );
        let x = f64_kf.state()[i];
        let ulp = f64::from(f32::EPSILON) * x.abs();
        let rounding = 3.0 * ulp / 2.0 * (updates / 3.0).sqrt();
        let diff = (f64::from(f32_kf.state()[i]) - x).abs();
        assert!(
            diff < 0.01 * sigma + rounding,
            "state {i}: {diff:e} against sigma {sigma:e} and rounding {rounding:e}"
        );
    }
}

#[test]
fn a_refused_update_leaves_the_filter_as_it_was() {
    let p0 = SMatrix::<f64, 2, 2>::identity();
    let mut kf = UdKf::new(SVector::from([1.0, 2.0]), &p0).unwrap();
    let before = (*kf.state(), kf.covariance());
    let h = SMatrix::<f64, 1, 2>::from_row_slice(&[1.0, 0.0]);
    let bad_r = SMatrix::<f64, 1, 1>::from([[0.0]]);
    assert!(kf.update(&SVector::from([3.0]), &h, &bad_r, None).is_err());
    let nan = SVector::from([f64::NAN]);
    let r = SMatrix::<f64, 1, 1>::from([[1.0]]);
    assert_eq!(
        kf.update(&nan, &h, &r, None).err(),
        Some(KfError::NonFiniteInput)
    );
    let gated = kf.update(&SVector::from([1e3]), &h, &r, Some(9.0)).unwrap();
    assert!(!gated.accepted);
    assert_eq!((*kf.state(), kf.covariance()), before);
    assert_eq!(kf.counters().errors, 2);
}
