//! A `results.json` checked against its own aggregates before
//! `--from-json` renders it: the seeds against the campaign seed, every
//! row's counts and derived figures against each other, the rows of one
//! cell against their shared telemetry, no row or cell twice, none
//! emptied. The file holds no runs, so what a row aggregates is checked
//! for consistency, not recomputed.

use super::{Results, RowStats};
use crate::bound::rms3;
use crate::montecarlo::run_seed;

/// Relative slack of an inequality between two aggregates of the same
/// runs computed in different orders (a few ulps of rounding).
const ROUNDING: f64 = 1e-12;

/// The first contradiction in `res`, naming the row (its index in `rows`,
/// label and cell) or the top-level field.
pub fn check_results(res: &Results) -> Result<(), String> {
    if res.runs_per_cell == 0 || res.run_seeds.len() as u64 != res.runs_per_cell {
        return Err(format!(
            "runs_per_cell = {} but run_seeds holds {} seeds",
            res.runs_per_cell,
            res.run_seeds.len()
        ));
    }
    if let Some((i, s)) = (0u64..)
        .zip(&res.run_seeds)
        .find(|(i, s)| **s != run_seed(res.campaign_seed, *i))
    {
        return Err(format!(
            "run_seeds[{i}] = {s} is not the seed campaign seed {} derives for run {i}",
            res.campaign_seed
        ));
    }
    if res.duration_s.is_some_and(|d| d <= 0.0) {
        return Err(format!("duration_s = {:?} is not positive", res.duration_s));
    }
    let mut waves: Vec<&str> = res
        .table1_open_loop
        .iter()
        .map(|r| r.waveform.as_str())
        .collect();
    waves.sort_unstable();
    if let Some(w) = waves.windows(2).find(|w| w[0] == w[1]) {
        return Err(format!(
            "table1_open_loop: waveform '{}' appears twice",
            w[0]
        ));
    }
    if res.rows.is_empty() {
        return Err("rows: none (an emptied result)".into());
    }
    for (n, r) in res.rows.iter().enumerate() {
        row(res, r).map_err(|why| name(n, r, &why))?;
    }
    cells(&res.rows)
}

fn name(n: usize, r: &RowStats, why: &str) -> String {
    format!("row {n} ('{}', cell {}): {why}", r.label, r.cell)
}

/// One row's counts and figures against each other.
fn row(res: &Results, r: &RowStats) -> Result<(), String> {
    if r.runs != res.runs_per_cell {
        return Err(format!(
            "runs = {} but every cell flies runs_per_cell = {}",
            r.runs, res.runs_per_cell
        ));
    }
    let failed: u64 = r.failed.values().sum();
    if r.failed.values().any(|n| *n == 0) || r.runs_ok + failed != r.runs {
        return Err(format!(
            "runs_ok = {} and failed {:?} do not add up to runs = {}",
            r.runs_ok, r.failed, r.runs
        ));
    }
    if r.within_3_sigma > r.runs_ok {
        return Err(format!(
            "within_3_sigma = {} exceeds runs_ok = {}",
            r.within_3_sigma, r.runs_ok
        ));
    }
    let figures = [
        r.rms_error_axis_um,
        r.mean_sigma_um,
        r.mean_bound_um,
        [r.bound_rms_um, r.thrust_noise_un, r.mean_excitation_scale],
        [
            r.max_tilt_nrad.primary,
            r.max_tilt_nrad.secondary,
            r.mean_max_tilt_primary_nrad,
        ],
    ];
    if figures.iter().flatten().any(|x| *x < 0.0) || r.mean_excitation_scale > 1.0 {
        return Err("a figure that is never negative is (or an excitation scale over 1)".into());
    }
    if r.rms_error_um != rms3(r.rms_error_axis_um) {
        return Err(format!(
            "rms_error_um = {} is not the RMS of rms_error_axis_um, {}",
            r.rms_error_um,
            rms3(r.rms_error_axis_um)
        ));
    }
    if r.runs_ok == 0 {
        let none = figures[..3].iter().flatten().all(|x| *x == 0.0)
            && r.bound_rms_um == 0.0
            && r.within_3_sigma == 0;
        return if none {
            Ok(())
        } else {
            Err("runs_ok = 0 but it has error statistics".into())
        };
    }
    if let Some(k) = (0..3).find(|&k| r.mean_sigma_um[k] <= 0.0) {
        return Err(format!(
            "mean_sigma_um[{k}] = 0 over {} ok runs, each with a positive sigma",
            r.runs_ok
        ));
    }
    // The mean of squares is never below the square of the mean.
    if r.bound_rms_um < rms3(r.mean_bound_um) * (1.0 - ROUNDING) {
        return Err(format!(
            "bound_rms_um = {} is below the RMS of mean_bound_um, {}",
            r.bound_rms_um,
            rms3(r.mean_bound_um)
        ));
    }
    if r.mean_max_tilt_primary_nrad > r.max_tilt_nrad.primary * (1.0 + ROUNDING) {
        return Err(format!(
            "mean_max_tilt_primary_nrad = {} exceeds the worst, max_tilt_nrad.primary = {}",
            r.mean_max_tilt_primary_nrad, r.max_tilt_nrad.primary
        ));
    }
    if r.samples_over_limit > 0 && r.max_tilt_nrad.primary.max(r.max_tilt_nrad.secondary) == 0.0 {
        return Err(format!(
            "samples_over_limit = {} with no tilt at all",
            r.samples_over_limit
        ));
    }
    Ok(())
}

/// What rows of one cell share: the same runs of the same scenario.
fn telemetry(r: &RowStats) -> impl PartialEq + std::fmt::Debug + '_ {
    (
        (r.table, r.scenario.as_str(), r.thrust_noise_un, r.truth_um),
        (r.runs, r.max_tilt_nrad, r.mean_max_tilt_primary_nrad),
        (r.samples_over_limit, r.mean_excitation_scale),
    )
}

/// The cells: each one run of rows together, its rows' labels and sources
/// each once, its rows agreeing on their shared telemetry; no row's
/// statistics copied into another cell.
fn cells(rows: &[RowStats]) -> Result<(), String> {
    let mut seen: Vec<&str> = Vec::new();
    for (n, r) in rows.iter().enumerate() {
        let prev = n.checked_sub(1).and_then(|p| rows.get(p));
        let starts = prev.is_none_or(|p| p.cell != r.cell);
        if starts && seen.contains(&r.cell.as_str()) {
            return Err(name(n, r, "its cell appears twice (a duplicated cell)"));
        }
        if starts {
            seen.push(&r.cell);
        }
        for (m, o) in rows.iter().enumerate().take(n) {
            if o.cell == r.cell {
                if o.label == r.label || o.source == r.source {
                    return Err(name(
                        n,
                        r,
                        &format!("duplicates row {m} (same cell, same label or source)"),
                    ));
                }
                if telemetry(o) != telemetry(r) {
                    return Err(name(
                        n,
                        r,
                        &format!("its cell's shared telemetry (table, scenario, runs, tilt, samples over the limit, excitation) differs from row {m}'s"),
                    ));
                }
            } else if r.runs_ok > 0
                && (o.rms_error_axis_um, o.mean_sigma_um, o.mean_bound_um)
                    == (r.rms_error_axis_um, r.mean_sigma_um, r.mean_bound_um)
            {
                return Err(name(
                    n,
                    r,
                    &format!("its statistics are row {m}'s, of another cell (a duplicated row)"),
                ));
            }
        }
    }
    Ok(())
}
