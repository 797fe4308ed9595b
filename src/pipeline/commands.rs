//! The commands: parse and check the arguments, run the pipeline, write what a person reads.
use super::identify::{auto_grid, run_bank, GridSpec, Identification, RunOptions};
use super::wref::{bias_channel, WRef};
use super::{attitude_file, demo, report};
use crate::attitude::GyroNoise;
use crate::bank::{grid, Backend, BankConfig, Grid, Sample};
use crate::cli::{AttitudeArgs, BankArgs, BenchArgs, Common, DemoArgs, IdentifyArgs, InputArgs, SimulateArgs};
use crate::io::out::{check_new_file, write_csv, write_recording, OutDir};
use crate::io::{read_recording, RateUnits, ReadOptions};
use crate::model::{units, RateProfile, Recording, Scenario, StarTracker};
use crate::plot::{self, Series};
use serde_json::json;
use std::io::IsTerminal;
use std::time::Instant;

/// A command's failure: the message and the exit code (2 = bad input or usage, 1 = anything else).
#[derive(Debug)]
pub struct CmdError {
    pub message: String,
    pub code: u8,
}

fn usage(m: impl Into<String>) -> CmdError {
    CmdError { message: m.into(), code: 2 }
}
fn failed(m: impl Into<String>) -> CmdError {
    CmdError { message: m.into(), code: 1 }
}

fn backend(c: &Common) -> Result<Backend, CmdError> {
    Backend::parse(&c.backend).map_err(|e| usage(format!("--backend: {e}")))
}

fn progress(c: &Common) -> bool {
    !c.quiet && std::io::stderr().is_terminal()
}

pub fn demo(a: DemoArgs) -> Result<(), CmdError> {
    let t0 = Instant::now();
    if a.grid_n == 0 || a.grid_n.is_multiple_of(2) {
        return Err(usage(format!("--grid-n {}: must be odd (the truth is the centre point)", a.grid_n)));
    }
    let out = OutDir::create(&a.out, a.common.force).map_err(usage)?;
    let s = Scenario::demo(a.seed);
    let opt = demo::DemoOptions {
        backend: backend(&a.common)?,
        grid_n: a.grid_n,
        progress: progress(&a.common),
        record_hypotheses: a.grid_n <= 15,
    };
    let d = demo::run(&s, &opt).map_err(failed)?;
    demo::write_outputs(&d, &out, t0.elapsed().as_secs_f64()).map_err(failed)
}

fn three(s: &str, what: &str) -> Result<[f64; 3], CmdError> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v.map_err(|_| usage(format!("{what} '{s}': not a number list")))?.as_slice() {
        [x] => Ok([*x; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(usage(format!("{what} '{s}': give one value or three comma-separated"))),
    }
}

pub fn simulate(a: SimulateArgs) -> Result<(), CmdError> {
    check_new_file(&a.out, a.force).map_err(usage)?;
    let profile = match a.profile.as_str() {
        "static" => RateProfile::Static,
        "constant" => RateProfile::Constant { rate: three(&a.rate, "--rate")? },
        "slew" => RateProfile::default_slew(),
        p => return Err(usage(format!("--profile '{p}': expected static, constant or slew"))),
    };
    let s =
        Scenario { dt: a.dt, duration_s: a.duration, q: three(&a.q, "--q")?, r: three(&a.r, "--r")?, profile, ..Scenario::demo(a.seed) };
    s.validate().map_err(|e| usage(format!("scenario: {e}")))?;
    let rec = crate::model::simulate(&s);
    write_recording(&a.out, &rec).map_err(failed)?;
    report::print_table(
        "mmae simulate",
        &[
            ("file".into(), a.out.display().to_string()),
            ("samples".into(), rec.len().to_string()),
            ("Q per axis".into(), format!("{:?}", s.q)),
            ("R per axis".into(), format!("{:?}", s.r)),
        ],
    );
    Ok(())
}

fn load(i: &InputArgs) -> Result<(Recording, WRef, Vec<Sample>), CmdError> {
    let opt = ReadOptions {
        units: RateUnits::parse(&i.units).map_err(|e| usage(format!("--units: {e}")))?,
        dt: i.dt,
        gyro_offset_s: i.gyro_offset,
        ..Default::default()
    };
    if let Some(dt) = i.dt {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(usage(format!("--dt {dt}: must be positive")));
        }
    }
    let path = i.file.display().to_string();
    let rec = read_recording(&path, &opt).map_err(|e| usage(e.to_string()))?;
    let w = match &i.w_ref {
        Some(s) => WRef::parse(s).map_err(usage)?,
        None => WRef::default_for(&rec),
    };
    let samples = bias_channel(&rec, w).map_err(usage)?;
    if samples.iter().filter(|s| s.valid).count() < 10 {
        return Err(usage(format!("{path}: fewer than 10 usable samples for --w-ref {}", w.name())));
    }
    Ok((rec, w, samples))
}

fn identify_samples(rec: &Recording, samples: &[Sample], b: &BankArgs, c: &Common) -> Result<Identification, CmdError> {
    let spec = GridSpec {
        shape: b.grid.as_deref().map(grid::parse_shape).transpose().map_err(|e| usage(format!("--grid: {e}")))?,
        q_range: b.q_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage(format!("--q-range: {e}")))?,
        r_range: b.r_range.as_deref().map(grid::parse_range).transpose().map_err(|e| usage(format!("--r-range: {e}")))?,
    };
    if !(b.bias_prior_sigma.is_finite() && b.bias_prior_sigma > 0.0) {
        return Err(usage(format!("--bias-prior-sigma {}: must be positive", b.bias_prior_sigma)));
    }
    let p0 = b.bias_prior_sigma * b.bias_prior_sigma;
    let (grid, ml, how) = match (spec.shape, spec.q_range, spec.r_range) {
        (Some((nq, nr)), Some(q), Some(r)) => {
            let g = Grid::log_spaced(nq, nr, q, r).map_err(|e| usage(e.to_string()))?;
            (g, None, format!("{nq}x{nr} log-spaced over the given ranges"))
        }
        _ => {
            let (g, ml, how) = auto_grid(samples, &spec, p0, progress(c)).map_err(usage)?;
            (g, Some(ml), how)
        }
    };
    let cfg = BankConfig { p0, floor: b.floor, block_len: b.block };
    let opt = RunOptions { cfg, backend: backend(c)?, record_hypotheses: false, max_points: 2000, progress: progress(c) };
    run_bank(samples, &rec.t, grid, how, ml, &opt).map_err(usage)
}

pub fn identify(a: IdentifyArgs) -> Result<(), CmdError> {
    let t0 = Instant::now();
    let out = a.output.out.as_ref().map(|p| OutDir::create(p, a.common.force)).transpose().map_err(usage)?;
    let (rec, w, samples) = load(&a.input)?;
    let t_load = t0.elapsed().as_secs_f64();
    let id = identify_samples(&rec, &samples, &a.bank, &a.common)?;
    let dt = rec.dt();
    let truth = rec.truth_qr.map(|(q, r)| (q[0], r[0]));
    let mut files = Vec::new();
    if let Some(o) = &out {
        files = report::write_identification_outputs(o, &id, truth).map_err(failed)?;
    }
    let summary = json!({
        "command": "identify",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "source": rec.source,
        "data": {"samples": rec.len(), "used_samples": samples.iter().filter(|s| s.valid).count(), "dt_s": dt, "duration_s": rec.t[rec.len() - 1] - rec.t[0], "w_ref": w.name()},
        "identification": report::identification_json(&id, dt),
        "truth": truth.map(|(q, r)| json!({"q": q, "r": r})),
        "timings_s": {"load_s": t_load, "bank_s": id.bank_seconds, "total_s": t0.elapsed().as_secs_f64()},
        "files": files,
    });
    let mut rows =
        vec![("file".into(), rec.source.clone()), ("samples, w_ref".into(), format!("{} at {:.4} s, {}", rec.len(), dt, w.name()))];
    rows.extend(report::identification_rows(&id, dt, truth));
    rows.push(("grid".into(), id.grid_how.clone()));
    report::finish(out.as_ref(), &summary, a.output.json, "mmae identify", &rows).map_err(failed)?;
    Ok(())
}

pub fn attitude(a: AttitudeArgs) -> Result<(), CmdError> {
    let t0 = Instant::now();
    let out = a.output.out.as_ref().map(|p| OutDir::create(p, a.common.force)).transpose().map_err(usage)?;
    for (n, v) in [("--star-rate", a.star_rate), ("--star-sigma", a.star_sigma)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(usage(format!("{n} {v}: must be positive")));
        }
    }
    let preset = units::Preset::parse(&a.preset).ok_or_else(|| usage(format!("--preset '{}': known presets: adis16400", a.preset)))?;
    let user = match (a.user_q, a.user_r) {
        (Some(q), Some(r)) if q > 0.0 && r > 0.0 && q.is_finite() && r.is_finite() => Some(GyroNoise { q, r }),
        (None, None) => None,
        _ => return Err(usage("--user-q and --user-r go together and must be positive")),
    };
    let (rec, w, samples) = load(&a.input)?;
    if rec.truth_q.is_none() {
        return Err(usage(format!("{}: field 'qw,qx,qy,qz': attitude needs a truth attitude", rec.source)));
    }
    let id = identify_samples(&rec, &samples, &a.bank, &a.common)?;
    let dt = rec.dt();
    let (fq, fr) = preset.spec().qr(dt);
    let fixed = GyroNoise { q: fq, r: fr };
    let st = StarTracker { rate_hz: a.star_rate, sigma_rad: a.star_sigma };
    let r = attitude_file::run(&rec, &id, &st, a.seed, fixed, user, a.bank.bias_prior_sigma).map_err(usage)?;
    let mut files = Vec::new();
    if let Some(o) = &out {
        let n = rec.len();
        let stride = n.div_ceil(4000).max(1);
        let ks: Vec<usize> = (0..n).step_by(stride).collect();
        let t: Vec<f64> = ks.iter().map(|&k| rec.t[k]).collect();
        let pick = |v: &[f64]| ks.iter().map(|&k| v[k]).collect::<Vec<f64>>();
        let mut s = vec![
            Series {
                name: format!("EKF with {} datasheet noise", preset.name()),
                x: &t,
                y: pick(&r.fixed.err_angle),
                color: plot::FIXED,
                width: 1,
                legend: true,
            },
            Series { name: "EKF with MMAE noise".into(), x: &t, y: pick(&r.mmae.err_angle), color: plot::MMAE, width: 1, legend: true },
        ];
        if let Some(u) = &r.user {
            s.push(Series {
                name: "EKF with user noise".into(),
                x: &t,
                y: pick(&u.err_angle),
                color: plot::ORACLE,
                width: 1,
                legend: true,
            });
        }
        plot::lines(
            &o.file("attitude_error.png").map_err(usage)?,
            "Attitude error against the truth (paper Fig. 10)",
            "time [s]",
            "error [rad]",
            &s,
            true,
        )
        .map_err(failed)?;
        write_csv(
            &o.file("attitude.csv").map_err(usage)?,
            &["t_s", "err_mmae_rad", "err_fixed_rad", "err_user_rad"],
            ks.iter()
                .map(|&k| vec![rec.t[k], r.mmae.err_angle[k], r.fixed.err_angle[k], r.user.as_ref().map_or(f64::NAN, |u| u.err_angle[k])]),
        )
        .map_err(failed)?;
        files = report::write_identification_outputs(o, &id, None).map_err(failed)?;
        files.extend(["attitude_error.png".into(), "attitude.csv".into()]);
    }
    let summary = json!({
        "command": "attitude",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "source": rec.source,
        "data": {"samples": rec.len(), "dt_s": dt, "w_ref": w.name(), "evaluated_samples": r.evaluated, "gyro_offset_s": a.input.gyro_offset},
        "star_tracker": {"rate_hz": st.rate_hz, "sigma_rad": st.sigma_rad, "seed": a.seed, "readings": r.star_readings},
        "identification": report::identification_json(&id, dt),
        "truth": null,
        "attitude": {
            "rms_error_rad": {"mmae": r.mmae.rms, "fixed": r.fixed.rms, "user": r.user.as_ref().map(|u| u.rms), "oracle": null},
            "mean_error_rad": {"mmae": r.mmae.mean, "fixed": r.fixed.mean, "user": r.user.as_ref().map(|u| u.mean)},
            "improvement_pct": 100.0 * (1.0 - r.mmae.rms / r.fixed.rms),
            "fixed_noise": {"q": fixed.q, "r": fixed.r, "how": format!("{} datasheet preset", preset.name())},
            "user_noise": user.map(|u| json!({"q": u.q, "r": u.r})),
        },
        "timings_s": {"total_s": t0.elapsed().as_secs_f64(), "bank_s": id.bank_seconds},
        "files": files,
    });
    let mut rows = vec![("file".into(), rec.source.clone()), ("samples evaluated".into(), r.evaluated.to_string())];
    rows.extend(report::identification_rows(&id, dt, None));
    rows.push(("RMS error, MMAE noise".into(), format!("{:.4e} rad (mean {:.4e})", r.mmae.rms, r.mmae.mean)));
    rows.push((format!("RMS error, {} noise", preset.name()), format!("{:.4e} rad (mean {:.4e})", r.fixed.rms, r.fixed.mean)));
    if let Some(u) = &r.user {
        rows.push(("RMS error, user noise".into(), format!("{:.4e} rad (mean {:.4e})", u.rms, u.mean)));
    }
    rows.push(("improvement MMAE vs preset".into(), format!("{:.1}%", 100.0 * (1.0 - r.mmae.rms / r.fixed.rms))));
    report::finish(out.as_ref(), &summary, a.output.json, "mmae attitude", &rows).map_err(failed)?;
    Ok(())
}

pub fn bench(a: BenchArgs) -> Result<(), CmdError> {
    use super::{bench, peers};
    let ns: Vec<usize> =
        a.n.split(',')
            .map(|x| x.trim().parse::<usize>().map_err(|_| usage(format!("--n '{}': not a list of integers", a.n))))
            .collect::<Result<_, _>>()?;
    for &n in &ns {
        bench::peer_grid(n).map_err(|e| usage(format!("--n: {e}")))?;
    }
    let backends: Vec<Backend> = a
        .backends
        .split(',')
        .map(|b| match Backend::parse(b.trim()) {
            Ok(Backend::Auto) => Err(usage("--backends: name the backends to time (reference, cpu, gpu), not auto")),
            Ok(b) => Ok(b),
            Err(e) => Err(usage(format!("--backends: {e}"))),
        })
        .collect::<Result<_, _>>()?;
    let (batch, streaming) = match a.mode.as_str() {
        "both" => (true, true),
        "batch" => (true, false),
        "streaming" => (false, true),
        m => return Err(usage(format!("--mode '{m}': expected batch, streaming or both"))),
    };
    if a.block == 0 || !(a.budget.is_finite() && a.budget > 0.0) {
        return Err(usage("--block must be >= 1 and --budget > 0"));
    }
    let out = OutDir::create(&a.out, a.force).map_err(usage)?;
    let show = !a.quiet && std::io::stderr().is_terminal();
    let opt = bench::BenchOptions {
        ns: ns.clone(),
        backends,
        batch,
        streaming,
        block: a.block,
        budget: std::time::Duration::from_secs_f64(a.budget),
        seed: a.seed,
        progress: show,
    };
    let machine = bench::machine();
    // the peers first: a failure there (no python3, no network for pip) costs nothing of the sweep
    let peers = if a.peers {
        peers::run(&peers::PeerOptions { dir: a.peers_dir.clone(), venv: a.venv.clone() }, &ns, !a.quiet)
            .map_err(|e| failed(format!("--peers: {e}")))?
    } else {
        serde_json::Value::Null
    };
    let (rows, notes) = bench::run(&opt).map_err(failed)?;
    println!("machine: {machine}");
    for n in &notes {
        println!("note: {n}");
    }
    print!("{}", bench::table(&rows));
    if let Some(p) = peers.as_object() {
        println!("\npeers (same run, same N):");
        for (name, pts) in p {
            for pt in pts.as_array().into_iter().flatten() {
                let n = pt["n"].as_u64().unwrap_or(0) as usize;
                let rate = pt["hyp_steps_per_s"].as_f64().unwrap_or(f64::NAN);
                let ours = rows.iter().find(|r| r.backend == "cpu" && r.n == n && r.mode == "batch").and_then(|r| r.hyp_steps_per_s);
                let ratio = ours.map(|o| format!("cpu/{name} = {:.3e}", o / rate)).unwrap_or_default();
                println!(
                    "  {name:<9} N={n:<7} {rate:.3e} hyp-steps/s ({} steps, {})  {ratio}",
                    pt["steps"],
                    pt["validation"].as_str().unwrap_or("?")
                );
            }
        }
    }
    bench::write_outputs(&rows, &notes, &peers, &out, &machine).map_err(failed)?;
    println!("outputs: {}", out.path.display());
    Ok(())
}
