//! `mmae demo`: the paper's simulation (Secs. III and IV.A) on the embedded default scenario.
//! True (Q, R) on a 7 x 7 grid like the paper's; EKF with the MMAE's online noise against the EKF with
//! mis-set noise against the oracle (true noise).
use crate::io::out::OutDir;
use crate::pipeline::attitude::ekf_run::{run_ekf, EkfRun, NoiseSchedule};
use crate::pipeline::identify::bank::{run_bank, Identification, RunOptions};
use crate::pipeline::identify::wref::{bias_channel, WRef};
use crate::pipeline::report;
use crate::plot::{self, Series};
use crate::Result;
use mmae_core::attitude::GyroNoise;
use mmae_core::bank::{Backend, BankConfig, Grid};
use mmae_core::model::simulate::{simulate, star_readings, Recording};
use mmae_core::model::Scenario;
use report::figure;
use serde_json::json;
use std::time::Instant;

/// The mis-set noise of the "fixed" EKF: Q 100x too small and R 10x too large, as a datasheet read without
/// the temperature drift might give (a bias believed far steadier than it is).
pub const MIS_SET: (f64, f64) = (0.01, 10.0);

/// Grid for the demo: n x n, log-spaced over 3 decades in each of Q and R, centred on the truth so the true
/// point is a grid point (n odd), as the paper's 7 x 7 bank.
pub fn demo_grid(n: usize, q: f64, r: f64) -> Grid {
    Grid::centred(n, q, r, 3.0).expect("positive truth gives a valid grid")
}

pub struct Settings {
    pub backend: Backend,
    pub grid_n: usize,
    pub progress: bool,
    /// Record per-hypothesis histories (Figs. 2, 3, 6).
    pub record_hypotheses: bool,
}

pub struct DemoResult {
    pub scenario: Scenario,
    pub rec: Recording,
    pub id: Identification,
    pub mmae: EkfRun,
    pub fixed: EkfRun,
    pub oracle: EkfRun,
    pub fixed_noise: GyroNoise,
    pub truth_index: usize,
    pub seconds: Vec<(&'static str, f64)>,
}

impl DemoResult {
    /// RMS improvement of the MMAE EKF over the mis-set EKF [%].
    pub fn improvement_pct(&self) -> f64 {
        100.0 * (1.0 - self.mmae.rms / self.fixed.rms)
    }
}

/// Runs the demo pipeline in memory.
pub fn run(s: &Scenario, opt: &Settings) -> Result<DemoResult> {
    s.validate()?;
    let mut seconds = Vec::new();
    let t0 = Instant::now();
    let rec = simulate(s);
    let stars = star_readings(&rec, &s.star_tracker, s.seed);
    seconds.push(("simulate", t0.elapsed().as_secs_f64()));
    let (q, r) = (s.q[0], s.r[0]);
    let grid = demo_grid(opt.grid_n, q, r);
    let truth_index = grid.nearest(q, r);
    let samples = bias_channel(&rec, WRef::Truth)?;
    let cfg = BankConfig { p0: s.bias0_sigma * s.bias0_sigma, ..Default::default() };
    let how = format!("{n}x{n} log-spaced over 3 decades centred on the truth", n = opt.grid_n);
    let ro = RunOptions { cfg, backend: opt.backend, record_hypotheses: opt.record_hypotheses, max_points: 1500, progress: opt.progress };
    let id = run_bank(&samples, &rec.t, grid, how, None, &ro)?;
    seconds.push(("bank", id.bank_seconds));
    let t1 = Instant::now();
    let sig = s.star_tracker.sigma_rad;
    let all = |_k: usize| true;
    let mmae = run_ekf(&rec, &stars, &NoiseSchedule::PerSample(&id.per_sample), sig, s.bias0_sigma, &all);
    let fixed_noise = GyroNoise { q: q * MIS_SET.0, r: r * MIS_SET.1 };
    let fixed = run_ekf(&rec, &stars, &NoiseSchedule::Constant(fixed_noise), sig, s.bias0_sigma, &all);
    let oracle = run_ekf(&rec, &stars, &NoiseSchedule::Constant(GyroNoise { q, r }), sig, s.bias0_sigma, &all);
    seconds.push(("ekf", t1.elapsed().as_secs_f64()));
    Ok(DemoResult { scenario: s.clone(), rec, id, mmae, fixed, oracle, fixed_noise, truth_index, seconds })
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Every file [`write_outputs`] may write (checked before the run, [`OutDir::plan`]).
pub const DEMO_FILES: &[&str] = &[
    "summary.json",
    "identification.csv",
    "attitude.csv",
    "fig2_bank_bias.png",
    "fig3_weights.png",
    "fig4_q_estimate.png",
    "fig5_r_estimate.png",
    "fig6_mmae_bias.png",
    "fig7_attitude_error.png",
    "fig8_bias_error.png",
    "posterior_heatmap.png",
    "report.html",
];

/// Writes the table, figures, CSVs and summary.json of a demo run.
pub fn write_outputs(d: &DemoResult, out: &OutDir, total_s: f64) -> Result<()> {
    let t0 = Instant::now();
    let s = &d.scenario;
    report::check_identification(&d.id, s.dt)?;
    crate::pipeline::error::ensure_finite(
        "attitude EKF",
        &[
            ("RMS error with MMAE noise", d.mmae.rms),
            ("RMS error with mis-set noise", d.fixed.rms),
            ("RMS error with true noise", d.oracle.rms),
        ],
    )?;
    let truth = Some((s.q[0], s.r[0]));
    let id = &d.id;
    let mut files = report::write_identification_outputs(out, id, truth)?;
    files.extend(bank_figures(d, out)?);
    // attitude figures and CSV, decimated to ~3000 points
    let n = d.rec.len();
    let stride = n.div_ceil(3000).max(1);
    let ks: Vec<usize> = (0..n).step_by(stride).filter(|&k| d.mmae.err_angle[k].is_finite()).collect();
    let t: Vec<f64> = ks.iter().map(|&k| d.rec.t[k]).collect();
    let pick = |v: &[f64]| ks.iter().map(|&k| v[k]).collect::<Vec<f64>>();
    // the oracle (the reference) wide and underneath, the estimate on top, so an MMAE run on the oracle stays visible
    let fig7 = vec![
        Series {
            name: "EKF with true noise (oracle)".into(),
            x: &t,
            y: pick(&d.oracle.err_angle),
            color: plot::ORACLE,
            width: 3,
            legend: true,
        },
        Series {
            name: "EKF with fixed (mis-set) noise".into(),
            x: &t,
            y: pick(&d.fixed.err_angle),
            color: plot::FIXED,
            width: 1,
            legend: true,
        },
        Series { name: "EKF with MMAE noise".into(), x: &t, y: pick(&d.mmae.err_angle), color: plot::MMAE, width: 1, legend: true },
    ];
    figure(out, "fig7_attitude_error.png", |p| plot::lines(p, "Attitude error angle (Fig. 7)", "time [s]", "error [rad]", &fig7, false))?;
    let bnorm = |r: &EkfRun| ks.iter().map(|&k| r.bias_err[k].iter().map(|x| x * x).sum::<f64>().sqrt()).collect::<Vec<f64>>();
    let (berr_fixed, berr_mmae) = (bnorm(&d.fixed), bnorm(&d.mmae));
    let fig8 = vec![
        Series { name: "EKF with fixed (mis-set) noise".into(), x: &t, y: berr_fixed.clone(), color: plot::FIXED, width: 1, legend: true },
        Series { name: "EKF with MMAE noise".into(), x: &t, y: berr_mmae.clone(), color: plot::MMAE, width: 1, legend: true },
    ];
    figure(out, "fig8_bias_error.png", |p| {
        plot::lines(p, "Bias estimation error |b - b_hat| (Fig. 8)", "time [s]", "error [rad/s]", &fig8, false)
    })?;
    files.extend(["fig7_attitude_error.png".into(), "fig8_bias_error.png".into()]);
    out.csv(
        "attitude.csv",
        &["t_s", "err_mmae_rad", "err_fixed_rad", "err_oracle_rad", "berr_mmae_rad_s", "berr_fixed_rad_s"],
        (0..ks.len()).map(|j| {
            let k = ks[j];
            vec![t[j], d.mmae.err_angle[k], d.fixed.err_angle[k], d.oracle.err_angle[k], berr_mmae[j], berr_fixed[j]]
        }),
    )?;
    files.push("attitude.csv".into());
    let plots_s = t0.elapsed().as_secs_f64();
    let mut timings = serde_json::Map::new();
    for (k, v) in &d.seconds {
        timings.insert(format!("{k}_s"), json!(v));
    }
    timings.insert("outputs_s".into(), json!(plots_s));
    timings.insert("total_s".into(), json!(total_s + plots_s));
    let summary = json!({
        "command": "demo",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "scenario": s,
        "data": {"samples": d.rec.len(), "dt_s": s.dt, "duration_s": s.duration_s, "star_readings": d.mmae.nis.len() + 1},
        "identification": report::identification_json(id, s.dt),
        "truth": {"q": s.q[0], "r": s.r[0], "grid_index": d.truth_index},
        "attitude": {
            "rms_error_rad": {"mmae": d.mmae.rms, "fixed": d.fixed.rms, "oracle": d.oracle.rms},
            "mean_error_rad": {"mmae": d.mmae.mean, "fixed": d.fixed.mean, "oracle": d.oracle.mean},
            "improvement_pct": d.improvement_pct(),
            "paper_improvement_pct": 11.3,
            "mmae_vs_oracle_pct": 100.0 * (d.mmae.rms / d.oracle.rms - 1.0),
            "fixed_noise": {"q": d.fixed_noise.q, "r": d.fixed_noise.r, "how": format!("truth x ({}, {})", MIS_SET.0, MIS_SET.1)},
            "mean_nees": {"mmae": mean(&d.mmae.nees), "fixed": mean(&d.fixed.nees), "oracle": mean(&d.oracle.nees)},
            "mean_nis": {"mmae": mean(&d.mmae.nis), "fixed": mean(&d.fixed.nis), "oracle": mean(&d.oracle.nis)},
        },
        "timings_s": timings,
        "files": files,
    });
    report::write_summary(out, &summary)?;
    let mut rows = report::identification_rows(id, s.dt, truth);
    rows.push(("true grid point wins".into(), format!("{}", id.moments.map_index == d.truth_index)));
    rows.push(("RMS attitude error, MMAE".into(), format!("{:.4e} rad", d.mmae.rms)));
    rows.push(("RMS attitude error, fixed".into(), format!("{:.4e} rad (Q x{}, R x{})", d.fixed.rms, MIS_SET.0, MIS_SET.1)));
    rows.push(("RMS attitude error, oracle".into(), format!("{:.4e} rad", d.oracle.rms)));
    rows.push(("improvement MMAE vs fixed".into(), format!("{:.1}% (paper: 11.3%)", d.improvement_pct())));
    rows.push(("MMAE vs oracle".into(), format!("{:+.2}%", 100.0 * (d.mmae.rms / d.oracle.rms - 1.0))));
    rows.push(("mean NEES oracle (6 dof)".into(), format!("{:.2}", mean(&d.oracle.nees))));
    rows.push(("outputs".into(), out.path.display().to_string()));
    let title = format!("mmae demo (seed {}, {} samples at {} Hz)", s.seed, d.rec.len(), 1.0 / s.dt);
    crate::pipeline::report::html::write(out, &title, &rows, &summary)?;
    report::print_table(&title, &rows);
    Ok(())
}

/// The bank figures of the paper (Figs. 2, 3, 6: each filter's x-axis bias estimate, its posterior weight,
/// the MMAE estimate against the truth), where the run kept the bank's history; the files written.
fn bank_figures(d: &DemoResult, out: &OutDir) -> Result<Vec<String>> {
    let (s, id) = (&d.scenario, &d.id);
    let h = &id.history;
    let tb = d.rec.truth_bias.as_ref().unwrap();
    // the history's times are sample times; the true x bias at each
    let idx: Vec<usize> = h.t.iter().map(|t| ((t / s.dt).round() as usize).min(d.rec.len() - 1)).collect();
    let true_bx: Vec<f64> = idx.iter().map(|&k| tb[k][0]).collect();
    if !h.hyp_bias_x.is_empty() {
        let n = id.grid.len();
        // the colour ramp runs over the grid's hypotheses: the key names its two ends
        let mut fig2: Vec<Series> = (0..n)
            .map(|i| Series {
                name: format!("filter {}: Q {:.1e}, R {:.1e} (colours between: the grid in order)", i + 1, id.grid.q[i], id.grid.r[i]),
                x: &h.t,
                y: h.hyp_bias_x.iter().map(|v| v[i]).collect(),
                color: plot::ramp(i, n),
                width: 1,
                legend: i == 0 || i + 1 == n,
            })
            .collect();
        fig2.push(Series { name: "true bias".into(), x: &h.t, y: true_bx.clone(), color: plot::TRUTH, width: 3, legend: true });
        figure(out, "fig2_bank_bias.png", |p| {
            plot::lines(p, "Bias estimates of the bank's filters, x axis (Fig. 2)", "time [s]", "bias [rad/s]", &fig2, false)
        })?;
        let mut fig3: Vec<Series> = (0..n)
            .map(|i| Series {
                name: if i == d.truth_index { "true filter".into() } else { format!("filter {i}") },
                x: &h.t,
                y: h.hyp_weight.iter().map(|v| v[i]).collect(),
                color: if i == d.truth_index { plot::TRUTH } else { plot::ramp(i, n) },
                width: if i == d.truth_index { 4 } else { 1 },
                legend: i == d.truth_index,
            })
            .collect();
        // draw the true filter last, on top
        fig3.sort_by_key(|s| s.width);
        figure(out, "fig3_weights.png", |p| {
            plot::lines(p, "Posterior weight of each filter (Fig. 3), true filter bold", "time [s]", "p_i", &fig3, false)
        })?;
        let mut fig6: Vec<Series> = (0..n)
            .map(|i| Series {
                name: format!("filter {i}"),
                x: &h.t,
                y: h.hyp_bias_x.iter().map(|v| v[i]).collect(),
                color: RGB_GREY,
                width: 1,
                legend: false,
            })
            .collect();
        fig6.push(Series { name: "true bias".into(), x: &h.t, y: true_bx.clone(), color: plot::TRUTH, width: 3, legend: true });
        fig6.push(Series {
            name: "MMAE E[b]".into(),
            x: &h.t,
            y: h.b_mean.iter().map(|b| b[0]).collect(),
            color: plot::MMAE,
            width: 2,
            legend: true,
        });
        figure(out, "fig6_mmae_bias.png", |p| {
            plot::lines(p, "MMAE bias estimate, the filters and the truth, x axis (Fig. 6)", "time [s]", "bias [rad/s]", &fig6, false)
        })?;
        return Ok(vec!["fig2_bank_bias.png".into(), "fig3_weights.png".into(), "fig6_mmae_bias.png".into()]);
    }
    Ok(Vec::new())
}

const RGB_GREY: plotters::style::RGBColor = plotters::style::RGBColor(170, 170, 170);
