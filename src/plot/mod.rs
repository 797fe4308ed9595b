//! PNG figures (plotters, bitmap backend, an embedded DejaVu Sans font so no system fonts are needed).
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

mod batch;
pub use batch::{batch, overlay, BatchPanel, OverlayPanel};

static FONT: Once = Once::new();

fn ensure_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Pixel sizes of the figure kinds: [`lines`], the heat maps ([`posterior_heatmap`], [`grid_heatmap`]),
/// [`loglog`] and [`allan`].
pub const LINES_PX: (u32, u32) = (1000, 600);
pub const HEATMAP_PX: (u32, u32) = (900, 790);
pub const LOGLOG_PX: (u32, u32) = (1000, 640);
pub const ALLAN_PX: (u32, u32) = (1100, 700);

/// One line of a plot.
pub struct Series<'a> {
    pub name: String,
    pub x: &'a [f64],
    pub y: Vec<f64>,
    pub color: RGBColor,
    /// Line width in pixels (the "true" series is drawn bold).
    pub width: u32,
    /// Show in the legend.
    pub legend: bool,
}

/// Colour `i` of `n` along a perceptual-ish ramp, for many similar lines.
pub fn ramp(i: usize, n: usize) -> RGBColor {
    let t = if n <= 1 { 0.5 } else { i as f64 / (n - 1) as f64 };
    let c = ViridisRGB::get_color(t);
    RGBColor(c.0, c.1, c.2)
}

pub const TRUTH: RGBColor = RGBColor(0, 0, 0);
pub const MMAE: RGBColor = RGBColor(31, 119, 180);
pub const FIXED: RGBColor = RGBColor(214, 39, 40);
pub const ORACLE: RGBColor = RGBColor(44, 160, 44);

/// A figure could not be drawn or written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot draw {}: {message}", path.display())]
pub struct PlotError {
    /// The figure's file (the final name, not the temporary one it is drawn into).
    pub path: std::path::PathBuf,
    pub message: String,
}

fn plot_error(path: &Path, message: String) -> PlotError {
    PlotError { path: crate::io::out::target_of(path), message }
}

fn err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| plot_error(path, format!("{e:?}"))
}

/// A line plot; `log_y` draws the y axis logarithmically (non-positive values dropped).
pub fn lines(path: &Path, title: &str, xlabel: &str, ylabel: &str, series: &[Series], log_y: bool) -> Result<(), PlotError> {
    ensure_font();
    let root = BitMapBackend::new(path, LINES_PX).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let finite = |v: &f64| v.is_finite() && (!log_y || *v > 0.0);
    let xs = series.iter().flat_map(|s| s.x.iter().copied()).filter(|v| v.is_finite());
    let (mut x0, mut x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let ys = series.iter().flat_map(|s| s.y.iter().copied()).filter(finite);
    let (mut y0, mut y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !x0.is_finite() || !y0.is_finite() {
        return Err(plot_error(path, "no finite data".into()));
    }
    // a log axis over less than a decade shows nothing a linear one does not, and its ticks (log10 values
    // at even steps) fall on numbers such as 4.571e-5: such a range is drawn linear, with round ticks
    let log_y = log_y && y1 / y0 >= 10.0;
    // one point (a record of one block): an axis around it
    if !(x1 > x0) {
        let d = if x0 == 0.0 { 1.0 } else { x0.abs() * 0.1 };
        x0 -= d;
        x1 += d;
    }
    if !(y1 > y0) {
        let d = if y0 == 0.0 { 1.0 } else { y0.abs() * 0.1 };
        y0 -= d;
        y1 += d;
    }
    // headroom above the data for the legend (upper right), so it never covers a line: one legend row is
    // about 4 % of the plot's height
    let rows = series.iter().filter(|s| s.legend).count();
    if rows > 0 {
        let f = 0.06 + 0.045 * rows as f64;
        if log_y {
            y1 *= (y1 / y0).powf(f / (1.0 - f));
        } else {
            y1 += (y1 - y0) * f / (1.0 - f);
        }
    }
    let mut b = ChartBuilder::on(&root);
    b.caption(title, ("sans-serif", 22)).margin(12).x_label_area_size(45).y_label_area_size(90);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            // log axes are drawn as log10 of the data on a linear axis, labelled with the data's values
            // enough digits that neighbouring ticks differ on narrow ranges
            let decades = if log_y { (y1 / y0).log10() } else { 1.0 };
            let digits = if decades < 0.02 {
                3
            } else if decades < 0.3 {
                2
            } else {
                1
            };
            let sci = move |v: &f64| format!("{:.*e}", digits, 10f64.powf(*v));
            let mut mesh = chart.configure_mesh();
            mesh.x_desc(xlabel).y_desc(ylabel).label_style(("sans-serif", 14)).y_labels(10);
            // a linear axis of small values (a Q, an R) in scientific notation
            let lin = |v: &f64| {
                let a = v.abs();
                if *v == 0.0 {
                    "0".to_string()
                } else if !(1e-3..1e5).contains(&a) {
                    format!("{v:.3e}")
                } else {
                    format!("{v:.4}").trim_end_matches('0').trim_end_matches('.').to_string()
                }
            };
            if log_y {
                mesh.y_label_formatter(&sci);
            } else {
                mesh.y_label_formatter(&lin);
            }
            mesh.draw().map_err(err(path))?;
            let ty = |y: f64| if log_y { y.log10() } else { y };
            for s in series {
                // runs of consecutive finite points, drawn apart: a gap in the data stays a gap
                let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
                for (x, y) in s.x.iter().copied().zip(s.y.iter().copied()) {
                    if x.is_finite() && finite(&y) {
                        runs.last_mut().unwrap().push((x, ty(y)));
                    } else if !runs.last().unwrap().is_empty() {
                        runs.push(Vec::new());
                    }
                }
                let style = ShapeStyle { color: s.color.to_rgba(), filled: false, stroke_width: s.width };
                // a wide polyline is drawn as one polygon whose miter joins spike far past the data at sharp
                // turns (Fig. 3's weights seemed to leave [0, 1]); wide lines are drawn segment by segment
                let segments = |r: Vec<(f64, f64)>| -> Vec<PathElement<(f64, f64)>> {
                    if s.width > 1 {
                        r.windows(2).map(|w| PathElement::new(vec![w[0], w[1]], style)).collect()
                    } else {
                        vec![PathElement::new(r, style)]
                    }
                };
                let mut runs = runs.into_iter().filter(|r| !r.is_empty());
                let first = runs.next().unwrap_or_default();
                let a = chart.draw_series(segments(first)).map_err(err(path))?;
                if s.legend {
                    let c = s.color;
                    let w = s.width.max(2);
                    a.label(s.name.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], ShapeStyle { color: c.to_rgba(), filled: false, stroke_width: w })
                    });
                }
                for r in runs {
                    chart.draw_series(segments(r)).map_err(err(path))?;
                }
            }
            if series.iter().any(|s| s.legend) {
                legend(&mut chart, path)?;
            }
        }};
    }
    if log_y {
        let (l0, l1) = (y0.log10(), y1.log10());
        let pad = 0.05 * (l1 - l0).max(0.2);
        body!(b.build_cartesian_2d(x0..x1, l0 - pad..l1 + pad).map_err(err(path))?);
    } else {
        let pad = 0.05 * (y1 - y0);
        body!(b.build_cartesian_2d(x0..x1, y0 - pad..y1 + pad).map_err(err(path))?);
    }
    root.present().map_err(err(path))?;
    Ok(())
}

/// Heat map of log10 p over a (Q, R) grid, cells indexed `iq * n_r + ir`; `mark` draws a cross (truth).
pub fn posterior_heatmap(
    path: &Path,
    title: &str,
    q_axis: &[f64],
    r_axis: &[f64],
    p: &[f64],
    mark: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let lp: Vec<f64> = p.iter().map(|v| v.max(1e-300).log10()).collect();
    let top = lp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = 12.0; // decades of probability shown
    let marks: Vec<Mark> = mark.map(|(q, r)| Mark { name: "truth".into(), q, r, color: RED, ring: false }).into_iter().collect();
    grid_heatmap(path, title, q_axis, r_axis, &lp, (top - span, top), &format!("colour: log10 posterior, top {span} decades"), &marks)
}

/// A labelled point on a grid heat map: a cross, or (`ring`) a larger circle drawn under the crosses, so
/// that a point sharing a cell with another stays visible.
pub struct Mark {
    pub name: String,
    pub q: f64,
    pub r: f64,
    pub color: RGBColor,
    pub ring: bool,
}

/// Heat map of `values` over a (Q, R) grid (cells `iq * n_r + ir`), coloured from `range.0` (dark) to
/// `range.1` (bright), with labelled crosses at `marks`.
#[allow(clippy::too_many_arguments)]
pub fn grid_heatmap(
    path: &Path,
    title: &str,
    q_axis: &[f64],
    r_axis: &[f64],
    values: &[f64],
    range: (f64, f64),
    colour_label: &str,
    marks: &[Mark],
) -> Result<(), PlotError> {
    ensure_font();
    let (nq, nr) = (q_axis.len(), r_axis.len());
    if nq * nr != values.len() || nq == 0 {
        return Err(plot_error(path, "values are not on a grid".into()));
    }
    let whole = BitMapBackend::new(path, HEATMAP_PX).into_drawing_area();
    whole.fill(&WHITE).map_err(err(path))?;
    // below the map: the colour bar and the marks' legend, off the data
    let (root, footer) = whole.split_vertically(HEATMAP_PX.1 - 80);
    let l = |v: f64| v.log10();
    let half = |a: &[f64]| if a.len() > 1 { 0.5 * (l(a[1]) - l(a[0])) } else { 0.25 };
    let (hq, hr) = (half(q_axis), half(r_axis));
    let (xq0, xq1) = (l(q_axis[0]) - hq, l(q_axis[nq - 1]) + hq);
    let (yr0, yr1) = (l(r_axis[0]) - hr, l(r_axis[nr - 1]) + hr);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(xq0..xq1, yr0..yr1)
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("log10 Q [(rad/s)^2 per step]")
        .y_desc("log10 R [(rad/s)^2]")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err(path))?;
    let span = (range.1 - range.0).max(1e-300);
    chart
        .draw_series((0..nq).flat_map(|iq| (0..nr).map(move |ir| (iq, ir))).map(|(iq, ir)| {
            let v = values[iq * nr + ir];
            let t = if v.is_finite() { ((v - range.0) / span).clamp(0.0, 1.0) } else { 0.0 };
            let c = ViridisRGB::get_color(t);
            let (x, y) = (l(q_axis[iq]), l(r_axis[ir]));
            Rectangle::new([(x - hq, y - hr), (x + hq, y + hr)], RGBColor(c.0, c.1, c.2).filled())
        }))
        .map_err(err(path))?;
    for m in marks.iter().filter(|m| m.ring).chain(marks.iter().filter(|m| !m.ring)) {
        let (x, y) = (l(m.q).clamp(xq0, xq1), l(m.r).clamp(yr0, yr1));
        let style = ShapeStyle { color: m.color.to_rgba(), filled: false, stroke_width: 3 };
        if m.ring {
            chart.draw_series(std::iter::once(Circle::new((x, y), 16, style))).map_err(err(path))?;
        } else {
            chart.draw_series(std::iter::once(Cross::new((x, y), 10, style))).map_err(err(path))?;
        }
    }
    // colour bar: range.0 (dark) .. range.1 (bright), ends labelled
    let font = ("sans-serif", 13);
    let (bx0, bx1, by0, by1) = (80i32, 380i32, 8i32, 22i32);
    for px in bx0..bx1 {
        let c = ViridisRGB::get_color((px - bx0) as f64 / (bx1 - bx0 - 1) as f64);
        footer.draw(&Rectangle::new([(px, by0), (px + 1, by1)], RGBColor(c.0, c.1, c.2).filled())).map_err(err(path))?;
    }
    footer.draw(&Rectangle::new([(bx0, by0), (bx1, by1)], BLACK.stroke_width(1))).map_err(err(path))?;
    footer.draw(&Text::new(format!("{:.3}", range.0), (bx0 - 60, by0), font)).map_err(err(path))?;
    footer.draw(&Text::new(format!("{:.3}", range.1), (bx1 + 6, by0), font)).map_err(err(path))?;
    footer.draw(&Text::new(colour_label.to_string(), (bx1 + 70, by0), font)).map_err(err(path))?;
    // the marks' legend, in a row under the bar
    let mut x = 20;
    for m in marks {
        let (cy, style) = (48, ShapeStyle { color: m.color.to_rgba(), filled: false, stroke_width: 2 });
        if m.ring {
            footer.draw(&Circle::new((x + 6, cy), 6, style)).map_err(err(path))?;
        } else {
            footer.draw(&Cross::new((x + 6, cy), 6, style)).map_err(err(path))?;
        }
        footer.draw(&Text::new(m.name.clone(), (x + 18, cy - 7), font)).map_err(err(path))?;
        x += 30 + 7 * m.name.len() as i32;
    }
    whole.present().map_err(err(path))?;
    Ok(())
}

/// One line of a log-log plot with its own x values.
pub struct XySeries {
    pub name: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub color: RGBColor,
}

/// A log-log line plot with markers (non-positive values dropped), e.g. cost against bank size.
pub fn loglog(path: &Path, title: &str, xlabel: &str, ylabel: &str, series: &[XySeries]) -> Result<(), PlotError> {
    ensure_font();
    let whole = BitMapBackend::new(path, LOGLOG_PX).into_drawing_area();
    whole.fill(&WHITE).map_err(err(path))?;
    // the legend in its own strip right of the plot, never on the data
    let (root, legend_area) = whole.split_horizontally(LOGLOG_PX.0 - 230);
    let pts = || series.iter().flat_map(|s| s.x.iter().zip(&s.y)).filter(|(x, y)| **x > 0.0 && **y > 0.0 && y.is_finite());
    let (x0, x1) = pts().fold((f64::INFINITY, 0f64), |(a, b), (x, _)| (a.min(*x), b.max(*x)));
    let (y0, y1) = pts().fold((f64::INFINITY, 0f64), |(a, b), (_, y)| (a.min(*y), b.max(*y)));
    if !(x1 > 0.0 && y1 > 0.0) {
        return Err(plot_error(path, "no positive data".into()));
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d((x0 / 1.5..x1 * 1.5).log_scale(), (y0 / 3.0..y1 * 3.0).log_scale())
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(err(path))?;
    for s in series {
        let p: Vec<(f64, f64)> =
            s.x.iter().zip(&s.y).filter(|(x, y)| **x > 0.0 && **y > 0.0 && y.is_finite()).map(|(x, y)| (*x, *y)).collect();
        let c = s.color;
        chart.draw_series(LineSeries::new(p.clone(), c.stroke_width(2))).map_err(err(path))?;
        chart.draw_series(p.iter().map(|&(x, y)| Circle::new((x, y), 4, c.filled()))).map_err(err(path))?;
    }
    for (k, s) in series.iter().enumerate() {
        let y = 70 + 26 * k as i32;
        legend_area.draw(&PathElement::new(vec![(6, y), (34, y)], s.color.stroke_width(3))).map_err(err(path))?;
        legend_area.draw(&Circle::new((20, y), 4, s.color.filled())).map_err(err(path))?;
        legend_area.draw(&Text::new(s.name.clone(), (42, y - 8), ("sans-serif", 15))).map_err(err(path))?;
    }
    whole.present().map_err(err(path))?;
    Ok(())
}

/// A model's Allan deviation at the data's averaging times: its mean and credible band.
pub struct ModelBand {
    pub name: String,
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// Its own colour (one of several candidate models, its mean drawn in it, `wide` for the chosen one);
    /// None: the band in the curve's colour with the mean dashed in it (one model per curve).
    pub color: Option<RGBColor>,
    pub wide: bool,
}

/// One axis of an Allan-deviation figure: the data with its interval, and optionally the model's band at
/// the same averaging times.
pub struct AllanCurve {
    pub name: String,
    pub tau: Vec<f64>,
    pub adev: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub models: Vec<ModelBand>,
    pub color: RGBColor,
    /// Points labelled on the curve (the IEEE 952 coefficients where they were read): (tau \[s\], deviation
    /// [deg/h], label).
    pub marks: Vec<(f64, f64, String)>,
}

/// A log-log Allan-deviation figure [deg/h against s]: each axis' points with vertical interval bars, the
/// model's band shaded and its mean drawn thin on top; the legend in its own strip right of the plot (never
/// on the data).
pub fn allan(path: &Path, title: &str, curves: &[AllanCurve]) -> Result<(), PlotError> {
    ensure_font();
    let root = BitMapBackend::new(path, ALLAN_PX).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let (plot_area, legend_area) = root.split_horizontally(ALLAN_PX.0 - 280);
    let all = || {
        curves.iter().flat_map(|c| {
            let m = c.models.iter().flat_map(|m| m.mean.iter().chain(&m.lo).chain(&m.hi));
            c.lo.iter().chain(&c.hi).chain(&c.adev).chain(m).copied().collect::<Vec<_>>()
        })
    };
    let ys: Vec<f64> = all().filter(|v| v.is_finite() && *v > 0.0).collect();
    let xs: Vec<f64> = curves.iter().flat_map(|c| c.tau.iter().copied()).filter(|v| *v > 0.0).collect();
    if ys.is_empty() || xs.is_empty() {
        return Err(plot_error(path, "no positive data".into()));
    }
    let (x0, x1) = xs.iter().fold((f64::INFINITY, 0f64), |(a, b), x| (a.min(*x), b.max(*x)));
    let (y0, y1) = ys.iter().fold((f64::INFINITY, 0f64), |(a, b), y| (a.min(*y), b.max(*y)));
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d((x0 / 1.5..x1 * 1.5).log_scale(), (y0 / 1.5..y1 * 1.5).log_scale())
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .x_desc("averaging time tau [s]")
        .y_desc("Allan deviation [deg/h]")
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(err(path))?;
    let pos = |x: &f64, y: &f64| *x > 0.0 && *y > 0.0 && y.is_finite();
    // model bands first (underneath), then the data, then the model means on top
    for c in curves {
        for ModelBand { lo, hi, color, .. } in &c.models {
            let mut poly: Vec<(f64, f64)> = c.tau.iter().zip(hi).filter(|(x, y)| pos(x, y)).map(|(x, y)| (*x, *y)).collect();
            poly.extend(c.tau.iter().zip(lo).rev().filter(|(x, y)| pos(x, y)).map(|(x, y)| (*x, *y)));
            chart.draw_series(std::iter::once(Polygon::new(poly, color.unwrap_or(c.color).mix(0.18).filled()))).map_err(err(path))?;
        }
    }
    for c in curves {
        let pts: Vec<(f64, f64)> = c.tau.iter().zip(&c.adev).filter(|(x, y)| pos(x, y)).map(|(x, y)| (*x, *y)).collect();
        chart.draw_series(LineSeries::new(pts.clone(), c.color.stroke_width(2))).map_err(err(path))?;
        chart.draw_series(pts.iter().map(|&(x, y)| Circle::new((x, y), 3, c.color.filled()))).map_err(err(path))?;
        let bars = c.tau.iter().zip(c.lo.iter().zip(&c.hi)).filter(|(x, (l, h))| pos(x, l) && pos(x, h));
        chart
            .draw_series(bars.map(|(x, (l, h))| PathElement::new(vec![(*x, *l), (*x, *h)], c.color.stroke_width(1))))
            .map_err(err(path))?;
    }
    for c in curves {
        for ModelBand { mean, color, wide, .. } in &c.models {
            let pts: Vec<(f64, f64)> = c.tau.iter().zip(mean).filter(|(x, y)| pos(x, y)).map(|(x, y)| (*x, *y)).collect();
            match color {
                Some(col) => chart.draw_series(LineSeries::new(pts.clone(), col.stroke_width(if *wide { 4 } else { 2 }))),
                // one model per curve: its mean dashed in the curve's colour (three axes in one figure)
                None => chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, c.color.stroke_width(2))),
            }
            .map_err(err(path))?;
            chart
                .draw_series(pts.iter().map(|&(x, y)| Cross::new((x, y), 3, color.unwrap_or(c.color).stroke_width(1))))
                .map_err(err(path))?;
        }
    }
    // the coefficients read off each curve: a ring and its label
    for c in curves {
        for (tau, v, label) in c.marks.iter().filter(|(t, v, _)| pos(t, v)) {
            chart.draw_series(std::iter::once(Circle::new((*tau, *v), 7, c.color.stroke_width(2)))).map_err(err(path))?;
            chart
                .draw_series(std::iter::once(Text::new(label.clone(), (*tau, *v), ("sans-serif", 15).into_font().color(&c.color))))
                .map_err(err(path))?;
        }
    }
    // the legend strip
    let mut y = 60;
    let font = ("sans-serif", 15);
    for c in curves {
        legend_area.draw(&PathElement::new(vec![(10, y), (40, y)], c.color.stroke_width(3))).map_err(err(path))?;
        legend_area.draw(&Circle::new((25, y), 3, c.color.filled())).map_err(err(path))?;
        legend_area.draw(&Text::new(c.name.clone(), (48, y - 8), font)).map_err(err(path))?;
        y += 26;
        for ModelBand { name, color, wide, .. } in &c.models {
            legend_area
                .draw(&Rectangle::new([(10, y - 7), (40, y + 7)], color.unwrap_or(c.color).mix(0.18).filled()))
                .map_err(err(path))?;
            match color {
                Some(col) => legend_area.draw(&PathElement::new(vec![(10, y), (40, y)], col.stroke_width(if *wide { 4 } else { 2 }))),
                // dashed, as the mean is drawn
                None => [(10, 18), (23, 31), (36, 40)]
                    .iter()
                    .try_for_each(|&(a, b)| legend_area.draw(&PathElement::new(vec![(a, y), (b, y)], c.color.stroke_width(2)))),
            }
            .map_err(err(path))?;
            legend_area.draw(&Text::new(name.clone(), (48, y - 8), font)).map_err(err(path))?;
            y += 30;
        }
    }
    legend_area.draw(&Text::new("bars: data's confidence interval".to_string(), (10, y + 10), ("sans-serif", 13))).map_err(err(path))?;
    legend_area.draw(&Text::new("band: model's credible band".to_string(), (10, y + 28), ("sans-serif", 13))).map_err(err(path))?;
    root.present().map_err(err(path))?;
    Ok(())
}

/// Size of the [`marginals`] figure.
pub const MARGINALS_PX: (u32, u32) = (1200, 820);

/// One parameter's marginal posterior over its (log-spaced) grid axis.
pub struct MarginalPanel {
    /// Parameter name with unit, e.g. "gm1_tau \[s\]".
    pub label: String,
    pub x: Vec<f64>,
    pub p: Vec<f64>,
    /// Vertical lines: (name, value, colour), e.g. the ML point or the truth.
    pub marks: Vec<(String, f64, RGBColor)>,
}

/// The joint marginal of two parameters (row-major, `p[i * y.len() + j]`).
pub struct PairPanel {
    pub xlabel: String,
    pub ylabel: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub p: Vec<f64>,
}

/// A bitmap figure's drawing area.
type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// A [`MARGINALS_PX`] figure with `title` (at `font` px) over a grid of `cells` panels, three to a row
/// ([`marginals`], [`segments`]): the whole area (to present) and the panels' areas.
fn titled_panels<'a>(path: &'a Path, title: &str, font: u32, cells: usize) -> Result<(Area<'a>, Vec<Area<'a>>), PlotError> {
    ensure_font();
    let whole = BitMapBackend::new(path, MARGINALS_PX).into_drawing_area();
    whole.fill(&WHITE).map_err(err(path))?;
    let (head, body) = whole.split_vertically(40);
    head.draw(&Text::new(title.to_string(), (12, 8), ("sans-serif", font))).map_err(err(path))?;
    let cols = cells.clamp(1, 3);
    let rows = cells.div_ceil(cols).max(1);
    let areas = body.split_evenly((rows, cols));
    Ok((whole, areas))
}

/// A model's posterior: one panel per parameter (probability per grid cell against log10 of the value;
/// marks as vertical lines, named under the panel), and the pair plot of the two most correlated
/// parameters (log10 posterior, 6 decades) in the last panel.
pub fn marginals(path: &Path, title: &str, panels: &[MarginalPanel], pair: Option<&PairPanel>) -> Result<(), PlotError> {
    let (whole, areas) = titled_panels(path, title, 22, panels.len() + usize::from(pair.is_some()))?;
    let l = |v: f64| v.log10();
    for (panel, area) in panels.iter().zip(&areas) {
        let (plot_area, foot) = area.split_vertically(area.dim_in_pixel().1 as i32 - 22);
        if panel.x.is_empty() {
            continue;
        }
        let half = if panel.x.len() > 1 { 0.5 * (l(panel.x[1]) - l(panel.x[0])) } else { 0.25 };
        let (x0, x1) = (l(panel.x[0]) - half, l(panel.x[panel.x.len() - 1]) + half);
        let top = panel.p.iter().copied().fold(0.0, f64::max).max(1e-300) * 1.1;
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(52)
            .build_cartesian_2d(x0..x1, 0.0..top)
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_desc(format!("log10 {}", panel.label))
            .x_labels(6)
            .y_desc("posterior per cell")
            .y_label_formatter(&|v| format!("{v:.2}"))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err(path))?;
        chart
            .draw_series(
                panel
                    .x
                    .iter()
                    .zip(&panel.p)
                    .map(|(x, p)| Rectangle::new([(l(*x) - half, 0.0), (l(*x) + half, *p)], MMAE.mix(0.55).filled())),
            )
            .map_err(err(path))?;
        let mut fx = 10;
        for (name, v, c) in &panel.marks {
            let xv = l(*v).clamp(x0, x1);
            chart.draw_series(std::iter::once(PathElement::new(vec![(xv, 0.0), (xv, top)], c.stroke_width(2)))).map_err(err(path))?;
            foot.draw(&PathElement::new(vec![(fx, 10), (fx + 18, 10)], c.stroke_width(2))).map_err(err(path))?;
            foot.draw(&Text::new(name.clone(), (fx + 22, 3), ("sans-serif", 12))).map_err(err(path))?;
            fx += 40 + 7 * name.len() as i32;
        }
    }
    if let (Some(pp), Some(area)) = (pair, areas.get(panels.len())) {
        let (nx, ny) = (pp.x.len(), pp.y.len());
        if nx * ny == pp.p.len() && nx > 0 && ny > 0 {
            let half = |a: &[f64]| if a.len() > 1 { 0.5 * (l(a[1]) - l(a[0])) } else { 0.25 };
            let (hx, hy) = (half(&pp.x), half(&pp.y));
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .caption("pair: log10 posterior (6 decades)", ("sans-serif", 13))
                .x_label_area_size(34)
                .y_label_area_size(52)
                .build_cartesian_2d(l(pp.x[0]) - hx..l(pp.x[nx - 1]) + hx, l(pp.y[0]) - hy..l(pp.y[ny - 1]) + hy)
                .map_err(err(path))?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(format!("log10 {}", pp.xlabel))
                .y_desc(format!("log10 {}", pp.ylabel))
                .label_style(("sans-serif", 12))
                .draw()
                .map_err(err(path))?;
            let top = pp.p.iter().copied().fold(0.0, f64::max).max(1e-300).log10();
            chart
                .draw_series((0..nx).flat_map(|i| (0..ny).map(move |j| (i, j))).map(|(i, j)| {
                    let v = pp.p[i * ny + j].max(1e-300).log10();
                    let c = ViridisRGB::get_color(((v - top + 6.0) / 6.0).clamp(0.0, 1.0));
                    let (x, y) = (l(pp.x[i]), l(pp.y[j]));
                    Rectangle::new([(x - hx, y - hy), (x + hx, y + hy)], RGBColor(c.0, c.1, c.2).filled())
                }))
                .map_err(err(path))?;
        }
    }
    whole.present().map_err(err(path))?;
    Ok(())
}

/// One parameter across a record's segments ([`segments`]).
pub struct SegmentPanel {
    /// Parameter name with unit.
    pub label: String,
    /// Each segment's middle \[s\].
    pub t: Vec<f64>,
    /// Each segment's value and its interval (NaN: no interval).
    pub value: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// The one value of all segments (a horizontal line).
    pub pooled: f64,
    /// A line under the panel (the parameter's test).
    pub note: String,
}

/// A segment test: one panel per parameter, log10 of each segment's value with its interval against the
/// segment's middle time, the pooled value as a horizontal line.
pub fn segments(path: &Path, title: &str, panels: &[SegmentPanel]) -> Result<(), PlotError> {
    let (whole, areas) = titled_panels(path, title, 20, panels.len())?;
    let l = |v: f64| v.log10();
    for (panel, area) in panels.iter().zip(&areas) {
        let (plot_area, foot) = area.split_vertically(area.dim_in_pixel().1 as i32 - 22);
        if panel.t.is_empty() {
            continue;
        }
        let ys: Vec<f64> = panel
            .value
            .iter()
            .chain(&panel.lo)
            .chain(&panel.hi)
            .chain(std::iter::once(&panel.pooled))
            .filter(|v| v.is_finite() && **v > 0.0)
            .map(|v| l(*v))
            .collect();
        let (y0, y1) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        if !(y0.is_finite() && y1.is_finite()) {
            continue;
        }
        let pad = 0.08 * (y1 - y0).max(1e-3);
        let step = if panel.t.len() > 1 { panel.t[1] - panel.t[0] } else { panel.t[0].abs().max(1.0) };
        let (x0, x1) = (panel.t[0] - 0.5 * step, panel.t[panel.t.len() - 1] + 0.5 * step);
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(62)
            .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_desc("segment middle [s]")
            .y_desc(format!("log10 {}", panel.label))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.3}"))
            .x_labels(6)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err(path))?;
        let yp = l(panel.pooled);
        if yp.is_finite() {
            chart.draw_series(std::iter::once(PathElement::new(vec![(x0, yp), (x1, yp)], FIXED.stroke_width(2)))).map_err(err(path))?;
        }
        for (i, &t) in panel.t.iter().enumerate() {
            let (v, lo, hi) = (panel.value[i], panel.lo[i], panel.hi[i]);
            if lo.is_finite() && hi.is_finite() && lo > 0.0 {
                chart
                    .draw_series(std::iter::once(PathElement::new(vec![(t, l(lo)), (t, l(hi))], MMAE.stroke_width(2))))
                    .map_err(err(path))?;
            }
            if v.is_finite() && v > 0.0 {
                chart.draw_series(std::iter::once(Circle::new((t, l(v)), 4, MMAE.filled()))).map_err(err(path))?;
            }
        }
        foot.draw(&PathElement::new(vec![(10, 10), (28, 10)], FIXED.stroke_width(2))).map_err(err(path))?;
        foot.draw(&Text::new(format!("all segments; dots: each one's ML, 95 %; {}", panel.note), (32, 3), ("sans-serif", 12)))
            .map_err(err(path))?;
    }
    whole.present().map_err(err(path))?;
    Ok(())
}

/// The rest-phase figure's size.
pub const REST_PX: (u32, u32) = (1100, 560);

/// A record's three rates against time \[s\], `rest` intervals \[s\] shaded: the rest phases a command found
/// from the readings. Each axis is drawn as its minimum-maximum envelope over about 1500 columns, so a
/// record of millions of readings keeps its spikes and draws in milliseconds. `unit` names the rates' unit
/// (the values are drawn as given).
pub fn rest_phases(path: &Path, title: &str, t: &[f64], rates: [&[f64]; 3], unit: &str, rest: &[(f64, f64)]) -> Result<(), PlotError> {
    ensure_font();
    let root = BitMapBackend::new(path, REST_PX).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let n = t.len();
    if n < 2 || rates.iter().any(|r| r.len() != n) {
        return Err(plot_error(path, "fewer than two readings".into()));
    }
    let (x0, x1) = (t[0], t[n - 1]);
    let finite = || rates.iter().flat_map(|r| r.iter().copied()).filter(|v| v.is_finite());
    let (mut y0, mut y1) = finite().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !(y0.is_finite() && x1 > x0) {
        return Err(plot_error(path, "no finite data".into()));
    }
    if !(y1 > y0) {
        (y0, y1) = (y0 - 1.0, y1 + 1.0);
    }
    let pad = 0.05 * (y1 - y0);
    let top = y1 + 0.18 * (y1 - y0);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0 - pad..top)
        .map_err(err(path))?;
    chart.configure_mesh().x_desc("time [s]").y_desc(format!("rate [{unit}]")).label_style(("sans-serif", 14)).draw().map_err(err(path))?;
    let shade = RGBColor(160, 220, 160);
    let a = chart
        .draw_series(rest.iter().map(|&(s, e)| Rectangle::new([(s, y0 - pad), (e, top)], shade.mix(0.45).filled())))
        .map_err(err(path))?;
    if !rest.is_empty() {
        a.label("rest phase").legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], shade.mix(0.6).filled()));
    }
    let columns = 1500usize.min(n);
    for (ax, (r, color)) in rates.iter().zip([FIXED, ORACLE, MMAE]).enumerate() {
        // per column the lowest and highest reading, visited in time order
        let mut env = Vec::with_capacity(2 * columns);
        for c in 0..columns {
            let (a, b) = (c * n / columns, ((c + 1) * n / columns).max(c * n / columns + 1));
            let seg = r[a..b].iter().copied().filter(|v| v.is_finite());
            let (lo, hi) = seg.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
            if lo.is_finite() {
                env.push((t[a], lo));
                env.push((t[b - 1], hi));
            }
        }
        chart
            .draw_series(std::iter::once(PathElement::new(env, color.stroke_width(1))))
            .map_err(err(path))?
            .label(mmae_core::model::AXIS_NAMES[ax])
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    legend(&mut chart, path)?;
    root.present().map_err(err(path))?;
    Ok(())
}

/// The legend of the line plots: upper right, on a translucent white box.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    path: &Path,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err(path))
}
