//! The Kalman filter in square-root form: `P = U D U^T`, `U` unit upper
//! triangular, `D` diagonal and positive.
//!
//! Why: the Joseph form of [`super::kf`] keeps `P` symmetric and positive
//! only because every update re-symmetrises and re-checks it; in low
//! precision a covariance carried as `P` can still lose definiteness where
//! its eigenvalues span more than the float's range. Carried as `U` and
//! `D`, `P` is symmetric by construction and positive while every `d_j` is,
//! which each step checks on one number per state rather than by a
//! factorisation (Bierman, "Factorization Methods for Discrete Sequential
//! Estimation", 1977; Thornton's time update, 1976).
//!
//! The paper's equations, in this form:
//! - prediction, eq. 45 (`P' = Phi P Phi^T + G Q G^T`): Thornton's modified
//!   weighted Gram-Schmidt, [`thornton_time_update`];
//! - gain, state update and covariance update, eqs. 46-48: Bierman's scalar
//!   update, [`bierman_scalar_update`], one measurement component at a time
//!   after whitening by the Cholesky factor of `R`.
//!
//! The normalised innovation squared of a vector measurement is the sum of
//! its whitened components' `nu_j^2 / alpha_j`, which equals `nu^T S^-1 nu`
//! (each `alpha_j` is the innovation variance of component `j` given the
//! ones before it); a gated update is computed on a copy and dropped.

use nalgebra::{Cholesky, RealField, SMatrix, SVector};

use super::kf::{all_finite, update_inputs_finite, KfCounters, KfError, UpdateReport};
use super::ud_factor::{at, el, factor, positive, put};

/// `P = U D U^T` for a symmetric positive-definite `P` (the upper modified
/// Cholesky factorisation, last column first). Only the upper triangle of
/// `p` is read.
pub fn ud_factor<T: RealField + Copy, const N: usize>(
    p: &SMatrix<T, N, N>,
) -> Result<(SMatrix<T, N, N>, SVector<T, N>), KfError> {
    if !all_finite(p) {
        return Err(KfError::NonFiniteInput);
    }
    factor(p).ok_or(KfError::NotPositiveDefinite)
}

/// `U D U^T`.
pub fn ud_covariance<T: RealField + Copy, const N: usize>(
    u: &SMatrix<T, N, N>,
    d: &SVector<T, N>,
) -> SMatrix<T, N, N> {
    let ud = SMatrix::<T, N, N>::from_fn(|i, j| at(u, i, j) * el(d, j));
    ud * u.transpose()
}

/// Bierman's measurement update of one scalar `z = h x + v`, `v ~ N(0, r)`
/// (paper eqs. 46-48 for one component): `x`, `U` and `D` updated in place;
/// returns the innovation `nu` and its variance `alpha = h P h^T + r`.
///
/// With `f = U^T h` and `v = D f`, the innovation variance is built one
/// state at a time, `alpha_j = alpha_(j-1) + f_j v_j` from `alpha_(-1) =
/// r`, and each `d_j` scales by `alpha_(j-1) / alpha_j`, a ratio in (0, 1]:
/// a positive `D` stays positive, whatever the rounding.
pub fn bierman_scalar_update<T: RealField + Copy, const N: usize>(
    x: &mut SVector<T, N>,
    u: &mut SMatrix<T, N, N>,
    d: &mut SVector<T, N>,
    h: &SVector<T, N>,
    z: T,
    r: T,
) -> Result<(T, T), KfError> {
    if !positive(r) {
        return Err(KfError::SingularInnovation);
    }
    let f: SVector<T, N> = u.transpose() * h;
    let v = SVector::<T, N>::from_fn(|i, _| el(d, i) * el(&f, i));
    let nu = z - h.dot(x);
    // b accumulates the unnormalised gain, K = b / alpha.
    let mut b = SVector::<T, N>::zeros();
    let mut alpha = r;
    for j in 0..N {
        let fj = el(&f, j);
        let vj = el(&v, j);
        let beta = alpha;
        alpha = beta + fj * vj;
        if !positive(alpha) {
            return Err(KfError::SingularInnovation);
        }
        let lambda = -fj / beta;
        if let Some(dj) = d.get_mut(j) {
            *dj *= beta / alpha;
        }
        for i in 0..j {
            let uij = at(u, i, j);
            let bi = el(&b, i);
            put(u, i, j, uij + bi * lambda);
            if let Some(e) = b.get_mut(i) {
                *e = bi + uij * vj;
            }
        }
        if let Some(e) = b.get_mut(j) {
            *e = vj;
        }
    }
    *x += b * (nu / alpha);
    Ok((nu, alpha))
}

/// Thornton's time update (paper eq. 45, `P' = Phi P Phi^T + G diag(q)
/// G^T`) by the modified weighted Gram-Schmidt orthogonalisation of the
/// rows of `W = [Phi U, G]` under the weights `diag(D, q)`: `U'` and `D'`
/// such that `U' D' U'^T = W diag(D, q) W^T`, with no `P` formed.
pub fn thornton_time_update<T: RealField + Copy, const N: usize, const L: usize>(
    u: &mut SMatrix<T, N, N>,
    d: &mut SVector<T, N>,
    phi: &SMatrix<T, N, N>,
    g: &SMatrix<T, N, L>,
    q: &SVector<T, L>,
) -> Result<(), KfError> {
    if !all_finite(phi) || !all_finite(g) || !q.iter().all(|v| v.is_finite() && *v >= T::zero()) {
        return Err(KfError::NonFiniteInput);
    }
    // The rows of W, in two blocks: a = Phi U (weights D), b = G (weights q).
    let mut a: SMatrix<T, N, N> = phi * *u;
    let mut b = *g;
    let mut u_new = SMatrix::<T, N, N>::identity();
    let mut d_new = SVector::<T, N>::zeros();
    for j in (0..N).rev() {
        let mut dj = T::zero();
        for k in 0..N {
            let w = at(&a, j, k);
            dj += el(d, k) * w * w;
        }
        for k in 0..L {
            let w = at(&b, j, k);
            dj += el(q, k) * w * w;
        }
        if !positive(dj) {
            return Err(KfError::NotPositiveDefinite);
        }
        if let Some(e) = d_new.get_mut(j) {
            *e = dj;
        }
        for i in 0..j {
            let mut s = T::zero();
            for k in 0..N {
                s += el(d, k) * at(&a, i, k) * at(&a, j, k);
            }
            for k in 0..L {
                s += el(q, k) * at(&b, i, k) * at(&b, j, k);
            }
            let uij = s / dj;
            put(&mut u_new, i, j, uij);
            for k in 0..N {
                let w = at(&a, i, k) - uij * at(&a, j, k);
                put(&mut a, i, k, w);
            }
            for k in 0..L {
                let w = at(&b, i, k) - uij * at(&b, j, k);
                put(&mut b, i, k, w);
            }
        }
    }
    *u = u_new;
    *d = d_new;
    Ok(())
}

/// A Kalman filter of `N` states carried as `x`, `U`, `D`.
#[derive(Debug, Clone)]
pub struct UdKf<T: RealField + Copy, const N: usize> {
    x: SVector<T, N>,
    u: SMatrix<T, N, N>,
    d: SVector<T, N>,
    counters: KfCounters,
    last: Option<UpdateReport<T>>,
}

impl<T: RealField + Copy, const N: usize> UdKf<T, N> {
    /// A filter at `x0` with covariance `p0` (finite, positive definite).
    pub fn new(x0: SVector<T, N>, p0: &SMatrix<T, N, N>) -> Result<Self, KfError> {
        if !all_finite(&x0) {
            return Err(KfError::NonFiniteInput);
        }
        let (u, d) = ud_factor(p0)?;
        Ok(Self {
            x: x0,
            u,
            d,
            counters: KfCounters::default(),
            last: None,
        })
    }

    /// Current state estimate.
    pub fn state(&self) -> &SVector<T, N> {
        &self.x
    }

    /// The factors `(U, D)`.
    pub fn factors(&self) -> (&SMatrix<T, N, N>, &SVector<T, N>) {
        (&self.u, &self.d)
    }

    /// `P = U D U^T` (formed on request: the filter never needs it).
    pub fn covariance(&self) -> SMatrix<T, N, N> {
        ud_covariance(&self.u, &self.d)
    }

    /// Update counters.
    pub fn counters(&self) -> KfCounters {
        self.counters
    }

    /// What the last update did.
    pub fn last_report(&self) -> Option<UpdateReport<T>> {
        self.last
    }

    /// Prediction of a state that moves, eq. 45: `x' = Phi x + w`, `P' = Phi
    /// P Phi^T + G diag(q) G^T`. On failure nothing changes.
    pub fn propagate<const L: usize>(
        &mut self,
        phi: &SMatrix<T, N, N>,
        w: &SVector<T, N>,
        g: &SMatrix<T, N, L>,
        q: &SVector<T, L>,
    ) -> Result<(), KfError> {
        let x = phi * self.x + w;
        let (mut u, mut d) = (self.u, self.d);
        let result = if all_finite(&x) {
            thornton_time_update(&mut u, &mut d, phi, g, q)
        } else {
            Err(KfError::NonFiniteInput)
        };
        match result {
            Ok(()) => {
                self.x = x;
                self.u = u;
                self.d = d;
                Ok(())
            }
            Err(e) => {
                self.counters.count(None);
                Err(e)
            }
        }
    }

    /// Prediction of a constant state (eq. 42, `F = I`) with a diagonal
    /// process noise `q_diag` (each >= 0).
    pub fn predict_diagonal(&mut self, q_diag: &SVector<T, N>) -> Result<(), KfError> {
        let eye = SMatrix::<T, N, N>::identity();
        self.propagate(&eye, &SVector::zeros(), &eye, q_diag)
    }

    /// Measurement update with `z = H x + v`, `v ~ N(0, R)`, rejected when
    /// `gate` is given and the NIS exceeds it. `R = L L^T` whitens the
    /// measurement (`L^-1 z = L^-1 H x + e`, `e ~ N(0, I)`), whose
    /// components then update one by one.
    pub fn update<const M: usize>(
        &mut self,
        z: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        gate: Option<T>,
    ) -> Result<UpdateReport<T>, KfError> {
        let result = self.try_update(z, h, r, gate);
        self.counters
            .count(result.as_ref().ok().map(|rep| rep.accepted));
        if let Ok(rep) = &result {
            self.last = Some(*rep);
        }
        result
    }

    fn try_update<const M: usize>(
        &mut self,
        z: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        gate: Option<T>,
    ) -> Result<UpdateReport<T>, KfError> {
        if !update_inputs_finite(z, h, r, gate) {
            return Err(KfError::NonFiniteInput);
        }
        let chol = Cholesky::new(*r).ok_or(KfError::SingularInnovation)?;
        let l = chol.l();
        let zw = l
            .solve_lower_triangular(z)
            .ok_or(KfError::SingularInnovation)?;
        let hw = l
            .solve_lower_triangular(h)
            .ok_or(KfError::SingularInnovation)?;
        let (mut x, mut u, mut d) = (self.x, self.u, self.d);
        let mut nis = T::zero();
        for j in 0..M {
            let hj = SVector::<T, N>::from_fn(|k, _| at(&hw, j, k));
            let (nu, alpha) =
                bierman_scalar_update(&mut x, &mut u, &mut d, &hj, el(&zw, j), T::one())?;
            nis += nu * nu / alpha;
        }
        if !nis.is_finite() || !all_finite(&x) || !all_finite(&u) || !all_finite(&d) {
            return Err(KfError::NotPositiveDefinite);
        }
        let test_ratio = gate.map(|g| nis / g);
        let accepted = !gate.is_some_and(|g| nis > g);
        if accepted {
            self.x = x;
            self.u = u;
            self.d = d;
        }
        Ok(UpdateReport {
            nis,
            test_ratio,
            accepted,
        })
    }
}
