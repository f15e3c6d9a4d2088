//! SVG figures in the spirit of the reference paper's Fig. 9–12, drawn with plotters'
//! SVG backend (no system fonts: text is written as SVG text elements):
//!
//! - [`map_svg`]: true landmarks, estimated landmarks with their x–y 3σ ellipses, and the
//!   true, odometry and estimated paths;
//! - [`paths_svg`]: the paths only;
//! - [`error_svg`]: squared position error over time of the odometry or of the estimate
//!   (the estimate's with its predicted variance σx² + σy²);
//! - [`nees_svg`]: Monte Carlo mean NEES per step with its χ² band.

use std::path::Path;

use nalgebra::{Matrix2, SymmetricEigen};
use plotters::coord::Shift;
use plotters::prelude::*;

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
const EVENT: RGBColor = RGBColor(255, 127, 14);
const FONT: &str = "sans-serif";

fn plot_err(path: &Path) -> impl Fn(Box<dyn std::error::Error>) -> EvalError + '_ {
    move |e| EvalError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Runs a drawing closure on an SVG file, mapping plotters' errors.
fn draw_svg(
    path: &Path,
    size: (u32, u32),
    f: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), Box<dyn std::error::Error>>,
) -> Result<(), EvalError> {
    let err = plot_err(path);
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(Box::new(e)))?;
    f(&root).map_err(&err)?;
    root.present().map_err(|e| err(Box::new(e)))?;
    Ok(())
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
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    records: &[StepRecord],
    world: &World,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    if let Some([x0, y0, x1, y1]) = world.room {
        chart
            .draw_series(LineSeries::new(
                [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)],
                RGBColor(120, 120, 120).stroke_width(2),
            ))?
            .label("room")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(120, 120, 120)));
    }
    for (track, color) in [
        (Track::Truth, TRUTH),
        (Track::Odometry, ODOMETRY),
        (Track::Estimate, ESTIMATE),
    ] {
        chart
            .draw_series(LineSeries::new(
                records.iter().map(|r| {
                    let p = track.of(r);
                    (p.x, p.y)
                }),
                color.stroke_width(2),
            ))?
            .label(format!("{} path", track.name()))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    Ok(())
}

const MAP_SIZE: (u32, u32) = (900, 760);
// Plot-area aspect: the figure less the label areas and margins (approximate).
const MAP_AREA_ASPECT: f64 = (900.0 - 60.0 - 30.0) / (760.0 - 50.0 - 40.0 - 30.0);

fn map_chart(
    path: &Path,
    title: &str,
    records: &[StepRecord],
    landmarks: &[EstimatedLandmark],
    world: &World,
) -> Result<(), EvalError> {
    let points = records
        .iter()
        .flat_map(|r| [r.truth, r.odometry, r.estimate])
        .map(|p| (p.x, p.y))
        .chain(world.landmarks.iter().map(|l| (l.position.x, l.position.y)))
        .chain(landmarks.iter().map(|l| (l.mean.x, l.mean.y)))
        .chain(world.room.iter().flat_map(|r| [(r[0], r[1]), (r[2], r[3])]));
    let (x0, x1, y0, y1) = equal_bounds(points, MAP_AREA_ASPECT);
    draw_svg(path, MAP_SIZE, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .max_light_lines(0)
            .draw()?;
        draw_paths(&mut chart, records, world)?;
        if !world.is_empty() {
            chart
                .draw_series(world.landmarks.iter().map(|l| {
                    Cross::new(
                        (l.position.x, l.position.y),
                        5,
                        LANDMARK_TRUE.stroke_width(2),
                    )
                }))?
                .label("landmarks (true)")
                .legend(|(x, y)| Cross::new((x + 10, y), 5, LANDMARK_TRUE.stroke_width(2)));
        }
        if !landmarks.is_empty() {
            for l in landmarks {
                let cov = l.cov.fixed_view::<2, 2>(0, 0).into_owned();
                chart.draw_series(std::iter::once(PathElement::new(
                    ellipse_points(l.mean.x, l.mean.y, &cov, 3.0, 48),
                    LANDMARK_EST.stroke_width(1),
                )))?;
            }
            chart
                .draw_series(
                    landmarks
                        .iter()
                        .map(|l| Circle::new((l.mean.x, l.mean.y), 3, LANDMARK_EST.filled())),
                )?
                .label("landmarks (estimated, 3σ)")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, LANDMARK_EST.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::MiddleMiddle)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()?;
        Ok(())
    })
}

/// `map.svg`: true landmarks (crosses), estimated landmarks (dots) with their x–y 3σ
/// covariance ellipses, the room, and the true, odometry and estimated paths (Fig. 9–10).
pub fn map_svg(
    path: impl AsRef<Path>,
    records: &[StepRecord],
    landmarks: &[EstimatedLandmark],
    world: &World,
) -> Result<(), EvalError> {
    map_chart(path.as_ref(), "Map and paths", records, landmarks, world)
}

/// `paths.svg`: the true, odometry and estimated paths (and the room's outline).
pub fn paths_svg(
    path: impl AsRef<Path>,
    records: &[StepRecord],
    world: &World,
) -> Result<(), EvalError> {
    let outline = World {
        landmarks: Vec::new(),
        room: world.room,
    };
    map_chart(path.as_ref(), "Paths", records, &[], &outline)
}

fn span_max(values: impl Iterator<Item = f64>) -> f64 {
    let m = values.filter(|v| v.is_finite()).fold(0.0, f64::max);
    if m > 0.0 { m * 1.08 } else { 1.0 }
}

/// Draws vertical event spans (shaded) with their labels.
fn draw_events<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    events: &[TimeSpan],
    y_max: f64,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    for ev in events {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(ev.start, 0.0), (ev.end.max(ev.start), y_max)],
            EVENT.mix(0.25).filled(),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            ev.label.clone(),
            (ev.start, y_max * 0.97),
            (FONT, 14).into_font().color(&EVENT),
        )))?;
    }
    Ok(())
}

/// `error_odometry.svg` / `error_estimate.svg`: squared position error over time of one
/// track (Fig. 11–12); for the estimate also its predicted variance σx² + σy². `events`
/// are shaded.
pub fn error_svg(
    path: impl AsRef<Path>,
    records: &[StepRecord],
    which: Track,
    events: &[TimeSpan],
) -> Result<(), EvalError> {
    let path = path.as_ref();
    let errors = step_errors(records);
    let sq: Vec<(f64, f64)> = errors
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
    let var: Vec<(f64, f64)> = if which == Track::Estimate {
        records
            .iter()
            .map(|r| (r.t, r.estimate_cov[(0, 0)] + r.estimate_cov[(1, 1)]))
            .collect()
    } else {
        Vec::new()
    };
    let t_end = records.last().map_or(1.0, |r| r.t).max(1e-9);
    let t_start = records.first().map_or(0.0, |r| r.t).min(t_end - 1e-9);
    let y_max = span_max(sq.iter().chain(&var).map(|p| p.1));
    let (title, color) = match which {
        Track::Odometry => ("Squared position error: odometry", ODOMETRY),
        Track::Estimate => ("Squared position error: estimate", ESTIMATE),
        Track::Truth => ("Squared position error: truth", TRUTH),
    };
    draw_svg(path, (900, 500), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(t_start..t_end, 0.0..y_max)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("squared error [m²]")
            .max_light_lines(0)
            .draw()?;
        draw_events(&mut chart, events, y_max)?;
        chart
            .draw_series(LineSeries::new(sq.iter().copied(), color.stroke_width(2)))?
            .label(format!("{} squared error", which.name()))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
        if !var.is_empty() {
            chart
                .draw_series(LineSeries::new(var.iter().copied(), TRUTH.stroke_width(1)))?
                .label("σx² + σy² (predicted)")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], TRUTH));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()?;
        Ok(())
    })
}

/// `nees.svg`: Monte Carlo mean robot NEES per step against time, with the band's bounds
/// and the expected value (the NEES dof); the caption gives the fraction inside.
/// `times[i]` is step i's time (same length as `mc.mean`).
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
    draw_svg(path, (900, 500), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(caption, (FONT, 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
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
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|&(t, m)| (t, m.min(y_max))),
                ESTIMATE.stroke_width(2),
            ))?
            .label("mean NEES")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], ESTIMATE.stroke_width(2)));
        for (value, label) in [(b.lower, "band lower"), (b.upper, "band upper")] {
            chart
                .draw_series(LineSeries::new(
                    [(t0, value), (t1, value)],
                    ODOMETRY.stroke_width(1),
                ))?
                .label(format!("{label} {value:.3}"))
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], ODOMETRY));
        }
        let dof = b.dof as f64;
        chart
            .draw_series(LineSeries::new(
                [(t0, dof), (t1, dof)],
                TRUTH.stroke_width(1),
            ))?
            .label(format!("expected {dof}"))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], TRUTH));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()?;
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
}
