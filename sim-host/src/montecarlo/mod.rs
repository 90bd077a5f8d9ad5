//! Monte Carlo: many seeds of one scenario, in parallel, from one campaign
//! seed. Run i's seed is derived from the campaign seed and i alone, so any
//! run can be re-run on its own (`comcal run --seed <printed seed>`) and a
//! campaign can be split into shards (`--seed-range A..B`) and merged.
//!
//! - `campaign`: run seeds, the records of a shard, the runs;
//! - `stats`: the statistics over the runs;
//! - `merge`: shards merged, or refused with why;
//! - `shard_file`: shard files written and read;
//! - `verify`: a shard and its runs checked against themselves.

mod campaign;
mod merge;
mod shard_file;
mod stats;
mod verify;

pub use campaign::{
    campaign, parse_range, run_seed, scenario_record, Build, FailedRun, RunRecord, Shard,
};
pub use merge::{merge, MergeError};
pub use shard_file::{missing_key, parse_shard, read_shard, PendingShard, ShardFileError};
pub use stats::{stats, BeamStats, ErrorStats, FaultStats, McStats, ModelStats};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::fnv1a64;
    use crate::sil::RunSummary;
    use crate::status::RunStatus;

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
            tilt_histograms: Vec::new(),
        }
    }

    fn failed(index: u64, status: RunStatus) -> RunRecord {
        let mut r = rec(index, 1e6, 1e-3);
        r.summary.status = status;
        r.summary.max_tilt_nrad.primary = 1e9;
        r.summary.frames_rejected = 1000;
        r
    }

    fn scenario() -> crate::scenario::Scenario {
        let mut s = crate::scenario::paper();
        s.duration_s = 5.0;
        s
    }

    /// Run `index` of campaign 1 as flown (merge checks every summary
    /// against itself and its scenario, so made-up ones would not do).
    fn flown(index: u64) -> RunRecord {
        let mut s = scenario();
        s.seed = run_seed(1, index);
        let (summary, tilt_histograms) = crate::sil::run(&s, &crate::sil::RunOptions::default())
            .map(|r| (r.summary, r.tilt_histograms))
            .unwrap_or_default();
        RunRecord {
            index,
            seed: s.seed,
            summary,
            tilt_histograms,
        }
    }

    fn shard(runs: &[RunRecord]) -> Shard {
        let s = scenario();
        let (scenario_toml, scenario_digest) = scenario_record(&s, 1).unwrap_or_default();
        let first = runs.iter().map(|r| r.index).min().unwrap_or(0);
        Shard {
            build: Build::this(),
            seed_range: [first, first + runs.len() as u64],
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
        let mut all: Vec<RunRecord> = (0..4).map(flown).collect();
        all[1].summary.status = RunStatus::NoEstimate("n".into());
        let (a, b) = (shard(&all[..2]), shard(&all[2..]));
        assert_eq!(merge(&named(&[b, a])), Ok(stats("paper", 1, &all)));
    }

    /// The pointing report of two shards merged is the one of the whole
    /// campaign: every beam's percentile is of every sample of every run,
    /// and a record keeps its histograms through its file's JSON.
    #[test]
    fn the_pointing_report_of_merged_shards_is_the_whole_campaigns() {
        let all: Vec<RunRecord> = (0..4).map(flown).collect();
        let text = serde_json::to_string(&all[0]).unwrap_or_default();
        assert_eq!(
            serde_json::from_str::<RunRecord>(&text).ok().as_ref(),
            all.first()
        );
        let whole = stats("paper", 1, &all);
        let (a, b) = (shard(&all[..2]), shard(&all[2..]));
        assert_eq!(merge(&named(&[b, a])), Ok(whole.clone()));
        let beams = whole.errors.map(|e| e.beams).unwrap_or_default();
        assert_eq!(beams.len(), 2);
        for (k, b) in beams.iter().enumerate() {
            let mut h = crate::tilt_histogram::TiltHistogram::default();
            for r in &all {
                assert_eq!(r.tilt_histograms.len(), 2);
                h.merge(&r.tilt_histograms[k]);
            }
            assert!(h.samples() >= 4 * 49, "{}", h.samples());
            assert_eq!(b.samples, h.samples());
            assert_eq!(b.p999_tilt_nrad, h.percentile_nrad(0.999, b.max_tilt_nrad));
            let p = b.p999_tilt_nrad.unwrap_or(f64::NAN);
            assert!(
                p > 0.0 && p <= b.max_tilt_nrad,
                "{p} against {}",
                b.max_tilt_nrad
            );
        }
        // One shard whose records predate the histograms: no percentile,
        // rather than one of half the samples.
        let mut old = all.clone();
        old[3].tilt_histograms.clear();
        let e = stats("paper", 1, &old)
            .errors
            .map(|e| e.beams)
            .unwrap_or_default();
        assert!(e
            .iter()
            .all(|b| b.p999_tilt_nrad.is_none() && b.samples == 0));
    }

    #[test]
    fn merge_refuses_what_does_not_belong_together() {
        let all: Vec<RunRecord> = (0..3).map(flown).collect();
        let (a, b) = (shard(&all[..2]), shard(&all[2..]));
        assert_eq!(
            merge(&named(&[a.clone(), b.clone()])).map(|s| s.runs),
            Ok(3)
        );
        assert!(matches!(
            merge(&named(&[a.clone(), a.clone()])),
            Err(MergeError::Duplicate { index: 0, .. })
        ));
        assert!(matches!(
            merge(&named(&[shard(&all[..1]), b.clone()])),
            Err(MergeError::Gap { .. })
        ));
        assert_eq!(merge(&[]), Err(MergeError::NoShards));
        assert!(matches!(
            merge(&named(&[shard(&[])])),
            Err(MergeError::Contradiction { .. })
        ));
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
