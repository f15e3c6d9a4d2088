//! The map and paths figures (`map.svg`, `paths.svg`): the room, the three paths, the
//! landmarks with their 3σ ellipses, one legend strip below the plot.

use super::*;
/// Draws the room outline and the three paths into a chart.
pub(super) fn draw_paths<DB: DrawingBackend>(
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
pub(super) fn map_legend(world: &World, landmarks: &[EstimatedLandmark]) -> Vec<LegendEntry> {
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
pub(super) const MAP_SIZE: (u32, u32) = (900, 760);
pub(super) const MAP_Y_LABELS: u32 = 50;

pub(super) fn map_chart(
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

pub(super) fn paths_chart(
    path: &Path,
    records: &[StepRecord],
    world: &World,
) -> Result<Layout, EvalError> {
    let outline = World {
        landmarks: Vec::new(),
        room: world.room,
    };
    map_chart(path, "Paths", records, &[], &outline)
}
