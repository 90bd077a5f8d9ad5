//! A campaign: the seed of each run, the records of a shard, the runs
//! in parallel.

use crate::rng::{fnv1a64, stream};
use crate::scenario::{FswFloat, Scenario};
use crate::sil::{run, RunOptions, RunSummary, SimError};
use crate::status::RunStatus;
use crate::tilt_histogram::TiltHistogram;
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The seed of run `index` of a campaign.
pub fn run_seed(campaign_seed: u64, index: u64) -> u64 {
    stream(campaign_seed, &format!("montecarlo.run.{index}")).next_u64()
}

/// One run's record, enough to merge shards and re-run it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// Index in the campaign.
    pub index: u64,
    /// Its seed.
    pub seed: u64,
    /// Its summary.
    pub summary: RunSummary,
    /// Every beam's tilt over every sample, in the order of
    /// `summary.beams` (none from a shard that predates them: the
    /// pointing report then gives no percentile).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tilt_histograms: Vec<TiltHistogram>,
}

/// A shard file: the campaign it belongs to and its runs.
///
/// The scenario is recorded in full, as run: its TOML after every override,
/// with the `seed` field set to the campaign seed (each run's own seed is
/// derived from it). Two shards belong together only if their scenario
/// digests are equal, so duration, offset, thrust noise and float type all
/// count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shard {
    /// The build that wrote it: shards of different builds may differ in
    /// their numerics and are not merged.
    pub build: Build,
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
    /// The run indices asked for, `[A, B)` (`--seed-range A..B`).
    pub seed_range: [u64; 2],
    /// Runs of this shard.
    pub runs: Vec<RunRecord>,
}

/// Which comcal wrote a shard.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Build {
    /// The comcal version (`Cargo.toml`).
    pub comcal_version: String,
    /// The git commit it was built from (`unknown` outside a checkout).
    pub commit: String,
    /// The version of the flight software's frames.
    pub protocol_version: u8,
}

impl Build {
    /// This binary's.
    pub fn this() -> Self {
        Self {
            comcal_version: env!("CARGO_PKG_VERSION").into(),
            commit: env!("COMCAL_GIT_COMMIT").into(),
            protocol_version: protocol::PROTOCOL_VERSION,
        }
    }
}

impl std::fmt::Display for Build {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "comcal {} at commit {}, protocol {}",
            self.comcal_version, self.commit, self.protocol_version
        )
    }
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
                tilt_histograms: r.tilt_histograms,
            })
        })
        .collect();
    Ok(Shard {
        build: Build::this(),
        scenario: scenario.name.clone(),
        scenario_toml,
        scenario_digest,
        fsw_float: scenario.onboard.float,
        campaign_seed,
        seed_range: [range.0, range.1],
        runs: runs?,
    })
}
