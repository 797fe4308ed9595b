//! `mmae._mmae`: the native half of the Python package. Each function takes the command line the CLI would
//! be given (`["identify", "<array>", "--grid", "16x16"]`, built from keyword arguments by `mmae/__init__.py`),
//! parses it with the CLI's own definitions (so every option, default, check and message is the CLI's), and
//! runs the command's own function on a record in memory. What it returns is what the CLI writes:
//! summary.json's text and the printed table. Errors are the CLI's messages: `ValueError` where the CLI
//! exits 2 (bad input or usage), `RuntimeError` where it exits 1 (an engine or GPU failure). The work runs
//! on a thread of its own with the GIL released; the caller's thread waits for it, checking for Ctrl-C
//! every 0.1 s: on one it raises KeyboardInterrupt at once and asks the work to stop (`mmae::stop`: the banks
//! end at their next block, no file is written after it).
use clap::Parser;
use mmae::cli::{Cli, Command};
use mmae::pipeline::commands::{allan_report, attitude_report, bench, identify_report, read_options, simulate, Input};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// A CLI failure as the Python exception of its exit status, with the CLI's message.
fn py_err(e: mmae::Error) -> PyErr {
    if e.exit_code() == mmae::error::EXIT_INPUT {
        PyValueError::new_err(e.to_string())
    } else {
        PyRuntimeError::new_err(e.to_string())
    }
}

/// Runs `f` on a thread of its own (64 MB of stack, as deep as the CLI's main thread needs at most), the
/// GIL released while waiting; Ctrl-C raises KeyboardInterrupt here at once and asks `f` to stop. A panic
/// in `f` is a RuntimeError, never the interpreter's end.
fn work<T: Send + 'static>(py: Python<'_>, f: impl FnOnce() -> mmae::Result<T> + Send + 'static) -> PyResult<T> {
    use std::sync::mpsc::RecvTimeoutError;
    mmae::stop::clear();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("mmae".into())
        .stack_size(64 << 20)
        .spawn(move || {
            let _ = tx.send(f());
        })
        .map_err(|e| PyRuntimeError::new_err(format!("cannot start the engine's thread: {e}")))?;
    let mut rx = rx;
    loop {
        // the receiver moves into the GIL-free wait and back (it is Send, not Sync)
        let (got, back) = py.detach(move || (rx.recv_timeout(std::time::Duration::from_millis(100)), rx));
        rx = back;
        match got {
            Ok(r) => return r.map_err(py_err),
            Err(RecvTimeoutError::Timeout) => {
                if let Err(e) = py.check_signals() {
                    mmae::stop::request();
                    return Err(e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(PyRuntimeError::new_err("the engine stopped without a result (an internal error; please report it)"))
            }
        }
    }
}

/// The CLI's parse of `argv` (without the program name); a usage error is a `ValueError` with clap's text.
fn parse(argv: Vec<String>) -> PyResult<Command> {
    let args = std::iter::once("mmae".to_string()).chain(argv);
    Cli::try_parse_from(args).map(|c| c.command).map_err(|e| PyValueError::new_err(e.render().to_string()))
}

/// What `run` and `run_file` return: summary.json's text and the printed table.
fn reply(report: &mmae::pipeline::report::Report) -> (String, String) {
    (serde_json::to_string(&report.summary).unwrap_or_default(), report.table())
}

/// Little-endian f64 bytes as numbers; `what` names the array in the error.
fn floats(bytes: &[u8], what: &str) -> PyResult<Vec<f64>> {
    if bytes.len() % 8 != 0 {
        return Err(PyValueError::new_err(format!("{what}: {} bytes is not a whole number of float64", bytes.len())));
    }
    Ok(bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))).collect())
}

/// Reads a file as the CLI's commands read it (`argv`: `identify PATH [input options]`): the times [s] and
/// rates [rad/s] as little-endian float64 bytes, and the source's description.
#[pyfunction]
fn read(py: Python<'_>, argv: Vec<String>) -> PyResult<(Vec<u8>, Vec<u8>, String)> {
    let Command::Identify(a) = parse(argv)? else { return Err(PyValueError::new_err("read takes identify's input options")) };
    let path = a.input.file.display().to_string();
    let opt = read_options(&a.input, a.common.quiet).map_err(py_err)?;
    let rec = work(py, move || mmae::io::read_recording(&path, &opt).map_err(mmae::Error::from))?;
    let t: Vec<u8> = rec.t.iter().flat_map(|v| v.to_le_bytes()).collect();
    let g: Vec<u8> = rec.gyro.iter().flat_map(|g| g.iter().flat_map(|v| v.to_le_bytes())).collect();
    Ok((t, g, rec.source))
}

/// Runs `identify` or `allan` (`argv`: the command line, its file argument a name for the array) on the
/// rates `gyro` (n x 3 float64, row-major, in the `--units` given) at times `t` (n float64 in `--time-unit`,
/// or `None` with `--dt`): summary.json's text and the table the CLI prints.
#[pyfunction]
#[pyo3(signature = (argv, gyro, t=None))]
fn run(py: Python<'_>, argv: Vec<String>, gyro: &[u8], t: Option<&[u8]>) -> PyResult<(String, String)> {
    let command = parse(argv)?;
    let g = floats(gyro, "gyro")?;
    if g.len() % 3 != 0 {
        return Err(PyValueError::new_err(format!("gyro: {} values is not n rows of 3", g.len())));
    }
    let gyro: Vec<[f64; 3]> = g.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let t = t.map(|t| floats(t, "t")).transpose()?;
    let input = match &command {
        Command::Identify(a) => &a.input,
        Command::Allan(a) => &a.input,
        _ => return Err(PyValueError::new_err("run takes identify or allan")),
    };
    let name = input.file.display().to_string();
    let opt = read_options(input, true).map_err(py_err)?;
    let report = work(py, move || -> mmae::Result<mmae::pipeline::report::Report> {
        let rec = mmae::io::csv_in::read_arrays(t.as_deref(), &gyro, &name, &opt)?;
        match command {
            Command::Identify(a) => identify_report(a, Input::Record(rec)),
            Command::Allan(a) => allan_report(a, Input::Record(rec)),
            _ => unreachable!("checked above"),
        }
    })?;
    Ok(reply(&report))
}

/// Runs `identify`, `allan` or `attitude` on the file its command line names, as the CLI would:
/// summary.json's text and the printed table.
#[pyfunction]
fn run_file(py: Python<'_>, argv: Vec<String>) -> PyResult<(String, String)> {
    let command = parse(argv)?;
    let report = work(py, move || match command {
        Command::Identify(a) => identify_report(a, Input::File),
        Command::Allan(a) => allan_report(a, Input::File),
        Command::Attitude(a) => attitude_report(a),
        _ => Err(mmae::pipeline::error::usage("command", "run_file takes identify, allan or attitude").into()),
    })?;
    Ok(reply(&report))
}

/// Runs `simulate` or `bench` (their command lines: `simulate --out FILE ...`, `bench --out DIR ...`),
/// which write their files and print their tables as the CLI does.
#[pyfunction]
fn run_writing(py: Python<'_>, argv: Vec<String>) -> PyResult<()> {
    match parse(argv)? {
        Command::Simulate(a) => work(py, move || simulate(a)),
        Command::Bench(a) => work(py, move || bench(a)),
        _ => Err(PyValueError::new_err("run_writing takes simulate or bench")),
    }
}

#[pymodule]
fn _mmae(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(run_file, m)?)?;
    m.add_function(wrap_pyfunction!(run_writing, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
