//! The figures' tests: legends cover no data, the σ² curve is readable, the map's axes are
//! equal, the output is deterministic.

use super::map::*;
use super::time::*;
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
            s.tag == "polyline" && s.stroke == stroke && s.segments.len() > 2 && !meets(s, &frame)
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
