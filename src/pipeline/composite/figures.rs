//! The composite identification's figures.
use super::allan_check::AllanCheck;
use super::axes::AxisModels;
use crate::Result;
use mmae_core::stats::allan::AllanAxis;

/// Candidate colours of the model figures (Tableau 10 and navy, olive; in the order the plotted candidates come; as many
/// as the catalogue has members, so no two bands of one figure share a colour).
const COLOURS: [plotters::style::RGBColor; 12] = [
    plotters::style::RGBColor(214, 39, 40),
    plotters::style::RGBColor(44, 160, 44),
    plotters::style::RGBColor(148, 103, 189),
    plotters::style::RGBColor(255, 127, 14),
    plotters::style::RGBColor(23, 190, 207),
    plotters::style::RGBColor(140, 86, 75),
    plotters::style::RGBColor(227, 119, 194),
    plotters::style::RGBColor(127, 127, 127),
    plotters::style::RGBColor(188, 189, 34),
    plotters::style::RGBColor(31, 119, 180),
    plotters::style::RGBColor(0, 0, 128),
    plotters::style::RGBColor(128, 128, 0),
];

/// The piecewise model's band in the model figures (magenta: neither a candidate's colour nor the data's black).
const PIECEWISE_COLOUR: plotters::style::RGBColor = plotters::style::RGBColor(190, 0, 190);

const _: () = assert!(COLOURS.len() >= mmae_core::model::composite::CATALOGUE.len(), "a colour per catalogue member");

/// The files of the model figures for each axis.
pub fn figure_files() -> Vec<String> {
    mmae_core::model::AXIS_NAMES
        .iter()
        .flat_map(|a| [format!("models_{a}.png"), format!("posterior_{a}.png"), format!("segments_{a}.png")])
        .collect()
}

/// models_A.png (the data's Allan deviation with every candidate's, the chosen one wide) and
/// posterior_A.png (the chosen model's marginals and pair plot) per axis, and segments_A.png (the
/// segment test's ML values) where it ran.
pub fn figures(out: &crate::io::out::OutDir, axes: &[AxisModels], allan: [&AllanAxis; 3], source: &str) -> Result<Vec<String>> {
    let deg_h = 180.0 / std::f64::consts::PI * 3600.0;
    let name = crate::pipeline::report::figure_name(source);
    let mut files = Vec::new();
    // a check's band in deg/h
    let band = |name: String, k: &AllanCheck, color: plotters::style::RGBColor, wide: bool| crate::plot::ModelBand {
        name,
        mean: k.mean.iter().map(|v| v * deg_h).collect(),
        lo: k.lo.iter().map(|v| v * deg_h).collect(),
        hi: k.hi.iter().map(|v| v * deg_h).collect(),
        color: Some(color),
        wide,
    };
    for am in axes {
        let sel = &am.selection;
        let d = allan[am.index];
        let models = sel
            .candidates
            .iter()
            .zip(&am.checks)
            .enumerate()
            .filter_map(|(i, (c, chk))| chk.as_ref().map(|k| (i, c, k)))
            .enumerate()
            .map(|(slot, (i, c, k))| {
                let name = format!("{}{} P={:.2}", c.model, if i == sel.chosen { " (chosen)" } else { "" }, c.probability);
                band(name, k, COLOURS[slot % COLOURS.len()], i == sel.chosen)
            })
            .chain(
                am.piecewise
                    .as_ref()
                    .zip(am.segments.as_ref())
                    .map(|(k, s)| band(format!("one fit per segment ({})", s.ranges_s.len()), k, PIECEWISE_COLOUR, false)),
            )
            .collect();
        let curve = crate::plot::AllanCurve {
            name: format!("{} (data, 95% CI)", am.axis()),
            tau: d.tau_s.clone(),
            adev: d.adev.iter().map(|v| v * deg_h).collect(),
            lo: d.lo.iter().map(|v| v * deg_h).collect(),
            hi: d.hi.iter().map(|v| v * deg_h).collect(),
            models,
            color: crate::plot::TRUTH,
            marks: Vec::new(),
        };
        let title = format!("Allan deviation and candidate models, axis {}: {name}", am.axis());
        files
            .push(crate::pipeline::report::figure(out, &format!("models_{}.png", am.axis()), |p| crate::plot::allan(p, &title, &[curve]))?);
        let f = sel.chosen();
        let panels: Vec<crate::plot::MarginalPanel> = f
            .params
            .iter()
            .map(|p| crate::plot::MarginalPanel {
                label: format!("{} [{}]{}", p.param.name, p.param.unit, if p.resolved { "" } else { " (under 3 grid steps)" }),
                x: p.axis.clone(),
                p: p.marginal.clone(),
                marks: vec![("ML".into(), p.ml, crate::plot::FIXED), ("mean".into(), p.mean, crate::plot::TRUTH)],
            })
            .collect();
        let pair = f.pair.as_ref().map(|(i, j, m2)| crate::plot::PairPanel {
            xlabel: format!("{} [{}]", f.params[*i].param.name, f.params[*i].param.unit),
            ylabel: format!("{} [{}]", f.params[*j].param.name, f.params[*j].param.unit),
            x: f.params[*i].axis.clone(),
            y: f.params[*j].axis.clone(),
            p: m2.clone(),
        });
        let title = format!("posterior of {} on axis {} ({} hypotheses, {}): {name}", f.model, am.axis(), f.points.len(), f.layout);
        files.push(crate::pipeline::report::figure(out, &format!("posterior_{}.png", am.axis()), |p| {
            crate::plot::marginals(p, &title, &panels, pair.as_ref())
        })?);
        if let Some(s) = &am.segments {
            let mid: Vec<f64> = s.ranges_s.iter().map(|r| 0.5 * (r.0 + r.1)).collect();
            let panels: Vec<crate::plot::SegmentPanel> = s
                .params
                .iter()
                .map(|p| crate::plot::SegmentPanel {
                    label: format!("{} [{}]", p.name, p.unit),
                    t: mid.clone(),
                    value: p.ml.clone(),
                    lo: p.ml.iter().zip(&p.ln_sd).map(|(v, sd)| v * (-1.96 * sd).exp()).collect(),
                    hi: p.ml.iter().zip(&p.ln_sd).map(|(v, sd)| v * (1.96 * sd).exp()).collect(),
                    pooled: p.pooled,
                    note: match p.wald {
                        Some(w) => {
                            format!("Wald {}{}", super::stationarity::Stationarity::p_words(w.2), if p.moves { " (moves)" } else { "" })
                        }
                        None => "not tested (a segment does not identify it)".into(),
                    },
                })
                .collect();
            let title = format!(
                "{} on {} segments, axis {}: LR {:.1} on {} dof, {}{}: {name}",
                s.model,
                s.ranges_s.len(),
                am.axis(),
                s.lr,
                s.dof,
                if s.bootstrap.is_some() { "Monte Carlo " } else { "" },
                super::stationarity::Stationarity::p_words(s.p_value)
            );
            files.push(crate::pipeline::report::figure(out, &format!("segments_{}.png", am.axis()), |p| {
                crate::plot::segments(p, &title, &panels)
            })?);
        }
    }
    Ok(files)
}
