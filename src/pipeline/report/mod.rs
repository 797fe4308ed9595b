//! What a person reads: the console table, summary.json sections, CSV histories and figures shared by the
//! commands.
pub mod html;

use crate::io::out::OutDir;
use crate::pipeline::identify::bank::Identification;
use crate::plot::{self, Series};
use crate::Result;
use mmae_core::model::units;
use serde_json::{json, Value};

/// The files [`write_identification_outputs`] writes (for [`OutDir::plan`]).
pub const IDENTIFICATION_FILES: &[&str] = &["identification.csv", "fig4_q_estimate.png", "fig5_r_estimate.png", "posterior_heatmap.png"];

/// The per-axis banks' posterior heat maps (identify without `--pooled-only`).
pub const PER_AXIS_HEATMAPS: &[&str] = &["posterior_heatmap_x.png", "posterior_heatmap_y.png", "posterior_heatmap_z.png"];

/// A record's name in a figure's title: its file's name, with a log's topic (`flight.ulg, sensor_combined`;
/// a log's source line holds its path, then its format and topic in parentheses).
pub fn figure_name(source: &str) -> String {
    let file = source.split(" (").next().unwrap_or(source);
    let name = std::path::Path::new(file).file_name().map_or_else(|| file.to_string(), |n| n.to_string_lossy().into_owned());
    let topic = source.split_once("topic ").map(|(_, t)| t.split([',', ')']).next().unwrap_or_default().trim());
    match topic {
        Some(t) if !t.is_empty() => format!("{name}, {t}"),
        _ => name,
    }
}

/// Draws figure `name` into `out` atomically with `draw` (given the path to draw into); returns `name`.
pub fn figure(out: &OutDir, name: &str, draw: impl FnOnce(&std::path::Path) -> Result<(), plot::PlotError>) -> Result<String> {
    out.write(name, |p| draw(p).map_err(crate::Error::from))
}

/// Refuses a non-finite identification result (never printed or written).
pub fn check_identification(id: &Identification, dt: f64) -> Result<()> {
    let m = &id.moments;
    crate::pipeline::error::ensure_finite(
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
    print!("{}", table_text(title, rows));
}

/// The widest line a table prints \[characters\]; everything else is in summary.json and report.html.
pub const TABLE_WIDTH: usize = 120;
/// The key column's widest; a longer key stands on a line of its own.
const KEY_WIDTH: usize = 44;

/// The table as printed: `key | value` lines of at most [`TABLE_WIDTH`] characters, a long value wrapped
/// at spaces onto continuation lines (a single word longer than the column is cut into pieces).
pub fn table_text(title: &str, rows: &[(String, String)]) -> String {
    let w = rows.iter().map(|r| r.0.chars().count()).filter(|&n| n <= KEY_WIDTH).max().unwrap_or(0);
    let room = TABLE_WIDTH - w - 3;
    let longest = rows.iter().map(|r| r.1.chars().count()).max().unwrap_or(0);
    let mut out = format!("\n{title}\n{}\n", "-".repeat((w + 3 + longest.min(room)).min(TABLE_WIDTH)));
    for (a, b) in rows {
        let mut lines = wrap(b, room);
        if lines.is_empty() {
            lines.push(String::new());
        }
        let mut key = a.clone();
        if a.chars().count() > w {
            out += &format!("{}\n", wrap(a, TABLE_WIDTH).join("\n"));
            key = String::new();
        }
        for (i, l) in lines.iter().enumerate() {
            let k = if i == 0 { key.as_str() } else { "" };
            out += format!("{k:<w$} | {l}").trim_end();
            out.push('\n');
        }
    }
    out
}

/// `text` in lines of at most `width` characters, broken at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        let mut word: Vec<char> = word.chars().collect();
        while word.len() > width {
            if !cur.is_empty() {
                lines.push(std::mem::take(&mut cur));
            }
            lines.push(word.drain(..width).collect());
        }
        let word: String = word.into_iter().collect();
        if !cur.is_empty() && cur.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur += &word;
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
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
        // a CRB that is not finite (a flat or singular information, e.g. R at its floor) is said, not printed
        let pm = |v: f64, sd: f64| {
            if sd.is_finite() {
                format!("{v:.4e} +- {sd:.1e}")
            } else {
                format!("{v:.4e} (no CRB: the likelihood is flat there)")
            }
        };
        rows.push(("ML (Q, R) +- CRB".into(), format!("({}, {})", pm(f.q, f.q_crb_std), pm(f.r, f.r_crb_std))));
    }
    if let Some((q, r)) = truth {
        rows.push(("truth (Q, R)".into(), format!("({q:.4e}, {r:.4e})")));
        rows.push(("error E[Q], E[R]".into(), format!("{:+.2}%, {:+.2}%", 100.0 * (m.q_mean / q - 1.0), 100.0 * (m.r_mean / r - 1.0))));
    }
    rows.push(("bank time".into(), format!("{:.3} s", id.bank_seconds)));
    rows
}

/// One table row for a per-axis identification: E\[Q\], E\[R\] with spreads, and the ARW.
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

/// identification.csv, Figs. 4 and 5 (E\[Q\], E\[R\] against the truth) and the posterior heat map.
pub fn write_identification_outputs(out: &OutDir, id: &Identification, truth: Option<(f64, f64)>) -> Result<Vec<String>> {
    write_identification_outputs_with_axes(out, id, &[], truth)
}

/// The axis colours of the per-axis traces (x, y, z), as the Allan figure's.
const AXIS_COLORS: [plotters::style::RGBColor; 3] = [plot::FIXED, plot::ORACLE, plotters::style::RGBColor(148, 103, 189)];

/// [`write_identification_outputs`] with the per-axis banks' online E\[Q\] and E\[R\] drawn beside the
/// pooled bank's in fig4 and fig5 (the values a user is told to take are the per-axis ones).
pub fn write_identification_outputs_with_axes(
    out: &OutDir,
    id: &Identification,
    axes: &[Identification],
    truth: Option<(f64, f64)>,
) -> Result<Vec<String>> {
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
        let pick = |i: &Identification| if name.starts_with("fig4") { i.history.q_mean.clone() } else { i.history.r_mean.clone() };
        for (ax, (i, color)) in axes.iter().zip(AXIS_COLORS).enumerate() {
            let label = format!("axis {} (per-axis bank)", mmae_core::model::AXIS_NAMES[ax]);
            s.push(Series { name: label, x: &i.history.t, y: pick(i), color, width: 1, legend: true });
        }
        let pooled = if axes.is_empty() { "E[.] (MMAE)" } else { "E[.] pooled (the paper's one bank)" };
        s.push(Series { name: pooled.into(), x: &h.t, y: ys.clone(), color: plot::MMAE, width: 2, legend: true });
        files.push(figure(out, name, |p| plot::lines(p, title, "time [s]", ylabel, &s, true))?);
    }
    if id.grid.shape.is_some() {
        let pooled = if axes.is_empty() { "" } else { "pooled bank: " };
        let title = format!("Final posterior, {pooled}{}-hypothesis grid", id.grid.len());
        files.push(figure(out, "posterior_heatmap.png", |p| {
            plot::posterior_heatmap(p, &title, &id.grid.q_axis, &id.grid.r_axis, &id.posterior, truth)
        })?);
    }
    for ((i, name), ax) in axes.iter().zip(PER_AXIS_HEATMAPS).zip(mmae_core::model::AXIS_NAMES) {
        if i.grid.shape.is_some() {
            let title = format!("Final posterior, axis {ax}'s bank: {}-hypothesis grid", i.grid.len());
            files.push(figure(out, name, |p| plot::posterior_heatmap(p, &title, &i.grid.q_axis, &i.grid.r_axis, &i.posterior, truth))?);
        }
    }
    Ok(files)
}

/// Writes summary.json.
pub fn write_summary(out: &OutDir, v: &Value) -> Result<()> {
    out.text("summary.json", &(serde_json::to_string_pretty(v).unwrap_or_default() + "\n"))?;
    Ok(())
}

/// What a command found, once its files are written: summary.json's content, the table's rows, and how
/// the CLI prints them. The Python package (`python/src/lib.rs`) returns it instead of printing.
#[derive(Debug, Clone)]
pub struct Report {
    /// "mmae identify".
    pub title: String,
    /// What summary.json holds.
    pub summary: Value,
    /// The printed table's (key, value) rows.
    pub rows: Vec<(String, String)>,
    /// Print the summary as JSON instead of the table (`--json`).
    pub json: bool,
    /// Nothing to print: the command's output went to stdout already (a single `--export` without `--out`).
    pub printed: bool,
}

impl Report {
    /// Writes summary.json and report.html into `out` (where given) and returns the report.
    pub fn written(out: Option<&OutDir>, title: &str, summary: Value, rows: Vec<(String, String)>, json: bool) -> Result<Report> {
        if let Some(o) = out {
            write_summary(o, &summary)?;
            crate::pipeline::report::html::write(o, title, &rows, &summary)?;
        }
        Ok(Report { title: title.to_string(), summary, rows, json, printed: false })
    }

    /// The report of a run whose output went to stdout already (a single `--export` without `--out`):
    /// nothing more to print, no files.
    pub fn printed(title: &str, summary: Value, rows: Vec<(String, String)>) -> Report {
        Report { title: title.to_string(), summary, rows, json: false, printed: true }
    }

    /// The CLI's output on stdout: the table, or summary.json's text with `--json`.
    pub fn print(&self) {
        if self.printed {
            return;
        }
        if self.json {
            println!("{}", serde_json::to_string_pretty(&self.summary).unwrap_or_default());
        } else {
            print_table(&self.title, &self.rows);
        }
    }

    /// The table as the CLI prints it.
    pub fn table(&self) -> String {
        table_text(&self.title, &self.rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A figure names the file and a log's topic, never a fragment of the source line.
    #[test]
    fn figure_names_are_the_file_and_topic() {
        assert_eq!(figure_name("/data/run 1/gyro.csv"), "gyro.csv");
        assert_eq!(figure_name("../x/a.bag (ROS 1 bag, topic /imu, sensor_msgs/Imu)"), "a.bag, /imu");
        assert_eq!(figure_name("logs/f.ulg (PX4 ULog, topic sensor_combined)"), "f.ulg, sensor_combined");
        assert_eq!(figure_name("<array>"), "<array>");
    }

    /// Every printed line fits in 120 characters, and the words of every key and value are all there, in
    /// order (a long value, a 60-character key, a 150-character word).
    #[test]
    fn table_lines_fit_and_keep_every_word() {
        let long = (0..40).map(|i| format!("w{i}")).collect::<Vec<_>>().join(" ") + " end";
        let rows = vec![
            ("short".to_string(), "1.2345e-3 rad".to_string()),
            ("RMS error, best fixed in hindsight (oracle: needs the truth)".to_string(), long.clone()),
            ("word".to_string(), "q".repeat(150)),
        ];
        let t = table_text("mmae test", &rows);
        assert!(t.lines().all(|l| l.chars().count() <= TABLE_WIDTH), "{t}");
        let words: Vec<&str> = t.split([' ', '\n', '|']).filter(|w| !w.is_empty()).collect();
        let joined = words.join(" ");
        assert!(joined.contains(&long), "{t}");
        assert!(joined.contains("RMS error, best fixed in hindsight (oracle: needs the truth)"));
        assert_eq!(t.matches('q').count(), 150);
    }
}
