//! Figures 11-14 of the paper for one run.

use super::error::{err, CliError};
use crate::plots::{decimate, draw, Panel, Series};
use crate::scenario::Scenario;
use crate::sil::{self, RunOptions, RunResult, RunSeries, TiltPair};
use protocol::units::{NRAD_PER_RAD, UM_PER_M};
use protocol::{EstimateFrame, ModelEstimate};
use std::path::{Path, PathBuf};

/// The files `write_plots` writes into its directory.
pub const PLOT_FILES: [&str; 4] = [
    "fig11_beam_tilt.svg",
    "fig12_error.svg",
    "fig13_outliers.svg",
    "fig14_models.svg",
];

/// The estimates of figure 13's "without outlier removal" curve: the same
/// scenario and seed run again, in process, with the outlier test off.
///
/// This is a second run, on purpose: the estimate without outlier removal
/// is in nothing the first run recorded (its flight software rejected the
/// outliers as it went). `comcal run --plots` calls it explicitly and hands
/// the result to [`write_plots`].
pub fn run_without_outlier_removal(s: &Scenario) -> Result<Vec<EstimateFrame>, CliError> {
    let mut no_outlier = s.clone();
    no_outlier.onboard.outlier_significance = 0.0;
    let r = sil::run(
        &no_outlier,
        &RunOptions {
            record_series: true,
            ..RunOptions::default()
        },
    )?;
    Ok(r.series.map(|x| x.estimates).unwrap_or_default())
}

/// Figures 11-14 of the paper for one run `r` (which must have kept its
/// series); figure 13 compares `r` with `without_outlier_removal`, the
/// estimates of [`run_without_outlier_removal`]. Nothing is simulated here.
pub fn write_plots(
    dir: &Path,
    s: &Scenario,
    r: &RunResult,
    without_outlier_removal: &[EstimateFrame],
) -> Result<Vec<PathBuf>, CliError> {
    write_plots_noted(dir, s, r, without_outlier_removal, None)
}

/// [`write_plots`] with `note` after every panel's title (a quick run's
/// "not an accuracy claim").
pub fn write_plots_noted(
    dir: &Path,
    s: &Scenario,
    r: &RunResult,
    without_outlier_removal: &[EstimateFrame],
    note: Option<&str>,
) -> Result<Vec<PathBuf>, CliError> {
    std::fs::create_dir_all(dir).map_err(|e| err(format!("{}: {e}", dir.display())))?;
    let Some(series) = &r.series else {
        return Ok(Vec::new());
    };
    let truth = s.truth.primary.com_offset_m;
    let est = settled(&series.estimates);
    let est2 = settled(without_outlier_removal);
    let files = [
        (PLOT_FILES[0], vec![fig11(s, series)]),
        (
            PLOT_FILES[1],
            fig12(&est, truth, r.summary.bound_um, t_end(series)),
        ),
        (PLOT_FILES[2], fig13(&est, &est2, truth)),
        (PLOT_FILES[3], fig14(&est, truth)),
    ];
    let mut out = Vec::new();
    for (name, mut panels) in files {
        if let Some(n) = note {
            for panel in &mut panels {
                panel.title = format!("{} ({n})", panel.title);
            }
        }
        let p = dir.join(name);
        draw(&p, &panels)?;
        out.push(p);
    }
    Ok(out)
}

/// A curve: (time s, value) points.
type Points = Vec<(f64, f64)>;

/// The body axes' names, in order.
const AXES: [&str; 3] = ["X", "Y", "Z"];

/// Points decimated to for a time series.
const MAX_POINTS: usize = 4000;

/// The estimates after the first 100 s, whose prior-sized sigma would
/// flatten the axes.
fn settled(estimates: &[EstimateFrame]) -> Vec<EstimateFrame> {
    estimates
        .iter()
        .filter(|e| e.t_ns as f64 * 1e-9 > 100.0)
        .copied()
        .collect()
}

/// One model's error against the truth on axis `i` (um) and its 1-sigma
/// (um), over time (s).
fn err_series(
    est: &[EstimateFrame],
    pick: fn(&EstimateFrame) -> ModelEstimate,
    truth: [f64; 3],
    i: usize,
) -> (Points, Points) {
    let pts: Points = est
        .iter()
        .map(|e| (e.t_ns as f64 * 1e-9, (pick(e).d_m[i] - truth[i]) * UM_PER_M))
        .collect();
    let sig: Points = est
        .iter()
        .map(|e| (e.t_ns as f64 * 1e-9, pick(e).sigma_m[i] * UM_PER_M))
        .collect();
    (pts, sig)
}

fn fused(e: &EstimateFrame) -> ModelEstimate {
    e.fused
}

fn accel(e: &EstimateFrame) -> ModelEstimate {
    e.accel
}

fn dynamics(e: &EstimateFrame) -> ModelEstimate {
    e.dynamics
}

/// Figure 11: the beam tilt of both spacecraft against the limit.
fn fig11(s: &Scenario, series: &RunSeries) -> Panel {
    let limit = s.onboard.theta_max_rad * NRAD_PER_RAD;
    let t_end = series.t_s.last().copied().unwrap_or(0.0);
    let tilt = |f: fn(&TiltPair) -> f64| {
        decimate(
            &series
                .t_s
                .iter()
                .zip(&series.tilt_nrad)
                .map(|(t, p)| (*t, f(p)))
                .collect::<Vec<_>>(),
            MAX_POINTS,
        )
    };
    let beam = |k: usize| {
        decimate(
            &series
                .t_s
                .iter()
                .zip(&series.beam_tilt_nrad)
                .map(|(t, b)| (*t, b.get(k).copied().unwrap_or(0.0)))
                .collect::<Vec<_>>(),
            MAX_POINTS,
        )
    };
    let mut lines: Vec<Series> = if series.beam_names.len() > 2 {
        // Every beam of the triangle, by its link.
        series
            .beam_names
            .iter()
            .enumerate()
            .map(|(k, name)| Series::new(name, beam(k)))
            .collect()
    } else {
        vec![
            Series::new("primary", tilt(|p| p.primary)),
            Series::new("secondary", tilt(|p| p.secondary)),
        ]
    };
    lines.push(Series::thin(
        "limit 10 nrad",
        vec![(0.0, limit), (t_end, limit)],
    ));
    Panel {
        title: format!(
            "Figure 11: beam tilt from the line of sight ({}, seed {})",
            s.name, s.seed
        ),
        x_label: "time (s)".into(),
        y_label: "beam tilt (nrad)".into(),
        series: lines,
        y_range: Some((0.0, limit * 1.2)),
    }
}

fn t_end(series: &RunSeries) -> f64 {
    series.t_s.last().copied().unwrap_or(0.0)
}

/// Figure 12: the fused error and its 1-sigma band, per axis, with the
/// Cramer-Rao bound of the whole run drawn as a band over its last tenth
/// (the bound is of the run's end; a zero bound, from a log that predates
/// it, is not drawn).
fn fig12(est: &[EstimateFrame], truth: [f64; 3], bound_um: [f64; 3], t_end_s: f64) -> Vec<Panel> {
    AXES.iter()
        .enumerate()
        .map(|(i, name)| {
            let (pts, sig) = err_series(est, fused, truth, i);
            let neg: Vec<(f64, f64)> = sig.iter().map(|(t, s)| (*t, -s)).collect();
            let mut series = vec![
                Series::new("fused error", pts),
                Series::thin("+1 sigma", sig),
                Series::thin("-1 sigma", neg),
            ];
            let b = bound_um.get(i).copied().unwrap_or(0.0);
            if b > 0.0 {
                let from = 0.9 * t_end_s;
                series.push(Series::new(
                    "+/- Cramer-Rao bound at the end",
                    vec![(from, b), (t_end_s, b), (t_end_s, -b), (from, -b)],
                ));
            }
            Panel {
                title: format!("Figure 12: fused estimation error, {name} axis"),
                x_label: "time (s)".into(),
                y_label: format!("error {name} (um)"),
                series,
                y_range: None,
            }
        })
        .collect()
}

/// Figure 13: the fused error with (`est`) and without (`est2`) outlier
/// removal, per axis.
fn fig13(est: &[EstimateFrame], est2: &[EstimateFrame], truth: [f64; 3]) -> Vec<Panel> {
    AXES.iter()
        .enumerate()
        .map(|(i, name)| Panel {
            title: format!("Figure 13: {name} error with and without outlier removal"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("with outlier removal", err_series(est, fused, truth, i).0),
                Series::new("without", err_series(est2, fused, truth, i).0),
            ],
            y_range: None,
        })
        .collect()
}

/// Figure 14: the single models' errors against the fused one, per axis.
fn fig14(est: &[EstimateFrame], truth: [f64; 3]) -> Vec<Panel> {
    AXES.iter()
        .enumerate()
        .map(|(i, name)| Panel {
            title: format!("Figure 14: {name} error, single models against fused"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("fused", err_series(est, fused, truth, i).0),
                Series::new("accelerometer model", err_series(est, accel, truth, i).0),
                Series::thin("dynamics model", err_series(est, dynamics, truth, i).0),
            ],
            y_range: None,
        })
        .collect()
}
