//! Outlier rejection, paper eqs. 55-57: the Mahalanobis distance of each
//! result against the mean (eq. 55) and covariance (eq. 56) of the buffered
//! results of both models, rejected when its square exceeds the chi-square
//! critical value for the chosen significance and degrees of freedom.
//!
//! The paper works on the whole data set after the fact; on board the
//! reference set is a bounded ring buffer of the most recent *accepted*
//! results (a rejected result does not enter the reference, so one outlier
//! cannot widen the covariance that judges the next). Until the buffer holds
//! `min_samples` results every result is accepted (warm-up).
//!
//! Where it is used: on the per-sample-inversion results in the
//! paper-literal mode. In the default mode each measurement goes into a
//! recursive filter and the filter's innovation gate is the outlier test:
//! the squared Mahalanobis distance of the measurement against the filter's
//! predicted mean `H x` and covariance `S = H P H^T + R`, compared with the
//! same chi-square critical value (see `kf`). That test uses the known
//! measurement noise instead of a sample covariance, and judges each raw
//! measurement before it can bias the estimate.

use heapless::Deque;
use nalgebra::{Cholesky, Matrix3, RealField, Vector3};

/// Capacity of the ring buffer of results.
pub const OUTLIER_CAPACITY: usize = protocol::validate::MAX_OUTLIER_WINDOW as usize;

/// The verdict on one result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OutlierVerdict<T> {
    /// Not enough buffered results yet: accepted untested.
    WarmUp,
    /// Accepted; squared Mahalanobis distance.
    Accepted(T),
    /// Rejected; squared Mahalanobis distance.
    Rejected(T),
}

/// Why a result could not be tested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum OutlierError {
    /// The result is not finite.
    NonFinite,
    /// The buffered results' covariance (eq. 56) is singular.
    SingularCovariance,
}

/// Mean of the buffered results, eq. 55.
pub fn sample_mean<'a, T: RealField + Copy>(
    items: impl Iterator<Item = &'a Vector3<T>>,
) -> Option<Vector3<T>> {
    let mut n = T::zero();
    let mut sum = Vector3::zeros();
    for c in items {
        sum += c;
        n += T::one();
    }
    (n > T::zero()).then(|| sum / n)
}

/// Unbiased covariance of the buffered results about `mu`, eq. 56.
pub fn sample_covariance<'a, T: RealField + Copy>(
    items: impl Iterator<Item = &'a Vector3<T>>,
    mu: &Vector3<T>,
) -> Option<Matrix3<T>> {
    let mut n = T::zero();
    let mut s = Matrix3::zeros();
    for c in items {
        let e = c - mu;
        s += e * e.transpose();
        n += T::one();
    }
    (n > T::one()).then(|| s / (n - T::one()))
}

/// Squared Mahalanobis distance `(c - mu)^T S^-1 (c - mu)` (eq. 57 squared).
pub fn mahalanobis_squared<T: RealField + Copy>(
    c: &Vector3<T>,
    mu: &Vector3<T>,
    s: &Matrix3<T>,
) -> Result<T, OutlierError> {
    let chol = Cholesky::new(*s).ok_or(OutlierError::SingularCovariance)?;
    let e = c - mu;
    let d2 = e.dot(&chol.solve(&e));
    if d2.is_finite() {
        Ok(d2)
    } else {
        Err(OutlierError::NonFinite)
    }
}

/// A Mahalanobis outlier test over a bounded buffer of 3-vectors.
#[derive(Debug, Clone)]
pub struct OutlierFilter<T: RealField + Copy> {
    buf: Deque<Vector3<T>, OUTLIER_CAPACITY>,
    window: usize,
    min_samples: usize,
    threshold: T,
    accepted: u32,
    rejected: u32,
    errors: u32,
}

impl<T: RealField + Copy> OutlierFilter<T> {
    /// `threshold` is the chi-square critical value (3 dof); `window` is
    /// clamped to [`OUTLIER_CAPACITY`], `min_samples` to at least 4.
    pub fn new(threshold: T, window: usize, min_samples: usize) -> Self {
        let window = window.clamp(4, OUTLIER_CAPACITY);
        Self {
            buf: Deque::new(),
            window,
            min_samples: min_samples.clamp(4, window),
            threshold,
            accepted: 0,
            rejected: 0,
            errors: 0,
        }
    }

    /// Test `c` against the buffer; an accepted result enters the buffer
    /// (the oldest leaves when full). On a singular buffer covariance the
    /// result is accepted into the buffer (so that the test can recover)
    /// and the error is returned and counted.
    pub fn test(&mut self, c: &Vector3<T>) -> Result<OutlierVerdict<T>, OutlierError> {
        if !c.iter().all(|v| v.is_finite()) {
            self.errors = self.errors.saturating_add(1);
            return Err(OutlierError::NonFinite);
        }
        let verdict = if self.buf.len() < self.min_samples {
            OutlierVerdict::WarmUp
        } else {
            let mu = sample_mean(self.buf.iter()).unwrap_or_else(Vector3::zeros);
            let s = sample_covariance(self.buf.iter(), &mu).unwrap_or_else(Matrix3::zeros);
            match mahalanobis_squared(c, &mu, &s) {
                Ok(d2) if d2 > self.threshold => OutlierVerdict::Rejected(d2),
                Ok(d2) => OutlierVerdict::Accepted(d2),
                Err(e) => {
                    self.errors = self.errors.saturating_add(1);
                    self.push(c);
                    return Err(e);
                }
            }
        };
        match verdict {
            OutlierVerdict::Rejected(_) => self.rejected = self.rejected.saturating_add(1),
            _ => {
                self.accepted = self.accepted.saturating_add(1);
                self.push(c);
            }
        }
        Ok(verdict)
    }

    fn push(&mut self, c: &Vector3<T>) {
        while self.buf.len() >= self.window {
            let _ = self.buf.pop_front();
        }
        let _ = self.buf.push_back(*c);
    }

    /// Results accepted (including warm-up).
    pub fn accepted(&self) -> u32 {
        self.accepted
    }

    /// Results rejected as outliers.
    pub fn rejected(&self) -> u32 {
        self.rejected
    }

    /// Results that could not be tested.
    pub fn errors(&self) -> u32 {
        self.errors
    }

    /// The critical value in use.
    pub fn threshold(&self) -> T {
        self.threshold
    }

    /// Number of buffered results.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// True when the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }
}

impl core::fmt::Display for OutlierError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => f.write_str("outlier test: result not finite"),
            Self::SingularCovariance => f.write_str("outlier test: buffered covariance singular"),
        }
    }
}
