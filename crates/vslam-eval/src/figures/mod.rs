//! SVG figures in the spirit of the reference paper's Fig. 9–12, drawn with plotters'
//! SVG backend (no system fonts: text is written as SVG text elements):
//!
//! - [`map_svg`]: true landmarks, estimated landmarks with their x–y 3σ ellipses, and the
//!   true, odometry and estimated paths;
//! - [`paths_svg`]: the paths only;
//! - [`error_svg`]: squared position error over time of the odometry or of the estimate
//!   (the estimate's with its predicted variance σx² + σy², on a logarithmic axis so that
//!   both curves are readable whatever their ratio);
//! - [`nees_svg`]: Monte Carlo mean NEES per step with its χ² band.
//!
//! Every legend is drawn in a strip of its own below the plot area (below the x axis's
//! labels), so it never covers data: plotters truncates every point drawn through a
//! chart to its plot area, and the strip lies outside it.

use std::path::Path;

use nalgebra::{Matrix2, SymmetricEigen};
use plotters::coord::Shift;
use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::EvalError;
use crate::metrics::{EstimatedLandmark, MonteCarloNees, StepRecord, step_errors};
use crate::output::Track;
use vslam_map::World;

/// A time interval to mark on a time plot: the runner's events (faults).
pub use vslam_map::Event as TimeSpan;

const TRUTH: RGBColor = RGBColor(0, 0, 0);
const ODOMETRY: RGBColor = RGBColor(214, 39, 40);
const ESTIMATE: RGBColor = RGBColor(31, 119, 180);
const LANDMARK_TRUE: RGBColor = RGBColor(44, 160, 44);
const LANDMARK_EST: RGBColor = RGBColor(148, 103, 189);
const ROOM: RGBColor = RGBColor(120, 120, 120);
const EVENT: RGBColor = RGBColor(255, 127, 14);
const FONT: &str = "sans-serif";
const TITLE_FONT: u32 = 22;
/// Margin of a chart inside its area \[px\].
const MARGIN: u32 = 15;
/// Height of the x axis's label area \[px\].
const X_LABELS: u32 = 40;

fn plot_err(path: &Path) -> impl Fn(Box<dyn std::error::Error>) -> EvalError + '_ {
    move |e| EvalError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Runs a drawing closure on an SVG file, mapping plotters' errors.
fn draw_svg<T>(
    path: &Path,
    size: (u32, u32),
    f: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<T, Box<dyn std::error::Error>>,
) -> Result<T, EvalError> {
    let err = plot_err(path);
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(Box::new(e)))?;
    let out = f(&root).map_err(&err)?;
    root.present().map_err(|e| err(Box::new(e)))?;
    Ok(out)
}

/// A rectangle of pixels of the figure, `x0..=x1` × `y0..=y1` (y down).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct PixelRect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl PixelRect {
    /// The rectangle of a drawing area's pixel ranges (plotters keeps the points it
    /// draws through a chart inside these, ends included).
    fn of_ranges((x, y): (std::ops::Range<i32>, std::ops::Range<i32>)) -> Self {
        Self {
            x0: x.start,
            y0: y.start,
            x1: x.end,
            y1: y.end,
        }
    }

    #[cfg(test)]
    fn contains(&self, (x, y): (f64, f64)) -> bool {
        (self.x0 as f64..=self.x1 as f64).contains(&x)
            && (self.y0 as f64..=self.y1 as f64).contains(&y)
    }

    #[cfg(test)]
    fn intersects(&self, o: &PixelRect) -> bool {
        self.x0 <= o.x1 && o.x0 <= self.x1 && self.y0 <= o.y1 && o.y0 <= self.y1
    }
}

/// Where a figure put its plot area and its legend, in pixels (for tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Layout {
    /// The plot area: every point drawn through the chart is inside it.
    plot: PixelRect,
    /// The legend's frame, or `None` without a legend.
    legend: Option<PixelRect>,
}

/// What a legend entry shows beside its label.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Glyph {
    /// A line sample of this colour and stroke width.
    Line(RGBColor, u32),
    /// A cross, as the true landmarks.
    Cross(RGBColor),
    /// A filled dot, as the estimated landmarks.
    Dot(RGBColor),
}

#[derive(Debug, Clone, PartialEq)]
struct LegendEntry {
    label: String,
    glyph: Glyph,
}

fn entry(label: impl Into<String>, glyph: Glyph) -> LegendEntry {
    LegendEntry {
        label: label.into(),
        glyph,
    }
}

const LEGEND_FONT: u32 = 14;
/// Height of one legend row \[px\].
const LEGEND_ROW: i32 = 22;
/// Padding inside the legend's frame \[px\].
const LEGEND_PAD: i32 = 8;
/// Width of an entry's glyph sample, and the gap from it to the label \[px\].
const LEGEND_SAMPLE: i32 = 24;
const LEGEND_TEXT_GAP: i32 = 8;
/// Gap between two columns of entries \[px\].
const LEGEND_COL_GAP: i32 = 28;
/// Gap above and below the legend's frame in its strip \[px\].
const LEGEND_GAP: i32 = 6;

/// A generous estimate of a label's width: 0.6 em per character (sans-serif averages
/// about 0.5 em; plotters cannot measure text without fonts).
fn label_width(label: &str) -> i32 {
    (0.6 * f64::from(LEGEND_FONT) * label.chars().count() as f64).ceil() as i32
}

/// The entries in a grid, row by row: `cols` columns of `col_w` pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct LegendGrid {
    cols: usize,
    rows: usize,
    col_w: i32,
}

impl LegendGrid {
    /// As many columns as fit in `max_width` pixels (at least one).
    fn new(entries: &[LegendEntry], max_width: i32) -> Self {
        let n = entries.len().max(1);
        let col_w = LEGEND_SAMPLE
            + LEGEND_TEXT_GAP
            + entries
                .iter()
                .map(|e| label_width(&e.label))
                .max()
                .unwrap_or(0);
        let fit = (max_width - 2 * LEGEND_PAD + LEGEND_COL_GAP) / (col_w + LEGEND_COL_GAP);
        let cols = usize::try_from(fit).unwrap_or(0).clamp(1, n);
        Self {
            cols,
            rows: n.div_ceil(cols),
            col_w,
        }
    }

    /// The frame's width and height.
    fn size(&self) -> (i32, i32) {
        let cols = self.cols as i32;
        (
            2 * LEGEND_PAD + cols * self.col_w + (cols - 1) * LEGEND_COL_GAP,
            2 * LEGEND_PAD + self.rows as i32 * LEGEND_ROW,
        )
    }

    /// Height of the strip that holds the legend (0 without entries).
    fn strip_height(entries: &[LegendEntry], max_width: i32) -> u32 {
        if entries.is_empty() {
            return 0;
        }
        (Self::new(entries, max_width).size().1 + 2 * LEGEND_GAP).unsigned_abs()
    }

    /// The frame centred on `center_x` (moved inside `0..=width` if it fits), its top
    /// at `top`.
    fn frame(&self, center_x: i32, top: i32, width: i32) -> PixelRect {
        let (w, h) = self.size();
        let x0 = (center_x - w / 2).min(width - w).max(0);
        PixelRect {
            x0,
            y0: top,
            x1: x0 + w,
            y1: top + h,
        }
    }

    /// Where entry `i` goes in `frame`: its glyph's left end and its row's centre line.
    fn cell(&self, frame: &PixelRect, i: usize) -> (i32, i32) {
        let (row, col) = ((i / self.cols) as i32, (i % self.cols) as i32);
        (
            frame.x0 + LEGEND_PAD + col * (self.col_w + LEGEND_COL_GAP),
            frame.y0 + LEGEND_PAD + row * LEGEND_ROW + LEGEND_ROW / 2,
        )
    }
}

/// Draws the legend in the strip below `plot`: a frame centred under the plot area, its
/// top `LEGEND_GAP` below `strip_top`, laid out in `max_width` pixels as the strip's
/// height was ([`LegendGrid::strip_height`]). Returns the frame (`None` without
/// entries).
fn draw_legend(
    root: &DrawingArea<SVGBackend<'_>, Shift>,
    entries: &[LegendEntry],
    plot: &PixelRect,
    strip_top: i32,
    max_width: i32,
) -> Result<Option<PixelRect>, Box<dyn std::error::Error>> {
    if entries.is_empty() {
        return Ok(None);
    }
    let width = root.dim_in_pixel().0 as i32;
    let grid = LegendGrid::new(entries, max_width);
    let frame = grid.frame((plot.x0 + plot.x1) / 2, strip_top + LEGEND_GAP, width);
    root.draw(&Rectangle::new(
        [(frame.x0, frame.y0), (frame.x1, frame.y1)],
        WHITE.filled(),
    ))?;
    root.draw(&Rectangle::new(
        [(frame.x0, frame.y0), (frame.x1, frame.y1)],
        BLACK.stroke_width(1),
    ))?;
    let text = (FONT, LEGEND_FONT)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for (i, e) in entries.iter().enumerate() {
        let (x, y) = grid.cell(&frame, i);
        let mid = x + LEGEND_SAMPLE / 2;
        match e.glyph {
            Glyph::Line(color, width) => root.draw(&PathElement::new(
                [(x, y), (x + LEGEND_SAMPLE, y)],
                color.stroke_width(width),
            ))?,
            Glyph::Cross(color) => root.draw(&Cross::new((mid, y), 5, color.stroke_width(2)))?,
            Glyph::Dot(color) => root.draw(&Circle::new((mid, y), 4, color.filled()))?,
        }
        root.draw(&Text::new(
            e.label.clone(),
            (x + LEGEND_SAMPLE + LEGEND_TEXT_GAP, y),
            text.clone(),
        ))?;
    }
    Ok(Some(frame))
}

/// Splits a figure's area into its title, the chart's area and, below it, the legend's
/// strip of `strip_h` pixels; returns the chart's area and the strip's top.
fn chart_and_strip<'a>(
    root: &DrawingArea<SVGBackend<'a>, Shift>,
    title: &str,
    strip_h: u32,
) -> Result<(DrawingArea<SVGBackend<'a>, Shift>, i32), Box<dyn std::error::Error>> {
    let body = root.titled(title, (FONT, TITLE_FONT))?;
    let h = body.dim_in_pixel().1;
    let (chart, strip) = body.split_vertically(h.saturating_sub(strip_h));
    Ok((chart, strip.get_pixel_range().1.start))
}

/// Bounds (x0, x1, y0, y1) of points, padded, widened so x and y have the same scale on
/// a plot area of `aspect` = width / height.
fn equal_bounds(points: impl Iterator<Item = (f64, f64)>, aspect: f64) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return (-1.0, 1.0, -1.0, 1.0);
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1.0);
    let (mut w, mut h) = (x1 - x0 + 2.0 * pad, y1 - y0 + 2.0 * pad);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    if w / h < aspect {
        w = h * aspect;
    } else {
        h = w / aspect;
    }
    (cx - w / 2.0, cx + w / 2.0, cy - h / 2.0, cy + h / 2.0)
}

/// Points of the `n_sigma`-σ ellipse of a 2×2 covariance around (x, y): `n` segments,
/// so `n + 1` points with the last equal to the first (a closed path).
///
/// `n = 0` (no segment) gives no points.
pub fn ellipse_points(
    x: f64,
    y: f64,
    cov: &Matrix2<f64>,
    n_sigma: f64,
    n: usize,
) -> Vec<(f64, f64)> {
    if n == 0 {
        // 2π·i / n would be 0/0 = NaN.
        return Vec::new();
    }
    let sym = 0.5 * (cov + cov.transpose());
    let eig = SymmetricEigen::new(sym);
    let (a, b) = (
        eig.eigenvalues[0].max(0.0).sqrt() * n_sigma,
        eig.eigenvalues[1].max(0.0).sqrt() * n_sigma,
    );
    let (e1, e2) = (eig.eigenvectors.column(0), eig.eigenvectors.column(1));
    (0..=n)
        .map(|i| {
            let phi = std::f64::consts::TAU * i as f64 / n as f64;
            let (s, c) = phi.sin_cos();
            (
                x + a * c * e1[0] + b * s * e2[0],
                y + a * c * e1[1] + b * s * e2[1],
            )
        })
        .collect()
}

mod map;
mod time;

pub use map::{map_svg, paths_svg};
pub use time::{error_svg, nees_svg};

#[cfg(test)]
mod tests;
