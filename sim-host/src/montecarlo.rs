//! Monte Carlo: many seeds of one scenario, in parallel, from one campaign
//! seed. Run i's seed is derived from the campaign seed and i alone, so any
//! run can be re-run on its own (`comcal run --seed <printed seed>`) and a
//! campaign can be split into shards (`--seed-range A..B`) and merged.

use crate::rng::stream;
use crate::scenario::Scenario;
use crate::sil::{run, RunOptions, RunSummary, SimError, TiltPair};
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    /// Scenario name.
    pub scenario: String,
    /// Campaign seed.
    pub campaign_seed: u64,
    /// Runs of this shard.
    pub runs: Vec<RunRecord>,
}

/// Campaign statistics (`--json` prints this object).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct McStats {
    /// Scenario name.
    pub scenario: String,
    /// Campaign seed.
    pub seed: u64,
    /// Runs in the statistics.
    pub runs: u64,
    /// Mean of the fused error per axis, um (a bias shows here).
    pub mean_error_um: [f64; 3],
    /// RMS of the fused error per axis, um.
    pub rms_error_axis_um: [f64; 3],
    /// Mean reported 1-sigma per axis, um (compare with the RMS error).
    pub mean_sigma_um: [f64; 3],
    /// Root of the mean over axes of the squared per-axis RMS, um.
    pub rms_error_um: f64,
    /// Worst beam tilt over all runs, nrad.
    pub max_tilt_nrad: TiltPair,
    /// Runs whose fused error was within 3 reported sigma on every axis.
    pub runs_within_3_sigma: u64,
    /// Frames rejected over all runs.
    pub frames_rejected: u64,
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

/// Run indices `range` of a campaign in parallel; `tick` is called after
/// each run.
pub fn campaign(
    scenario: &Scenario,
    campaign_seed: u64,
    range: (u64, u64),
    tick: &(dyn Fn() + Sync),
) -> Result<Shard, SimError> {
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
        campaign_seed,
        runs: runs?,
    })
}

/// Statistics over runs.
pub fn stats(scenario: &str, seed: u64, runs: &[RunRecord]) -> McStats {
    let n = runs.len().max(1) as f64;
    let mut mean = [0.0; 3];
    let mut ms = [0.0; 3];
    let mut sig = [0.0; 3];
    let mut tilt = TiltPair::default();
    let mut within = 0;
    let mut rejected = 0;
    for r in runs {
        let s = &r.summary;
        for i in 0..3 {
            mean[i] += s.error_um[i] / n;
            ms[i] += s.error_um[i] * s.error_um[i] / n;
            sig[i] += s.sigma_um[i] / n;
        }
        tilt.primary = tilt.primary.max(s.max_tilt_nrad.primary);
        tilt.secondary = tilt.secondary.max(s.max_tilt_nrad.secondary);
        if (0..3).all(|i| s.error_um[i].abs() <= 3.0 * s.sigma_um[i]) {
            within += 1;
        }
        rejected += s.frames_rejected;
    }
    McStats {
        scenario: scenario.to_string(),
        seed,
        runs: runs.len() as u64,
        mean_error_um: mean,
        rms_error_axis_um: ms.map(f64::sqrt),
        mean_sigma_um: sig,
        rms_error_um: (ms.iter().sum::<f64>() / 3.0).sqrt(),
        max_tilt_nrad: tilt,
        runs_within_3_sigma: within,
        frames_rejected: rejected,
    }
}

/// Merge shards of one campaign; duplicate or foreign runs are errors.
pub fn merge(shards: &[Shard]) -> Result<McStats, String> {
    let first = shards.first().ok_or("no shard files")?;
    let mut runs: Vec<RunRecord> = Vec::new();
    for s in shards {
        if s.scenario != first.scenario || s.campaign_seed != first.campaign_seed {
            return Err(format!(
                "shard of scenario '{}' seed {} does not belong to campaign '{}' seed {}",
                s.scenario, s.campaign_seed, first.scenario, first.campaign_seed
            ));
        }
        runs.extend(s.runs.iter().cloned());
    }
    runs.sort_by_key(|r| r.index);
    if let Some(w) = runs.windows(2).find(|w| w[0].index == w[1].index) {
        return Err(format!("run {} appears in more than one shard", w[0].index));
    }
    Ok(stats(&first.scenario, first.campaign_seed, &runs))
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
        RunRecord {
            index,
            seed: index,
            summary: RunSummary {
                error_um: [e, -e, 0.0],
                sigma_um: [s; 3],
                ..RunSummary::default()
            },
        }
    }

    #[test]
    fn stats_match_hand_computation() {
        let runs = [rec(0, 3.0, 2.0), rec(1, -1.0, 2.0)];
        let st = stats("x", 1, &runs);
        assert_eq!(st.mean_error_um, [1.0, -1.0, 0.0]);
        assert!((st.rms_error_axis_um[0] - 5.0_f64.sqrt()).abs() < 1e-12);
        assert!((st.rms_error_um - (10.0_f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(st.runs_within_3_sigma, 2);
    }

    #[test]
    fn merge_equals_unsharded_and_rejects_overlap() {
        let all = [rec(0, 1.0, 1.0), rec(1, 2.0, 1.0), rec(2, -4.0, 1.0)];
        let a = Shard {
            scenario: "x".into(),
            campaign_seed: 1,
            runs: all[..2].to_vec(),
        };
        let b = Shard {
            scenario: "x".into(),
            campaign_seed: 1,
            runs: all[2..].to_vec(),
        };
        assert_eq!(merge(&[b.clone(), a.clone()]), Ok(stats("x", 1, &all)));
        assert!(merge(&[a.clone(), a.clone()]).is_err());
        let c = Shard {
            campaign_seed: 2,
            ..b
        };
        assert!(merge(&[a, c]).is_err());
    }
}
