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
    /// Drawn dashed (a line that would hide another, or be hidden).
    pub dashed: bool,
}

impl Series {
    /// A series from a label and points.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            thin: false,
            dashed: false,
        }
    }

    /// A thin line (limits, 1-sigma band edges).
    pub fn thin(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            thin: true,
            dashed: false,
        }
    }
}

/// Points a line may have and still get a marker on each: below it a
/// reader must see where the measurements are (three noise levels are
/// three points, not a curve).
pub const MARKERS_BELOW_POINTS: usize = 20;

/// Whether a line of `n` points gets a marker on each: a two-point line
/// is a limit, drawn plain.
fn has_markers(n: usize) -> bool {
    n > 2 && n < MARKERS_BELOW_POINTS
}

/// Width of the legend column right of each panel's plot area, px: the
/// legend never sits on the data.
const LEGEND_WIDTH_PX: u32 = 250;

/// Whether two lines coincide on the page: the same x at every point and
/// y within [`COINCIDE_FRACTION`] of their joint span, a pixel of a panel
/// (a fused estimate that is the accelerometer model's but for the
/// dynamics model's tiny weight).
pub fn coincide(a: &Series, b: &Series) -> bool {
    let ys = a.points.iter().chain(&b.points).map(|p| p.1);
    let (lo, hi) = ys.fold((f64::MAX, f64::MIN), |(l, h), y| (l.min(y), h.max(y)));
    let tol = COINCIDE_FRACTION * (hi - lo).max(f64::MIN_POSITIVE);
    !a.points.is_empty()
        && a.points.len() == b.points.len()
        && a.points
            .iter()
            .zip(&b.points)
            .all(|(p, q)| p.0 == q.0 && (p.1 - q.1).abs() <= tol)
}

/// Largest difference, as a fraction of the span, at which two lines
/// coincide: one pixel of a plot area about 250 px high.
pub const COINCIDE_FRACTION: f64 = 4e-3;

/// The lines in drawing order, each with its colour: a line that
/// coincides with a later one is drawn last, dashed, on top, and its label
/// says so (otherwise the later line hides it).
fn drawing_order(series: &[Series]) -> Vec<(Series, RGBColor)> {
    let mut under = Vec::new();
    let mut over = Vec::new();
    for (i, s) in series.iter().enumerate() {
        let color = COLORS.get(i % COLORS.len()).copied().unwrap_or(BLACK);
        let twin = series.iter().skip(i + 1).find(|t| coincide(s, t));
        match twin {
            Some(t) => {
                let mut s = s.clone();
                s.label = format!("{} (coincides with {})", s.label, t.label);
                s.dashed = true;
                over.push((s, color));
            }
            None => under.push((s.clone(), color)),
        }
    }
    under.extend(over);
    under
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
        let root = SVGBackend::with_string(&mut svg, (1200, height)).into_drawing_area();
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

/// The x and y ranges of a panel: fitted to the data, a time axis from 0.
fn ranges(p: &Panel) -> ((f64, f64), (f64, f64)) {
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
    // A run starts at 0 s: a time axis from the first settled estimate
    // (100 s) would hide that the estimate has a start.
    if p.x_label.starts_with("time") {
        x0 = x0.min(0.0);
    }
    if let Some((a, b)) = p.y_range {
        (y0, y1) = (a, b);
    }
    if (y1 - y0).abs() < f64::EPSILON * y1.abs().max(1.0) {
        y0 -= 1.0;
        y1 += 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    ((x0, x1.max(x0 + 1e-9)), (y0 - pad, y1 + pad))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Panel,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let (width, _) = area.dim_in_pixel();
    let (plot_area, legend_area) = area.split_horizontally(width.saturating_sub(LEGEND_WIDTH_PX));
    let ((x0, x1), (y0, y1)) = ranges(p);
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(&p.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc(p.y_label.as_str())
        .draw()
        .map_err(|e| e.to_string())?;
    let lines = drawing_order(&p.series);
    for (s, color) in &lines {
        let style = if s.thin {
            color.mix(0.6).stroke_width(1)
        } else {
            color.stroke_width(2)
        };
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let few = has_markers(pts.len());
        if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts.clone(), 8, 6, style))
                .map_err(|e| e.to_string())?;
        } else {
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(|e| e.to_string())?;
        }
        if few {
            chart
                .draw_series(pts.iter().map(|pt| Circle::new(*pt, 4, color.filled())))
                .map_err(|e| e.to_string())?;
        }
    }
    draw_legend(&legend_area, &lines)
}

/// The legend in its own column, one entry per line, in the style drawn.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    lines: &[(Series, RGBColor)],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let font = ("sans-serif", 13).into_font();
    let mut y = 40;
    for (s, color) in lines {
        let sample = if s.dashed {
            vec![(4, y), (10, y), (16, y), (22, y)]
        } else {
            vec![(4, y), (22, y)]
        };
        if s.dashed {
            for pair in sample.chunks(2) {
                area.draw(&PathElement::new(pair.to_vec(), color.stroke_width(2)))
                    .map_err(|e| e.to_string())?;
            }
        } else {
            area.draw(&PathElement::new(sample, color.stroke_width(2)))
                .map_err(|e| e.to_string())?;
        }
        if has_markers(s.points.len()) {
            area.draw(&Circle::new((13, y), 4, color.filled()))
                .map_err(|e| e.to_string())?;
        }
        // Long labels wrap at the column's width (about 30 characters).
        for (k, part) in wrap(&s.label, 30).iter().enumerate() {
            let line_y = y - 6 + 15 * i32::try_from(k).unwrap_or(0);
            area.draw(&Text::new(part.clone(), (28, line_y), font.clone()))
                .map_err(|e| e.to_string())?;
        }
        y += 15 * i32::try_from(wrap(&s.label, 30).len()).unwrap_or(1) + 8;
    }
    Ok(())
}

/// `text` in lines of at most `width` characters, broken at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for word in text.split(' ') {
        match out.last_mut() {
            Some(line) if line.len() + 1 + word.len() <= width => {
                line.push(' ');
                line.push_str(word);
            }
            _ => out.push(word.to_string()),
        }
    }
    out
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

    fn panel(series: Vec<Series>) -> Panel {
        Panel {
            title: "t".into(),
            x_label: "time (s)".into(),
            y_label: "error X (um)".into(),
            series,
            y_range: None,
        }
    }

    fn svg_of(tag: &str, p: &Panel) -> String {
        let dir = crate::output::TestDir::new(tag);
        let path = dir.join("t.svg");
        let r = draw(&path, std::slice::from_ref(p));
        assert!(r.is_ok(), "{r:?}");
        std::fs::read_to_string(&path).unwrap_or_default()
    }

    #[test]
    fn a_line_under_an_identical_one_is_drawn_dashed_on_top_and_says_so() {
        let pts: Vec<(f64, f64)> = (0..200)
            .map(|i| (f64::from(i), f64::from(i).sin()))
            .collect();
        let nudged: Vec<(f64, f64)> = pts.iter().map(|(x, y)| (*x, y + 1e-7)).collect();
        let p = panel(vec![
            Series::new("fused", pts.clone()),
            Series::new("accelerometer model", nudged),
            Series::thin(
                "dynamics model",
                pts.iter().map(|(x, _)| (*x, 5.0)).collect(),
            ),
        ]);
        let order = drawing_order(&p.series);
        let last = order.last().map(|(s, _)| s.clone());
        assert!(last.as_ref().is_some_and(|s| s.dashed), "{order:?}");
        assert_eq!(
            last.map(|s| s.label),
            Some("fused (coincides with accelerometer model)".to_string())
        );
        let svg = svg_of("plot-coincide", &p);
        assert!(
            svg.contains("fused (coincides with"),
            "legend does not say so"
        );
        // Lines 1% apart are two lines, drawn as given.
        let apart: Vec<(f64, f64)> = pts.iter().map(|(x, y)| (*x, y + 0.02)).collect();
        let order = drawing_order(&[Series::new("a", pts), Series::new("b", apart)]);
        assert!(order.iter().all(|(s, _)| !s.dashed));
    }

    #[test]
    fn few_points_get_markers_and_the_legend_sits_right_of_the_plot() {
        let three = vec![(0.3, 10.0), (0.8, 20.0), (1.5, 30.0)];
        let mut p = panel(vec![Series::new("rms error", three)]);
        p.x_label = "thrust noise (uN)".into();
        let svg = svg_of("plot-markers", &p);
        // Three on the line, one in the legend.
        assert_eq!(svg.matches("<circle").count(), 4, "{svg}");
        let dense: Vec<(f64, f64)> = (0..500).map(|i| (f64::from(i), 0.0)).collect();
        let svg = svg_of("plot-dense", &panel(vec![Series::new("dense", dense)]));
        assert_eq!(svg.matches("<circle").count(), 0);
        // The legend's text starts right of the plot area.
        let x = svg
            .split("<text x=\"")
            .filter_map(|t| {
                let (x, rest) = t.split_once('"')?;
                rest.contains(">\ndense").then(|| x.parse::<u32>().ok())?
            })
            .next();
        assert!(x.is_some_and(|x| x > 1200 - LEGEND_WIDTH_PX), "{x:?}");
    }

    #[test]
    fn time_axes_start_at_zero() {
        let late = vec![(100.0, 1.0), (600.0, 2.0)];
        assert_eq!(
            ranges(&panel(vec![Series::new("e", late.clone())])).0,
            (0.0, 600.0)
        );
        let mut p = panel(vec![Series::new("e", late)]);
        p.x_label = "thrust noise (uN)".into();
        assert_eq!(ranges(&p).0, (100.0, 600.0));
    }
}
