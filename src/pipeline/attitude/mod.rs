//! `mmae attitude`: the attitude bank from the gyro and star-tracker (or motion-capture) readings, and the
//! attitude EKF it tunes, against the datasheet preset, the paper's bias channel and (with a truth) the
//! hindsight-best fixed tuning.
//!
//! What runs the estimation reads no truth: the gyro offset comes from the star readings
//! ([`crate::pipeline::attitude::offset::from_stars`]), the bank's search over (offset, star sigma, Q, R) from their
//! innovations ([`crate::pipeline::attitude::search`]). A file's truth, where it has one, scores the EKFs,
//! makes the simulated star readings (without `mq_*` columns), feeds the paper's bias channel (its
//! reference rate) and the hindsight oracle.
pub mod bank;
pub mod ekf_run;
pub mod model;
pub mod nis;
pub mod offset;
pub mod search;

use crate::io::out::OutDir;
use crate::io::{read_recording, ReadOptions};
use crate::options::{AttPoint, AttitudeOptions, GyroOffset};
use crate::pipeline::error::{ensure_finite, usage, PipelineError};
use crate::pipeline::identify::bank::{GridSpec, Identification};
use crate::pipeline::identify::wref::{bias_channel, WRef};
use crate::pipeline::input::{
    check_bank_args, check_channel, check_input_args, identify_samples, plan_out, positive, progress, read_options, write_exports, Input,
    RGB_PURPLE,
};
use crate::pipeline::report;
use crate::plot::{self, Series};
use crate::Result;
use bank as ab;
use mmae_core::attitude::GyroNoise;
use mmae_core::bank::attitude::InnovationLikelihood;
use mmae_core::bank::{grid, memory, Grid};
use mmae_core::model::simulate::StarReading;
use mmae_core::model::{Recording, StarTracker};
use nis::NisByRate;
use offset::StarOffset;
use search::{AttitudeSearch, OffsetStart};
use serde_json::json;
use std::time::Instant;

/// The files `mmae attitude` writes beside the identification's.
pub const ATTITUDE_FILES: &[&str] = &["attitude_error.png", "attitude.csv", "attitude_bank_posterior.png", "rms_over_grid.png"];

/// One way of choosing the attitude EKF's noise, and its run.
struct Method {
    /// Key in summary.json and the CSV.
    key: &'static str,
    label: String,
    noise: String,
    run: ekf_run::EkfRun,
    color: plotters::style::RGBColor,
}

/// The attitude bank's options, checked before any work.
struct BankOptions {
    grid: Grid,
    sigmas: Vec<f64>,
    sigma_searched: bool,
    run: ab::BankRun,
    how: String,
}

fn bank_options(a: &AttitudeOptions) -> Result<BankOptions> {
    let (anq, anr) =
        a.att_grid.as_deref().map(grid::parse_shape).transpose().map_err(|e| usage("--att-grid", e))?.unwrap_or(ab::DEFAULT_SHAPE);
    let aq =
        a.att_q_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage("--att-q-range", e))?.unwrap_or(ab::DEFAULT_Q_RANGE);
    let ar =
        a.att_r_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage("--att-r-range", e))?.unwrap_or(ab::DEFAULT_R_RANGE);
    let be = a.common.backend;
    let largest = memory::grid_count(anq, anr)?.max((search::POINTS * search::POINTS) as u64);
    memory::check_bytes(&format!("attitude grid {anq}x{anr}"), largest, be.attitude_bytes_per_hypothesis(), be.name(), 0)?;
    let grid = Grid::log_spaced(anq, anr, aq, ar)?;
    if a.att_block == 0 {
        return Err(usage("--att-block", "must be at least 1").into());
    }
    let (sigmas, sigma_searched) = match a.att_star_sigmas.as_str() {
        "auto" => (ab::star_sigma_candidates(a.star_sigma), true),
        "off" => (vec![a.star_sigma], false),
        list => {
            let mut v: Vec<f64> = list
                .split(',')
                .map(|x| x.trim().parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0))
                .collect::<Option<_>>()
                .ok_or_else(|| usage("--att-star-sigmas", format!("'{list}': expected auto, off or positive numbers, comma-separated")))?;
            v.sort_by(f64::total_cmp);
            v.dedup();
            let searched = v.len() > 1;
            (v, searched)
        }
    };
    let lik = match a.att_likelihood {
        crate::options::AttLikelihood::Gaussian => InnovationLikelihood::Gaussian,
        crate::options::AttLikelihood::StudentT => InnovationLikelihood::StudentT { nu: a.att_nu },
    };
    let how = format!("{anq}x{anr} log-spaced over Q {:e}:{:e}, R {:e}:{:e}; {lik:?} innovation likelihood", aq.0, aq.1, ar.0, ar.1);
    let run =
        ab::BankRun { floor: a.att_floor, block_len: a.att_block, progress: false, ..ab::BankRun::new(a.bank.bias_prior_sigma, lik, be) };
    Ok(BankOptions { grid, sigmas, sigma_searched, run, how })
}

/// The star-tracker readings: the file's measured attitude, else simulated from its truth.
fn star_readings(rec: &Recording, st: &StarTracker, seed: u64) -> Result<(Vec<StarReading>, &'static str)> {
    let data = |m: &str| PipelineError::Data { file: rec.source.clone(), message: m.to_string() };
    let (stars, source) = match &rec.meas {
        Some(m) => (m.clone(), "measured (the file's mq_w,mq_x,mq_y,mq_z columns, or its --attitude-topic)"),
        None if rec.truth_q.is_some() => (mmae_core::model::simulate::star_readings(rec, st, seed), "simulated from the truth"),
        None => return Err(data("field 'qw,qx,qy,qz': attitude needs a truth attitude (to simulate star-tracker readings) or a measured attitude: columns mq_w,mq_x,mq_y,mq_z, or a bag's pose or orientation topic (--attitude-topic)").into()),
    };
    if stars.len() < 2 {
        return Err(data("fewer than 2 star-tracker readings (measured or simulated from the truth)").into());
    }
    Ok((stars, source))
}

/// Where the gyro offset comes from: given, estimated from the star readings, or not resolvable (0).
struct OffsetChoice {
    start: OffsetStart,
    how: &'static str,
    estimate: Option<StarOffset>,
}

fn offset_choice(rec: &Recording, stars: &[StarReading], given: GyroOffset) -> OffsetChoice {
    match given {
        GyroOffset::Seconds(s) => OffsetChoice { start: OffsetStart::Fixed(s), how: "given", estimate: None },
        GyroOffset::Auto => match offset::from_stars(rec, stars) {
            Some(e) if e.resolved => {
                OffsetChoice { start: OffsetStart::Refine(e), how: "estimated from the star readings", estimate: Some(e) }
            }
            Some(e) => OffsetChoice {
                start: OffsetStart::Fixed(0.0),
                how: "not resolved by the star readings (too little motion to align on): 0 used",
                estimate: Some(e),
            },
            None => OffsetChoice { start: OffsetStart::Fixed(0.0), how: "none (too few star-reading pairs): 0 used", estimate: None },
        },
    }
}

pub fn attitude(a: AttitudeOptions) -> Result<()> {
    attitude_report(a, Input::File)?.print();
    Ok(())
}

/// `attitude` on its file (or the record given), its files written, its report returned.
pub fn attitude_report(a: AttitudeOptions, input: Input) -> Result<report::Report> {
    let t0 = Instant::now();
    let (user, spec, bo) = check_args(&a)?;
    let mut files_planned = report::IDENTIFICATION_FILES.to_vec();
    files_planned.extend_from_slice(ATTITUDE_FILES);
    let out = plan_out(&a.output, a.common.force, &files_planned)?;
    let (rec, stars, star_source) = load(&a, input)?;
    let data = |m: &str| PipelineError::Data { file: rec.source.clone(), message: m.to_string() };
    let has_truth = rec.truth_q.is_some();
    let w = a.input.w_ref.unwrap_or_else(|| WRef::default_for(&rec));
    // the paper's two-stage scheme, the bias channel's online E[Q], E[R]: it needs a reference rate (the
    // truth's, or rest phases), so without a truth it runs only when --w-ref says how
    let run_bias_channel = has_truth || a.input.w_ref.is_some() || rec.moving.is_some();
    if run_bias_channel {
        check_channel(&rec, &bias_channel(&rec, w)?, w)?;
    }
    let truth = rec.truth_q.as_ref();
    let moving = rec.moving.clone();
    let eval = move |k: usize| truth.is_some_and(|t| t[k].is_some()) && moving.as_ref().is_none_or(|m| m[k]);
    let evaluated = (0..rec.len()).filter(|&k| eval(k)).count();
    if has_truth && evaluated == 0 {
        return Err(data("no sample has both a truth attitude and motion to score the attitude error on").into());
    }
    let (oc, paper) = run_bank(&a, &rec, &stars, &bo)?;
    let run = ab::BankRun { backend: bo.run.backend.resolved().0, ..bo.run };
    let choice = model::choose(&a, &rec, &stars, paper, &run, progress(&a.common))?;
    let (s, cal) = (&choice.chosen().search, choice.chosen().calibration);
    let tau = s.map[0];
    // every EKF and the bias channel on the gyro's clock: the truth (scoring, the bias channel's reference
    // rate) resampled by the bank's offset, the readings placed on it
    let (al, stars_g) = ab::on_gyro_clock(&rec, &stars, tau);
    let id = if run_bias_channel { Some(identify_samples(&al, &bias_channel(&al, w)?, &spec, &a.bank, &a.common, 3)?) } else { None };
    let oracle = a.best_fixed.then(|| {
        let t0 = offset::from_truth(&rec).filter(|e| e.correlation >= offset::MIN_CORRELATION).map_or(tau, |e| e.offset_s);
        ab::best_fixed(&rec, &stars, &bo.grid, t0, a.star_sigma, a.bank.bias_prior_sigma, &eval, ab::ORACLE_ROUNDS)
    });
    let (methods, variants, chosen) = methods(&a, &al, &stars_g, s, cal, id.as_ref(), user, oracle.as_ref(), &eval);
    if has_truth {
        let finite: Vec<(&str, f64)> = methods.iter().map(|m| (m.key, m.run.rms)).collect();
        ensure_finite("attitude EKF", &finite)?;
    }
    let mut files = Vec::new();
    if let Some(o) = &out {
        if let Some(id) = &id {
            files = report::write_identification_outputs(o, id, None)?;
        }
        files.extend(write_figures(o, &al, &methods, s, &bo.grid, oracle.as_ref(), id.as_ref(), &chosen, user, &a, &eval)?);
    }
    let nis_split = NisByRate::of(&al, &stars_g, &methods[0].run);
    let warnings = warnings(&rec, w, id.as_ref(), s, &methods[0].run, nis_split.as_ref());
    crate::pipeline::identify::warnings::print(&warnings);
    // the exports: the attitude bank's effective noise as the values a filter should use, the bias
    // channel's sensor noise beside it
    let mut export = None;
    if !a.output.export.is_empty() {
        let effective = Some((chosen.2.q, chosen.2.r));
        let noise = match &id {
            Some(id) => {
                let sensor = (id.moments.q_mean, id.moments.r_mean);
                let mut noise = crate::io::export::ExportNoise::from_banks(rec.dt(), [sensor; 3], effective, &rec.source);
                noise.estimate = "the bias channel's MMAE bank (one (Q, R) for the three axes), N = sqrt(R dt), K = sqrt(Q / dt)".into();
                for (term, why) in crate::pipeline::identify::warnings::export_withheld(id, None, rec.dt()).into_iter().enumerate() {
                    if let Some(why) = why {
                        (0..3).for_each(|ax| noise.withhold(ax, term, why.clone()));
                    }
                }
                noise
            }
            // without a reference rate the bias channel does not run: the attitude bank's tuning alone
            None => crate::io::export::ExportNoise {
                dt: rec.dt(),
                axes: [(None, None); 3],
                estimate: "none: the bias channel needs a reference rate (a truth attitude, a moving mask or --w-ref)".into(),
                effective,
                source: rec.source.clone(),
                withheld: Default::default(),
                topic: None,
                gyro_matrix: None,
            },
        };
        // the chosen calibration filter's I + M, for the tools that take one
        let gyro_matrix = chosen.3.calibration.map(|(model, s, _)| {
            let m = model.matrix(&s);
            std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)] + if i == j { 1.0 } else { 0.0 }))
        });
        let noise = crate::io::export::ExportNoise { topic: rec.topic.clone(), gyro_matrix, ..noise };
        let (exported, on_stdout) = write_exports(&a.output, out.as_ref(), &noise)?;
        files.extend(exported);
        export = Some(noise);
        if on_stdout {
            let summary = json!({"command": "attitude", "source": rec.source, "files": files, "warnings": warnings});
            return Ok(report::Report::printed("mmae attitude", summary, Vec::new()));
        }
    }
    let o = Outcome {
        a: &a,
        rec: &rec,
        star_source,
        readings: stars.len(),
        w,
        evaluated,
        oc: &oc,
        s,
        choice: &choice,
        bo: &bo,
        id: id.as_ref(),
        oracle: oracle.as_ref(),
        methods: &methods,
        variants: &variants,
        chosen: &chosen,
        user,
        nis_split: nis_split.as_ref(),
    };
    let mut summary = o.summary(warnings, files, t0.elapsed().as_secs_f64());
    let mut rows = o.rows();
    if let Some(e) = &export {
        summary["export"] = e.json();
        rows.extend(e.rows());
    }
    report::Report::written(out.as_ref(), "mmae attitude", summary, rows, a.output.json)
}

/// The options' checks before any work: the user's noise (both or neither), the bias channel's grid, the
/// attitude bank's options.
fn check_args(a: &AttitudeOptions) -> Result<(Option<GyroNoise>, GridSpec, BankOptions)> {
    check_input_args(&a.input)?;
    positive("--star-rate", a.star_rate)?;
    positive("--star-sigma", a.star_sigma)?;
    positive("--att-nu", a.att_nu)?;
    for &s in &a.att_cal_sigma {
        positive("--att-cal-sigma", s)?;
    }
    for &w in &a.att_cal_walk {
        if !(w >= 0.0 && w.is_finite()) {
            return Err(usage("--att-cal-walk", format!("{w} is not a finite number >= 0")).into());
        }
    }
    let user = match (a.user_q, a.user_r) {
        (Some(q), Some(r)) if q > 0.0 && r > 0.0 && q.is_finite() && r.is_finite() => Some(GyroNoise { q, r }),
        (None, None) => None,
        _ => return Err(usage("--user-q, --user-r", "go together and must be positive finite numbers").into()),
    };
    let spec = check_bank_args(&a.bank, a.common.backend)?;
    Ok((user, spec, bank_options(a)?))
}

/// The reader's options of `attitude`: the input's, with the gyro not shifted (it is aligned to the star
/// readings' time base later) and the attitude topic.
pub fn attitude_read_options(a: &AttitudeOptions) -> Result<ReadOptions> {
    Ok(ReadOptions { gyro_offset_s: 0.0, attitude_topic: a.attitude_topic.clone(), ..read_options(&a.input, a.common.quiet)? })
}

/// The recording (the file's, or the one given, read with [`attitude_read_options`]) and its star readings,
/// measured or simulated, with where they came from.
fn load(a: &AttitudeOptions, input: Input) -> Result<(Recording, Vec<StarReading>, &'static str)> {
    let rec = match input {
        Input::File => read_recording(&a.input.file.display().to_string(), &attitude_read_options(a)?)?,
        Input::Record(r) => *r,
    };
    if rec.meas.is_none() && a.star_rate * rec.dt() > 1.0 + 1e-9 {
        return Err(usage(
            "--star-rate",
            format!(
                "{} Hz is above the gyro's {:.4} Hz: a simulated reading comes at most once per gyro sample",
                a.star_rate,
                1.0 / rec.dt()
            ),
        )
        .into());
    }
    let st = StarTracker { rate_hz: a.star_rate, sigma_rad: a.star_sigma };
    let (stars, star_source) = star_readings(&rec, &st, a.seed)?;
    if a.best_fixed && rec.truth_q.is_none() {
        return Err(usage("--best-fixed", "needs a truth attitude to score the tunings against").into());
    }
    Ok((rec, stars, star_source))
}

/// The attitude bank: the offset from the star readings, then the search over (offset, sigma, Q, R).
fn run_bank(a: &AttitudeOptions, rec: &Recording, stars: &[StarReading], bo: &BankOptions) -> Result<(OffsetChoice, AttitudeSearch)> {
    let oc = offset_choice(rec, stars, a.input.gyro_offset);
    if let (Some(e), OffsetStart::Fixed(_)) = (&oc.estimate, &oc.start) {
        eprintln!(
            "warning: gyro offset not resolved by the star readings ({:.2} ms +- {:.2} ms over {} pairs): 0 used; --gyro-offset SECONDS sets it",
            e.offset_s * 1e3,
            e.se_s * 1e3,
            e.pairs
        );
    }
    let start = search::Start {
        offset: oc.start,
        sigmas: bo.sigmas.clone(),
        sigma_searched: bo.sigma_searched,
        grid_q: bo.grid.q_axis.clone(),
        grid_r: bo.grid.r_axis.clone(),
        limits: search::Limits::DEFAULT,
        max_rounds: a.att_refine,
        refine: None,
    };
    let (backend, note) = bo.run.backend.resolved();
    if let Some(n) = note {
        crate::progress::note_once(&n);
    }
    let s = search::search(rec, stars, start, &ab::BankRun { backend, ..bo.run }, progress(&a.common))?;
    report::check_identification(&s.id, rec.dt())?;
    Ok((oc, s))
}

/// The attitude command's warnings: irregular sampling, the bias channel's implausible noise and joined
/// rest phases, the search's open or bounded axes, and the chosen EKF's NIS (split by rate).
fn warnings(
    rec: &Recording,
    w: WRef,
    id: Option<&Identification>,
    s: &AttitudeSearch,
    chosen: &ekf_run::EkfRun,
    nis_split: Option<&NisByRate>,
) -> Vec<String> {
    let mut warnings: Vec<String> = crate::pipeline::identify::warnings::irregular_sampling(&rec.t).into_iter().collect();
    warnings.extend(crate::pipeline::identify::warnings::gaps_accepted(&rec.t));
    if let Some(id) = id {
        warnings.extend(crate::pipeline::identify::warnings::implausible_noise(
            "bias channel",
            id.moments.q_mean,
            id.moments.r_mean,
            rec.dt(),
        ));
        if w == WRef::Rest {
            warnings.extend(crate::pipeline::identify::warnings::rest_phases_joined(rec));
        }
    }
    if !s.converged {
        let open: Vec<&str> = s.marginals.iter().filter(|m| !m.resolved()).map(|m| m.name).collect();
        warnings.push(format!(
            "attitude bank: the search stopped after {} refinement rounds (--att-refine) with {} not yet resolved to 3 grid steps",
            s.rounds.len() - 1,
            open.join(", ")
        ));
    }
    for m in s.marginals.iter().filter(|m| m.bounded.is_some()) {
        warnings.push(format!("attitude bank: {} is not identified by this record, only {}", m.name, m.words()));
    }
    if let Some(mut wn) = crate::pipeline::identify::warnings::nis_inconsistent("attitude bank's EKF", mean_nis(chosen), chosen.nis.len()) {
        if let Some(n) = nis_split {
            wn += &n.words();
        }
        warnings.push(wn);
    }
    warnings
}

fn mean_nis(r: &ekf_run::EkfRun) -> f64 {
    r.nis.iter().sum::<f64>() / r.nis.len().max(1) as f64
}

/// Everything the attitude command reports: summary.json and the table.
struct Outcome<'a> {
    a: &'a AttitudeOptions,
    rec: &'a Recording,
    star_source: &'static str,
    readings: usize,
    w: WRef,
    evaluated: usize,
    oc: &'a OffsetChoice,
    s: &'a AttitudeSearch,
    choice: &'a model::ModelChoice,
    bo: &'a BankOptions,
    id: Option<&'a Identification>,
    oracle: Option<&'a ab::Oracle>,
    methods: &'a [Method],
    variants: &'a [Variant],
    chosen: &'a Variant,
    user: Option<GyroNoise>,
    nis_split: Option<&'a NisByRate>,
}

impl Outcome<'_> {
    fn has_truth(&self) -> bool {
        self.rec.truth_q.is_some()
    }

    fn improvement_pct(&self) -> f64 {
        let fixed_rms = self.methods.iter().find(|m| m.key == "fixed").map_or(f64::NAN, |m| m.run.rms);
        100.0 * (1.0 - self.methods[0].run.rms / fixed_rms)
    }

    fn summary(&self, warnings: Vec<String>, files: Vec<String>, total_s: f64) -> serde_json::Value {
        let (a, rec, s, oc) = (self.a, self.rec, self.s, self.oc);
        let dt = rec.dt();
        let obj = |f: &dyn Fn(&Method) -> serde_json::Value| -> serde_json::Value {
            serde_json::Value::Object(self.methods.iter().map(|m| (m.key.to_string(), f(m))).collect())
        };
        let mut rms_json = obj(&|m| json!(m.run.rms));
        if self.user.is_none() {
            rms_json["user"] = serde_json::Value::Null;
        }
        let (fq, fr) = a.preset.spec().qr(dt);
        let m0 = &s.id.moments;
        let offset_json = |e: &StarOffset| {
            let (lo, hi) = e.interval95();
            json!({"offset_s": e.offset_s, "se_s": e.se_s, "lo95_s": lo, "hi95_s": hi, "pairs": e.pairs, "resolved": e.resolved, "contrast": e.contrast,
                   "rms_residual_rad": e.rms_residual_rad, "rms_residual_at_zero_rad": e.rms_residual_zero_rad, "bias_rad_s": e.bias_rad_s,
                   "method": "least squares on star-to-star relative rotations against the integrated gyro, a constant bias fitted with it"})
        };
        let n = self.nis_split;
        json!({
            "command": "attitude",
            "mmae_version": env!("CARGO_PKG_VERSION"),
            "source": rec.source,
            "data": {"samples": rec.len(), "dt_s": dt, "w_ref": self.w.name(), "evaluated_samples": self.evaluated, "gyro_offset_s": s.map[0], "gyro_offset_how": oc.how,
                     "gyro_offset_from_stars": oc.estimate.as_ref().map(offset_json)},
            "star_tracker": {"source": self.star_source, "rate_hz": if rec.meas.is_some() { serde_json::Value::Null } else { json!(a.star_rate) }, "sigma_rad": a.star_sigma, "seed": a.seed, "readings": self.readings},
            "identification": self.id.map(|id| report::identification_json(id, dt)),
            "attitude_bank": {
                "q_hat": m0.q_mean, "r_hat": m0.r_mean, "q_std": m0.q_std(), "r_std": m0.r_std(),
                "map_q": s.map[2], "map_r": s.map[3], "map_p": s.map_p, "map_offset_s": s.map[0],
                "n_hypotheses": s.posterior.len(), "hypotheses_run": s.hypotheses_total(), "converged": s.converged, "engine": s.id.engine, "grid": s.id.grid_how, "bank_s": s.seconds(),
                "point": self.chosen.1,
                "model": self.choice.json(),
                "calibration": self.chosen.3.calibration.as_ref().map(|c| model::calibration_json(c, self.choice.prior_sigma())),
                "tuning": {"q": self.chosen.2.q, "r": self.chosen.2.r},
                "star_sigma_rad": s.map[1],
                "posterior": {"gyro_offset_s": s.marginals[0].json(), "star_sigma_rad": s.marginals[1].json(), "q": s.marginals[2].json(), "r": s.marginals[3].json()},
                "rounds": s.rounds.iter().map(|r| json!({"hypotheses": r.hypotheses, "seconds": r.seconds,
                    "offset_s": [r.ranges[0].0, r.ranges[0].1, r.ranges[0].2], "star_sigma_rad": [r.ranges[1].0, r.ranges[1].1, r.ranges[1].2],
                    "q": [r.ranges[2].0, r.ranges[2].1, r.ranges[2].2], "r": [r.ranges[3].0, r.ranges[3].1, r.ranges[3].2]})).collect::<Vec<_>>(),
                "start_grid": self.bo.how,
                "nis_by_rate": n.map(|n| json!({"rate_split_rad_s": n.split_rad_s, "slow_half_mean_nis": n.slow, "fast_half_mean_nis": n.fast, "median_nis": n.median, "fast_half_excess_along_rate_rad2": n.fast_along, "fast_half_excess_across_rate_rad2": n.fast_across, "fast_half_excess_share_along_rate": n.along_share()})),
                "points": self.variants.iter().map(|v| (v.1.to_string(), json!({"q": v.2.q, "r": v.2.r, "rms_error_rad": v.3.rms, "mean_nis": mean_nis(&v.3)}))).collect::<serde_json::Map<_, _>>(),
            },
            "best_fixed": self.oracle.map(|o| json!({"offset_s": o.offset_s, "q": o.noise.q, "r": o.noise.r, "rms_error_rad": o.rms, "ekf_runs": o.runs, "star_sigma_rad": a.star_sigma})),
            "truth": null,
            "attitude": {
                "rms_error_rad": rms_json,
                "mean_error_rad": obj(&|m| json!(m.run.mean)),
                "mean_nis": obj(&|m| json!(mean_nis(&m.run))),
                "noise": obj(&|m| json!(m.noise)),
                "improvement_pct": self.has_truth().then(|| self.improvement_pct()),
                "fixed_noise": {"q": fq, "r": fr, "how": format!("{} datasheet preset", a.preset.name())},
                "user_noise": self.user.map(|u| json!({"q": u.q, "r": u.r})),
            },
            "warnings": warnings,
            "timings_s": {"total_s": total_s, "bank_s": self.id.map(|id| id.bank_seconds), "attitude_bank_s": s.seconds()},
            "files": files,
        })
    }

    fn rows(&self) -> Vec<(String, String)> {
        let (rec, s) = (self.rec, self.s);
        let mut rows = vec![
            ("file".into(), rec.source.clone()),
            ("samples evaluated".into(), self.evaluated.to_string()),
            ("star-tracker readings".into(), format!("{} ({})", self.readings, self.star_source)),
            ("gyro offset".into(), offset_words(s, self.oc.how)),
        ];
        if let Some(id) = self.id {
            rows.extend(report::identification_rows(id, rec.dt(), None));
        }
        rows.push((
            "attitude bank".into(),
            format!("{} hypotheses in {} rounds, {:.1} s; MAP p = {:.3}", s.hypotheses_total(), s.rounds.len(), s.seconds(), s.map_p),
        ));
        for m in &s.marginals[1..] {
            rows.push((format!("  {} [{}]", m.name, m.unit), m.words()));
        }
        rows.push(("attitude filter model".into(), self.choice.words()));
        if let Some(c) = &self.chosen.3.calibration {
            rows.extend(model::calibration_rows(c, self.choice.prior_sigma()));
        }
        for m in self.methods {
            let err = if self.has_truth() { format!("{:.4e} rad (mean {:.4e})", m.run.rms, m.run.mean) } else { "n/a (no truth)".into() };
            rows.push((format!("RMS error, {}", m.label), format!("{err}, NIS {:.2}; {}", mean_nis(&m.run), m.noise)));
        }
        if self.has_truth() {
            rows.push(("improvement MMAE vs preset".into(), format!("{:.1}%", self.improvement_pct())));
        }
        rows
    }
}

/// The table's words for the offset: the search's posterior, or where the value came from.
fn offset_words(s: &AttitudeSearch, how: &str) -> String {
    let m = &s.marginals[0];
    if m.fixed {
        format!("{:.3} ms ({how})", s.map[0] * 1e3)
    } else {
        format!("{:.3} ms [{:.3}, {:.3}] 95 % ({how}, refined by the bank)", m.mean * 1e3, m.lo95 * 1e3, m.hi95 * 1e3)
    }
}

type Variant = (AttPoint, &'static str, GyroNoise, ekf_run::EkfRun);

/// The EKFs compared: the attitude bank's chosen point first, then the bias channel, the datasheet preset,
/// the user's noise and the hindsight oracle. All run on the gyro's clock of the bank's offset (`al`, `stars`
/// on it), except the oracle (its own offset).
#[allow(clippy::too_many_arguments)]
fn methods(
    a: &AttitudeOptions,
    al: &Recording,
    stars: &[StarReading],
    s: &AttitudeSearch,
    cal: Option<mmae_core::attitude::Calibration>,
    id: Option<&Identification>,
    user: Option<GyroNoise>,
    oracle: Option<&ab::Oracle>,
    eval: &(dyn Fn(usize) -> bool + Sync),
) -> (Vec<Method>, Vec<Variant>, Variant) {
    let (sig, sb0, sig_bank) = (a.star_sigma, a.bank.bias_prior_sigma, s.map[1]);
    let ida = &s.id;
    let pts = ab::point_estimates(ida);
    let ekf = |n: GyroNoise| ab::ekf_with(al, stars, n, sig, sb0, eval);
    // the bank's points drive the chosen model's filter
    let ekf_bank = |n: GyroNoise| ekf_run::run_filter(al, stars, &ekf_run::NoiseSchedule::Constant(n), sig_bank, sb0, cal, eval);
    let online = ekf_run::run_filter(al, stars, &ekf_run::NoiseSchedule::PerSample(&ida.per_sample), sig_bank, sb0, cal, eval);
    let map = GyroNoise { q: s.map[2], r: s.map[3] };
    let variants = vec![
        (AttPoint::Map, "map", map, ekf_bank(map)),
        (AttPoint::Mean, "mean", pts.mean, ekf_bank(pts.mean)),
        (AttPoint::LogMean, "log_mean", pts.log_mean, ekf_bank(pts.log_mean)),
        (AttPoint::Online, "online", GyroNoise { q: ida.moments.q_mean, r: ida.moments.r_mean }, online),
    ];
    let chosen = variants.iter().find(|v| v.0 == a.att_point).expect("every AttPoint has a variant").clone();
    let (fq, fr) = a.preset.spec().qr(al.dt());
    let fixed = GyroNoise { q: fq, r: fr };
    let mut methods = vec![
        Method {
            key: "mmae",
            label: "attitude MMAE bank".into(),
            noise: format!(
                "{} of the attitude bank ({} filter): Q {:.3e}, R {:.3e}, star sigma {sig_bank:.3e} rad, offset {:.3} ms",
                chosen.1,
                model::name(cal.map(|c| c.model)),
                chosen.2.q,
                chosen.2.r,
                s.map[0] * 1e3
            ),
            run: chosen.3.clone(),
            color: plot::MMAE,
        },
        Method {
            key: "fixed",
            label: format!("{} datasheet", a.preset.name()),
            noise: format!("Q {fq:.3e}, R {fr:.3e}"),
            run: ekf(fixed),
            color: plot::FIXED,
        },
    ];
    if let Some(id) = id {
        methods.insert(
            1,
            Method {
                key: "bias_channel",
                label: "bias-channel MMAE (paper)".into(),
                noise: format!("online E[Q], E[R] of the bias channel: final Q {:.3e}, R {:.3e}", id.moments.q_mean, id.moments.r_mean),
                run: ekf_run::run_ekf(al, stars, &ekf_run::NoiseSchedule::PerSample(&id.per_sample), sig, sb0, eval),
                color: RGB_PURPLE,
            },
        );
    }
    if let Some(u) = user {
        methods.push(Method {
            key: "user",
            label: "user noise".into(),
            noise: format!("Q {:.3e}, R {:.3e}", u.q, u.r),
            run: ekf(u),
            color: plot::ORACLE,
        });
    }
    if let Some(o) = oracle {
        methods.push(Method {
            key: "best_fixed",
            label: "best fixed in hindsight (oracle: needs the truth)".into(),
            noise: format!("offset {:.3} ms, Q {:.3e}, R {:.3e} ({} EKF runs)", o.offset_s * 1e3, o.noise.q, o.noise.r, o.runs),
            run: o.run.clone(),
            color: plot::TRUTH,
        });
    }
    (methods, variants, chosen)
}

/// attitude_error.png and attitude.csv over the scored samples `ks`.
fn write_error(o: &OutDir, rec: &Recording, methods: &[Method], ks: &[usize], series: &[Series]) -> Result<Vec<String>> {
    let fig = report::figure(o, "attitude_error.png", |p| {
        plot::lines(
            p,
            "Attitude error against the truth, 2 s moving RMS where scored (paper Fig. 10)",
            "time [s]",
            "RMS error [rad]",
            series,
            true,
        )
    })?;
    let header: Vec<String> = std::iter::once("t_s".to_string()).chain(methods.iter().map(|m| format!("err_{}_rad", m.key))).collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let csv = o.csv(
        "attitude.csv",
        &header,
        ks.iter().map(|&k| std::iter::once(rec.t[k]).chain(methods.iter().map(|m| m.run.err_angle[k])).collect()),
    )?;
    Ok(vec![fig, csv])
}

/// attitude_error.png and attitude.csv (where a truth attitude scores the filters), rms_over_grid.png (with
/// the oracle) and attitude_bank_posterior.png.
#[allow(clippy::too_many_arguments)]
fn write_figures(
    o: &OutDir,
    rec: &Recording,
    methods: &[Method],
    s: &AttitudeSearch,
    coarse: &Grid,
    oracle: Option<&ab::Oracle>,
    id: Option<&Identification>,
    chosen: &Variant,
    user: Option<GyroNoise>,
    a: &AttitudeOptions,
    eval: &(dyn Fn(usize) -> bool + Sync),
) -> Result<Vec<String>> {
    let mut files = Vec::new();
    let n = rec.len();
    let dt = rec.dt();
    // the scored interval (none without a truth attitude: then no error figure and no error table)
    let first = (0..n).find(|&k| eval(k));
    let last = (0..n).rev().find(|&k| eval(k));
    let scored = first.zip(last).map_or(0..0, |(f, l)| f..l + 1);
    let stride = scored.len().div_ceil(4000).max(1);
    let ks: Vec<usize> = scored.clone().step_by(stride).collect();
    let t: Vec<f64> = ks.iter().map(|&k| rec.t[k]).collect();
    let pick = |v: &[f64]| ks.iter().map(|&k| v[k]).collect::<Vec<f64>>();
    // 2 s moving RMS of the scored samples (the raw error is in attitude.csv); the default method on top
    let half = ((1.0 / dt).round() as usize).max(1);
    let moving_rms = |e: &[f64]| -> Vec<f64> {
        let mut c2 = vec![0.0; e.len() + 1];
        let mut cn = vec![0usize; e.len() + 1];
        for (k, v) in e.iter().enumerate() {
            let ok = eval(k) && v.is_finite();
            c2[k + 1] = c2[k] + if ok { v * v } else { 0.0 };
            cn[k + 1] = cn[k] + usize::from(ok);
        }
        let n = e.len();
        (0..n)
            .map(|k| {
                let (a, b) = (k.saturating_sub(half), (k + half + 1).min(n));
                let c = cn[b] - cn[a];
                if c * 2 > b - a {
                    ((c2[b] - c2[a]) / c as f64).sqrt()
                } else {
                    f64::NAN
                }
            })
            .collect()
    };
    // the default method first and widest, the others over it, so that a line equal to it still shows
    let series: Vec<Series> = methods
        .iter()
        .map(|m| Series {
            name: format!("EKF, {}", m.label),
            x: &t,
            y: pick(&moving_rms(&m.run.err_angle)),
            color: m.color,
            width: if m.key == "mmae" { 4 } else { 1 },
            legend: true,
        })
        .collect();
    if !ks.is_empty() {
        files.extend(write_error(o, rec, methods, &ks, &series)?);
    }
    let ida = &s.id;
    if let Some(or) = oracle {
        // how much worse than the hindsight best each fixed tuning of the coarse grid is, with every method's point
        let (rms, _) = &or.coarse;
        let vals: Vec<f64> = rms.iter().map(|r| -(r / or.rms).log10()).collect();
        let (fq, fr) = a.preset.spec().qr(dt);
        let mut marks = vec![plot::Mark {
            name: format!("attitude bank ({})", chosen.1),
            q: chosen.2.q,
            r: chosen.2.r,
            color: plot::MMAE,
            ring: false,
        }];
        if let Some(id) = id {
            marks.push(plot::Mark {
                name: "bias channel (final)".into(),
                q: id.moments.q_mean,
                r: id.moments.r_mean,
                color: RGB_PURPLE,
                ring: false,
            });
        }
        marks.push(plot::Mark { name: format!("{} datasheet", a.preset.name()), q: fq, r: fr, color: plot::FIXED, ring: false });
        if let Some(u) = user {
            marks.push(plot::Mark { name: "user".into(), q: u.q, r: u.r, color: plot::ORACLE, ring: false });
        }
        marks.push(plot::Mark { name: "best fixed (hindsight)".into(), q: or.noise.q, r: or.noise.r, color: plot::TRUTH, ring: true });
        let title = format!("RMS attitude error over the {}-point starting grid", coarse.len());
        files.push(report::figure(o, "rms_over_grid.png", |p| {
            plot::grid_heatmap(
                p,
                &title,
                &coarse.q_axis,
                &coarse.r_axis,
                &vals,
                (-0.5, 0.0),
                "colour: -log10(RMS / best RMS); bright = best, dark = 3.2x worse or more",
                &marks,
            )
        })?);
    }
    let title = format!("Attitude bank: (Q, R) posterior at the MAP offset and star sigma, {} hypotheses", ida.grid.len());
    files.push(report::figure(o, "attitude_bank_posterior.png", |p| {
        plot::posterior_heatmap(p, &title, &ida.grid.q_axis, &ida.grid.r_axis, &ida.posterior, oracle.map(|o| (o.noise.q, o.noise.r)))
    })?);
    Ok(files)
}
