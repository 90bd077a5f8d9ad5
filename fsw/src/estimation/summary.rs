//! What the estimator reports: each model's estimate with its 1-sigma,
//! covariance and counters, and the fused one.

use nalgebra::{Matrix3, RealField, Vector3};

use super::kf::{KfCounters, UpdateReport};
use crate::math::to_f64;

/// One model's (or the fused) estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelEstimate {
    /// COM offset `d` (body, m).
    pub d_m: [f64; 3],
    /// 1-sigma of each component of `d` (m).
    pub sigma_m: [f64; 3],
    /// Covariance of `d` (m^2).
    pub cov_m2: [[f64; 3]; 3],
    /// Last normalised innovation squared.
    pub last_nis: f64,
    /// Last `nis / gate` (0 without a gate).
    pub last_test_ratio: f64,
    /// Updates accepted.
    pub accepted: u32,
    /// Updates rejected by the innovation gate.
    pub rejected_gate: u32,
    /// Results rejected by the Mahalanobis outlier test.
    pub rejected_outlier: u32,
    /// Updates or per-sample solutions that failed (typed error, counted).
    pub errors: u32,
    /// Times the model's drift states were re-opened after a lock-out (the
    /// accelerometer model's gate rejecting sample after sample).
    pub reopened: u32,
}

/// The estimator's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimateSummary {
    /// Accelerometer model, recursive 9-state filter.
    pub accel: ModelEstimate,
    /// Dynamics model, recursive filter with `H = [F x]`.
    pub dynamics: ModelEstimate,
    /// Per-sample inversion of the accelerometer model (eq. 50) after
    /// outlier rejection and `H = I` preprocessing (paper-literal mode only).
    pub accel_inversion: ModelEstimate,
    /// Per-sample minimum-norm solution of the dynamics model (eq. 52) after
    /// outlier rejection and `H = I` preprocessing (paper-literal mode only).
    pub dynamics_inversion: ModelEstimate,
    /// Fusion (eqs. 53-54) of the recursive pair, or of the inversion pair
    /// in the paper-literal mode.
    pub fused: ModelEstimate,
    /// Health bits ([`super::health`]).
    pub health: u16,
    /// Valid frames processed.
    pub frames: u32,
    /// Frames marked invalid and skipped.
    pub invalid_frames: u32,
}

pub(super) fn mat3_to_f64<T: RealField + Copy>(m: &Matrix3<T>) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m.get((i, j)).map_or(f64::NAN, |x| to_f64(*x));
        }
    }
    out
}

pub(super) fn model_estimate<T: RealField + Copy>(d: &Vector3<T>, p: &Matrix3<T>) -> ModelEstimate {
    let cov = mat3_to_f64(p);
    let mut sigma = [0.0; 3];
    for (i, s) in sigma.iter_mut().enumerate() {
        let v = cov
            .get(i)
            .and_then(|r| r.get(i))
            .copied()
            .unwrap_or(f64::NAN);
        *s = libm::sqrt(v.max(0.0));
    }
    ModelEstimate {
        d_m: crate::math::vec3_to_f64(d),
        sigma_m: sigma,
        cov_m2: cov,
        ..ModelEstimate::default()
    }
}

pub(super) fn with_counters<T: RealField + Copy>(
    mut e: ModelEstimate,
    c: KfCounters,
    last: Option<UpdateReport<T>>,
) -> ModelEstimate {
    e.accepted = c.accepted;
    e.rejected_gate = c.rejected_gate;
    e.errors = c.errors;
    if let Some(r) = last {
        e.last_nis = to_f64(r.nis);
        e.last_test_ratio = r.test_ratio.map_or(0.0, to_f64);
    }
    e
}
