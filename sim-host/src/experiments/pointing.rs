//! The pointing table of the experiments (`comcal experiments --pointing`):
//! every built-in scenario flown as `comcal montecarlo` flies it, from the
//! same campaign seed, and its pointing report (worst tilt, 99.9th
//! percentile over every sample, the guard's smallest margin, runs and
//! samples over the limit) for every beam, with the RMS error beside it.
//! No figure is typed in: each row is the campaign's statistics.

use crate::montecarlo::{campaign, stats, McStats};
use crate::scenario::{builtins, Scenario};
use crate::sil::SimError;
use serde::{Deserialize, Serialize};

/// The table: how it was made and one campaign a built-in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointingTable {
    /// Campaign seed of every row.
    pub campaign_seed: u64,
    /// Runs per row.
    pub runs: u64,
    /// Duration of every row instead of its scenario's, s (none: each its
    /// own).
    pub duration_s: Option<f64>,
    /// The command that made it.
    pub command: String,
    /// Each built-in's statistics: every one in the order of `comcal
    /// scenarios`, or those `--scenario` named, in their order.
    pub rows: Vec<McStats>,
}

/// The `scenarios` (cut to `duration_s` when given) over `runs` runs of
/// campaign `campaign_seed`; `tick` after each run.
pub fn pointing_table(
    scenarios: Vec<Scenario>,
    campaign_seed: u64,
    runs: u64,
    duration_s: Option<f64>,
    command: &str,
    tick: &(dyn Fn() + Sync),
) -> Result<PointingTable, SimError> {
    let mut rows = Vec::new();
    for mut s in scenarios {
        if let Some(d) = duration_s {
            s.duration_s = d.min(s.duration_s);
        }
        rows.push(row(&s, campaign_seed, runs, tick)?);
    }
    Ok(PointingTable {
        campaign_seed,
        runs,
        duration_s,
        command: command.into(),
        rows,
    })
}

fn row(s: &Scenario, seed: u64, runs: u64, tick: &(dyn Fn() + Sync)) -> Result<McStats, SimError> {
    let shard = campaign(s, seed, (0, runs), tick)?;
    Ok(stats(&s.name, seed, &shard.runs))
}

/// `x` in nrad with two decimals, or what stands for a figure not computed.
fn nrad(x: Option<f64>, absent: &str) -> String {
    x.map_or(absent.to_string(), |v| format!("{v:.2}"))
}

/// The table as Markdown: one line a beam of every built-in in it.
pub fn pointing_md(t: &PointingTable) -> String {
    let all: Vec<String> = builtins().into_iter().map(|s| s.name).collect();
    let named: Vec<&String> = t.rows.iter().map(|r| &r.scenario).collect();
    let (title, which) = if named.iter().copied().eq(all.iter()) {
        ("every built-in scenario".to_string(), "every built-in")
    } else {
        (format!("{} built-in scenarios", named.len()), "each")
    };
    let mut out = format!(
        "# Pointing of {title}\n\n\
         Written by `{}`: {which} flown as `comcal montecarlo --scenario NAME --runs {} --seed {}` flies it{}. \
         Per beam: the worst tilt over every sample of every ok run; its 99.9th percentile over those samples \
         (nearest rank, read from 0.01 nrad bins as the upper edge of the bin, capped at the worst tilt: \
         at most 0.01 nrad above the exact order statistic); the smallest pointing margin the primary's guard \
         (MPC) predicted, on the beams the primary sends (`-`: the holding spacecraft predicts none); \
         the runs and the samples over the 10 nrad limit (theta_max). The RMS error is the fused estimate's over \
         the ok runs. Failed runs are counted apart.\n\n\
         | scenario | beam | worst (nrad) | 99.9% (nrad) | guard margin min (nrad) | runs over | samples over | RMS error (um) | ok runs |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
        t.command,
        t.runs,
        t.campaign_seed,
        match (t.duration_s, t.runs < crate::experiments::FULL_RUNS) {
            (Some(d), _) => format!(", cut to {d} s (not an accuracy claim)"),
            (None, true) => format!(
                " (fewer than {} runs a row: not an accuracy claim)",
                crate::experiments::FULL_RUNS
            ),
            (None, false) => String::new(),
        }
    );
    for r in &t.rows {
        let Some(e) = &r.errors else {
            out.push_str(&format!(
                "| `{}` | | | | | | | no ok run | 0 of {} |\n",
                r.scenario, r.runs
            ));
            continue;
        };
        for (k, b) in e.beams.iter().enumerate() {
            let (name, rms, ok) = if k == 0 {
                (
                    format!("`{}`", r.scenario),
                    format!("{:.2}", e.rms_error_um),
                    format!("{} of {}", r.runs_ok, r.runs),
                )
            } else {
                Default::default()
            };
            out.push_str(&format!(
                "| {name} | {} | {:.2} | {} | {} | {} | {} | {rms} | {ok} |\n",
                b.beam,
                b.max_tilt_nrad,
                nrad(b.p999_tilt_nrad, "not recorded"),
                nrad(b.min_guard_margin_nrad, "-"),
                b.runs_over_limit,
                b.samples_over_limit,
            ));
        }
    }
    out
}
