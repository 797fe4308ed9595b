//! `mmae._mmae`: the native half of the Python package. Each function takes the keyword arguments as the
//! command line would spell them (`["identify", "--grid=16x16", "--", "<array>"]`, built by `mmae/__init__.py`),
//! builds the command's options struct ([`mmae::options`]) from them with the CLI's own parser (so every
//! option, default and check is the CLI's, its messages in the keyword arguments' words), and runs the
//! command's own function on a record in memory. What it returns is what the CLI writes:
//! summary.json's text and the printed table. Errors are the CLI's messages: `ValueError` where the CLI
//! exits 2 (bad input or usage), `RuntimeError` where it exits 1 (an engine or GPU failure). The work runs
//! on a thread of its own with the GIL released; the caller's thread waits for it, checking for Ctrl-C
//! every 0.1 s: on one it asks the call's run to stop (`mmae::run`: the banks end at their next block, an ML fit
//! at its next likelihood pass, no file is written after it) and raises KeyboardInterrupt once it has.
use clap::Parser;
use mmae::cli::{Cli, Command};
use mmae::pipeline::allan::allan_report;
use mmae::pipeline::attitude::{attitude_read_options, attitude_report};
use mmae::pipeline::bench::bench;
use mmae::pipeline::identify::identify_report;
use mmae::pipeline::input::{check_input_args, read_options, Input};
use mmae::pipeline::simulate::simulate;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// A CLI failure as the Python exception of its exit status, with the CLI's message.
fn py_err(e: mmae::Error) -> PyErr {
    let msg = pythonic(&e.to_string());
    if e.exit_code() == mmae::error::EXIT_INPUT {
        PyValueError::new_err(msg)
    } else {
        PyRuntimeError::new_err(msg)
    }
}

/// How long a stopped run is waited for (its banks end at their next block, an ML fit at its next
/// likelihood pass: well under a second on 1e6 readings).
const STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(5);

/// Runs `f` as a run of its own ([`mmae::run::Run`]: its stop token, progress and quietness this call's
/// alone) on threads of its own, the GIL released while waiting; Ctrl-C asks `f` to stop and raises KeyboardInterrupt here once it has (at most
/// [`STOP_WAIT`] later; a RuntimeWarning says so where it runs on). A panic
/// in `f` is a RuntimeError, never the interpreter's end. With `progress` (a callable), the stages'
/// progress ([`mmae::progress::Event`]) is handed to it as a dict on this thread, at most every 0.5 s a
/// stage, instead of going to stderr; an exception it raises stops the work and is raised here.
fn work<T: Send + 'static>(
    py: Python<'_>,
    progress: Option<Py<PyAny>>,
    quiet: bool,
    f: impl FnOnce() -> mmae::Result<T> + Send + 'static,
) -> PyResult<T> {
    use std::sync::mpsc::RecvTimeoutError;
    if let Some(cb) = &progress {
        if !cb.bind(py).is_callable() {
            return Err(pyo3::exceptions::PyTypeError::new_err("progress: expected a callable taking one dict, or None"));
        }
    }
    // this call's own run: its stop token, its progress channel, its quietness (another thread's call has its own)
    // quiet: nothing on stderr; the warnings are in the result (`Result.warnings`)
    let mut run = mmae::run::Run::new().quiet(quiet).keep_warnings(quiet);
    let events = progress.as_ref().map(|_| {
        let (tx, rx) = std::sync::mpsc::channel();
        run = run.clone().progress_to(tx);
        rx
    });
    let stop = run.stop_token();
    // the reports so far to the callback; its exception, if it raised one
    let report = |py: Python<'_>| -> PyResult<()> {
        if let (Some(cb), Some(rx)) = (&progress, &events) {
            for e in rx.try_iter() {
                let d = pyo3::types::PyDict::new(py);
                d.set_item("what", &e.what)?;
                d.set_item("done", e.done)?;
                d.set_item("total", e.total)?;
                d.set_item("unit", &e.unit)?;
                d.set_item("elapsed_s", e.elapsed_s)?;
                d.set_item("finished", e.finished)?;
                d.set_item("line", &e.line)?;
                cb.call1(py, (d,))?;
            }
        }
        Ok(())
    };
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("mmae".into())
        .spawn(move || {
            let _ = tx.send(run.run(f));
        })
        .map_err(|e| PyRuntimeError::new_err(format!("cannot start the engine's thread: {e}")))?;
    let mut rx = rx;
    let out = loop {
        // the receiver moves into the GIL-free wait and back (it is Send, not Sync)
        let (got, back) = py.detach(move || (rx.recv_timeout(std::time::Duration::from_millis(100)), rx));
        rx = back;
        match got {
            Ok(r) => break report(py).and(r.map_err(py_err)),
            Err(RecvTimeoutError::Timeout) => {
                if let Err(e) = py.check_signals().and_then(|_| report(py)) {
                    // the work ends at its next bank block or likelihood pass: waited for, so that none of
                    // it runs on beside the caller's next call
                    stop.request();
                    let (ended, _) = py.detach(move || (rx.recv_timeout(STOP_WAIT), rx));
                    if ended.is_err() {
                        let msg = format!(
                            "mmae: the stopped run did not end within {} s; it runs on in the background and writes nothing",
                            STOP_WAIT.as_secs()
                        );
                        let _ = PyErr::warn(
                            py,
                            &py.get_type::<pyo3::exceptions::PyRuntimeWarning>(),
                            &std::ffi::CString::new(msg).expect("no NUL"),
                            0,
                        );
                    }
                    break Err(e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                break Err(PyRuntimeError::new_err("the engine stopped without a result (an internal error; please report it)"))
            }
        }
    };
    out
}

/// The command's options, built by the CLI's own parser from `argv` (the keyword arguments as `--name=value`,
/// the file or array name after `--`), so every default and check is the CLI's; a usage error is a
/// `ValueError` in the keyword arguments' words ([`pythonic`]). The command's `quiet` holds for the call:
/// the progress lines and the notes (which backend ran, a software adapter's) alike.
fn parse(argv: Vec<String>) -> PyResult<Command> {
    let args = std::iter::once("mmae".to_string()).chain(argv);
    Cli::try_parse_from(args).map(|c| c.command).map_err(|e| PyValueError::new_err(usage_error(&e)))
}

/// clap's error as a Python caller reads it: its first lines without the usage and `--help` hints, options
/// as keyword arguments.
fn usage_error(e: &clap::Error) -> String {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    if e.kind() == ErrorKind::UnknownArgument {
        if let Some(ContextValue::String(arg)) = e.get(ContextKind::InvalidArg) {
            let name = arg.trim_start_matches('-').split('=').next().unwrap_or_default().replace('-', "_");
            return format!("unexpected keyword argument '{name}'");
        }
    }
    let text = e.render().to_string();
    let kept: Vec<&str> = text
        .lines()
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with("tip:"))
        .collect();
    pythonic(kept.join("\n").trim_start_matches("error: "))
}

/// The flags that are booleans: `--force` reads `force=True` to a Python caller.
const FLAGS: &[&str] = &["force", "quiet", "json", "pooled_only", "no_model", "best_fixed", "gyro_only", "peers"];

/// A message of the CLI's in the Python package's words: `--max-gap` is `max_gap`, `--force` is `force=True`,
/// value names (`<DT>`) dropped.
fn pythonic(msg: &str) -> String {
    let mut out = String::with_capacity(msg.len());
    let mut rest = msg;
    while let Some(i) = rest.find("--") {
        out.push_str(&rest[..i]);
        let after = &rest[i + 2..];
        let n = after.find(|c: char| !(c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')).unwrap_or(after.len());
        if n == 0 || !after.as_bytes()[0].is_ascii_lowercase() {
            out.push_str("--");
            rest = after;
            continue;
        }
        let name = after[..n].replace('-', "_");
        out.push_str(&name);
        if FLAGS.contains(&name.as_str()) {
            out.push_str("=True");
        }
        rest = &after[n..];
        // clap's value name after the option: ` <DT>` or `=<DT>`
        for lead in [" <", "=<"] {
            if let Some(r) = rest.strip_prefix(lead) {
                if let Some(j) = r.find('>') {
                    if r[..j].chars().all(|c| c.is_ascii_uppercase() || c == '_') {
                        rest = &r[j + 1..];
                    }
                }
            }
        }
    }
    out.push_str(rest);
    out
}

/// What `run` and `run_file` return: summary.json's text and the printed table.
fn reply(report: &mmae::pipeline::report::Report) -> (String, String) {
    (serde_json::to_string(&report.summary).unwrap_or_default(), report.table())
}

/// Reads a file as the CLI's commands read it (`argv`: `identify PATH [input options]`): the times \[s\] and
/// rates [rad/s] as little-endian float64 bytes, and the source's description.
#[pyfunction]
#[pyo3(signature = (argv, progress=None))]
fn read(py: Python<'_>, argv: Vec<String>, progress: Option<Py<PyAny>>) -> PyResult<(Vec<u8>, Vec<u8>, String)> {
    let Command::Identify(a) = parse(argv)? else { return Err(PyValueError::new_err("read takes identify's input options")) };
    let path = a.input.file.display().to_string();
    check_input_args(&a.input).map_err(py_err)?;
    let opt = read_options(&a.input, a.common.quiet).map_err(py_err)?;
    let rec = work(py, progress, a.common.quiet, move || mmae::io::read_recording(&path, &opt).map_err(mmae::Error::from))?;
    let t: Vec<u8> = rec.t.iter().flat_map(|v| v.to_le_bytes()).collect();
    let g: Vec<u8> = rec.gyro.iter().flat_map(|g| g.iter().flat_map(|v| v.to_le_bytes())).collect();
    Ok((t, g, rec.source))
}

/// A numpy array of `W` float64 columns (`W` = 1: a 1-D array) copied into rows while the GIL is held, so
/// no Python code can change it during the copy; any strides numpy holds. The copy costs milliseconds for
/// 1e6 rows of three (BENCHMARKS.md, `scripts/python-array-copy.py`), against seconds of work on them.
fn rows<const W: usize>(a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f64; W]>> {
    let shape_err = |shape: &[usize]| {
        let want = if W == 1 { "(n,)".to_string() } else { format!("(n, {W})") };
        PyValueError::new_err(format!("{what}: expected a float64 array of shape {want}, got shape {shape:?}"))
    };
    if W == 1 {
        let arr = a.cast::<PyArray1<f64>>().map_err(|_| type_err(a, what))?.readonly();
        let v = arr.as_array();
        return Ok(v.iter().map(|&x| std::array::from_fn(|_| x)).collect());
    }
    let arr = a.cast::<PyArray2<f64>>().map_err(|_| type_err(a, what))?.readonly();
    let v = arr.as_array();
    if v.ncols() != W {
        return Err(shape_err(v.shape()));
    }
    // a C-contiguous array as one slice (the common case), any other by its strides
    if let Some(s) = v.as_slice() {
        return Ok(s.chunks_exact(W).map(|r| std::array::from_fn(|j| r[j])).collect());
    }
    Ok(v.rows().into_iter().map(|r| std::array::from_fn(|j| r[j])).collect())
}

/// The error for an argument that is not a float64 numpy array of the right dimension.
fn type_err(a: &Bound<'_, PyAny>, what: &str) -> PyErr {
    let got = a.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
    let detail = match a.getattr("dtype").and_then(|d| d.str()).map(|d| d.to_string()) {
        Ok(dtype) => format!("a {got} of dtype {dtype}, ndim {}", a.getattr("ndim").map(|n| n.to_string()).unwrap_or_default()),
        Err(_) => format!("a {got}"),
    };
    pyo3::exceptions::PyTypeError::new_err(format!("{what}: expected a float64 numpy array, got {detail}"))
}

/// Runs `identify`, `allan` or `attitude` (`argv`: the command line, its file argument a name for the
/// array) on the rates `gyro` (n x 3 float64 numpy array, in the `--units` given) at times `t` (n float64
/// in `--time-unit`, or `None` with `--dt`), with the truth and measured attitude (n x 4, w x y z, NaN rows
/// where there is none) where given. The arrays are copied ([`rows`]) while the GIL is held, then read by
/// the CSV reader's checks as the run's first step: summary.json's text and the table the CLI prints.
#[pyfunction]
#[pyo3(signature = (argv, gyro, t=None, truth=None, measured=None, progress=None))]
fn run(
    py: Python<'_>,
    argv: Vec<String>,
    gyro: &Bound<'_, PyAny>,
    t: Option<&Bound<'_, PyAny>>,
    truth: Option<&Bound<'_, PyAny>>,
    measured: Option<&Bound<'_, PyAny>>,
    progress: Option<Py<PyAny>>,
) -> PyResult<(String, String)> {
    let command = parse(argv)?;
    let quiet = command.quiet();
    let gyro = rows::<3>(gyro, "gyro")?;
    let t = t.map(|t| rows::<1>(t, "t")).transpose()?;
    let truth = truth.map(|q| rows::<4>(q, "truth")).transpose()?;
    let measured = measured.map(|q| rows::<4>(q, "measured")).transpose()?;
    let (input, opt) = match &command {
        Command::Identify(a) => (&a.input, read_options(&a.input, true)),
        Command::Allan(a) => (&a.input, read_options(&a.input, true)),
        Command::Attitude(a) => (&a.input, attitude_read_options(a)),
        _ => return Err(PyValueError::new_err("run takes identify, allan or attitude")),
    };
    if !matches!(command, Command::Attitude(_)) && (truth.is_some() || measured.is_some()) {
        return Err(PyValueError::new_err("truth and measured attitude are read by attitude only"));
    }
    let name = input.file.display().to_string();
    check_input_args(input).map_err(py_err)?;
    let opt = opt.map_err(py_err)?;
    // the copies' checks (the CSV reader's) run inside the call's run, so Ctrl-C reaches a long read too
    let report = work(py, progress, quiet, move || -> mmae::Result<mmae::pipeline::report::Report> {
        let arrays = mmae::io::csv_in::Arrays {
            t: t.as_deref().map(|t| t.as_flattened()),
            gyro: &gyro,
            truth: truth.as_deref(),
            measured: measured.as_deref(),
        };
        let rec = mmae::io::csv_in::read_arrays(&arrays, &name, &opt)?;
        drop((gyro, t, truth, measured));
        match command {
            Command::Identify(a) => identify_report(a, Input::Record(Box::new(rec))),
            Command::Allan(a) => allan_report(a, Input::Record(Box::new(rec))),
            Command::Attitude(a) => attitude_report(a, Input::Record(Box::new(rec))),
            _ => unreachable!("checked above"),
        }
    })?;
    Ok(reply(&report))
}

/// Runs `identify`, `allan`, `attitude` (on the file its command line names) or `fleet`, as the CLI would:
/// summary.json's text and the printed table.
#[pyfunction]
#[pyo3(signature = (argv, progress=None))]
fn run_file(py: Python<'_>, argv: Vec<String>, progress: Option<Py<PyAny>>) -> PyResult<(String, String)> {
    let command = parse(argv)?;
    let report = work(py, progress, command.quiet(), move || match command {
        Command::Identify(a) => identify_report(a, Input::File),
        Command::Allan(a) => allan_report(a, Input::File),
        Command::Attitude(a) => attitude_report(a, Input::File),
        Command::Fleet(a) => mmae::pipeline::fleet::fleet_report(a),
        _ => Err(mmae::pipeline::error::usage("command", "run_file takes identify, allan, attitude or fleet").into()),
    })?;
    Ok(reply(&report))
}

/// `fleet`'s command line as its options.
fn fleet_options(argv: Vec<String>) -> PyResult<mmae::options::FleetOptions> {
    match parse(argv)? {
        Command::Fleet(a) => Ok(a),
        _ => Err(PyValueError::new_err("expected fleet's command line")),
    }
}

/// A fleet folder's lock ([`mmae::pipeline::fleet::lock`]), held by the Python caller of the cluster path
/// from [`fleet_plan`] to after [`fleet_assemble`]: `release()` it when done (the end of the process
/// releases it too).
#[pyclass(module = "mmae._mmae")]
struct FleetLock(std::sync::Mutex<Option<mmae::pipeline::fleet::lock::FleetLock>>);

#[pymethods]
impl FleetLock {
    /// Releases the lock (again: nothing).
    fn release(&self) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).take();
    }
}

/// The cluster path of `mmae.fleet`, its first step ([`mmae::pipeline::fleet::plan`]): checks the options,
/// prepares and locks the folder, and returns the recordings not done yet as `(path, id)` with the lock.
#[pyfunction]
fn fleet_plan(argv: Vec<String>) -> PyResult<(Vec<(String, String)>, FleetLock)> {
    let a = fleet_options(argv)?;
    let mut p = mmae::pipeline::fleet::plan(&a).map_err(py_err)?;
    let todo = p.units.iter().zip(&p.done).filter(|(_, d)| !**d).map(|(u, _)| (u.path.display().to_string(), u.id.clone())).collect();
    Ok((todo, FleetLock(std::sync::Mutex::new(p.lock.take()))))
}

/// One recording of a fleet, identified where this runs (a cluster's worker, the GIL released): its
/// unit record and its summary.json's text ("" where it failed), for [`fleet_store`] where the fleet was
/// called. Never raises for the recording's own failure: that is its row.
#[pyfunction]
fn fleet_unit(py: Python<'_>, argv: Vec<String>, path: String, id: String) -> PyResult<(String, String)> {
    let mut a = fleet_options(argv)?;
    // `auto` decided once per worker process (the GPU context is shared within it), not once a recording
    a.identify.common.backend = a.identify.common.backend.resolved().0;
    let unit = mmae::pipeline::fleet::Unit { path: path.into(), id };
    let r = work(py, None, true, move || Ok(mmae::pipeline::fleet::identify_unit(&a.identify, &unit)))?;
    let summary = r.summary.as_ref().map(|s| serde_json::to_string(s).unwrap_or_default()).unwrap_or_default();
    Ok((serde_json::to_string(&r).unwrap_or_default(), summary))
}

/// Stores a [`fleet_unit`]'s result in the fleet's folder (`--out` of `argv`), its rows named `file` (the
/// path as the plan found it: a worker is sent the absolute path, which its own working folder cannot
/// change).
#[pyfunction]
fn fleet_store(argv: Vec<String>, unit: String, summary: String, file: String) -> PyResult<()> {
    let a = fleet_options(argv)?;
    let out = a.identify.output.out.ok_or_else(|| PyValueError::new_err("fleet needs out"))?;
    let mut r: mmae::pipeline::fleet::UnitResult =
        serde_json::from_str(&unit).map_err(|e| PyValueError::new_err(format!("not a fleet unit's record: {e}")))?;
    // the path the worker read, as the plan found it, in the rows' names and messages alike
    let read = std::mem::replace(&mut r.file, file.clone());
    for row in &mut r.rows {
        row.file = file.clone();
        row.error = row.error.replace(&read, &file);
        row.warnings = row.warnings.replace(&read, &file);
    }
    if !summary.is_empty() {
        r.summary = Some(serde_json::from_str(&summary).map_err(|e| PyValueError::new_err(format!("not a summary: {e}")))?);
    }
    mmae::pipeline::fleet::store(&out, &r).map_err(py_err)
}

/// The fleet's folder assembled from its stored recordings (fleet.csv, the batch rule, figures,
/// summary.json, report.html): summary.json's text and the table. `identified`: recordings this call
/// identified, `seconds` its wall time.
#[pyfunction]
fn fleet_assemble(argv: Vec<String>, identified: usize, seconds: f64) -> PyResult<(String, String)> {
    let a = fleet_options(argv)?;
    // the same recordings, now read back from the folder (nothing written, the backend not decided again)
    let p = mmae::pipeline::fleet::Plan::read(&a).map_err(py_err)?;
    let report = mmae::pipeline::fleet::assemble(&p, identified, seconds).map_err(py_err)?;
    Ok(reply(&report))
}

/// Runs `simulate` or `bench` (their command lines: `simulate --out FILE ...`, `bench --out DIR ...`),
/// which write their files and print their tables as the CLI does.
#[pyfunction]
#[pyo3(signature = (argv, progress=None))]
fn run_writing(py: Python<'_>, argv: Vec<String>, progress: Option<Py<PyAny>>) -> PyResult<()> {
    match parse(argv)? {
        Command::Simulate(a) => work(py, progress, a.quiet, move || simulate(a)),
        Command::Bench(a) => work(py, progress, a.quiet, move || bench(a)),
        _ => Err(PyValueError::new_err("run_writing takes simulate or bench")),
    }
}

/// The options of `command` as keyword arguments, for the package's docstrings: `(name, help, default)`
/// each, from the CLI's own definitions (so `help(mmae.identify)` lists what the CLI's `--help` does).
#[pyfunction]
fn options(command: &str) -> PyResult<Vec<(String, String, Option<String>)>> {
    use clap::CommandFactory;
    let cli = Cli::command();
    let sub = cli.find_subcommand(command).ok_or_else(|| PyValueError::new_err(format!("no command '{command}'")))?;
    Ok(sub
        .get_arguments()
        .filter_map(|a| {
            let long = a.get_long()?;
            let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
            let default = a.get_default_values().first().map(|v| v.to_string_lossy().into_owned());
            Some((long.replace('-', "_"), help, default))
        })
        .collect())
}

#[pymodule]
fn _mmae(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(options, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(run_file, m)?)?;
    m.add_function(wrap_pyfunction!(run_writing, m)?)?;
    m.add_class::<FleetLock>()?;
    m.add_function(wrap_pyfunction!(fleet_plan, m)?)?;
    m.add_function(wrap_pyfunction!(fleet_unit, m)?)?;
    m.add_function(wrap_pyfunction!(fleet_store, m)?)?;
    m.add_function(wrap_pyfunction!(fleet_assemble, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
