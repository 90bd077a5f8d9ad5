//! Monte Carlo: many seeds of one scenario, in parallel, from one campaign
//! seed. Run i's seed is derived from the campaign seed and i alone, so any
//! run can be re-run on its own (`comcal run --seed <printed seed>`) and a
//! campaign can be split into shards (`--seed-range A..B`) and merged.

use crate::rng::{fnv1a64, stream};
use crate::scenario::{FswFloat, Scenario};
use crate::sil::{run, ModelSummary, RunOptions, RunSummary, SimError, TiltPair};
use crate::status::RunStatus;
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The seed of run `index` of a campaign.
pub fn run_seed(campaign_seed: u64, index: u64) -> u64 {
    stream(campaign_seed, &format!("montecarlo.run.{index}")).next_u64()
}

/// One run's record, enough to merge shards and re-run it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Index in the campaign.
    pub index: u64,
    /// Its seed.
    pub seed: u64,
    /// Its summary.
    pub summary: RunSummary,
}

/// A shard file: the campaign it belongs to and its runs.
///
/// The scenario is recorded in full, as run: its TOML after every override,
/// with the `seed` field set to the campaign seed (each run's own seed is
/// derived from it). Two shards belong together only if their scenario
/// digests are equal, so duration, offset, thrust noise and float type all
/// count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    /// Scenario name.
    pub scenario: String,
    /// The scenario as run (`Scenario::to_toml`).
    pub scenario_toml: String,
    /// FNV-1a 64 of `scenario_toml`.
    pub scenario_digest: u64,
    /// Float type of the flight software.
    pub fsw_float: FswFloat,
    /// Campaign seed.
    pub campaign_seed: u64,
    /// Runs of this shard.
    pub runs: Vec<RunRecord>,
}

/// A run that produced no valid estimate, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailedRun {
    /// Index in the campaign.
    pub index: u64,
    /// Its seed.
    pub seed: u64,
    /// How it ended.
    pub status: RunStatus,
}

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
            }
        }
        v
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

/// Parse `A..B`.
pub fn parse_range(text: &str) -> Result<(u64, u64), String> {
    let (a, b) = text
        .split_once("..")
        .ok_or_else(|| format!("--seed-range '{text}': expected A..B"))?;
    let a: u64 = a
        .trim()
        .parse()
        .map_err(|_| format!("--seed-range: '{a}' is not a whole number"))?;
    let b: u64 = b
        .trim()
        .parse()
        .map_err(|_| format!("--seed-range: '{b}' is not a whole number"))?;
    if b <= a {
        return Err(format!("--seed-range {a}..{b} is empty"));
    }
    Ok((a, b))
}

/// The scenario as a campaign records it: its seed field is the campaign
/// seed. Returns the TOML text and its digest.
pub fn scenario_record(scenario: &Scenario, campaign_seed: u64) -> Result<(String, u64), SimError> {
    let mut s = scenario.clone();
    s.seed = campaign_seed;
    let text = s.to_toml().map_err(SimError::Scenario)?;
    let digest = fnv1a64(text.as_bytes());
    Ok((text, digest))
}

/// Run indices `range` of a campaign in parallel; `tick` is called after
/// each run.
pub fn campaign(
    scenario: &Scenario,
    campaign_seed: u64,
    range: (u64, u64),
    tick: &(dyn Fn() + Sync),
) -> Result<Shard, SimError> {
    let (scenario_toml, scenario_digest) = scenario_record(scenario, campaign_seed)?;
    let runs: Result<Vec<RunRecord>, SimError> = (range.0..range.1)
        .into_par_iter()
        .map(|index| {
            let mut s = scenario.clone();
            s.seed = run_seed(campaign_seed, index);
            let r = run(&s, &RunOptions::default());
            tick();
            r.map(|r| RunRecord {
                index,
                seed: s.seed,
                summary: r.summary,
            })
        })
        .collect();
    Ok(Shard {
        scenario: scenario.name.clone(),
        scenario_toml,
        scenario_digest,
        fsw_float: scenario.onboard.float,
        campaign_seed,
        runs: runs?,
    })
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
        errors: error_stats(&ok),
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

/// Why shards cannot be merged. `file` names the shard as given.
#[derive(Debug, Clone, PartialEq)]
pub enum MergeError {
    /// No shard at all.
    NoShards,
    /// The shards hold no run.
    NoRuns,
    /// A shard's recorded digest is not the digest of its recorded scenario.
    DigestCorrupt {
        /// The shard.
        file: String,
        /// Recorded digest.
        recorded: u64,
        /// Digest of the recorded scenario text.
        computed: u64,
    },
    /// A shard's campaign seed differs from the first shard's.
    CampaignSeed {
        /// The shard.
        file: String,
        /// Its campaign seed.
        seed: u64,
        /// The first shard.
        first_file: String,
        /// The first shard's campaign seed.
        first_seed: u64,
    },
    /// A shard's flight-software float type differs from the first shard's.
    Float {
        /// The shard.
        file: String,
        /// Its float type.
        float: FswFloat,
        /// The first shard.
        first_file: String,
        /// The first shard's float type.
        first_float: FswFloat,
    },
    /// A shard ran a different scenario (digests differ).
    Scenario {
        /// The shard.
        file: String,
        /// The first shard.
        first_file: String,
        /// What differs, `key: first vs this` (at most a few keys).
        differences: Vec<String>,
    },
    /// A run's seed is not the one the campaign derives for its index.
    ForgedSeed {
        /// The shard.
        file: String,
        /// The run's index.
        index: u64,
        /// The seed it carries.
        seed: u64,
        /// `run_seed(campaign_seed, index)`.
        expected: u64,
    },
    /// A run index appears twice.
    Duplicate {
        /// The run's index.
        index: u64,
        /// The shard it appears in first.
        first_file: String,
        /// The shard it appears in again.
        file: String,
    },
    /// The merged indices are not 0..N without gaps.
    Gap {
        /// Missing index ranges `[a, b)` up to the largest index present.
        missing: Vec<(u64, u64)>,
        /// Largest index present.
        largest: u64,
    },
}

fn ranges(missing: &[(u64, u64)]) -> String {
    let mut parts: Vec<String> = missing
        .iter()
        .take(5)
        .map(|&(a, b)| {
            if b == a + 1 {
                a.to_string()
            } else {
                format!("{a}..{b}")
            }
        })
        .collect();
    if missing.len() > 5 {
        parts.push(format!("and {} more ranges", missing.len() - 5));
    }
    parts.join(", ")
}

impl std::fmt::Display for MergeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoShards => f.write_str("montecarlo-merge: no shard files"),
            Self::NoRuns => f.write_str("montecarlo-merge: the shards hold no runs: nothing to merge"),
            Self::DigestCorrupt {
                file,
                recorded,
                computed,
            } => write!(
                f,
                "{file}: scenario digest {recorded:#018x} is not the digest of its scenario ({computed:#018x}): damaged or edited shard"
            ),
            Self::CampaignSeed {
                file,
                seed,
                first_file,
                first_seed,
            } => write!(
                f,
                "{file}: campaign seed {seed} differs from {first_file} (campaign seed {first_seed}): not the same campaign"
            ),
            Self::Float {
                file,
                float,
                first_file,
                first_float,
            } => write!(
                f,
                "{file}: flight software float type {float} differs from {first_file} ({first_float}): not the same campaign"
            ),
            Self::Scenario {
                file,
                first_file,
                differences,
            } => {
                write!(
                    f,
                    "{file}: scenario differs from {first_file}: not the same campaign"
                )?;
                if differences.is_empty() {
                    f.write_str(" (scenario text differs)")
                } else {
                    write!(f, " ({}: {first_file} vs {file})", differences.join("; "))
                }
            }
            Self::ForgedSeed {
                file,
                index,
                seed,
                expected,
            } => write!(
                f,
                "{file}: run {index} has seed {seed}, but the campaign derives {expected} for it: not a run of this campaign"
            ),
            Self::Duplicate {
                index,
                first_file,
                file,
            } => {
                if file == first_file {
                    write!(f, "{file}: run {index} appears twice")
                } else {
                    write!(f, "run {index} appears in both {first_file} and {file}")
                }
            }
            Self::Gap { missing, largest } => write!(
                f,
                "the merged runs must be indices 0..{} without gaps; missing: {}",
                largest + 1,
                ranges(missing)
            ),
        }
    }
}

impl std::error::Error for MergeError {}

/// The keys whose values differ between two scenario TOML texts, as
/// `key: a vs b`, at most `limit` of them.
fn toml_differences(a: &str, b: &str, limit: usize) -> Vec<String> {
    fn walk(path: &str, a: &toml::Value, b: &toml::Value, out: &mut Vec<String>) {
        match (a, b) {
            (toml::Value::Table(x), toml::Value::Table(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(&p, u, v, out),
                        (u, v) => out.push(format!(
                            "{p}: {} vs {}",
                            u.map_or("absent".into(), ToString::to_string),
                            v.map_or("absent".into(), ToString::to_string)
                        )),
                    }
                }
            }
            (x, y) if x != y => out.push(format!("{path}: {x} vs {y}")),
            _ => {}
        }
    }
    let (Ok(x), Ok(y)) = (a.parse::<toml::Table>(), b.parse::<toml::Table>()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    walk("", &toml::Value::Table(x), &toml::Value::Table(y), &mut out);
    if out.len() > limit {
        let more = out.len() - limit;
        out.truncate(limit);
        out.push(format!("and {more} more"));
    }
    out
}

/// Merge shards of one campaign, each with the name of its file. Refuses
/// shards of another scenario (any field, float type included) or campaign
/// seed, runs whose seed the campaign does not derive, duplicates, gaps and
/// an empty set; the statistics then equal the unsharded campaign's.
pub fn merge(shards: &[(String, Shard)]) -> Result<McStats, MergeError> {
    let (first_file, first) = shards.first().ok_or(MergeError::NoShards)?;
    let mut runs: Vec<(&str, &RunRecord)> = Vec::new();
    for (file, s) in shards {
        let computed = fnv1a64(s.scenario_toml.as_bytes());
        if computed != s.scenario_digest {
            return Err(MergeError::DigestCorrupt {
                file: file.clone(),
                recorded: s.scenario_digest,
                computed,
            });
        }
        if s.campaign_seed != first.campaign_seed {
            return Err(MergeError::CampaignSeed {
                file: file.clone(),
                seed: s.campaign_seed,
                first_file: first_file.clone(),
                first_seed: first.campaign_seed,
            });
        }
        if s.fsw_float != first.fsw_float {
            return Err(MergeError::Float {
                file: file.clone(),
                float: s.fsw_float,
                first_file: first_file.clone(),
                first_float: first.fsw_float,
            });
        }
        if s.scenario_digest != first.scenario_digest || s.scenario != first.scenario {
            return Err(MergeError::Scenario {
                file: file.clone(),
                first_file: first_file.clone(),
                differences: toml_differences(&first.scenario_toml, &s.scenario_toml, 4),
            });
        }
        for r in &s.runs {
            let expected = run_seed(s.campaign_seed, r.index);
            if r.seed != expected || r.summary.seed != expected {
                return Err(MergeError::ForgedSeed {
                    file: file.clone(),
                    index: r.index,
                    seed: if r.seed == expected {
                        r.summary.seed
                    } else {
                        r.seed
                    },
                    expected,
                });
            }
            runs.push((file, r));
        }
    }
    runs.sort_by_key(|(_, r)| r.index);
    if let Some(w) = runs.windows(2).find(|w| w[0].1.index == w[1].1.index) {
        return Err(MergeError::Duplicate {
            index: w[0].1.index,
            first_file: w[0].0.to_string(),
            file: w[1].0.to_string(),
        });
    }
    let Some(last) = runs.last() else {
        return Err(MergeError::NoRuns);
    };
    let largest = last.1.index;
    let mut missing = Vec::new();
    let mut next = 0;
    for (_, r) in &runs {
        if r.index > next {
            missing.push((next, r.index));
        }
        next = r.index + 1;
    }
    if !missing.is_empty() {
        return Err(MergeError::Gap { missing, largest });
    }
    let runs: Vec<RunRecord> = runs.into_iter().map(|(_, r)| r.clone()).collect();
    Ok(stats(&first.scenario, first.campaign_seed, &runs))
}

/// A shard file that cannot be read or written.
#[derive(Debug)]
pub enum ShardFileError {
    /// The output cannot be created there (checked before any run).
    NotWritable {
        /// The shard path asked for.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The output path is a directory.
    IsDirectory {
        /// The shard path asked for.
        path: PathBuf,
    },
    /// Writing or renaming the shard failed.
    Write {
        /// The shard path asked for.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Serialising the shard failed.
    Encode {
        /// The shard path asked for.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
    /// A shard file cannot be read.
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A file is not a shard (or one from before scenarios were recorded).
    Parse {
        /// The file.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
}

impl std::fmt::Display for ShardFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotWritable { path, source } => write!(
                f,
                "--out {}: cannot write a shard there ({source}); nothing was simulated",
                path.display()
            ),
            Self::IsDirectory { path } => write!(
                f,
                "--out {}: is a directory; give the shard's file name; nothing was simulated",
                path.display()
            ),
            Self::Write { path, source } => {
                write!(f, "{}: writing the shard failed: {source}", path.display())
            }
            Self::Encode { path, source } => {
                write!(f, "{}: encoding the shard failed: {source}", path.display())
            }
            Self::Read { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Parse { path, source } => write!(
                f,
                "{}: not a shard file of this comcal version: {source}",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ShardFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::NotWritable { source, .. }
            | Self::Write { source, .. }
            | Self::Read { source, .. } => Some(source),
            Self::Encode { source, .. } | Self::Parse { source, .. } => Some(source),
            Self::IsDirectory { .. } => None,
        }
    }
}

/// A shard output reserved before the campaign runs: its temporary sibling
/// is created (so a missing or read-only directory fails at once) and renamed
/// onto the asked-for path only when the shard is complete. Dropped without
/// `commit`, the temporary file is removed.
#[derive(Debug)]
pub struct PendingShard {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<File>,
}

impl PendingShard {
    /// Reserve `path`: fails if its directory is missing or not writable, or
    /// if `path` is a directory.
    pub fn reserve(path: &Path) -> Result<Self, ShardFileError> {
        if path.is_dir() {
            return Err(ShardFileError::IsDirectory { path: path.into() });
        }
        let name = path
            .file_name()
            .map_or_else(|| "shard".into(), |n| n.to_string_lossy().into_owned());
        let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|source| ShardFileError::NotWritable {
                path: path.into(),
                source,
            })?;
        Ok(Self {
            path: path.into(),
            tmp,
            file: Some(file),
        })
    }

    /// The path the shard goes to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write the shard to the temporary file and rename it into place.
    pub fn commit(mut self, shard: &Shard) -> Result<(), ShardFileError> {
        let path = self.path.clone();
        let write = |source| ShardFileError::Write {
            path: path.clone(),
            source,
        };
        let text =
            serde_json::to_string_pretty(shard).map_err(|source| ShardFileError::Encode {
                path: path.clone(),
                source,
            })?;
        let Some(mut file) = self.file.take() else {
            return Err(write(std::io::Error::other("shard already written")));
        };
        file.write_all(text.as_bytes()).map_err(write)?;
        file.sync_all().map_err(write)?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(write)?;
        self.tmp = PathBuf::new();
        Ok(())
    }
}

impl Drop for PendingShard {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Read a shard file.
pub fn read_shard(path: &Path) -> Result<Shard, ShardFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| ShardFileError::Read {
        path: path.into(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| ShardFileError::Parse {
        path: path.into(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_depend_on_campaign_and_index_only() {
        assert_eq!(run_seed(7, 3), run_seed(7, 3));
        assert_ne!(run_seed(7, 3), run_seed(7, 4));
        assert_ne!(run_seed(7, 3), run_seed(8, 3));
    }

    #[test]
    fn ranges_parse_and_reject_nonsense() {
        assert_eq!(parse_range("0..10"), Ok((0, 10)));
        assert!(parse_range("5..5").is_err());
        assert!(parse_range("a..b").is_err());
        assert!(parse_range("7").is_err());
    }

    fn rec(index: u64, e: f64, s: f64) -> RunRecord {
        let seed = run_seed(1, index);
        RunRecord {
            index,
            seed,
            summary: RunSummary {
                seed,
                error_um: [e, -e, 0.0],
                sigma_um: [s; 3],
                ..RunSummary::default()
            },
        }
    }

    fn failed(index: u64, status: RunStatus) -> RunRecord {
        let mut r = rec(index, 1e6, 1e-3);
        r.summary.status = status;
        r.summary.max_tilt_nrad.primary = 1e9;
        r.summary.frames_rejected = 1000;
        r
    }

    fn shard(runs: &[RunRecord]) -> Shard {
        let mut s = crate::scenario::paper();
        s.duration_s = 5.0;
        let (scenario_toml, scenario_digest) = scenario_record(&s, 1).unwrap_or_default();
        Shard {
            scenario: s.name.clone(),
            scenario_toml,
            scenario_digest,
            fsw_float: s.onboard.float,
            campaign_seed: 1,
            runs: runs.to_vec(),
        }
    }

    fn named(shards: &[Shard]) -> Vec<(String, Shard)> {
        shards
            .iter()
            .enumerate()
            .map(|(i, s)| (format!("shard{i}.json"), s.clone()))
            .collect()
    }

    #[test]
    fn stats_match_hand_computation() {
        let runs = [rec(0, 3.0, 2.0), rec(1, -1.0, 2.0)];
        let st = stats("x", 1, &runs);
        let Some(e) = st.errors else {
            unreachable!("two ok runs have statistics")
        };
        assert_eq!(e.mean_error_um, [1.0, -1.0, 0.0]);
        assert!((e.rms_error_axis_um[0] - 5.0_f64.sqrt()).abs() < 1e-12);
        assert!((e.rms_error_um - (10.0_f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(e.runs_within_3_sigma, 2);
        assert_eq!((st.runs, st.runs_ok, st.runs_failed), (2, 2, 0));
    }

    #[test]
    fn the_bound_statistics_match_hand_computation() {
        let mut runs = [rec(0, 3.0, 2.0), rec(1, -1.0, 2.0)];
        runs[0].summary.bound_um = [1.0, 2.0, 3.0];
        runs[1].summary.bound_um = [3.0, 2.0, 1.0];
        let Some(e) = stats("x", 1, &runs).errors else {
            unreachable!("two ok runs have statistics")
        };
        assert_eq!(e.mean_bound_um, [2.0, 2.0, 2.0]);
        // (1 + 4 + 9 + 9 + 4 + 1) / 6 squared bounds.
        assert!((e.bound_rms_um - (28.0_f64 / 6.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn failed_runs_are_counted_apart_and_never_averaged() {
        let ok = [rec(0, 3.0, 2.0), rec(2, -1.0, 2.0)];
        let runs = [
            ok[0].clone(),
            failed(1, RunStatus::NoEstimate("no update".into())),
            ok[1].clone(),
            failed(3, RunStatus::ConfigRefused("bad layout".into())),
            failed(4, RunStatus::NoEstimate("no update".into())),
        ];
        let st = stats("x", 1, &runs);
        assert_eq!((st.runs, st.runs_ok, st.runs_failed), (5, 2, 3));
        assert_eq!(st.failed_by_status.get("no_estimate"), Some(&2));
        assert_eq!(st.failed_by_status.get("config_refused"), Some(&1));
        let idx: Vec<u64> = st.failed_runs.iter().map(|f| f.index).collect();
        assert_eq!(idx, [1, 3, 4]);
        assert_eq!(st.failed_runs[1].status.name(), "config_refused");
        assert_eq!(st.failed_runs[0].seed, run_seed(1, 1));
        // The statistics are exactly those of the ok runs alone.
        assert_eq!(st.errors, stats("x", 1, &ok).errors);
        let Some(e) = st.errors else {
            unreachable!("two ok runs have statistics")
        };
        assert_eq!(e.runs_within_3_sigma, 2);
        assert_eq!(e.max_tilt_nrad.primary, 0.0);
        assert_eq!(e.frames_rejected, 0);
    }

    #[test]
    fn no_ok_run_has_no_statistics() {
        let st = stats("x", 1, &[failed(0, RunStatus::TruthNonFinite("t".into()))]);
        assert_eq!(st.errors, None);
        assert_eq!((st.runs, st.runs_ok, st.runs_failed), (1, 0, 1));
        let v = serde_json::to_value(&st).unwrap_or_default();
        assert!(v.get("rms_error_um").is_none(), "{v}");
        assert_eq!(v["runs_failed"], 1);
    }

    #[test]
    fn merge_equals_unsharded_and_keeps_the_failure_accounting() {
        let all = [
            rec(0, 1.0, 1.0),
            failed(1, RunStatus::NoEstimate("n".into())),
            rec(2, 2.0, 1.0),
            rec(3, -4.0, 1.0),
        ];
        let (a, b) = (shard(&all[..2]), shard(&all[2..]));
        assert_eq!(merge(&named(&[b, a])), Ok(stats("paper", 1, &all)));
    }

    #[test]
    fn merge_refuses_what_does_not_belong_together() {
        let all = [rec(0, 1.0, 1.0), rec(1, 2.0, 1.0), rec(2, -4.0, 1.0)];
        let (a, b) = (shard(&all[..2]), shard(&all[2..]));
        assert!(matches!(
            merge(&named(&[a.clone(), a.clone()])),
            Err(MergeError::Duplicate { index: 0, .. })
        ));
        assert!(matches!(
            merge(&named(&[shard(&all[..1]), b.clone()])),
            Err(MergeError::Gap { .. })
        ));
        assert_eq!(merge(&[]), Err(MergeError::NoShards));
        assert_eq!(merge(&named(&[shard(&[])])), Err(MergeError::NoRuns));
        let mut c = b.clone();
        c.campaign_seed = 2;
        assert!(matches!(
            merge(&named(&[a.clone(), c])),
            Err(MergeError::CampaignSeed { .. })
        ));
        let mut c = b.clone();
        c.runs[0].seed ^= 1;
        assert!(matches!(
            merge(&named(&[a.clone(), c])),
            Err(MergeError::ForgedSeed { index: 2, .. })
        ));
        let mut c = b.clone();
        c.scenario_toml = c
            .scenario_toml
            .replace("duration_s = 5.0", "duration_s = 6.0");
        assert!(matches!(
            merge(&named(&[a.clone(), c.clone()])),
            Err(MergeError::DigestCorrupt { .. })
        ));
        c.scenario_digest = fnv1a64(c.scenario_toml.as_bytes());
        let Err(e) = merge(&named(&[a, c])) else {
            unreachable!("a different duration is refused")
        };
        let text = e.to_string();
        assert!(text.contains("shard1.json"), "{text}");
        assert!(text.contains("duration_s: 5.0 vs 6.0"), "{text}");
    }
}
