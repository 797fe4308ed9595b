//! `mmae fleet`: `identify` on every recording of a fleet (a production batch, a vehicle fleet's logs), in
//! parallel, into one folder:
//!
//! ```text
//! OUT/fleet.json                  the run's options (a rerun with other options is refused)
//! OUT/fleet.lock                  held while a run writes (a second run at once is refused: lock.rs)
//! OUT/units/<id>/summary.json     each recording's identify summary
//! OUT/units/<id>/unit.json        its fleet.csv rows, its file's size and time: the mark that it is done
//! OUT/fleet.csv                   a row per recording and axis (rows::HEADER), the batch rule's marks
//! OUT/summary.json, report.html, fleet_n_k.png, fleet_allan.png
//! ```
//!
//! **Resumable.** A recording is done when its unit.json is there; unit.json is written last and every
//! file atomically ([`crate::io::out`]), so a run stopped anywhere (Ctrl-C, a crash, a full disk) leaves
//! whole units or none, and a rerun skips the done ones (redoing a unit whose file's size or time
//! changed). fleet.csv is rewritten, whole, as units finish (at most every [`CSV_EVERY_S`]) and at the end.
//! **One bad file** is a row with its error (a panic in its identification too), never the run's end.
//! The steps are public for the Python package's cluster path, which runs [`identify_unit`] on the
//! cluster's workers and [`store`] and [`assemble`] where it was called: [`plan`], [`identify_unit`],
//! [`store`], [`assemble`].
pub mod figures;
pub mod lock;
pub mod outliers;
pub mod paths;
pub mod rows;

use crate::io::out::{write_stream, OutDir};
use crate::options::{FleetOptions, IdentifyOptions};
use crate::pipeline::error::{usage, PipelineError};
use crate::pipeline::input::Input;
use crate::pipeline::report::Report;
use crate::Result;
use mmae_core::model::AXIS_NAMES;
use rows::Row;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use paths::Unit;

/// The run's options' record in its folder.
pub const FLEET_JSON: &str = "fleet.json";
pub const FLEET_CSV: &str = "fleet.csv";
pub const UNITS: &str = "units";
pub const UNIT_JSON: &str = "unit.json";
pub const FIGURE_BATCH: &str = "fleet_n_k.png";
pub const FIGURE_ALLAN: &str = "fleet_allan.png";
/// The least time between two rewrites of fleet.csv while units finish \[s\].
pub const CSV_EVERY_S: f64 = 10.0;

/// `mmae fleet`: the table printed.
pub fn fleet(a: FleetOptions) -> Result<()> {
    fleet_report(a)?.print();
    Ok(())
}

/// What a recording's identification left: its rows (or its error), what its file was when read (a
/// changed file is done again), and its summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UnitResult {
    pub file: String,
    pub id: String,
    /// The file's size \[bytes\] and modification time \[ns since the Unix epoch\] when it was read (None
    /// where it could not be read).
    pub size_bytes: Option<u64>,
    pub modified_ns: Option<u64>,
    pub rows: Vec<Row>,
    /// The recording's `identify` summary (None where it failed); stored as `units/<id>/summary.json`.
    #[serde(skip)]
    pub summary: Option<Value>,
    /// Wall time of its identification \[s\].
    pub seconds: f64,
}

/// The fleet's plan: its recordings, which of them are done, and its folder.
pub struct Plan {
    pub out: PathBuf,
    pub units: Vec<Unit>,
    /// Per unit: done already (a rerun's skip).
    pub done: Vec<bool>,
    /// The per-recording options (identify's, without file or output).
    pub identify: IdentifyOptions,
    /// `--outlier-z`: the batch rule's threshold, None for its default ([`outliers::Threshold`]).
    pub threshold: Option<f64>,
    /// The folder's lock, held by a plan that writes ([`plan`]) until it is dropped; None in a plan
    /// only read ([`Plan::read`], whose caller holds the lock of the plan it began with).
    pub lock: Option<lock::FleetLock>,
}

/// The identify options of the fleet's recordings, with what does not change a result cleared: the text
/// that must match for a rerun to resume.
fn options_key(o: &IdentifyOptions) -> String {
    let mut k = o.clone();
    k.input.file = PathBuf::new();
    k.output = Default::default();
    k.common.force = false;
    k.common.quiet = false;
    format!("{k:?}")
}

fn stat(path: &Path) -> (Option<u64>, Option<u64>) {
    match std::fs::metadata(path) {
        Ok(m) => {
            let t = m.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map(|d| d.as_nanos() as u64);
            (Some(m.len()), t)
        }
        Err(_) => (None, None),
    }
}

/// The fleet's options checked, its folder and its recordings (the paths expanded), before any work.
fn check(a: &FleetOptions) -> Result<(PathBuf, Vec<Unit>)> {
    let o = &a.identify;
    let out = o.output.out.clone().ok_or_else(|| usage("--out", "fleet needs an output folder (--out DIR)"))?;
    if !o.output.export.is_empty() {
        return Err(usage("--export", "not taken by fleet: each recording's N and K are in fleet.csv and its summary.json").into());
    }
    if a.jobs == Some(0) {
        return Err(usage("--jobs", "needs at least 1").into());
    }
    if let Some(z) = a.outlier_z.filter(|z| !(z.is_finite() && *z > 0.0)) {
        return Err(usage("--outlier-z", format!("{z} must be a positive number")).into());
    }
    // identify's own checks of the options, before any work (a per-recording error would repeat it n times)
    crate::pipeline::input::check_input_args(&o.input)?;
    crate::pipeline::input::check_bank_args(&o.bank, o.common.backend)?;
    if let Some(m) = &o.model {
        crate::pipeline::composite::ModelChoice::parse(m)?;
    }
    let mut args = vec![o.input.file.clone()];
    args.extend(a.more.iter().cloned());
    let units = paths::expand(&args, &out)?;
    if out.exists() && !out.is_dir() {
        return Err(crate::io::out::OutputError::NotAFolder(out).into());
    }
    Ok((out, units))
}

/// The options recorded in `out`'s fleet.json: None where there is no record, an error where it cannot
/// be read or is not a fleet's.
fn recorded_options(out: &Path) -> Result<Option<String>> {
    let record = out.join(FLEET_JSON);
    if !record.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&record).map_err(|e| usage("--out", format!("{}: cannot read: {e}", record.display())))?;
    let old: Value = serde_json::from_str(&text).map_err(|e| usage("--out", format!("{}: not a fleet's record: {e}", record.display())))?;
    Ok(Some(old["options"].as_str().unwrap_or_default().to_string()))
}

fn other_options(out: &Path) -> crate::Error {
    usage(
        "--out",
        format!(
            "{} holds a fleet run with other options (its {FLEET_JSON}); pass --force to do every recording again with these, or choose another folder",
            out.display()
        ),
    )
    .into()
}

/// Per unit: done already, by its unit.json, with the file unchanged since (size and time).
fn done_marks(out: &Path, units: &[Unit]) -> Vec<bool> {
    units
        .iter()
        .map(|u| {
            let Some(r) = read_unit(out, &u.id) else { return false };
            let (size, modified) = stat(&u.path);
            r.size_bytes == size && r.modified_ns == modified
        })
        .collect()
}

impl Plan {
    /// The plan of a fleet run already begun in the options' folder, read without writing anything or
    /// deciding `--backend auto` (what the assembly after a cluster's units needs): the recordings and
    /// which are done. Refused where the folder holds no fleet run, or one with other options.
    pub fn read(a: &FleetOptions) -> Result<Plan> {
        let (out, units) = check(a)?;
        match recorded_options(&out)? {
            Some(k) if k == options_key(&a.identify) => {}
            Some(_) => return Err(other_options(&out)),
            None => return Err(usage("--out", format!("{} holds no fleet run ({FLEET_JSON})", out.display())).into()),
        }
        let done = done_marks(&out, &units);
        Ok(Plan { out, units, done, identify: a.identify.clone(), threshold: a.outlier_z, lock: None })
    }
}

/// Checks the options, expands the paths and reads which recordings the folder holds already. A folder
/// that exists and is not a fleet's is refused, as is a fleet's run with other options, unless `--force`
/// (then every recording is done again), and so is a folder another run is writing into (its lock,
/// [`lock`]). Takes the lock, writes the record of the options and clears what a killed run left.
pub fn plan(a: &FleetOptions) -> Result<Plan> {
    let o = &a.identify;
    let (out, units) = check(a)?;
    let key = options_key(o);
    let record = out.join(FLEET_JSON);
    let fresh = match recorded_options(&out)? {
        Some(k) if k != key && !o.common.force => return Err(other_options(&out)),
        Some(_) => o.common.force,
        // a folder holding only a lock: a run killed between taking it and writing its record
        None if out.is_dir()
            && std::fs::read_dir(&out).is_ok_and(|mut d| d.any(|e| e.map_or(true, |e| e.file_name() != lock::FLEET_LOCK)))
            && !o.common.force =>
        {
            return Err(usage(
                "--out",
                format!(
                    "{} exists and holds no fleet run ({FLEET_JSON}); pass --force to write into it, or choose another folder",
                    out.display()
                ),
            )
            .into())
        }
        None => true,
    };
    // before anything is cleared or written: another run's temporary files are not a killed run's
    let lock = lock::take(&out)?;
    clear_stale(&out);
    let done = if fresh { vec![false; units.len()] } else { done_marks(&out, &units) };
    // the record of the options first: a rerun with other ones is refused even if this run is stopped
    std::fs::create_dir_all(out.join(UNITS)).map_err(|source| crate::io::out::OutputError::Create { path: out.join(UNITS), source })?;
    write_stream(&record, |w| {
        w.write_all(
            (serde_json::to_string_pretty(&json!({"mmae_version": env!("CARGO_PKG_VERSION"), "options": key})).unwrap_or_default() + "\n")
                .as_bytes(),
        )
    })?;
    // `auto` decided once for the fleet: each recording deciding it again would open the GPU driver
    // every time (on 2 cores with llvmpipe present: 0.2 s and 170 MB of the fleet's peak per recording at once)
    let mut identify = o.clone();
    let (backend, note) = identify.common.backend.resolved();
    if let Some(n) = note.filter(|_| !o.common.quiet && !crate::run::quiet()) {
        eprintln!("{n}");
    }
    identify.common.backend = backend;
    Ok(Plan { out, units, done, identify, threshold: a.outlier_z, lock: Some(lock) })
}

/// Removes the temporary files a killed run left (Ctrl-C removes its own; a crash or SIGKILL cannot).
fn clear_stale(out: &Path) {
    let tmp = |d: &Path| {
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with(crate::io::out::TMP_PREFIX) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    };
    tmp(out);
    for e in std::fs::read_dir(out.join(UNITS)).into_iter().flatten().flatten() {
        tmp(&e.path());
    }
}

fn read_unit(out: &Path, id: &str) -> Option<UnitResult> {
    let text = std::fs::read_to_string(out.join(UNITS).join(id).join(UNIT_JSON)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Identifies one recording with the fleet's identify options (nothing written, nothing printed: its
/// warnings are in its summary). Any failure, a panic included, is the result's one row with its error.
pub fn identify_unit(o: &IdentifyOptions, unit: &Unit) -> UnitResult {
    let t0 = Instant::now();
    let file = unit.path.display().to_string();
    let (size_bytes, modified_ns) = stat(&unit.path);
    let mut opt = o.clone();
    opt.input.file = unit.path.clone();
    opt.output = Default::default();
    opt.common.quiet = true;
    opt.common.force = false;
    let got = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| crate::pipeline::identify::identify_report(opt, Input::File)));
    let (rows, summary) = match got {
        Ok(Ok(report)) => (rows::from_summary(&file, &report.summary), Some(report.summary)),
        Ok(Err(e)) => (vec![Row::failed(&file, &e.to_string())], None),
        Err(panic) => {
            let what =
                panic.downcast_ref::<String>().cloned().or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
            (vec![Row::failed(&file, &format!("internal error (please report it): {what}"))], None)
        }
    };
    UnitResult { file, id: unit.id.clone(), size_bytes, modified_ns, rows, summary, seconds: t0.elapsed().as_secs_f64() }
}

/// Stores a recording's result in the fleet's folder: its summary.json, then its unit.json (the mark that
/// it is done), each atomically.
pub fn store(out: &Path, r: &UnitResult) -> Result<()> {
    let dir = out.join(UNITS).join(&r.id);
    std::fs::create_dir_all(&dir).map_err(|source| crate::io::out::OutputError::Create { path: dir.clone(), source })?;
    let summary = dir.join("summary.json");
    match &r.summary {
        Some(s) => write_stream(&summary, |w| w.write_all((serde_json::to_string_pretty(s).unwrap_or_default() + "\n").as_bytes()))?,
        None => {
            let _ = std::fs::remove_file(&summary);
        }
    }
    let text = serde_json::to_string_pretty(r).unwrap_or_default() + "\n";
    write_stream(&dir.join(UNIT_JSON), |w| w.write_all(text.as_bytes()))?;
    Ok(())
}

/// The fleet's rows so far, in the plan's order, marked by the batch rule.
fn marked_rows(plan: &Plan) -> (Vec<Row>, outliers::Marked, Vec<Option<UnitResult>>) {
    let results: Vec<Option<UnitResult>> = plan.units.iter().map(|u| read_unit(&plan.out, &u.id)).collect();
    let (rows, marked) = mark(plan, results.iter().flatten().flat_map(|r| r.rows.iter().cloned()));
    (rows, marked, results)
}

/// `rows` marked by the plan's batch rule.
fn mark(plan: &Plan, rows: impl Iterator<Item = Row>) -> (Vec<Row>, outliers::Marked) {
    let mut rows: Vec<Row> = rows.collect();
    let marked = outliers::mark(
        &mut rows,
        plan.threshold.map_or(outliers::Threshold::FamilyWise(outliers::FAMILY_ALPHA), outliers::Threshold::Fixed),
    );
    (rows, marked)
}

fn write_csv(out: &Path, rows: &[Row]) -> Result<()> {
    crate::io::out::write_text_csv(&out.join(FLEET_CSV), rows::HEADER, rows.iter().map(Row::fields))?;
    Ok(())
}

/// Runs the plan's recordings not yet done, `jobs` at once (each a run of its own on the caller's stop),
/// storing each as it ends; a progress line over the fleet. Returns how many were identified.
pub fn run_units(plan: &Plan, jobs: usize, progress: bool) -> Result<usize> {
    let todo: Vec<&Unit> = plan.units.iter().zip(&plan.done).filter(|(_, d)| !**d).map(|(u, _)| u).collect();
    let skipped = plan.units.len() - todo.len();
    if skipped > 0 && progress && !crate::run::quiet() {
        eprintln!("fleet: {skipped} of {} recordings done already in {} (resumed)", plan.units.len(), plan.out.display());
    }
    if todo.is_empty() {
        return Ok(0);
    }
    let bar = crate::progress::Progress::new(todo.len() as u64, "fleet", progress);
    // the cores shared out between the recordings at once: more threads than cores, each recording's
    // banks spinning against the others', cost a third of the fleet's time on 2 cores (BENCHMARKS.md)
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let threads = (cores / jobs.min(todo.len()).max(1)).max(1);
    let stop = crate::run::stop();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel::<UnitResult>();
    let mut failure: Option<crate::Error> = None;
    let mut finished = 0usize;
    std::thread::scope(|s| {
        for w in 0..jobs.min(todo.len()) {
            let (tx, next, worker_stop, todo) = (tx.clone(), &next, stop.clone(), &todo);
            let o = &plan.identify;
            let spawned = std::thread::Builder::new().name(format!("mmae-fleet-{w}")).spawn_scoped(s, move || loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                if i >= todo.len() || worker_stop.is_requested() {
                    break;
                }
                let run = crate::run::Run::new().quiet(true).keep_warnings(true).stop_with(worker_stop.clone()).threads(threads);
                let r = run.run(|| identify_unit(o, todo[i]));
                // a stopped identification is not a result: the recording stays to do
                if worker_stop.is_requested() || tx.send(r).is_err() {
                    break;
                }
            });
            if let Err(e) = spawned {
                failure = Some(
                    PipelineError::Data { file: plan.out.display().to_string(), message: format!("cannot start a worker thread: {e}") }
                        .into(),
                );
                stop.request();
            }
        }
        drop(tx);
        // each recording's rows so far, in the plan's order: read from the folder once, then kept as the
        // results come, for the periodic fleet.csv
        let mut kept: Vec<Option<Vec<Row>>> = plan.units.iter().map(|u| read_unit(&plan.out, &u.id).map(|r| r.rows)).collect();
        let position: std::collections::HashMap<&str, usize> = plan.units.iter().enumerate().map(|(i, u)| (u.id.as_str(), i)).collect();
        let mut last_csv = Instant::now();
        for r in rx {
            if failure.is_some() {
                continue;
            }
            if let Err(e) = store(&plan.out, &r) {
                // nothing more can be kept (a full disk): the workers stop at their next block
                failure = Some(e);
                stop.request();
                continue;
            }
            finished += 1;
            bar.inc(1);
            if let Some(&i) = position.get(r.id.as_str()) {
                kept[i] = Some(r.rows);
            }
            if last_csv.elapsed().as_secs_f64() >= CSV_EVERY_S {
                let (rows, _) = mark(plan, kept.iter().flatten().flatten().cloned());
                if let Err(e) = write_csv(&plan.out, &rows) {
                    failure = Some(e);
                    stop.request();
                }
                last_csv = Instant::now();
            }
        }
    });
    bar.finish();
    if let Some(e) = failure {
        return Err(e);
    }
    if stop.is_requested() {
        return Err(crate::io::out::OutputError::Stopped(plan.out.join(FLEET_CSV)).into());
    }
    Ok(finished)
}

/// Writes fleet.csv, the figures, summary.json and report.html from the units stored, and returns the
/// report. `identified`: how many recordings this run identified (the rest were done before).
pub fn assemble(plan: &Plan, identified: usize, seconds: f64) -> Result<Report> {
    let t0 = Instant::now();
    let (rows, marked, results) = marked_rows(plan);
    write_csv(&plan.out, &rows)?;
    let out = OutDir::plan(&plan.out, true, &[FLEET_CSV, FIGURE_BATCH, FIGURE_ALLAN])?;
    let mut files = vec![FLEET_CSV.to_string()];
    let stored: Vec<&UnitResult> = results.iter().flatten().collect();
    let failed: Vec<&UnitResult> = stored.iter().copied().filter(|r| r.rows.iter().any(|x| !x.error.is_empty())).collect();
    let ok = stored.len() - failed.len();
    if ok > 0 {
        // each unit's Allan curves alone (a few kB), not its summary: the assembly's memory stays bounded
        let allan: Vec<(String, figures::Curves)> = stored
            .iter()
            .filter(|r| r.rows.iter().all(|x| x.error.is_empty()))
            .filter_map(|r| {
                let text = std::fs::read_to_string(plan.out.join(UNITS).join(&r.id).join("summary.json")).ok()?;
                Some((r.file.clone(), figures::curves(&serde_json::from_str::<Value>(&text).ok()?["allan"])))
            })
            .collect();
        files.extend(figures::write(&out, &rows, &marked, &allan)?);
    }
    let missing = plan.units.len() - stored.len();
    let compute_s: f64 = stored.iter().map(|r| r.seconds).sum();
    let summary = json!({
        "command": "fleet",
        "mmae_version": env!("CARGO_PKG_VERSION"),
        "source": format!("{} recordings", plan.units.len()),
        "recordings": plan.units.len(),
        "identified": ok,
        "failed": failed.iter().map(|r| json!({"file": r.file, "error": r.rows[0].error})).collect::<Vec<_>>(),
        "not_done": missing,
        "identified_by_this_run": identified,
        "batch": marked.json(),
        "units_folder": UNITS,
        "warnings": failed.iter().map(|r| format!("{}: {}", r.file, r.rows[0].error)).collect::<Vec<_>>(),
        "timings_s": {"total_s": seconds + t0.elapsed().as_secs_f64(), "identify_sum_s": compute_s, "assemble_s": t0.elapsed().as_secs_f64()},
        "files": files,
    });
    let mut table = vec![
        ("recordings".into(), format!("{} ({} identified, {} failed{})", plan.units.len(), ok, failed.len(), if missing > 0 { format!(", {missing} not done") } else { String::new() })),
        ("this run".into(), format!("{identified} identified in {seconds:.1} s (the identifications' own times sum to {compute_s:.1} s over every stored recording)")),
    ];
    for (ax, a) in AXIS_NAMES.iter().enumerate() {
        let (bn, bk) = marked.batches[ax];
        let words = |b: Option<outliers::Batch>, unit: &str| match b {
            Some(b) => format!("median {:.4e} {unit}, MAD of ln {:.3}", b.median_ln.exp(), b.mad_ln),
            None => format!("fewer than {} units", outliers::MIN_UNITS),
        };
        table.push((format!("{a}: batch N"), words(bn, "rad/s/sqrt(Hz)")));
        table.push((format!("{a}: batch K"), words(bk, "rad/s^2/sqrt(Hz)")));
    }
    table.push((
        "outside the batch".into(),
        if marked.outliers.is_empty() {
            "none".into()
        } else {
            marked.outliers.iter().map(|(f, w)| format!("{f} ({})", w.join(", "))).collect::<Vec<_>>().join("; ")
        },
    ));
    table.push(("rule".into(), marked.rule()));
    for r in &failed {
        table.push(("failed".into(), format!("{}: {}", r.file, r.rows[0].error)));
    }
    table.push(("folder".into(), format!("{} ({FLEET_CSV}, {UNITS}/<id>/summary.json)", plan.out.display())));
    Report::written(Some(&out), "mmae fleet", summary, table, plan.identify.output.json)
}

/// `mmae fleet`'s work: plan, the recordings not done yet, the folder assembled.
pub fn fleet_report(a: FleetOptions) -> Result<Report> {
    let t0 = Instant::now();
    let p = plan(&a)?;
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let identified = run_units(&p, jobs, !a.identify.common.quiet)?;
    assemble(&p, identified, t0.elapsed().as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options(args: &[&str]) -> FleetOptions {
        use clap::Parser;
        match crate::cli::Cli::try_parse_from(std::iter::once("mmae").chain(args.iter().copied())).unwrap().command {
            crate::cli::Command::Fleet(a) => a,
            _ => unreachable!("a fleet command line"),
        }
    }

    /// `Plan::read` writes nothing: it refuses a folder without a fleet run (and does not create it), reads
    /// back the recordings and done marks a run left without touching its record, and refuses other
    /// options.
    #[test]
    fn reading_a_plan_writes_nothing() {
        let d = std::env::temp_dir().join(format!("mmae-fleet-read-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("in")).unwrap();
        for f in ["a.csv", "b.csv"] {
            std::fs::write(d.join("in").join(f), "t_s,gx_rad_s,gy_rad_s,gz_rad_s\n").unwrap();
        }
        let (input, out) = (d.join("in").display().to_string(), d.join("out").display().to_string());
        let a = options(&["fleet", &input, "--out", &out]);
        let e = Plan::read(&a).err().expect("no fleet run yet").to_string();
        assert!(e.contains("holds no fleet run"), "{e}");
        assert!(!d.join("out").exists(), "read created the folder");
        let p = plan(&a).unwrap();
        let record = d.join("out").join(FLEET_JSON);
        let (text, time) = (std::fs::read(&record).unwrap(), std::fs::metadata(&record).unwrap().modified().unwrap());
        // one recording done: its unit.json, with its file's size and time
        let (size_bytes, modified_ns) = stat(&p.units[0].path);
        let r = UnitResult {
            file: p.units[0].path.display().to_string(),
            id: p.units[0].id.clone(),
            size_bytes,
            modified_ns,
            rows: vec![],
            summary: None,
            seconds: 0.0,
        };
        store(&p.out, &r).unwrap();
        let listing = |dir: &Path| {
            let mut v: Vec<PathBuf> = walk(dir);
            v.sort();
            v
        };
        let before = listing(&d.join("out"));
        let q = Plan::read(&a).unwrap();
        assert_eq!(q.units.iter().map(|u| &u.id).collect::<Vec<_>>(), p.units.iter().map(|u| &u.id).collect::<Vec<_>>());
        assert_eq!(q.done, vec![true, false]);
        assert_eq!(std::fs::read(&record).unwrap(), text);
        assert_eq!(std::fs::metadata(&record).unwrap().modified().unwrap(), time);
        assert_eq!(listing(&d.join("out")), before, "read wrote a file");
        let e = Plan::read(&options(&["fleet", &input, "--out", &out, "--grid", "8x8"])).err().expect("other options").to_string();
        assert!(e.contains("other options"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    fn walk(dir: &Path) -> Vec<PathBuf> {
        let mut out = vec![];
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            }
            out.push(p);
        }
        out
    }
}
