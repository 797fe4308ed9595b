//! The fleet's figures: every unit's N and K against the batch (fleet_n_k.png) and the Allan deviations
//! overlaid (fleet_allan.png), the units outside the batch in red.
use super::outliers::Marked;
use super::rows::Row;
use super::{FIGURE_ALLAN, FIGURE_BATCH};
use crate::io::out::OutDir;
use crate::plot::{BatchPanel, OverlayPanel};
use crate::Result;
use mmae_core::model::AXIS_NAMES;
use serde_json::Value;

/// rad/s in deg/h.
const DEG_H: f64 = 180.0 / std::f64::consts::PI * 3600.0;

/// A unit's Allan deviation per axis: (tau \[s\], deviation \[deg/h\]).
pub type Curves = [(Vec<f64>, Vec<f64>); 3];

/// The curves of a summary's `allan` block (empty where an axis has none).
pub fn curves(allan: &Value) -> Curves {
    let v = |axis: &Value, k: &str| {
        axis[k].as_array().map(|v| v.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect::<Vec<f64>>()).unwrap_or_default()
    };
    [0, 1, 2].map(|ax| {
        let axis = &allan["axes"][ax];
        (v(axis, "tau_s"), v(axis, "adev").into_iter().map(|d| d * DEG_H).collect())
    })
}

/// Writes both figures; `allan`: each identified unit's file and its Allan curves.
pub fn write(out: &OutDir, rows: &[Row], marked: &Marked, allan: &[(String, Curves)]) -> Result<Vec<String>> {
    let mut panels = Vec::new();
    for (what, unit, pick) in [("N", "rad/s/sqrt(Hz)", 0usize), ("K", "rad/s^2/sqrt(Hz)", 1)] {
        for (ax, a) in AXIS_NAMES.iter().enumerate() {
            let on: Vec<&Row> = rows.iter().filter(|r| r.axis == *a).collect();
            let b = if pick == 0 { marked.batches[ax].0 } else { marked.batches[ax].1 };
            let (median, lo, hi) = match b {
                Some(b) => {
                    let half = marked.threshold * 1.4826 * b.mad_ln;
                    (b.median_ln.exp(), (b.median_ln - half).exp(), (b.median_ln + half).exp())
                }
                None => (f64::NAN, f64::NAN, f64::NAN),
            };
            panels.push(BatchPanel {
                label: format!("{what} on {a} [{unit}]"),
                values: on.iter().map(|r| if pick == 0 { r.n } else { r.k }.unwrap_or(f64::NAN)).collect(),
                outside: on.iter().map(|r| if pick == 0 { r.n_z } else { r.k_z }.is_some_and(|z| z.abs() > marked.threshold)).collect(),
                median,
                lo,
                hi,
            });
        }
    }
    let mut files = vec![crate::pipeline::report::figure(out, FIGURE_BATCH, |p| {
        crate::plot::batch(p, "The banks' N and K of every unit against the batch", &panels)
    })?];
    let outside = |file: &str| marked.outliers.iter().any(|(f, _)| f == file);
    let overlay: Vec<OverlayPanel> = AXIS_NAMES
        .iter()
        .enumerate()
        .map(|(ax, a)| OverlayPanel {
            label: format!("axis {a}"),
            curves: allan.iter().map(|(file, c)| (c[ax].0.clone(), c[ax].1.clone(), outside(file))).collect(),
        })
        .collect();
    files.push(crate::pipeline::report::figure(out, FIGURE_ALLAN, |p| {
        crate::plot::overlay(p, "Allan deviations of every unit (red: outside the batch)", &overlay)
    })?);
    Ok(files)
}
