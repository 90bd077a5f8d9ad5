//! Figures 11-14 of the paper for one run.

use super::{err, CliError};
use crate::plots::{decimate, draw, Panel, Series};
use crate::scenario::Scenario;
use crate::sil::{self, RunOptions, RunResult};
use std::path::{Path, PathBuf};

/// The files `write_plots` writes into its directory.
pub const PLOT_FILES: [&str; 4] = [
    "fig11_beam_tilt.svg",
    "fig12_error.svg",
    "fig13_outliers.svg",
    "fig14_models.svg",
];

/// Figures 11-14 of the paper for one run; figure 13 (without outlier
/// removal) and the single-model curves come from re-running the same
/// scenario and seed with the outlier test off.
pub fn write_plots(dir: &Path, s: &Scenario, r: &RunResult) -> Result<Vec<PathBuf>, CliError> {
    std::fs::create_dir_all(dir).map_err(|e| err(format!("{}: {e}", dir.display())))?;
    let Some(series) = &r.series else {
        return Ok(Vec::new());
    };
    let n = 4000;
    let limit = s.onboard.theta_max_rad * 1e9;
    let t_end = series.t_s.last().copied().unwrap_or(0.0);
    let tilt = |f: fn(&crate::sil::TiltPair) -> f64| {
        decimate(
            &series
                .t_s
                .iter()
                .zip(&series.tilt_nrad)
                .map(|(t, p)| (*t, f(p)))
                .collect::<Vec<_>>(),
            n,
        )
    };
    let mut out = Vec::new();
    let p = dir.join(PLOT_FILES[0]);
    draw(
        &p,
        &[Panel {
            title: format!(
                "Figure 11: beam tilt from the line of sight ({}, seed {})",
                s.name, s.seed
            ),
            x_label: "time (s)".into(),
            y_label: "beam tilt (nrad)".into(),
            series: vec![
                Series::new("primary", tilt(|p| p.primary)),
                Series::new("secondary", tilt(|p| p.secondary)),
                Series::thin("limit 10 nrad", vec![(0.0, limit), (t_end, limit)]),
            ],
            y_range: Some((0.0, limit * 1.2)),
        }],
    )?;
    out.push(p);

    let truth = s.truth.primary.com_offset_m;
    let axes = ["X", "Y", "Z"];
    let err_series = |est: &[protocol::EstimateFrame],
                      pick: fn(&protocol::EstimateFrame) -> protocol::ModelEstimate,
                      i: usize| {
        let pts: Vec<(f64, f64)> = est
            .iter()
            .map(|e| (e.t_ns as f64 * 1e-9, (pick(e).d_m[i] - truth[i]) * 1e6))
            .collect();
        let sig: Vec<(f64, f64)> = est
            .iter()
            .map(|e| (e.t_ns as f64 * 1e-9, pick(e).sigma_m[i] * 1e6))
            .collect();
        (pts, sig)
    };
    let fused = |e: &protocol::EstimateFrame| e.fused;
    let accel = |e: &protocol::EstimateFrame| e.accel;
    let dynm = |e: &protocol::EstimateFrame| e.dynamics;
    // Skip the first estimates, whose prior-sized sigma would flatten the axes.
    let est: Vec<_> = series
        .estimates
        .iter()
        .filter(|e| e.t_ns as f64 * 1e-9 > 100.0)
        .copied()
        .collect();
    let mut panels = Vec::new();
    for (i, name) in axes.iter().enumerate() {
        let (pts, sig) = err_series(&est, fused, i);
        let neg: Vec<(f64, f64)> = sig.iter().map(|(t, s)| (*t, -s)).collect();
        panels.push(Panel {
            title: format!("Figure 12: fused estimation error, {name} axis"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("fused error", pts),
                Series::thin("+1 sigma", sig),
                Series::thin("-1 sigma", neg),
            ],
            y_range: None,
        });
    }
    let p = dir.join(PLOT_FILES[1]);
    draw(&p, &panels)?;
    out.push(p);

    let mut no_outlier = s.clone();
    no_outlier.onboard.outlier_significance = 0.0;
    let r2 = sil::run(
        &no_outlier,
        &RunOptions {
            record_series: true,
            ..RunOptions::default()
        },
    )?;
    let est2: Vec<_> = r2
        .series
        .map(|x| x.estimates)
        .unwrap_or_default()
        .into_iter()
        .filter(|e| e.t_ns as f64 * 1e-9 > 100.0)
        .collect();
    let mut panels = Vec::new();
    for (i, name) in axes.iter().enumerate() {
        panels.push(Panel {
            title: format!("Figure 13: {name} error with and without outlier removal"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("with outlier removal", err_series(&est, fused, i).0),
                Series::new("without", err_series(&est2, fused, i).0),
            ],
            y_range: None,
        });
    }
    let p = dir.join(PLOT_FILES[2]);
    draw(&p, &panels)?;
    out.push(p);

    let mut panels = Vec::new();
    for (i, name) in axes.iter().enumerate() {
        panels.push(Panel {
            title: format!("Figure 14: {name} error, single models against fused"),
            x_label: "time (s)".into(),
            y_label: format!("error {name} (um)"),
            series: vec![
                Series::new("fused", err_series(&est, fused, i).0),
                Series::new("accelerometer model", err_series(&est, accel, i).0),
                Series::thin("dynamics model", err_series(&est, dynm, i).0),
            ],
            y_range: None,
        });
    }
    let p = dir.join(PLOT_FILES[3]);
    draw(&p, &panels)?;
    out.push(p);
    Ok(out)
}
