//! `--timeseries FILE.csv` (docs/telemetry-format.md, "Time series"): one
//! row per estimate frame: the fused estimate and each model's, their
//! 1-sigma, each model's innovation test ratio and gate counts, the
//! guard's smallest predicted margin since the frame before, and the
//! largest tilt of every beam over the steps since the row before (truth
//! tilts from `run`, the primary's measured tilts from `replay` and
//! `estimate`, which have no truth).

use crate::output::{AtomicFile, OutputError};
use protocol::units::{NRAD_PER_RAD, UM_PER_M};
use protocol::EstimateFrame;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Per step, the tilt of each beam, nrad.
#[derive(Debug, Clone, Default)]
pub struct TiltSeries {
    /// `truth` or `measured`: the columns' prefix.
    pub kind: &'static str,
    /// Each beam's name in the columns (`A_B`: A's telescope towards B).
    pub names: Vec<String>,
    /// Time (s) and each beam's tilt (nrad; NaN: no sample).
    pub samples: Vec<(f64, Vec<f64>)>,
}

/// The columns: the estimate's, then one per beam.
pub fn header(tilt: &TiltSeries) -> Vec<String> {
    let mut c = vec!["t_s".to_string()];
    for model in ["fused", "accel", "dyn"] {
        for what in ["estimate", "sigma"] {
            for axis in ["x", "y", "z"] {
                c.push(format!("{model}_{what}_{axis}_um"));
            }
        }
    }
    c.extend(
        [
            "accel_nis_over_gate",
            "dyn_nis_over_gate",
            "accel_updates",
            "accel_outliers",
            "dyn_outliers",
            "margin_nrad",
            "excitation_scale",
            "health",
        ]
        .map(String::from),
    );
    for n in &tilt.names {
        c.push(format!("{}_tilt_max_{n}_nrad", tilt.kind));
    }
    c
}

/// Write the time series of `estimates` and `tilt` to `path`, whole or
/// not at all.
pub fn write_timeseries(
    path: &Path,
    estimates: &[EstimateFrame],
    tilt: &TiltSeries,
) -> Result<PathBuf, OutputError> {
    let mut f = AtomicFile::create(path)?;
    let werr = |e| OutputError::write(path, e);
    writeln!(f, "{}", header(tilt).join(",")).map_err(werr)?;
    for (e, worst) in estimates.iter().zip(worst_tilts(estimates, tilt)) {
        writeln!(f, "{}", row(e, &worst)).map_err(werr)?;
    }
    f.commit()
}

/// Per estimate frame, each beam's largest tilt over the steps since the
/// frame before (NaN: no sample yet).
fn worst_tilts(estimates: &[EstimateFrame], tilt: &TiltSeries) -> Vec<Vec<f64>> {
    let mut samples = tilt.samples.iter().peekable();
    let mut out = Vec::with_capacity(estimates.len());
    for e in estimates {
        let t_s = e.t_ns as f64 * 1e-9;
        let mut worst = vec![f64::NAN; tilt.names.len()];
        // The beams' largest tilt over the steps up to this frame's time.
        while let Some((_, v)) = samples.next_if(|(ts, _)| *ts <= t_s + 1e-9) {
            for (w, x) in worst.iter_mut().zip(v) {
                // NaN is "no sample yet": any sample replaces it.
                if !x.is_nan() && (w.is_nan() || *x > *w) {
                    *w = *x;
                }
            }
        }
        out.push(worst);
    }
    out
}

/// The time series as columns, named as [`header`] names them, with the
/// values [`write_timeseries`] writes (NaN where its cell is empty): the
/// Python package's `timeseries`.
pub fn columns(estimates: &[EstimateFrame], tilt: &TiltSeries) -> Vec<(String, Vec<f64>)> {
    let rows: Vec<Vec<f64>> = estimates
        .iter()
        .zip(worst_tilts(estimates, tilt))
        .map(|(e, worst)| {
            let mut c = vec![e.t_ns as f64 * 1e-9];
            for m in [&e.fused, &e.accel, &e.dynamics] {
                c.extend(m.d_m.iter().chain(&m.sigma_m).map(|v| v * UM_PER_M));
            }
            c.extend([
                e.test_ratio_accel,
                e.test_ratio_dyn,
                f64::from(e.updates_accel),
                f64::from(e.outliers_accel),
                f64::from(e.outliers_dyn),
                finite_or_nan(e.pointing_margin_rad * NRAD_PER_RAD),
                e.excitation_scale,
                f64::from(e.health),
            ]);
            c.extend(worst.iter().map(|x| finite_or_nan(*x)));
            c
        })
        .collect();
    header(tilt)
        .into_iter()
        .enumerate()
        .map(|(k, name)| {
            let col = rows.iter().map(|r| r.get(k).copied().unwrap_or(f64::NAN));
            (name, col.collect())
        })
        .collect()
}

/// What an empty CSV cell stands for, as a number.
fn finite_or_nan(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        f64::NAN
    }
}

/// Empty for a value the frame does not know (a margin no MPC predicted,
/// a tilt no sample gave).
fn cell(x: f64) -> String {
    if x.is_finite() {
        format!("{x:e}")
    } else {
        String::new()
    }
}

fn row(e: &EstimateFrame, worst: &[f64]) -> String {
    let mut c = vec![format!("{:e}", e.t_ns as f64 * 1e-9)];
    for m in [&e.fused, &e.accel, &e.dynamics] {
        for v in m.d_m.iter().chain(&m.sigma_m) {
            c.push(format!("{:e}", v * UM_PER_M));
        }
    }
    c.push(format!("{:e}", e.test_ratio_accel));
    c.push(format!("{:e}", e.test_ratio_dyn));
    c.push(e.updates_accel.to_string());
    c.push(e.outliers_accel.to_string());
    c.push(e.outliers_dyn.to_string());
    c.push(cell(e.pointing_margin_rad * NRAD_PER_RAD));
    c.push(format!("{:e}", e.excitation_scale));
    c.push(e.health.to_string());
    c.extend(worst.iter().map(|x| cell(*x)));
    c.join(",")
}

/// A beam's name as a column takes it: `A->B` becomes `A_B`.
pub fn beam_column(name: &str) -> String {
    name.replace("->", "_")
}

/// The primary's measured tilts, nrad: the magnitude of each telescope's
/// two-axis sample, NaN where it is not valid.
pub fn measured_tilt_nrad(s: &protocol::SensorFrame) -> [f64; 2] {
    let mag = |t: [f64; 2], ok: bool| {
        if ok {
            t[0].hypot(t[1]) * protocol::units::NRAD_PER_RAD
        } else {
            f64::NAN
        }
    };
    [
        mag(s.tilt_rad, s.valid & protocol::valid::TILT != 0),
        mag(s.tilt2_rad, s.valid & protocol::valid::TILT2 != 0),
    ]
}

/// The primary's measured tilts per sensor frame (time, s; each
/// telescope's tilt, nrad) as a series: its first telescope, and its
/// second when it has one (`two`, a triangle).
pub fn measured(samples: &[(f64, [f64; 2])], two: bool) -> TiltSeries {
    let names = if two { vec!["1", "2"] } else { vec!["1"] };
    TiltSeries {
        kind: "measured",
        names: names.iter().map(|n| format!("primary_{n}")).collect(),
        samples: samples
            .iter()
            .map(|(ts, v)| (*ts, v.iter().take(names.len()).copied().collect()))
            .collect(),
    }
}
