//! What a person reads: the console table, summary.json sections, CSV histories and figures shared by the
//! commands.
use super::identify::Identification;
use crate::io::out::OutDir;
use crate::model::units;
use crate::plot::{self, Series};
use crate::Result;
use serde_json::{json, Value};

/// The files [`write_identification_outputs`] writes (for [`OutDir::plan`]).
pub const IDENTIFICATION_FILES: &[&str] = &["identification.csv", "fig4_q_estimate.png", "fig5_r_estimate.png", "posterior_heatmap.png"];

/// Draws figure `name` into `out` atomically with `draw` (given the path to draw into); returns `name`.
pub fn figure(out: &OutDir, name: &str, draw: impl FnOnce(&std::path::Path) -> Result<(), plot::PlotError>) -> Result<String> {
    out.write(name, |p| draw(p).map_err(crate::Error::from))
}

/// Refuses a non-finite identification result (never printed or written).
pub fn check_identification(id: &Identification, dt: f64) -> Result<()> {
    let m = &id.moments;
    super::error::ensure_finite(
        "identification",
        &[
            ("E[Q]", m.q_mean),
            ("E[R]", m.r_mean),
            ("posterior std of Q", m.q_std()),
            ("posterior std of R", m.r_std()),
            ("MAP probability", m.map_p),
            ("sigma_u", units::rrw_from_q(m.q_mean, dt)),
            ("sigma_v", units::arw_from_r(m.r_mean, dt)),
            ("E[b] x", m.b_mean[0]),
            ("E[b] y", m.b_mean[1]),
            ("E[b] z", m.b_mean[2]),
        ],
    )?;
    Ok(())
}

/// The `identification` section of summary.json (Q, R per step in (rad/s)^2; physical units beside).
pub fn identification_json(id: &Identification, dt: f64) -> Value {
    let m = &id.moments;
    let (mq, mr) = (id.grid.q[m.map_index], id.grid.r[m.map_index]);
    let sv = units::arw_from_r(m.r_mean, dt);
    let su = units::rrw_from_q(m.q_mean, dt);
    json!({
        "q_hat": m.q_mean, "r_hat": m.r_mean, "q_std": m.q_std(), "r_std": m.r_std(),
        "map_q": mq, "map_r": mr, "map_p": m.map_p,
        "b_hat_rad_s": m.b_mean,
        "n_hypotheses": id.grid.len(),
        "sigma_u_rad_s1_5": su, "sigma_v_rad_sqrt_s": sv,
        "arw_deg_sqrt_h": units::arw_to_deg_per_sqrt_h(sv),
        "rrw_deg_h_sqrt_h": units::rrw_to_deg_per_h_sqrt_h(su),
        "noise_density_deg_s_sqrt_hz": sv.to_degrees(),
        "engine": id.engine,
        "grid": {
            "shape": id.grid.shape.map(|(a, b)| vec![a, b]),
            "q_range": [id.grid.q_axis.first(), id.grid.q_axis.last()],
            "r_range": [id.grid.r_axis.first(), id.grid.r_axis.last()],
            "how": id.grid_how,
        },
        "ml": id.ml.map(|f| json!({"q": f.q, "r": f.r, "q_crb_std": f.q_crb_std, "r_crb_std": f.r_crb_std, "log_likelihood": f.log_likelihood})),
    })
}

/// Prints a two-column table.
pub fn print_table(title: &str, rows: &[(String, String)]) {
    let w = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    let v = rows.iter().map(|r| r.1.len()).max().unwrap_or(0);
    println!("\n{title}\n{}", "-".repeat(w + v + 3));
    for (a, b) in rows {
        println!("{a:<w$} | {b}");
    }
}

/// Table rows for an identification.
pub fn identification_rows(id: &Identification, dt: f64, truth: Option<(f64, f64)>) -> Vec<(String, String)> {
    let m = &id.moments;
    let sv = units::arw_from_r(m.r_mean, dt);
    let su = units::rrw_from_q(m.q_mean, dt);
    let mut rows = vec![
        ("engine".into(), id.engine.clone()),
        ("hypotheses".into(), format!("{}", id.grid.len())),
        ("E[Q] +- std  [(rad/s)^2/step]".into(), format!("{:.4e} +- {:.2e}", m.q_mean, m.q_std())),
        ("E[R] +- std  [(rad/s)^2]".into(), format!("{:.4e} +- {:.2e}", m.r_mean, m.r_std())),
        ("MAP (Q, R)".into(), format!("({:.4e}, {:.4e})  p = {:.3}", id.grid.q[m.map_index], id.grid.r[m.map_index], m.map_p)),
        ("sigma_v (ARW)".into(), format!("{sv:.4e} rad/sqrt(s) = {:.3} deg/sqrt(h)", units::arw_to_deg_per_sqrt_h(sv))),
        ("sigma_u (RRW)".into(), format!("{su:.4e} rad/s^1.5 = {:.3} deg/h/sqrt(h)", units::rrw_to_deg_per_h_sqrt_h(su))),
    ];
    if let Some(f) = &id.ml {
        rows.push(("ML (Q, R) +- CRB".into(), format!("({:.4e} +- {:.1e}, {:.4e} +- {:.1e})", f.q, f.q_crb_std, f.r, f.r_crb_std)));
    }
    if let Some((q, r)) = truth {
        rows.push(("truth (Q, R)".into(), format!("({q:.4e}, {r:.4e})")));
        rows.push(("error E[Q], E[R]".into(), format!("{:+.2}%, {:+.2}%", 100.0 * (m.q_mean / q - 1.0), 100.0 * (m.r_mean / r - 1.0))));
    }
    rows.push(("bank time".into(), format!("{:.3} s", id.bank_seconds)));
    rows
}

/// One table row for a per-axis identification: E[Q], E[R] with spreads, and the ARW.
pub fn axis_row(id: &Identification, dt: f64) -> String {
    let m = &id.moments;
    let sv = units::arw_from_r(m.r_mean, dt);
    format!(
        "Q {:.4e} +- {:.2e}, R {:.4e} +- {:.2e}  (ARW {:.3} deg/sqrt(h))",
        m.q_mean,
        m.q_std(),
        m.r_mean,
        m.r_std(),
        units::arw_to_deg_per_sqrt_h(sv)
    )
}

/// identification.csv, Figs. 4 and 5 (E[Q], E[R] against the truth) and the posterior heat map.
pub fn write_identification_outputs(out: &OutDir, id: &Identification, truth: Option<(f64, f64)>) -> Result<Vec<String>> {
    let h = &id.history;
    let mut files = Vec::new();
    files.push(
        out.csv(
            "identification.csv",
            &["t_s", "q_hat", "q_std", "r_hat", "r_std", "bx_hat", "by_hat", "bz_hat"],
            (0..h.t.len())
                .map(|k| vec![h.t[k], h.q_mean[k], h.q_std[k], h.r_mean[k], h.r_std[k], h.b_mean[k][0], h.b_mean[k][1], h.b_mean[k][2]]),
        )?,
    );
    for (name, title, ylabel, ys, tv) in [
        ("fig4_q_estimate.png", "MMAE estimate of Q (Fig. 4)", "Q [(rad/s)^2 per step]", &h.q_mean, truth.map(|t| t.0)),
        ("fig5_r_estimate.png", "MMAE estimate of R (Fig. 5)", "R [(rad/s)^2]", &h.r_mean, truth.map(|t| t.1)),
    ] {
        // the reference first, the estimate on top of it (so an estimate on the truth stays visible)
        let mut s = Vec::new();
        if let Some(v) = tv {
            s.push(Series { name: "truth".into(), x: &h.t, y: vec![v; h.t.len()], color: plot::TRUTH, width: 4, legend: true });
        }
        s.push(Series { name: "E[.] (MMAE)".into(), x: &h.t, y: ys.clone(), color: plot::MMAE, width: 2, legend: true });
        files.push(figure(out, name, |p| plot::lines(p, title, "time [s]", ylabel, &s, true))?);
    }
    if id.grid.shape.is_some() {
        let title = format!("Final posterior over the {}-hypothesis grid", id.grid.len());
        files.push(figure(out, "posterior_heatmap.png", |p| {
            plot::posterior_heatmap(p, &title, &id.grid.q_axis, &id.grid.r_axis, &id.posterior, truth)
        })?);
    }
    Ok(files)
}

/// Writes summary.json.
pub fn write_summary(out: &OutDir, v: &Value) -> Result<()> {
    out.text("summary.json", &(serde_json::to_string_pretty(v).unwrap_or_default() + "\n"))?;
    Ok(())
}

/// Ends a file command: summary.json and report.html into the output folder (if any), then the JSON on stdout (`json`) or
/// the table.
pub fn finish(out: Option<&OutDir>, summary: &Value, json: bool, title: &str, rows: &[(String, String)]) -> Result<()> {
    if let Some(o) = out {
        write_summary(o, summary)?;
        super::html::write(o, title, rows, summary)?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(summary).unwrap_or_default());
    } else {
        print_table(title, rows);
    }
    Ok(())
}
