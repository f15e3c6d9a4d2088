//! The time figures: the error plots (`error_odometry.svg`, `error_estimate.svg`, the
//! estimate's on a log axis beside its σx² + σy²) and the Monte Carlo NEES (`nees.svg`),
//! with the run's events marked.

use super::*;
pub(super) fn span_max(values: impl Iterator<Item = f64>) -> f64 {
    let m = values.filter(|v| v.is_finite()).fold(0.0, f64::max);
    if m > 0.0 { m * 1.08 } else { 1.0 }
}

/// The y axis of an error plot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum YAxis {
    /// `0..hi`.
    Linear { hi: f64 },
    /// `lo..hi`, logarithmic; values below `lo` are drawn at `lo`.
    Log { lo: f64, hi: f64 },
}

/// Fraction of the (positive, finite) values a logarithmic axis may draw at its bottom.
pub(super) const LOG_CLIPPED: f64 = 0.05;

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
    pub(super) fn for_curves(curves: &[&[f64]]) -> Self {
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

    pub(super) fn bottom(&self) -> f64 {
        match *self {
            Self::Linear { .. } => 0.0,
            Self::Log { lo, .. } => lo,
        }
    }

    pub(super) fn top(&self) -> f64 {
        match *self {
            Self::Linear { hi } | Self::Log { hi, .. } => hi,
        }
    }

    /// `v` as drawn: inside the axis's range.
    pub(super) fn clamp(&self, v: f64) -> f64 {
        if v.is_nan() {
            return self.bottom();
        }
        v.clamp(self.bottom(), self.top())
    }

    /// Height of `v` on the plot: 0 at the bottom, 1 at the top.
    #[cfg(test)]
    pub(super) fn fraction(&self, v: f64) -> f64 {
        let v = self.clamp(v);
        match *self {
            Self::Linear { hi } => v / hi,
            Self::Log { lo, hi } => (v / lo).ln() / (hi / lo).ln(),
        }
    }

    /// The value at height `f` (0 at the bottom, 1 at the top).
    pub(super) fn at(&self, f: f64) -> f64 {
        match *self {
            Self::Linear { hi } => f * hi,
            Self::Log { lo, hi } => lo * (hi / lo).powf(f),
        }
    }
}

/// Draws vertical event spans (shaded) with their labels near the top of the y axis;
/// a label starting in the last tenth of the time axis ends at its span's end instead.
pub(super) fn draw_events<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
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
pub(super) fn time_shift(t_start: f64, t_end: f64) -> (f64, String) {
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
pub(super) fn error_curves(
    records: &[StepRecord],
    which: Track,
) -> (Vec<(f64, f64)>, Vec<(f64, f64)>) {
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

pub(super) const ERROR_SIZE: (u32, u32) = (900, 500);
pub(super) const ERROR_Y_LABELS: u32 = 70;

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

pub(super) fn error_chart(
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
pub(super) struct TimeAxis<'a> {
    pub(super) t0: f64,
    pub(super) t1: f64,
    pub(super) shift: f64,
    pub(super) desc: &'a str,
}

/// Draws the events and the curves (already shifted and clamped) of an error plot;
/// returns the plot area.
pub(super) fn draw_time_curves<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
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
