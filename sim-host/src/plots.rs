//! SVG figures of a run (the paper's figures 11-14), drawn with plotters.

use crate::output::{write_atomic, OutputError};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Dashed or thin style for reference lines and bands.
    pub thin: bool,
}

impl Series {
    /// A series from a label and points.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            thin: false,
        }
    }

    /// A thin line (limits, 1-sigma band edges).
    pub fn thin(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            thin: true,
        }
    }
}

/// One panel of a figure.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Panel caption.
    pub title: String,
    /// X-axis label with unit.
    pub x_label: String,
    /// Y-axis label with unit.
    pub y_label: String,
    /// Lines.
    pub series: Vec<Series>,
    /// Optional fixed y range; otherwise fitted to the data.
    pub y_range: Option<(f64, f64)>,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(90, 90, 90),
];

/// Why a figure was not written.
#[derive(Debug)]
pub enum PlotError {
    /// Drawing failed.
    Draw {
        /// The figure file.
        path: PathBuf,
        /// What plotters said.
        why: String,
    },
    /// Writing the file failed.
    Output(OutputError),
}

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Draw { path, why } => write!(f, "{}: {why}", path.display()),
            Self::Output(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Draw { .. } => None,
            Self::Output(e) => e.source(),
        }
    }
}

/// Draw panels stacked vertically into one SVG file, which appears only
/// when complete.
pub fn draw(path: &Path, panels: &[Panel]) -> Result<(), PlotError> {
    let height = 320 * u32::try_from(panels.len().max(1)).unwrap_or(1);
    let draw_err = |why: String| PlotError::Draw {
        path: path.to_path_buf(),
        why,
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (960, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_panel(area, panel).map_err(draw_err)?;
        }
        root.present().map_err(|e| draw_err(e.to_string()))?;
    }
    write_atomic(path, svg.as_bytes()).map_err(PlotError::Output)?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let pts = p.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if let Some((a, b)) = p.y_range {
        (y0, y1) = (a, b);
    }
    if (y1 - y0).abs() < f64::EPSILON * y1.abs().max(1.0) {
        y0 -= 1.0;
        y1 += 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in p.series.iter().enumerate() {
        let color = COLORS.get(i % COLORS.len()).copied().unwrap_or(BLACK);
        let style = if s.thin {
            color.mix(0.6).stroke_width(1)
        } else {
            color.stroke_width(2)
        };
        let pts = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite());
        chart
            .draw_series(LineSeries::new(pts, style))
            .map_err(|e| e.to_string())?
            .label(s.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

/// Keep at most `n` evenly spaced points: a 36,000-sample run is not drawn
/// point by point.
pub fn decimate(points: &[(f64, f64)], n: usize) -> Vec<(f64, f64)> {
    if points.len() <= n || n == 0 {
        return points.to_vec();
    }
    let stride = points.len().div_ceil(n);
    points.iter().step_by(stride).copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_an_svg_with_labels() {
        let dir = crate::output::TestDir::new("plot");
        let path = dir.join("t.svg");
        let pts: Vec<(f64, f64)> = (0..100)
            .map(|i| (f64::from(i), (f64::from(i) * 0.1).sin()))
            .collect();
        let r = draw(
            &path,
            &[Panel {
                title: "test".into(),
                x_label: "time (s)".into(),
                y_label: "tilt (nrad)".into(),
                series: vec![
                    Series::new("sin", pts),
                    Series::thin("limit", vec![(0.0, 1.0), (99.0, 1.0)]),
                ],
                y_range: None,
            }],
        );
        assert!(r.is_ok(), "{r:?}");
        let svg = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(svg.contains("<svg") && svg.contains("tilt (nrad)") && svg.contains("limit"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn decimate_keeps_ends_and_bounds_count() {
        let pts: Vec<(f64, f64)> = (0..10_000).map(|i| (f64::from(i), 0.0)).collect();
        let d = decimate(&pts, 500);
        assert!(d.len() <= 500 && d.len() >= 250);
        assert_eq!(d[0], (0.0, 0.0));
    }
}
