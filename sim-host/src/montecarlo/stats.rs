//! The statistics over a campaign's runs.

use crate::sil::{ModelSummary, RunSummary, TiltPair};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use super::campaign::{FailedRun, RunRecord};
use crate::tilt_histogram::{TiltHistogram, TILT_PERCENTILE};

/// The error statistics, over the runs whose status is ok.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Mean of the fused error per axis, um (a bias shows here).
    pub mean_error_um: [f64; 3],
    /// RMS of the fused error per axis, um.
    pub rms_error_axis_um: [f64; 3],
    /// Mean reported 1-sigma per axis, um (compare with the RMS error).
    pub mean_sigma_um: [f64; 3],
    /// Root of the mean over axes of the squared per-axis RMS, um.
    pub rms_error_um: f64,
    /// Mean Cramer-Rao bound of what was executed per axis, um (compare
    /// with the mean 1-sigma and the RMS error).
    pub mean_bound_um: [f64; 3],
    /// Root of the mean over runs and axes of the squared bound, um: what
    /// `rms_error_um` would be for an efficient estimator.
    pub bound_rms_um: f64,
    /// Worst beam tilt over the ok runs, nrad.
    pub max_tilt_nrad: TiltPair,
    /// Every beam over the ok runs (named by its link, `A->B`; empty from
    /// summaries that predate them).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beams: Vec<BeamStats>,
    /// Ok runs whose fused error was within 3 reported sigma on every axis.
    pub runs_within_3_sigma: u64,
    /// Frames rejected over the ok runs.
    pub frames_rejected: u64,
    /// The accelerometer model alone, over the same ok runs.
    #[serde(default)]
    pub accel_model: ModelStats,
    /// The dynamics model alone, over the same ok runs.
    #[serde(default)]
    pub dynamics_model: ModelStats,
    /// Faults flown and reported over the ok runs (omitted when none was
    /// either).
    #[serde(default, skip_serializing_if = "FaultStats::is_empty")]
    pub faults: FaultStats,
}

/// One beam over the ok runs of a campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct BeamStats {
    /// The beam, `A->B`.
    pub beam: String,
    /// Largest tilt in any run, nrad.
    pub max_tilt_nrad: f64,
    /// Runs in which it went over theta_max.
    pub runs_over_limit: u64,
    /// Samples over theta_max, all runs.
    pub samples_over_limit: u64,
    /// The 99.9th percentile of its tilt over every sample of every run,
    /// nrad (`crate::tilt_histogram`: the upper edge of a 0.01 nrad bin;
    /// absent when a run's record carries no histogram).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p999_tilt_nrad: Option<f64>,
    /// Samples its percentile is over, all runs (0: no histogram).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub samples: u64,
    /// Smallest pointing margin the guard predicted in any run, nrad: the
    /// primary's MPC, which guards the beams the primary sends (`A->`);
    /// absent for the others, whose flight software only holds and
    /// predicts none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_guard_margin_nrad: Option<f64>,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

impl BeamStats {
    /// Every beam of `ok`, in the order of the first run's (the scenario's,
    /// the same in every run).
    fn over(ok: &[&RunSummary]) -> Vec<Self> {
        let Some(first) = ok.first() else {
            return Vec::new();
        };
        let mut v: Vec<Self> = first
            .beams
            .iter()
            .map(|b| Self {
                beam: b.beam.clone(),
                ..Self::default()
            })
            .collect();
        for s in ok {
            for (st, b) in v.iter_mut().zip(&s.beams) {
                st.max_tilt_nrad = st.max_tilt_nrad.max(b.max_tilt_nrad);
                st.runs_over_limit += u64::from(b.samples_over_limit > 0);
                st.samples_over_limit += b.samples_over_limit;
                if b.beam.starts_with("A->") && s.min_margin_nrad.is_finite() {
                    let m = st.min_guard_margin_nrad.unwrap_or(f64::INFINITY);
                    st.min_guard_margin_nrad = Some(m.min(s.min_margin_nrad));
                }
            }
        }
        v
    }

    /// The percentile of every beam from the ok runs' histograms, merged;
    /// none when one of them has no histogram for its beams (a record
    /// that predates them), so that a percentile is never of part of the
    /// samples.
    fn with_percentiles(v: &mut [Self], ok: &[&RunRecord]) {
        let complete = ok
            .iter()
            .all(|r| r.tilt_histograms.len() == r.summary.beams.len());
        if !complete {
            return;
        }
        for (k, st) in v.iter_mut().enumerate() {
            let mut all = TiltHistogram::default();
            for h in ok.iter().filter_map(|r| r.tilt_histograms.get(k)) {
                all.merge(h);
            }
            st.samples = all.samples();
            st.p999_tilt_nrad = all.percentile_nrad(TILT_PERCENTILE, st.max_tilt_nrad);
        }
    }
}

/// Faults over the ok runs of a campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FaultStats {
    /// Runs in which the truth flew a fault.
    pub runs_injected: u64,
    /// Runs in which a flight software reported one.
    pub runs_detected: u64,
    /// Reports per kind and thruster (`thruster_stuck_on 0`, ...).
    pub detected_by_kind: BTreeMap<String, u64>,
    /// Reports detected before the first fault flown started, or in a run
    /// that flew none.
    pub false_alarms: u64,
    /// Detection time after the first fault flown started, over the
    /// reports that were not false alarms: mean and worst, s.
    pub mean_latency_s: f64,
    /// See `mean_latency_s`.
    pub max_latency_s: f64,
    /// Runs with a beam over theta_max.
    pub runs_over_limit: u64,
    /// Samples over it, both spacecraft, all runs.
    pub samples_over_limit: u64,
}

impl FaultStats {
    /// No fault flown or reported.
    pub fn is_empty(&self) -> bool {
        self.runs_injected == 0 && self.runs_detected == 0
    }

    fn over(ok: &[&RunSummary]) -> Self {
        let mut st = Self::default();
        let mut latencies = Vec::new();
        for s in ok {
            let first = s
                .faults
                .injected
                .iter()
                .map(|f| f.start_s)
                .min_by(f64::total_cmp);
            st.runs_injected += u64::from(first.is_some());
            st.runs_detected += u64::from(!s.faults.detected.is_empty());
            st.runs_over_limit += u64::from(s.samples_over_limit > 0);
            st.samples_over_limit += s.samples_over_limit;
            for d in &s.faults.detected {
                let key = match d.thruster {
                    Some(k) => format!("{} {k}", d.kind),
                    None => d.kind.clone(),
                };
                *st.detected_by_kind.entry(key).or_insert(0) += 1;
                match first {
                    Some(t0) if d.detected_s >= t0 => latencies.push(d.detected_s - t0),
                    _ => st.false_alarms += 1,
                }
            }
        }
        if !latencies.is_empty() {
            st.mean_latency_s = latencies.iter().sum::<f64>() / latencies.len() as f64;
            st.max_latency_s = latencies.iter().copied().fold(0.0, f64::max);
        }
        st
    }
}

/// One model's statistics over the ok runs (its own estimate and sigma,
/// not the fused ones).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ModelStats {
    /// RMS error per axis, um.
    pub rms_error_axis_um: [f64; 3],
    /// Root of the mean of the squared per-axis RMS errors, um.
    pub rms_error_um: f64,
    /// Mean reported 1-sigma per axis, um.
    pub mean_sigma_um: [f64; 3],
    /// Ok runs whose error was within 3 of its sigma on every axis.
    pub runs_within_3_sigma: u64,
}

impl ModelStats {
    fn over(ok: &[&RunSummary], pick: fn(&RunSummary) -> &ModelSummary) -> Self {
        let n = ok.len().max(1) as f64;
        let mut ms = [0.0; 3];
        let mut sig = [0.0; 3];
        let mut within = 0;
        for s in ok {
            let m = pick(s);
            for i in 0..3 {
                ms[i] += m.error_um[i] * m.error_um[i] / n;
                sig[i] += m.sigma_um[i] / n;
            }
            if (0..3).all(|i| m.error_um[i].abs() <= 3.0 * m.sigma_um[i]) {
                within += 1;
            }
        }
        Self {
            rms_error_axis_um: ms.map(f64::sqrt),
            rms_error_um: (ms.iter().sum::<f64>() / 3.0).sqrt(),
            mean_sigma_um: sig,
            runs_within_3_sigma: within,
        }
    }
}

/// Campaign statistics (`--json` prints this object).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct McStats {
    /// Scenario name.
    pub scenario: String,
    /// Campaign seed.
    pub seed: u64,
    /// Runs of the campaign, ok and failed.
    pub runs: u64,
    /// Runs whose status is ok: the runs in the statistics.
    pub runs_ok: u64,
    /// Runs without a valid estimate, never in the statistics.
    pub runs_failed: u64,
    /// Failed runs per status name (`config_refused`, `no_estimate`, ...).
    pub failed_by_status: BTreeMap<String, u64>,
    /// The failed runs, by index.
    pub failed_runs: Vec<FailedRun>,
    /// The statistics over the ok runs; absent when no run is ok.
    #[serde(flatten)]
    pub errors: Option<ErrorStats>,
}

/// Statistics over runs: the error statistics over the ok runs only, the
/// others counted apart by status.
pub fn stats(scenario: &str, seed: u64, runs: &[RunRecord]) -> McStats {
    let ok: Vec<&RunSummary> = runs
        .iter()
        .map(|r| &r.summary)
        .filter(|s| s.status.is_ok())
        .collect();
    let mut failed_by_status = BTreeMap::new();
    let mut failed_runs = Vec::new();
    for r in runs.iter().filter(|r| !r.summary.status.is_ok()) {
        *failed_by_status
            .entry(r.summary.status.name().to_string())
            .or_insert(0) += 1;
        failed_runs.push(FailedRun {
            index: r.index,
            seed: r.seed,
            status: r.summary.status.clone(),
        });
    }
    McStats {
        scenario: scenario.to_string(),
        seed,
        runs: runs.len() as u64,
        runs_ok: ok.len() as u64,
        runs_failed: failed_runs.len() as u64,
        failed_by_status,
        failed_runs,
        errors: error_stats(&ok).map(|mut e| {
            let ok: Vec<&RunRecord> = runs.iter().filter(|r| r.summary.status.is_ok()).collect();
            BeamStats::with_percentiles(&mut e.beams, &ok);
            e
        }),
    }
}

/// The error statistics of `ok`, or `None` if it is empty.
fn error_stats(ok: &[&RunSummary]) -> Option<ErrorStats> {
    if ok.is_empty() {
        return None;
    }
    let n = ok.len() as f64;
    let mut mean = [0.0; 3];
    let mut ms = [0.0; 3];
    let mut sig = [0.0; 3];
    let mut bound = [0.0; 3];
    let mut bound_ms = 0.0;
    let mut tilt = TiltPair::default();
    let mut within = 0;
    let mut rejected = 0;
    for s in ok {
        for i in 0..3 {
            mean[i] += s.error_um[i] / n;
            ms[i] += s.error_um[i] * s.error_um[i] / n;
            sig[i] += s.sigma_um[i] / n;
            bound[i] += s.bound_um[i] / n;
            bound_ms += s.bound_um[i] * s.bound_um[i] / (3.0 * n);
        }
        tilt.primary = tilt.primary.max(s.max_tilt_nrad.primary);
        tilt.secondary = tilt.secondary.max(s.max_tilt_nrad.secondary);
        if (0..3).all(|i| s.error_um[i].abs() <= 3.0 * s.sigma_um[i]) {
            within += 1;
        }
        rejected += s.frames_rejected;
    }
    Some(ErrorStats {
        mean_error_um: mean,
        rms_error_axis_um: ms.map(f64::sqrt),
        mean_sigma_um: sig,
        rms_error_um: (ms.iter().sum::<f64>() / 3.0).sqrt(),
        mean_bound_um: bound,
        bound_rms_um: bound_ms.sqrt(),
        max_tilt_nrad: tilt,
        beams: BeamStats::over(ok),
        runs_within_3_sigma: within,
        frames_rejected: rejected,
        accel_model: ModelStats::over(ok, |s| &s.accel_model),
        dynamics_model: ModelStats::over(ok, |s| &s.dynamics_model),
        faults: FaultStats::over(ok),
    })
}
