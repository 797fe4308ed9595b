//! The figures of a batch of units (`mmae fleet`): each unit's coefficients against the batch, and their
//! Allan deviations overlaid.
use super::{err, titled_panels, PlotError, FIXED, MMAE, TRUTH};
use plotters::prelude::*;
use std::path::Path;

/// One coefficient on one axis across a batch of units ([`batch`]).
pub struct BatchPanel {
    /// The coefficient with its unit ("N on x [rad/s/sqrt(Hz)]").
    pub label: String,
    /// Each unit's value (NaN: none) and whether the batch rule put it outside.
    pub values: Vec<f64>,
    pub outside: Vec<bool>,
    /// The batch's median and the rule's limits (NaN: no rule on this panel).
    pub median: f64,
    pub lo: f64,
    pub hi: f64,
}

/// A batch of units: one panel per coefficient and axis, log10 of each unit's value against the unit's
/// index, the batch's median as a line, the rule's limits dashed, the units outside in red.
pub fn batch(path: &Path, title: &str, panels: &[BatchPanel]) -> Result<(), PlotError> {
    let (whole, areas) = titled_panels(path, title, 20, panels.len())?;
    for (panel, area) in panels.iter().zip(&areas) {
        let (plot_area, foot) = area.split_vertically(area.dim_in_pixel().1 as i32 - 22);
        let l = |v: f64| if v.is_finite() && v > 0.0 { v.log10() } else { f64::NAN };
        let ys: Vec<f64> =
            panel.values.iter().chain([&panel.median, &panel.lo, &panel.hi]).map(|v| l(*v)).filter(|v| v.is_finite()).collect();
        let (y0, y1) = ys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
        if !(y0.is_finite() && y1.is_finite()) {
            continue;
        }
        let pad = 0.08 * (y1 - y0).max(1e-3);
        let n = panel.values.len().max(1) as f64;
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(62)
            .build_cartesian_2d(-0.5..n - 0.5, (y0 - pad)..(y1 + pad))
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_desc("unit")
            .y_desc(format!("log10 {}", panel.label))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| format!("{v:.2}"))
            .x_labels(6)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err(path))?;
        let m = l(panel.median);
        if m.is_finite() {
            chart
                .draw_series(std::iter::once(PathElement::new(vec![(-0.5, m), (n - 0.5, m)], TRUTH.stroke_width(2))))
                .map_err(err(path))?;
        }
        for lim in [panel.lo, panel.hi].map(l).into_iter().filter(|v| v.is_finite()) {
            chart.draw_series(DashedLineSeries::new(vec![(-0.5, lim), (n - 0.5, lim)], 8, 5, FIXED.stroke_width(1))).map_err(err(path))?;
        }
        for (i, (&v, &out)) in panel.values.iter().zip(&panel.outside).enumerate() {
            let y = l(v);
            if y.is_finite() {
                let c = if out { FIXED } else { MMAE };
                chart.draw_series(std::iter::once(Circle::new((i as f64, y), if out { 6 } else { 4 }, c.filled()))).map_err(err(path))?;
            }
        }
        foot.draw(&Text::new(
            format!(
                "line: the batch's median; dashed: the rule's limits at the batch's typical sd; red: outside ({} units)",
                panel.values.len()
            ),
            (10, 3),
            ("sans-serif", 12),
        ))
        .map_err(err(path))?;
    }
    whole.present().map_err(err(path))?;
    Ok(())
}

/// Many units' Allan deviations on one axis ([`overlay`]): (tau \[s\], deviation \[deg/h\], outside the batch).
pub struct OverlayPanel {
    pub label: String,
    pub curves: Vec<(Vec<f64>, Vec<f64>, bool)>,
}

/// Allan deviations overlaid, one log-log panel per axis: every unit's curve thin and grey, those outside
/// the batch red and drawn last.
pub fn overlay(path: &Path, title: &str, panels: &[OverlayPanel]) -> Result<(), PlotError> {
    let (whole, areas) = titled_panels(path, title, 20, panels.len())?;
    let grey = RGBColor(120, 120, 120);
    for (panel, area) in panels.iter().zip(&areas) {
        let pos = |x: &f64, y: &f64| *x > 0.0 && *y > 0.0 && y.is_finite();
        let pts = || panel.curves.iter().flat_map(|(t, a, _)| t.iter().zip(a)).filter(|(x, y)| pos(x, y));
        let (x0, x1) = pts().fold((f64::INFINITY, 0f64), |(a, b), (x, _)| (a.min(*x), b.max(*x)));
        let (y0, y1) = pts().fold((f64::INFINITY, 0f64), |(a, b), (_, y)| (a.min(*y), b.max(*y)));
        if !(x1 > 0.0 && y1 > 0.0) {
            continue;
        }
        let mut chart = ChartBuilder::on(area)
            .caption(panel.label.clone(), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(62)
            .build_cartesian_2d((x0 / 1.3..x1 * 1.3).log_scale(), (y0 / 1.3..y1 * 1.3).log_scale())
            .map_err(err(path))?;
        chart
            .configure_mesh()
            .x_desc("tau [s]")
            .y_desc("Allan deviation [deg/h]")
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err(path))?;
        for outside in [false, true] {
            for (t, a, _) in panel.curves.iter().filter(|c| c.2 == outside) {
                let p: Vec<(f64, f64)> = t.iter().zip(a).filter(|(x, y)| pos(x, y)).map(|(x, y)| (*x, *y)).collect();
                let style = if outside { FIXED.stroke_width(2) } else { grey.mix(0.5).stroke_width(1) };
                chart.draw_series(LineSeries::new(p, style)).map_err(err(path))?;
            }
        }
    }
    whole.present().map_err(err(path))?;
    Ok(())
}
