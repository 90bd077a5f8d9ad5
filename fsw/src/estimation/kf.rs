//! Kalman filter for a (nearly) constant state, paper eqs. 42-48.
//!
//! State transition `F = I` (eq. 42: the state is constant; a random walk
//! enters only through the process noise `Q`), prediction eq. 45, gain
//! eq. 46, state update eq. 47, Joseph-form covariance update eq. 48 followed
//! by re-symmetrisation. Every update is fallible and on error leaves the
//! state and covariance exactly as they were. The normalised innovation
//! squared `nu^T S^-1 nu` is published per update and, with a gate, an update
//! whose NIS exceeds the gate is rejected, counted and reported.

use nalgebra::{Cholesky, RealField, SMatrix, SVector};

use crate::math::lit;

/// Why a Kalman filter step failed (state and covariance unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum KfError {
    /// The measurement, its matrix, its noise or the process noise holds a
    /// NaN or an infinity.
    NonFiniteInput,
    /// The innovation covariance `S = H P H^T + R` is not positive definite
    /// (its Cholesky factorisation failed).
    SingularInnovation,
    /// The updated (or initial, or predicted) covariance is not finite or not
    /// positive definite.
    NotPositiveDefinite,
}

impl core::fmt::Display for KfError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFiniteInput => f.write_str("non-finite Kalman filter input"),
            Self::SingularInnovation => f.write_str("innovation covariance not positive definite"),
            Self::NotPositiveDefinite => f.write_str("covariance not positive definite"),
        }
    }
}

/// What one update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateReport<T> {
    /// Normalised innovation squared `nu^T S^-1 nu` (chi-square with M dof
    /// when the filter is consistent).
    pub nis: T,
    /// `nis / gate` when a gate was given (above 1 means rejected).
    pub test_ratio: Option<T>,
    /// False when the gate rejected the update (state unchanged).
    pub accepted: bool,
}

/// Counters of a filter's updates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct KfCounters {
    /// Updates applied.
    pub accepted: u32,
    /// Updates rejected by the innovation gate.
    pub rejected_gate: u32,
    /// Updates (or predictions) that failed with an error.
    pub errors: u32,
}

impl KfCounters {
    /// Count one update's outcome: accepted, gated (`Some(false)`) or
    /// failed (`None`).
    pub(super) fn count(&mut self, accepted: Option<bool>) {
        let c = match accepted {
            Some(true) => &mut self.accepted,
            Some(false) => &mut self.rejected_gate,
            None => &mut self.errors,
        };
        *c = c.saturating_add(1);
    }
}

/// A measurement update's inputs (`z`, `H`, `R` and the gate) all finite:
/// the check both filters make before they touch their state.
pub(super) fn update_inputs_finite<T: RealField + Copy, const N: usize, const M: usize>(
    z: &SVector<T, M>,
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
    gate: Option<T>,
) -> bool {
    all_finite(z) && all_finite(h) && all_finite(r) && gate.is_none_or(|g| g.is_finite())
}

/// `P` symmetric positive definite: its UD factors exist with every
/// `d_j > 0` (the same test as a Cholesky factorisation, by
/// [`super::ud_factor::factor`], written with no indexing that could panic:
/// nalgebra's Cholesky of the 15-state triangle model kept a
/// dimension assertion, and so a panic, in the f64 flight build).
fn positive_definite<T: RealField + Copy, const N: usize>(p: &SMatrix<T, N, N>) -> bool {
    super::ud_factor::factor(p).is_some()
}

/// `(m + m^T) / 2`.
fn symmetrised<T: RealField + Copy, const N: usize>(m: &SMatrix<T, N, N>) -> SMatrix<T, N, N> {
    (m + m.transpose()) * lit::<T>(0.5)
}

/// Over the storage as one slice: the matrix iterator's per-entry stride
/// logic cost more than the test (about 1,500 host instructions a control
/// step in the estimator).
pub(super) fn all_finite<T: RealField + Copy, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
) -> bool {
    m.as_slice().iter().all(|v| v.is_finite())
}

/// Joseph-form covariance update, eq. 48: `(I - K H) P (I - K H)^T + K R
/// K^T`, with the products associated so that no N x N x N product is
/// formed: `(I - K H) P = P - K (P H^T)^T` (P symmetric, `P H^T` is already
/// at hand from the gain) and `X (I - K H)^T = X - (X H^T) K^T`. The same
/// expression term for term (it does not use the optimal-gain identity
/// that turns it into `(I - K H) P`), so it keeps the Joseph form's
/// robustness to gain error; about a third of the multiplications for N =
/// 9, M = 3.
fn joseph<T: RealField + Copy, const N: usize, const M: usize>(
    p: &SMatrix<T, N, N>,
    pht: &SMatrix<T, N, M>,
    k: &SMatrix<T, N, M>,
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
) -> SMatrix<T, N, N> {
    let ikh_p = p - k * pht.transpose();
    let x_ht = ikh_p * h.transpose();
    ikh_p - x_ht * k.transpose() + k * (r * k.transpose())
}

/// A Kalman filter over a constant state of size `N`; the measurement size
/// `M` is chosen per update.
#[derive(Debug, Clone)]
pub struct ConstantKf<T: RealField + Copy, const N: usize> {
    x: SVector<T, N>,
    p: SMatrix<T, N, N>,
    counters: KfCounters,
    last: Option<UpdateReport<T>>,
    /// Updates the gate rejected since the last accepted one (or the last
    /// re-opening): what a model's lock-out recovery watches.
    gated_in_a_row: u16,
}

impl<T: RealField + Copy, const N: usize> ConstantKf<T, N> {
    /// A filter at `x0` with covariance `p0` (finite, positive definite).
    pub fn new(x0: SVector<T, N>, p0: SMatrix<T, N, N>) -> Result<Self, KfError> {
        let mut f = Self::blank();
        f.init(x0, p0)?;
        Ok(f)
    }

    /// Zero state and covariance: only a place for [`ConstantKf::init`]
    /// to fill (a model built in place starts from it).
    pub(crate) fn blank() -> Self {
        Self {
            x: SVector::zeros(),
            p: SMatrix::zeros(),
            counters: KfCounters::default(),
            last: None,
            gated_in_a_row: 0,
        }
    }

    /// [`ConstantKf::new`] in place; on an error `self` is left as it was.
    pub(crate) fn init(&mut self, x0: SVector<T, N>, p0: SMatrix<T, N, N>) -> Result<(), KfError> {
        if !all_finite(&x0) || !all_finite(&p0) {
            return Err(KfError::NonFiniteInput);
        }
        let p = symmetrised(&p0);
        if !positive_definite(&p) {
            return Err(KfError::NotPositiveDefinite);
        }
        self.x = x0;
        self.p = p;
        self.counters = KfCounters::default();
        self.last = None;
        self.gated_in_a_row = 0;
        Ok(())
    }

    /// Forget what the filter has learnt about the states
    /// `first..first + variances.len()`: their rows and columns of the
    /// covariance are cleared and their variances set to `variances` (a
    /// prior), the estimate and the other states kept. The covariance stays
    /// symmetric and positive definite (block-diagonal in these states).
    /// The run of gated updates starts again from zero.
    pub fn reopen_states(&mut self, first: usize, variances: &[T]) {
        self.gated_in_a_row = 0;
        for (k, v) in variances.iter().enumerate() {
            let i = first + k;
            for j in 0..N {
                if let Some(p) = self.p.get_mut((i, j)) {
                    *p = T::zero();
                }
                if let Some(p) = self.p.get_mut((j, i)) {
                    *p = T::zero();
                }
            }
            if let Some(p) = self.p.get_mut((i, i)) {
                *p = *v;
            }
        }
    }

    /// The state estimate.
    pub fn state(&self) -> &SVector<T, N> {
        &self.x
    }

    /// The state covariance.
    pub fn covariance(&self) -> &SMatrix<T, N, N> {
        &self.p
    }

    /// Update counters.
    pub fn counters(&self) -> KfCounters {
        self.counters
    }

    /// The report of the last update that did not fail.
    pub fn last_report(&self) -> Option<UpdateReport<T>> {
        self.last
    }

    /// Updates the gate rejected in a row, up to now (a failed update
    /// neither extends nor ends the run).
    pub fn gated_in_a_row(&self) -> u16 {
        self.gated_in_a_row
    }

    /// Prediction, eqs. 42 and 45 with `F = I`: `x` unchanged, `P + Q`.
    pub fn predict(&mut self, q: &SMatrix<T, N, N>) -> Result<(), KfError> {
        if !all_finite(q) {
            self.counters.errors = self.counters.errors.saturating_add(1);
            return Err(KfError::NonFiniteInput);
        }
        let p = symmetrised(&(self.p + q));
        if !all_finite(&p) || !positive_definite(&p) {
            self.counters.errors = self.counters.errors.saturating_add(1);
            return Err(KfError::NotPositiveDefinite);
        }
        self.p = p;
        Ok(())
    }

    /// Prediction of a state that moves (eqs. 42 and 45 in full):
    /// `x' = Phi x + u`, `P' = Phi P Phi^T + Q`. On failure nothing changes.
    /// Only symmetrised and checked finite, not factorised: it runs every
    /// step, and the update that follows factorises the innovation anyway.
    pub fn propagate(
        &mut self,
        phi: &SMatrix<T, N, N>,
        u: &SVector<T, N>,
        q: &SMatrix<T, N, N>,
    ) -> Result<(), KfError> {
        let x = phi * self.x + u;
        let p = symmetrised(&(phi * self.p * phi.transpose() + q));
        if !all_finite(&x) || !all_finite(&p) {
            self.counters.errors = self.counters.errors.saturating_add(1);
            return Err(KfError::NonFiniteInput);
        }
        self.x = x;
        self.p = p;
        Ok(())
    }

    /// Prediction with a diagonal process noise `q_diag` (each >= 0). Adding
    /// a non-negative diagonal keeps a symmetric positive-definite P so, so
    /// unlike [`Self::predict`] it needs no factorisation: it runs every
    /// control step.
    pub fn predict_diagonal(&mut self, q_diag: &SVector<T, N>) -> Result<(), KfError> {
        if !q_diag.iter().all(|q| q.is_finite() && *q >= T::zero()) {
            self.counters.errors = self.counters.errors.saturating_add(1);
            return Err(KfError::NonFiniteInput);
        }
        for (i, q) in q_diag.iter().enumerate() {
            if let Some(v) = self.p.get_mut((i, i)) {
                *v += *q;
            }
        }
        Ok(())
    }

    /// Measurement update with `z = H x + v`, `v ~ N(0, R)` (eqs. 43-48),
    /// rejected when `gate` is given and the NIS exceeds it.
    pub fn update<const M: usize>(
        &mut self,
        z: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        gate: Option<T>,
    ) -> Result<UpdateReport<T>, KfError> {
        self.update_with_gain(z, h, r, gate).map(|(rep, _)| rep)
    }

    /// [`Self::update`], also returning the gain `K` of an accepted update
    /// (`None` when gated), for what must follow the filter's corrections
    /// (the consider sensitivity of [`super::consider`]).
    pub fn update_with_gain<const M: usize>(
        &mut self,
        z: &SVector<T, M>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        gate: Option<T>,
    ) -> Result<(UpdateReport<T>, Option<SMatrix<T, N, M>>), KfError> {
        let result = self.try_update(z, h, r, gate);
        self.counters
            .count(result.as_ref().ok().map(|(rep, _)| rep.accepted));
        if let Ok((rep, _)) = &result {
            self.gated_in_a_row = if rep.accepted {
                0
            } else {
                self.gated_in_a_row.saturating_add(1)
            };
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
    ) -> Result<(UpdateReport<T>, Option<SMatrix<T, N, M>>), KfError> {
        if !update_inputs_finite(z, h, r, gate) {
            return Err(KfError::NonFiniteInput);
        }
        // Eq. 44: predicted measurement; innovation and its covariance.
        let nu = z - h * self.x;
        let pht = self.p * h.transpose();
        let s = symmetrised(&(h * pht + r));
        let chol = Cholesky::new(s).ok_or(KfError::SingularInnovation)?;
        let nis = nu.dot(&chol.solve(&nu));
        if !nis.is_finite() {
            return Err(KfError::SingularInnovation);
        }
        let test_ratio = gate.map(|g| nis / g);
        if gate.is_some_and(|g| nis > g) {
            return Ok((
                UpdateReport {
                    nis,
                    test_ratio,
                    accepted: false,
                },
                None,
            ));
        }
        // Eq. 46: K = P H^T S^-1 = (S^-1 H P)^T since P and S are symmetric.
        let k: SMatrix<T, N, M> = chol.solve(&pht.transpose()).transpose();
        // Eq. 47.
        let x = self.x + k * nu;
        // Eq. 48 (Joseph form), then re-symmetrised.
        let p = symmetrised(&joseph(&self.p, &pht, &k, h, r));
        if !all_finite(&x) || !all_finite(&p) || !positive_definite(&p) {
            return Err(KfError::NotPositiveDefinite);
        }
        self.x = x;
        self.p = p;
        Ok((
            UpdateReport {
                nis,
                test_ratio,
                accepted: true,
            },
            Some(k),
        ))
    }
}
