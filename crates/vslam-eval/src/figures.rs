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

/// Draws the room outline and the three paths into a chart.
fn draw_paths<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    records: &[StepRecord],
    world: &World,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    if let Some([x0, y0, x1, y1]) = world.room {
        chart.draw_series(LineSeries::new(
            [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)],
            ROOM.stroke_width(2),
        ))?;
    }
    for (track, color) in [
        (Track::Truth, TRUTH),
        (Track::Odometry, ODOMETRY),
        (Track::Estimate, ESTIMATE),
    ] {
        chart.draw_series(LineSeries::new(
            records.iter().map(|r| {
                let p = track.of(r);
                (p.x, p.y)
            }),
            color.stroke_width(2),
        ))?;
    }
    Ok(())
}

/// The legend of a map: the room (if any), the three paths, the landmarks drawn.
fn map_legend(world: &World, landmarks: &[EstimatedLandmark]) -> Vec<LegendEntry> {
    let mut entries = Vec::new();
    if world.room.is_some() {
        entries.push(entry("room", Glyph::Line(ROOM, 2)));
    }
    for (track, color) in [
        (Track::Truth, TRUTH),
        (Track::Odometry, ODOMETRY),
        (Track::Estimate, ESTIMATE),
    ] {
        entries.push(entry(
            format!("{} path", track.name()),
            Glyph::Line(color, 2),
        ));
    }
    if !world.is_empty() {
        entries.push(entry("landmarks (true)", Glyph::Cross(LANDMARK_TRUE)));
    }
    if !landmarks.is_empty() {
        entries.push(entry("landmarks (estimated, 3σ)", Glyph::Dot(LANDMARK_EST)));
    }
    entries
}

/// The map's size without its legend strip.
const MAP_SIZE: (u32, u32) = (900, 760);
const MAP_Y_LABELS: u32 = 50;

fn map_chart(
    path: &Path,
    title: &str,
    records: &[StepRecord],
    landmarks: &[EstimatedLandmark],
    world: &World,
) -> Result<Layout, EvalError> {
    let points = records
        .iter()
        .flat_map(|r| [r.truth, r.odometry, r.estimate])
        .map(|p| (p.x, p.y))
        .chain(world.landmarks.iter().map(|l| (l.position.x, l.position.y)))
        .chain(landmarks.iter().map(|l| (l.mean.x, l.mean.y)))
        .chain(world.room.iter().flat_map(|r| [(r[0], r[1]), (r[2], r[3])]));
    let legend = map_legend(world, landmarks);
    let plot_w = (MAP_SIZE.0 - 2 * MARGIN - MAP_Y_LABELS) as i32;
    let strip_h = LegendGrid::strip_height(&legend, plot_w);
    draw_svg(path, (MAP_SIZE.0, MAP_SIZE.1 + strip_h), |root| {
        let (area, strip_top) = chart_and_strip(root, title, strip_h)?;
        let builder = || {
            let mut b = ChartBuilder::on(&area);
            b.margin(MARGIN)
                .x_label_area_size(X_LABELS)
                .y_label_area_size(MAP_Y_LABELS);
            b
        };
        // The plot area's exact aspect, from a chart that draws nothing, so that x and y
        // have the same scale.
        let (px, py) = builder()
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?
            .plotting_area()
            .get_pixel_range();
        let aspect = f64::from(px.end - px.start) / f64::from((py.end - py.start).max(1));
        let (x0, x1, y0, y1) = equal_bounds(points, aspect);
        let mut chart = builder().build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .max_light_lines(0)
            .draw()?;
        draw_paths(&mut chart, records, world)?;
        if !world.is_empty() {
            chart.draw_series(world.landmarks.iter().map(|l| {
                Cross::new(
                    (l.position.x, l.position.y),
                    5,
                    LANDMARK_TRUE.stroke_width(2),
                )
            }))?;
        }
        for l in landmarks {
            let cov = l.cov.fixed_view::<2, 2>(0, 0).into_owned();
            chart.draw_series(std::iter::once(PathElement::new(
                ellipse_points(l.mean.x, l.mean.y, &cov, 3.0, 48),
                LANDMARK_EST.stroke_width(1),
            )))?;
        }
        chart.draw_series(
            landmarks
                .iter()
                .map(|l| Circle::new((l.mean.x, l.mean.y), 3, LANDMARK_EST.filled())),
        )?;
        let plot = PixelRect::of_ranges(chart.plotting_area().get_pixel_range());
        let legend = draw_legend(root, &legend, &plot, strip_top, plot_w)?;
        Ok(Layout { plot, legend })
    })
}

/// `map.svg`: true landmarks (crosses), estimated landmarks (dots) with their x–y 3σ
/// covariance ellipses, the room, and the true, odometry and estimated paths (Fig. 9–10);
/// the legend below the plot.
pub fn map_svg(
    path: impl AsRef<Path>,
    records: &[StepRecord],
    landmarks: &[EstimatedLandmark],
    world: &World,
) -> Result<(), EvalError> {
    map_chart(path.as_ref(), "Map and paths", records, landmarks, world).map(|_| ())
}

/// `paths.svg`: the true, odometry and estimated paths (and the room's outline); the
/// legend below the plot.
pub fn paths_svg(
    path: impl AsRef<Path>,
    records: &[StepRecord],
    world: &World,
) -> Result<(), EvalError> {
    paths_chart(path.as_ref(), records, world).map(|_| ())
}

fn paths_chart(path: &Path, records: &[StepRecord], world: &World) -> Result<Layout, EvalError> {
    let outline = World {
        landmarks: Vec::new(),
        room: world.room,
    };
    map_chart(path, "Paths", records, &[], &outline)
}

fn span_max(values: impl Iterator<Item = f64>) -> f64 {
    let m = values.filter(|v| v.is_finite()).fold(0.0, f64::max);
    if m > 0.0 { m * 1.08 } else { 1.0 }
}

/// The y axis of an error plot.
#[derive(Debug, Clone, Copy, PartialEq)]
enum YAxis {
    /// `0..hi`.
    Linear { hi: f64 },
    /// `lo..hi`, logarithmic; values below `lo` are drawn at `lo`.
    Log { lo: f64, hi: f64 },
}

/// Fraction of the (positive, finite) values a logarithmic axis may draw at its bottom.
const LOG_CLIPPED: f64 = 0.05;

impl YAxis {
    /// The error plot's axis for the curves `curves`: linear from 0 for a single curve;
    /// for two (the squared error and the predicted variance) logarithmic, from half the
    /// lowest of the curves' 5th percentiles (of their positive values) to 1.5 times the
    /// highest value, over at least two decades. Then each curve sits above the bottom
    /// at 95 % of its positive values at least and reaches up to its own maximum, however many
    /// orders of magnitude apart the curves are, or however much taller one's spikes
    /// are: on a linear axis the variance was squashed onto the t axis by an error
    /// spike 10–30 times its size (MRCLAM robots 2–4). Linear as well when a curve has
    /// no positive value (nothing to place on a logarithmic axis).
    fn for_curves(curves: &[&[f64]]) -> Self {
        let linear = Self::Linear {
            hi: span_max(curves.iter().flat_map(|c| c.iter().copied())),
        };
        if curves.len() < 2 {
            return linear;
        }
        let mut lo = f64::INFINITY;
        let mut hi = 0.0_f64;
        for c in curves {
            let mut pos: Vec<f64> = c
                .iter()
                .copied()
                .filter(|v| v.is_finite() && *v > 0.0)
                .collect();
            if pos.is_empty() {
                return linear;
            }
            pos.sort_by(f64::total_cmp);
            let k = ((pos.len() - 1) as f64 * LOG_CLIPPED).floor() as usize;
            lo = lo.min(pos[k]);
            hi = hi.max(pos[pos.len() - 1]);
        }
        let hi = 1.5 * hi;
        Self::Log {
            lo: (0.5 * lo).min(hi / 100.0),
            hi,
        }
    }

    fn bottom(&self) -> f64 {
        match *self {
            Self::Linear { .. } => 0.0,
            Self::Log { lo, .. } => lo,
        }
    }

    fn top(&self) -> f64 {
        match *self {
            Self::Linear { hi } | Self::Log { hi, .. } => hi,
        }
    }

    /// `v` as drawn: inside the axis's range.
    fn clamp(&self, v: f64) -> f64 {
        if v.is_nan() {
            return self.bottom();
        }
        v.clamp(self.bottom(), self.top())
    }

    /// Height of `v` on the plot: 0 at the bottom, 1 at the top.
    #[cfg(test)]
    fn fraction(&self, v: f64) -> f64 {
        let v = self.clamp(v);
        match *self {
            Self::Linear { hi } => v / hi,
            Self::Log { lo, hi } => (v / lo).ln() / (hi / lo).ln(),
        }
    }

    /// The value at height `f` (0 at the bottom, 1 at the top).
    fn at(&self, f: f64) -> f64 {
        match *self {
            Self::Linear { hi } => f * hi,
            Self::Log { lo, hi } => lo * (hi / lo).powf(f),
        }
    }
}

/// Draws vertical event spans (shaded) with their labels near the top of the y axis;
/// a label starting in the last tenth of the time axis ends at its span's end instead.
fn draw_events<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    events: &[TimeSpan],
    t_shift: f64,
    (t0, t1): (f64, f64),
    axis: YAxis,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    for ev in events {
        let (start, end) = (ev.start - t_shift, ev.end.max(ev.start) - t_shift);
        chart.draw_series(std::iter::once(Rectangle::new(
            [(start, axis.bottom()), (end, axis.top())],
            EVENT.mix(0.25).filled(),
        )))?;
        let late = start > t0 + 0.9 * (t1 - t0);
        let (x, h) = if late {
            (end, HPos::Right)
        } else {
            (start, HPos::Left)
        };
        chart.draw_series(std::iter::once(Text::new(
            ev.label.clone(),
            (x, axis.at(0.97)),
            (FONT, 14)
                .into_font()
                .color(&EVENT)
                .pos(Pos::new(h, VPos::Top)),
        )))?;
    }
    Ok(())
}

/// Times of a run as plotted: shifted to start near 0 when they are absolute (a
/// dataset's Unix time, whose axis labels would be ten digits long): returns the shift
/// and the axis's description.
fn time_shift(t_start: f64, t_end: f64) -> (f64, String) {
    if t_start.abs() > 1e4 && t_start.abs() > 10.0 * (t_end - t_start) {
        let shift = t_start.floor();
        (shift, format!("t − {shift:.0} [s]"))
    } else {
        (0.0, "t [s]".to_string())
    }
}

/// The curves of an error plot: `(t, squared error)` and, for the estimate, `(t, σx² +
/// σy²)`.
#[allow(clippy::type_complexity)]
fn error_curves(records: &[StepRecord], which: Track) -> (Vec<(f64, f64)>, Vec<(f64, f64)>) {
    let sq = step_errors(records)
        .iter()
        .map(|e| {
            let v = match which {
                Track::Odometry => e.odometry_sq_error,
                Track::Estimate => e.estimate_sq_error,
                Track::Truth => 0.0,
            };
            (e.t, v)
        })
        .collect();
    let var = if which == Track::Estimate {
        records
            .iter()
            .map(|r| (r.t, r.estimate_cov[(0, 0)] + r.estimate_cov[(1, 1)]))
            .collect()
    } else {
        Vec::new()
    };
    (sq, var)
}

const ERROR_SIZE: (u32, u32) = (900, 500);
const ERROR_Y_LABELS: u32 = 70;

/// `error_odometry.svg` / `error_estimate.svg`: squared position error over time of one
/// track (Fig. 11–12); for the estimate also its predicted variance σx² + σy², on a
/// logarithmic axis (see the module's notes). `events` are shaded. The legend is below
/// the plot.
pub fn error_svg(
    path: impl AsRef<Path>,
    records: &[StepRecord],
    which: Track,
    events: &[TimeSpan],
) -> Result<(), EvalError> {
    error_chart(path.as_ref(), records, which, events).map(|_| ())
}

fn error_chart(
    path: &Path,
    records: &[StepRecord],
    which: Track,
    events: &[TimeSpan],
) -> Result<(Layout, YAxis), EvalError> {
    let (sq, var) = error_curves(records, which);
    let t_end = records.last().map_or(1.0, |r| r.t).max(1e-9);
    let t_start = records.first().map_or(0.0, |r| r.t).min(t_end - 1e-9);
    let (t_shift, t_desc) = time_shift(t_start, t_end);
    let (t0, t1) = (t_start - t_shift, t_end - t_shift);
    let sq_values: Vec<f64> = sq.iter().map(|p| p.1).collect();
    let var_values: Vec<f64> = var.iter().map(|p| p.1).collect();
    let axis = if var.is_empty() {
        YAxis::for_curves(&[&sq_values])
    } else {
        YAxis::for_curves(&[&sq_values, &var_values])
    };
    let (title, color) = match which {
        Track::Odometry => ("Squared position error: odometry", ODOMETRY),
        Track::Estimate => ("Squared position error: estimate", ESTIMATE),
        Track::Truth => ("Squared position error: truth", TRUTH),
    };
    let mut legend = vec![entry(
        format!("{} squared error", which.name()),
        Glyph::Line(color, 2),
    )];
    if !var.is_empty() {
        legend.push(entry("σx² + σy² (predicted)", Glyph::Line(TRUTH, 1)));
    }
    let plot_w = (ERROR_SIZE.0 - 2 * MARGIN - ERROR_Y_LABELS) as i32;
    let strip_h = LegendGrid::strip_height(&legend, plot_w);
    let as_drawn = |c: &[(f64, f64)]| -> Vec<(f64, f64)> {
        c.iter()
            .map(|&(t, v)| (t - t_shift, axis.clamp(v)))
            .collect()
    };
    let mut curves = vec![(as_drawn(&sq), color.stroke_width(2))];
    if !var.is_empty() {
        curves.push((as_drawn(&var), TRUTH.stroke_width(1)));
    }
    let time = TimeAxis {
        t0,
        t1,
        shift: t_shift,
        desc: &t_desc,
    };
    let layout = draw_svg(path, (ERROR_SIZE.0, ERROR_SIZE.1 + strip_h), |root| {
        let (area, strip_top) = chart_and_strip(root, title, strip_h)?;
        let mut builder = ChartBuilder::on(&area);
        builder
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(ERROR_Y_LABELS);
        let plot = match axis {
            YAxis::Linear { hi } => {
                let mut chart = builder.build_cartesian_2d(t0..t1, 0.0..hi)?;
                chart
                    .configure_mesh()
                    .x_desc(time.desc)
                    .y_desc("squared error [m²]")
                    .max_light_lines(0)
                    .draw()?;
                draw_time_curves(&mut chart, &time, events, axis, &curves)?
            }
            YAxis::Log { lo, hi } => {
                let mut chart = builder.build_cartesian_2d(t0..t1, (lo..hi).log_scale())?;
                chart
                    .configure_mesh()
                    .x_desc(time.desc)
                    .y_desc("squared error [m²], log scale")
                    .y_label_formatter(&|v: &f64| format!("{v:.0e}"))
                    .max_light_lines(0)
                    .draw()?;
                draw_time_curves(&mut chart, &time, events, axis, &curves)?
            }
        };
        let legend = draw_legend(root, &legend, &plot, strip_top, plot_w)?;
        Ok(Layout { plot, legend })
    })?;
    Ok((layout, axis))
}

/// The time axis of a time plot: its range as plotted, the shift from the records'
/// times, its description.
struct TimeAxis<'a> {
    t0: f64,
    t1: f64,
    shift: f64,
    desc: &'a str,
}

/// Draws the events and the curves (already shifted and clamped) of an error plot;
/// returns the plot area.
fn draw_time_curves<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    time: &TimeAxis<'_>,
    events: &[TimeSpan],
    axis: YAxis,
    curves: &[(Vec<(f64, f64)>, ShapeStyle)],
) -> Result<PixelRect, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    draw_events(chart, events, time.shift, (time.t0, time.t1), axis)?;
    for (points, style) in curves {
        chart.draw_series(LineSeries::new(points.iter().copied(), *style))?;
    }
    Ok(PixelRect::of_ranges(
        chart.plotting_area().get_pixel_range(),
    ))
}

/// `nees.svg`: Monte Carlo mean robot NEES per step against time, with the band's bounds
/// and the expected value (the NEES dof); the caption gives the fraction inside, the
/// legend is below the plot. `times[i]` is step i's time (same length as `mc.mean`).
pub fn nees_svg(
    path: impl AsRef<Path>,
    times: &[f64],
    mc: &MonteCarloNees,
) -> Result<(), EvalError> {
    let path = path.as_ref();
    if times.len() != mc.mean.len() {
        return Err(EvalError::InvalidInput {
            reason: format!(
                "{} times for {} mean NEES values",
                times.len(),
                mc.mean.len()
            ),
        });
    }
    let pts: Vec<(f64, f64)> = times
        .iter()
        .zip(&mc.mean)
        .filter_map(|(t, m)| m.map(|m| (*t, m)))
        .collect();
    let t0 = times.first().copied().unwrap_or(0.0);
    let t1 = times.last().copied().unwrap_or(1.0).max(t0 + 1e-9);
    let b = mc.band;
    let y_max = span_max(
        pts.iter()
            .map(|p| p.1)
            .chain([b.upper * 1.5, b.dof as f64 * 2.0]),
    )
    .min(b.upper * 6.0);
    let caption = format!(
        "Mean robot NEES over {} runs, {:.0} % band: {} of steps inside",
        b.runs,
        100.0 * b.confidence,
        mc.fraction_inside
            .map_or("none".to_string(), |f| format!("{:.1} %", 100.0 * f)),
    );
    let dof = b.dof as f64;
    let legend = vec![
        entry("mean NEES", Glyph::Line(ESTIMATE, 2)),
        entry(
            format!("band lower {:.3}", b.lower),
            Glyph::Line(ODOMETRY, 1),
        ),
        entry(
            format!("band upper {:.3}", b.upper),
            Glyph::Line(ODOMETRY, 1),
        ),
        entry(format!("expected {dof}"), Glyph::Line(TRUTH, 1)),
    ];
    const Y_LABELS: u32 = 60;
    let plot_w = (ERROR_SIZE.0 - 2 * MARGIN - Y_LABELS) as i32;
    let strip_h = LegendGrid::strip_height(&legend, plot_w);
    draw_svg(path, (ERROR_SIZE.0, ERROR_SIZE.1 + strip_h), |root| {
        let body = root.titled(&caption, (FONT, 20))?;
        let h = body.dim_in_pixel().1;
        let (area, strip) = body.split_vertically(h.saturating_sub(strip_h));
        let mut chart = ChartBuilder::on(&area)
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(t0..t1, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("mean NEES")
            .max_light_lines(0)
            .draw()?;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(t0, b.lower), (t1, b.upper)],
            ODOMETRY.mix(0.08).filled(),
        )))?;
        chart.draw_series(LineSeries::new(
            pts.iter().map(|&(t, m)| (t, m.min(y_max))),
            ESTIMATE.stroke_width(2),
        ))?;
        for value in [b.lower, b.upper] {
            chart.draw_series(LineSeries::new(
                [(t0, value), (t1, value)],
                ODOMETRY.stroke_width(1),
            ))?;
        }
        chart.draw_series(LineSeries::new(
            [(t0, dof), (t1, dof)],
            TRUTH.stroke_width(1),
        ))?;
        let plot = PixelRect::of_ranges(chart.plotting_area().get_pixel_range());
        draw_legend(
            root,
            &legend,
            &plot,
            strip.get_pixel_range().1.start,
            plot_w,
        )?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n = 0` used to give one point at 2π·0/0 = NaN.
    #[test]
    fn ellipse_with_no_segments_has_no_points() {
        let cov = Matrix2::new(4.0, 0.0, 0.0, 1.0);
        assert!(ellipse_points(1.0, 2.0, &cov, 3.0, 0).is_empty());
        let one = ellipse_points(1.0, 2.0, &cov, 3.0, 1);
        assert_eq!(one.len(), 2);
        assert!(one.iter().all(|p| p.0.is_finite() && p.1.is_finite()));
        let ring = ellipse_points(1.0, 2.0, &cov, 3.0, 4);
        assert_eq!(ring.len(), 5);
        assert!((ring[0].0 - ring[4].0).abs() < 1e-12 && (ring[0].1 - ring[4].1).abs() < 1e-12);
        // The semi-axes are 3σ: 6 along x, 3 along y.
        let reach_x = ring.iter().map(|p| (p.0 - 1.0).abs()).fold(0.0, f64::max);
        let reach_y = ring.iter().map(|p| (p.1 - 2.0).abs()).fold(0.0, f64::max);
        assert!((reach_x - 6.0).abs() < 1e-9 && (reach_y - 3.0).abs() < 1e-9);
    }

    use nalgebra::{Matrix3, Vector3};
    use vslam_geometry::Pose2;
    use vslam_map::WorldLandmark;

    fn temp_svg(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!(
            "vslam-eval-figures-{name}-{}.svg",
            std::process::id()
        ))
    }

    fn record(t: f64, truth: (f64, f64), odometry: (f64, f64), var: f64) -> StepRecord {
        StepRecord {
            t,
            truth: Pose2::new(truth.0, truth.1, 0.0),
            odometry: Pose2::new(odometry.0, odometry.1, 0.0),
            estimate: Pose2::new(truth.0 + 0.05, truth.1 - 0.05, 0.0),
            estimate_cov: Matrix3::from_diagonal(&Vector3::new(var / 2.0, var / 2.0, 1e-4)),
            nis: None,
            nis_dof: 0,
            landmarks_mapped: 0,
            step_seconds: 0.0,
        }
    }

    /// Paths that sweep the whole plot: the truth row by row (y = 0, 0.5, …, 10), the
    /// odometry column by column, so that a legend anywhere inside the plot area would
    /// lie on data; landmarks in the four corners and the centre.
    fn sweeping_run() -> (Vec<StepRecord>, Vec<EstimatedLandmark>, World) {
        let mut records = Vec::new();
        for k in 0..=20 {
            let c = 0.5 * k as f64;
            let (a, b) = if k % 2 == 0 { (0.0, 10.0) } else { (10.0, 0.0) };
            for (j, u) in [a, b].into_iter().enumerate() {
                let t = records.len() as f64;
                records.push(record(t, (u, c), (c, if j == 0 { a } else { b }), 0.01));
            }
        }
        let corners = [
            (0.0, 0.0),
            (10.0, 0.0),
            (0.0, 10.0),
            (10.0, 10.0),
            (5.0, 5.0),
        ];
        let world = World {
            landmarks: corners
                .iter()
                .enumerate()
                .map(|(i, &(x, y))| WorldLandmark {
                    id: i as u64,
                    position: Vector3::new(x, y, 1.0),
                })
                .collect(),
            room: Some([-0.5, -0.5, 10.5, 10.5]),
        };
        let landmarks = corners
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| EstimatedLandmark {
                feature_id: i as u64,
                mean: Vector3::new(x + 0.1, y - 0.1, 1.0),
                cov: Matrix3::identity() * 0.04,
            })
            .collect();
        (records, landmarks, world)
    }

    /// One drawn SVG element: its tag, its stroke colour (lower case) and the pixels
    /// it covers, as segments (a point is a segment of length 0).
    #[derive(Debug)]
    struct Shape {
        tag: String,
        stroke: String,
        segments: Vec<((f64, f64), (f64, f64))>,
    }

    fn shapes(svg: &str) -> Vec<Shape> {
        let doc = roxmltree::Document::parse(svg).expect("valid XML");
        let num = |n: &roxmltree::Node<'_, '_>, a: &str| -> f64 {
            n.attribute(a)
                .unwrap_or_else(|| panic!("<{}> without {a}", n.tag_name().name()))
                .parse()
                .unwrap()
        };
        let mut out = Vec::new();
        for n in doc.descendants().filter(|n| n.is_element()) {
            let tag = n.tag_name().name();
            let segments = match tag {
                "polyline" | "polygon" => {
                    let pts: Vec<(f64, f64)> = n
                        .attribute("points")
                        .unwrap()
                        .split_whitespace()
                        .map(|p| {
                            let (x, y) = p.split_once(',').unwrap();
                            (x.parse().unwrap(), y.parse().unwrap())
                        })
                        .collect();
                    if pts.len() == 1 {
                        vec![(pts[0], pts[0])]
                    } else {
                        pts.windows(2).map(|w| (w[0], w[1])).collect()
                    }
                }
                "line" => vec![(
                    (num(&n, "x1"), num(&n, "y1")),
                    (num(&n, "x2"), num(&n, "y2")),
                )],
                "circle" => {
                    let (x, y, r) = (num(&n, "cx"), num(&n, "cy"), num(&n, "r"));
                    vec![
                        ((x - r, y - r), (x + r, y + r)),
                        ((x - r, y + r), (x + r, y - r)),
                    ]
                }
                "rect" => {
                    let (x, y) = (num(&n, "x"), num(&n, "y"));
                    let (w, h) = (num(&n, "width"), num(&n, "height"));
                    vec![((x, y), (x + w, y + h)), ((x, y + h), (x + w, y))]
                }
                "text" => {
                    let p = (num(&n, "x"), num(&n, "y"));
                    vec![(p, p)]
                }
                "svg" => continue,
                other => panic!("unexpected <{other}> in a figure"),
            };
            let stroke = n
                .attribute("stroke")
                .or(n.attribute("fill"))
                .unwrap_or("")
                .to_lowercase();
            out.push(Shape {
                tag: tag.to_string(),
                stroke,
                segments,
            });
        }
        out
    }

    /// Whether the segment a–b meets the rectangle (Liang–Barsky).
    fn segment_meets(r: &PixelRect, a: (f64, f64), b: (f64, f64)) -> bool {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
        for (p, q) in [
            (-dx, a.0 - r.x0 as f64),
            (dx, r.x1 as f64 - a.0),
            (-dy, a.1 - r.y0 as f64),
            (dy, r.y1 as f64 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return false;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        t0 <= t1
    }

    fn meets(shape: &Shape, r: &PixelRect) -> bool {
        shape.segments.iter().any(|&(a, b)| segment_meets(r, a, b))
    }

    /// The SVG elements a legend of `entries` draws: its background and its border,
    /// then per entry its glyph (a cross is two lines) and its label.
    fn legend_element_count(entries: &[LegendEntry]) -> usize {
        2 + entries
            .iter()
            .map(|e| match e.glyph {
                Glyph::Line(..) | Glyph::Dot(_) => 2,
                Glyph::Cross(_) => 3,
            })
            .sum::<usize>()
    }

    /// The legend is outside the plot area, inside the figure, and nothing but its own
    /// elements meets its frame; every data element is inside the plot area.
    fn check_legend_clear(svg: &str, layout: &Layout, entries: &[LegendEntry], size: (u32, u32)) {
        let frame = layout.legend.expect("a legend");
        let plot = layout.plot;
        assert!(
            !frame.intersects(&plot),
            "{frame:?} overlaps the plot {plot:?}"
        );
        assert!(frame.x0 >= 0 && frame.y0 >= 0, "{frame:?}");
        assert!(
            frame.x1 <= size.0 as i32 && frame.y1 <= size.1 as i32,
            "{frame:?} in {size:?}"
        );
        let all = shapes(svg);
        // Less the figure's white background.
        let background = |s: &Shape| {
            s.tag == "rect" && s.segments[0] == ((0.0, 0.0), (f64::from(size.0), f64::from(size.1)))
        };
        let in_legend: Vec<&Shape> = all
            .iter()
            .filter(|s| !background(s) && meets(s, &frame))
            .collect();
        assert_eq!(
            in_legend.len(),
            legend_element_count(entries),
            "elements meeting the legend's frame {frame:?}: {in_legend:#?}"
        );
        // The labels fit in the frame, by the width estimate the layout uses.
        let grid = LegendGrid::new(entries, plot.x1 - plot.x0);
        for (i, e) in entries.iter().enumerate() {
            let (x, y) = grid.cell(&frame, i);
            let end = x + LEGEND_SAMPLE + LEGEND_TEXT_GAP + label_width(&e.label);
            assert!(end <= frame.x1 - LEGEND_PAD, "{} overflows", e.label);
            assert!(y - LEGEND_ROW / 2 >= frame.y0 && y + LEGEND_ROW / 2 <= frame.y1);
        }
        // The data (every polyline or circle outside the legend) is in the plot area.
        for s in all.iter().filter(|s| {
            // Curves, outlines and dots; not the axes and ticks (two points).
            (s.tag == "circle" || s.tag == "polyline" && s.segments.len() > 1) && !meets(s, &frame)
        }) {
            let slack = if s.tag == "circle" { 5.0 } else { 0.0 };
            for &(a, b) in &s.segments {
                for p in [a, b] {
                    let grown = PixelRect {
                        x0: plot.x0 - slack as i32,
                        y0: plot.y0 - slack as i32,
                        x1: plot.x1 + slack as i32,
                        y1: plot.y1 + slack as i32,
                    };
                    assert!(grown.contains(p), "{} at {p:?} outside {plot:?}", s.tag);
                }
            }
        }
    }

    fn svg_size(svg: &str) -> (u32, u32) {
        let doc = roxmltree::Document::parse(svg).unwrap();
        let root = doc.root_element();
        (
            root.attribute("width").unwrap().parse().unwrap(),
            root.attribute("height").unwrap().parse().unwrap(),
        )
    }

    #[test]
    fn map_and_paths_legends_cover_no_data() {
        let (records, landmarks, world) = sweeping_run();
        let path = temp_svg("map");
        let layout = map_chart(&path, "Map and paths", &records, &landmarks, &world).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        let entries = map_legend(&world, &landmarks);
        assert_eq!(entries.len(), 6);
        check_legend_clear(&svg, &layout, &entries, svg_size(&svg));
        // The sweep reaches every part of the plot: a legend-sized box anywhere in the
        // plot area would meet data (so the check above can fail).
        let frame = layout.legend.unwrap();
        let (w, h) = (frame.x1 - frame.x0, frame.y1 - frame.y0);
        let data: Vec<Shape> = shapes(&svg)
            .into_iter()
            .filter(|s| s.tag == "polyline" && !meets(s, &frame))
            .collect();
        let p = layout.plot;
        for (x0, y0) in [
            (p.x0, p.y0),
            (p.x1 - w, p.y0),
            (p.x0, p.y1 - h),
            (p.x1 - w, p.y1 - h),
            ((p.x0 + p.x1 - w) / 2, (p.y0 + p.y1 - h) / 2),
        ] {
            let b = PixelRect {
                x0,
                y0,
                x1: x0 + w,
                y1: y0 + h,
            };
            assert!(data.iter().any(|s| meets(s, &b)), "{b:?} is empty");
        }

        let layout = paths_chart(&path, &records, &world).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        let outline = World {
            landmarks: Vec::new(),
            room: world.room,
        };
        check_legend_clear(&svg, &layout, &map_legend(&outline, &[]), svg_size(&svg));
        std::fs::remove_file(&path).unwrap();
    }

    /// The map keeps x and y at one scale: the plot's aspect, measured, is used.
    #[test]
    fn map_has_equal_axes() {
        let (records, landmarks, world) = sweeping_run();
        let path = temp_svg("aspect");
        let layout = map_chart(&path, "Map and paths", &records, &landmarks, &world).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        // The room's outline: a polyline of 5 points, a square of 11 m.
        let room = shapes(&svg)
            .into_iter()
            .find(|s| s.stroke == "#787878" && s.tag == "polyline" && s.segments.len() == 4)
            .expect("the room");
        let xs: Vec<f64> = room.segments.iter().map(|s| s.0.0).collect();
        let ys: Vec<f64> = room.segments.iter().map(|s| s.0.1).collect();
        let span = |v: &[f64]| {
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                - v.iter().copied().fold(f64::INFINITY, f64::min)
        };
        let (w, h) = (span(&xs), span(&ys));
        assert!((w - h).abs() <= 2.0, "room drawn {w} × {h} px");
        assert!(w > 0.5 * (layout.plot.x1 - layout.plot.x0) as f64);
    }

    fn slip() -> Vec<TimeSpan> {
        vec![
            TimeSpan {
                start: 10.0,
                end: 12.0,
                label: "slip".into(),
            },
            TimeSpan {
                start: 39.0,
                end: 40.0,
                label: "lift".into(),
            },
        ]
    }

    #[test]
    fn error_legends_cover_no_data() {
        let (records, _, _) = sweeping_run();
        let path = temp_svg("error");
        for which in [Track::Odometry, Track::Estimate] {
            let (layout, _) = error_chart(&path, &records, which, &slip()).unwrap();
            let svg = std::fs::read_to_string(&path).unwrap();
            let n = if which == Track::Estimate { 2 } else { 1 };
            let entries: Vec<LegendEntry> = (0..n)
                .map(|i| {
                    let label = if i == 0 {
                        format!("{} squared error", which.name())
                    } else {
                        "σx² + σy² (predicted)".into()
                    };
                    entry(label, Glyph::Line(TRUTH, 1))
                })
                .collect();
            check_legend_clear(&svg, &layout, &entries, svg_size(&svg));
            let doc = roxmltree::Document::parse(&svg).unwrap();
            let texts: Vec<&str> = doc
                .descendants()
                .filter(|n| n.has_tag_name("text"))
                .filter_map(|n| n.text())
                .map(str::trim)
                .filter(|t| ["slip", "lift"].contains(t))
                .collect();
            assert_eq!(texts, ["slip", "lift"]);
        }
        std::fs::remove_file(&path).unwrap();
    }

    /// A run like MRCLAM robot 3's: a predicted variance around 0.01–0.05 m², an error
    /// mostly of its size with one spike 30 times taller.
    fn spiky_run() -> Vec<StepRecord> {
        (0..600)
            .map(|i| {
                let t = i as f64 * 0.5;
                let var = 0.01 + 0.04 * (0.5 + 0.5 * (t / 40.0).sin());
                let e = if (100..110).contains(&i) {
                    1.7
                } else {
                    (var * (0.3 + 1.4 * (0.5 + 0.5 * (t / 7.0).cos()))).sqrt()
                };
                record(t, (t * 0.01, 0.0), (t * 0.01, 0.0), var).with_estimate_error(e)
            })
            .collect()
    }

    trait WithError {
        fn with_estimate_error(self, e: f64) -> Self;
    }

    impl WithError for StepRecord {
        fn with_estimate_error(mut self, e: f64) -> Self {
            self.estimate = Pose2::new(self.truth.x + e, self.truth.y, 0.0);
            self
        }
    }

    /// Heights (0 at the bottom of the plot area, 1 at its top) of the vertices of the
    /// data polylines of colour `stroke` (not the legend's).
    fn heights(svg: &str, layout: &Layout, stroke: &str) -> Vec<f64> {
        let frame = layout.legend.unwrap();
        let p = layout.plot;
        let mut h: Vec<f64> = shapes(svg)
            .into_iter()
            .filter(|s| {
                // A curve, not an axis or a tick (two points).
                s.tag == "polyline"
                    && s.stroke == stroke
                    && s.segments.len() > 2
                    && !meets(s, &frame)
            })
            .flat_map(|s| s.segments.into_iter().map(|seg| seg.1.1))
            .map(|y| (p.y1 as f64 - y) / (p.y1 - p.y0) as f64)
            .collect();
        h.sort_by(f64::total_cmp);
        h
    }

    /// The criterion of a readable curve: at 90 % of its steps above the bottom of the
    /// plot, its median at 20 % of the height or more, its top at 30 % or more.
    fn readable(h: &[f64]) -> Result<(), String> {
        let n = h.len();
        let above = h.iter().filter(|&&v| v > 0.005).count() as f64 / n as f64;
        let (median, top) = (h[n / 2], h[n - 1]);
        if above >= 0.9 && median >= 0.2 && top >= 0.3 {
            Ok(())
        } else {
            Err(format!(
                "above {above:.3}, median {median:.3}, top {top:.3}"
            ))
        }
    }

    #[test]
    fn variance_is_readable_beside_an_error_spike() {
        let records = spiky_run();
        let path = temp_svg("variance");
        let (layout, axis) = error_chart(&path, &records, Track::Estimate, &[]).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(axis, YAxis::Log { .. }), "{axis:?}");
        let error = heights(&svg, &layout, "#1f77b4");
        let var = heights(&svg, &layout, "#000000");
        // (plotters leaves out a vertex on the pixel of the one before)
        for h in [&error, &var] {
            assert!(h.len() * 10 >= records.len() * 9 && h.len() <= records.len());
        }
        readable(&error).unwrap_or_else(|e| panic!("error: {e}"));
        readable(&var).unwrap_or_else(|e| panic!("variance: {e}"));

        // On the linear axis of before (0 to 1.08 × the highest value), the variance
        // was squashed onto the t axis: the criterion fails there.
        let (sq, v) = error_curves(&records, Track::Estimate);
        let values = |c: &[(f64, f64)]| c.iter().map(|p| p.1).collect::<Vec<f64>>();
        let linear = YAxis::Linear {
            hi: span_max(sq.iter().chain(&v).map(|p| p.1)),
        };
        let mut h: Vec<f64> = values(&v).iter().map(|&x| linear.fraction(x)).collect();
        h.sort_by(f64::total_cmp);
        assert!(readable(&h).is_err(), "the linear axis would do: {h:?}");
    }

    #[test]
    fn log_axis_holds_both_curves() {
        // Orders of magnitude apart: a diverged estimate (error² ~ 100 m²) against a
        // confident variance (~1e-3 m²).
        let err: Vec<f64> = (0..200).map(|i| 100.0 + (i % 7) as f64).collect();
        let var: Vec<f64> = (0..200).map(|i| 1e-3 * (1.0 + 0.01 * i as f64)).collect();
        let axis = YAxis::for_curves(&[&err, &var]);
        let YAxis::Log { lo, hi } = axis else {
            panic!("{axis:?}")
        };
        assert!(lo < 1e-3 && hi > 106.0 && hi / lo >= 100.0);
        for c in [&err, &var] {
            let clipped = c.iter().filter(|&&v| v < lo).count();
            assert!(clipped as f64 <= LOG_CLIPPED * c.len() as f64 + 1.0);
            let top = c.iter().copied().fold(0.0, f64::max);
            assert!(axis.fraction(top) > 0.05 && axis.fraction(top) < 1.0);
        }
        // Zero errors (a perfect start) are drawn at the bottom, not at -∞.
        let with_zeros: Vec<f64> = [0.0; 5].iter().chain(&err).copied().collect();
        let axis = YAxis::for_curves(&[&with_zeros, &var]);
        assert_eq!(axis.clamp(0.0), axis.bottom());
        assert_eq!(axis.fraction(0.0), 0.0);
        // One curve, or a curve without a positive value: linear from 0.
        assert!(matches!(YAxis::for_curves(&[&err]), YAxis::Linear { .. }));
        assert!(matches!(
            YAxis::for_curves(&[&err, &[0.0, 0.0]]),
            YAxis::Linear { .. }
        ));
        assert_eq!(YAxis::for_curves(&[&[], &[]]), YAxis::Linear { hi: 1.0 });
        // at() inverts fraction().
        let axis = YAxis::for_curves(&[&err, &var]);
        for f in [0.0, 0.3, 0.97, 1.0] {
            assert!((axis.fraction(axis.at(f)) - f).abs() < 1e-12);
        }
    }

    #[test]
    fn absolute_times_are_shifted() {
        assert_eq!(time_shift(0.0, 120.0), (0.0, "t [s]".to_string()));
        assert_eq!(time_shift(0.1, 120.0).0, 0.0);
        let (shift, desc) = time_shift(1_248_444_174.6, 1_248_445_000.0);
        assert_eq!(shift, 1_248_444_174.0);
        assert_eq!(desc, "t − 1248444174 [s]");
    }

    #[test]
    fn figures_are_deterministic() {
        let (records, landmarks, world) = sweeping_run();
        let (a, b) = (temp_svg("det-a"), temp_svg("det-b"));
        for p in [&a, &b] {
            map_svg(p, &records, &landmarks, &world).unwrap();
        }
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        for p in [&a, &b] {
            error_svg(p, &spiky_run(), Track::Estimate, &slip()).unwrap();
        }
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        std::fs::remove_file(&a).unwrap();
        std::fs::remove_file(&b).unwrap();
    }

    #[test]
    fn legend_grid_wraps_and_stays_in_the_figure() {
        let line = Glyph::Line(TRUTH, 1);
        let short: Vec<LegendEntry> = (0..7).map(|i| entry(format!("entry {i}"), line)).collect();
        let grid = LegendGrid::new(&short, 400);
        assert!(grid.cols >= 2 && grid.cols * grid.rows >= 7 && grid.cols * (grid.rows - 1) < 7);
        let (w, h) = grid.size();
        assert!(w <= 400, "{w}");
        assert_eq!(
            LegendGrid::strip_height(&short, 400),
            (h + 2 * LEGEND_GAP) as u32
        );
        // Every cell inside the frame, no two alike.
        let frame = grid.frame(200, 10, 900);
        let cells: Vec<(i32, i32)> = (0..7).map(|i| grid.cell(&frame, i)).collect();
        for (i, c) in cells.iter().enumerate() {
            assert!(frame.contains((f64::from(c.0), f64::from(c.1))));
            assert!(!cells[..i].contains(c));
        }
        // A label wider than the room: one column, the frame kept inside the figure.
        let long = [entry("x".repeat(60), line)];
        let grid = LegendGrid::new(&long, 400);
        assert_eq!((grid.cols, grid.rows), (1, 1));
        let frame = grid.frame(200, 10, 1000);
        assert!(frame.x0 >= 0 && frame.x1 <= 1000, "{frame:?}");
        assert_eq!(LegendGrid::strip_height(&[], 400), 0);
    }
}
