"""mmae from Python: the engine of the ``mmae`` command line on numpy arrays, in the same process.

Each function mirrors a command, its keyword arguments named as the command's options (``--q-range`` is
``q_range``, ``--model-axes x,z`` is ``model_axes=["x", "z"]``, a flag such as ``--pooled-only`` is
``pooled_only=True``). The command line is built from them and parsed by the CLI's own definitions, so
every default, check and message is the CLI's. Units are the CLI's: times in seconds (or ``time_unit``),
rates in rad/s (or ``units="deg/s"``), Q and R in (rad/s)^2 per sample.

    >>> import mmae
    >>> t, gyro = mmae.read("my_gyro.csv")        # or a ROS bag, a ROS 2 bag folder, a PX4 ULog
    >>> r = mmae.identify(gyro, t=t)
    >>> r.per_axis["x"]["N"]                      # rad/s/sqrt(Hz), with its 95 % interval
    >>> r.to_dict() == json.load(open("my_gyro/summary.json"))   # the CLI's summary, one schema

Errors are the CLI's messages: ``ValueError`` for bad input or options (the CLI's exit status 2),
``RuntimeError`` for an engine or GPU failure (exit status 1).

Progress goes to stderr as the CLI's does (``quiet=True`` silences it), or, with ``progress=callback`` on any
function, to ``callback(event)`` on the calling thread instead (a notebook shows no stderr of the engine's):
``event`` a dict with ``what`` (the stage, as the CLI's line names it), ``done``, ``total`` (None for a count
of unknown length), ``unit``, ``elapsed_s`` [s], ``finished`` (the stage's last report) and ``line`` (the CLI's
plain line), at most every 0.5 s a stage and at its end. An exception the callback raises stops the run.
"""
import json as _json
import os as _os
from typing import Any as _Any, Dict as _Dict, Optional as _Optional, Tuple as _Tuple

import numpy as _np

# Mesa's Vulkan drivers print "XDG_RUNTIME_DIR is invalid or not set" on every instance without it (the
# CLI sets a private one first thing in main; here, before the engine loads)
if "XDG_RUNTIME_DIR" not in _os.environ:
    import tempfile as _tempfile

    _xdg = _os.path.join(_tempfile.gettempdir(), "mmae-xdg-" + _os.environ.get("USER", "user"))
    _os.makedirs(_xdg, mode=0o700, exist_ok=True)
    _os.environ["XDG_RUNTIME_DIR"] = _xdg

from . import _mmae  # noqa: E402

__version__ = _mmae.__version__
__all__ = ["read", "identify", "allan", "attitude", "simulate", "bench", "fleet", "Result"]

# the file argument the array stands in for (named in messages and in summary.json's `source`)
_ARRAY_NAME = "<array>"


def _flags(options: _Dict[str, _Any]) -> list:
    """Keyword arguments as the command line spells them, each one argument: ``q_range="1e-12:1e-6"`` ->
    ``--q-range=1e-12:1e-6`` (so a value such as ``-0.01`` is never read as an option); True -> the flag
    alone; False and None -> left out; a list or tuple -> comma-joined."""
    argv = []
    for key, value in options.items():
        if value is None or value is False:
            continue
        if not isinstance(key, str) or not key.isidentifier():
            raise TypeError(f"unexpected keyword argument {key!r}")
        flag = "--" + key.replace("_", "-")
        if value is True:
            argv.append(flag)
        elif isinstance(value, (list, tuple)):
            argv.append(flag + "=" + ",".join(str(v) for v in value))
        else:
            argv.append(flag + "=" + str(value))
    return argv


def _argv(command: str, options: _Dict[str, _Any], positional=None) -> list:
    """``command``'s arguments: the options, then the file (or the array's name) after ``--``, read as a name
    whatever it holds."""
    return [command] + _flags(options) + ([] if positional is None else ["--", _os.fspath(positional)])


def _array(a, width: _Optional[int], what: str):
    """An (n, width) float64 array (or (n,) for ``width`` None) for the engine, which copies it while it
    holds the GIL: float32 and integer arrays are converted, strided and Fortran-ordered ones read as they
    are; a complex array is an error (its imaginary part would be lost)."""
    if a is None:
        return None
    if _np.iscomplexobj(a):
        raise ValueError(f"{what}: a complex array; rates and times are real")
    a = _np.asarray(a, dtype=_np.float64)
    if width is None and a.ndim != 1:
        raise ValueError(f"{what}: expected shape (n,), got {a.shape}")
    if width is not None and (a.ndim != 2 or a.shape[1] != width):
        raise ValueError(f"{what}: expected shape (n, {width}), got {a.shape}")
    return a


class Result:
    """A command's result: ``to_dict()`` is what the CLI writes to summary.json for the same input and
    options; ``table`` the table it prints; attributes for what people read most."""

    def __init__(self, summary_json: str, table: str, out: _Optional[str], figures: _Optional[_Dict[str, bytes]] = None):
        self._summary = _json.loads(summary_json)
        self.table = table
        self.out = out
        self._figures = figures

    def to_dict(self) -> dict:
        """summary.json's content (a fresh copy)."""
        return _json.loads(_json.dumps(self._summary))

    @property
    def warnings(self) -> list:
        return list(self._summary.get("warnings", []))

    @property
    def per_axis(self) -> _Dict[str, _Dict[str, _Any]]:
        """Per axis (x, y, z): the IEEE 952 coefficients read from the Allan deviation, each a dict with
        ``value`` and its 95 % interval ``lo``, ``hi`` (None where the record does not show the term):
        ``N`` [rad/s/sqrt(Hz)], ``K`` [rad/s^2/sqrt(Hz)], ``B`` [rad/s]; and the per-axis bank's ``Q``, ``R``
        [(rad/s)^2 per sample] where it ran."""
        out = {}
        banks = {a.get("axis"): a for a in (self._summary.get("identification") or {}).get("axes", [])}
        for a in (self._summary.get("allan") or {}).get("axes", []):
            c = a.get("coefficients", {})

            def term(key):
                v = c.get(key)
                return None if v is None else {k: v.get(k) for k in ("value", "lo", "hi")}

            axis = a.get("axis")
            row = {"N": term("n_rad_sqrt_s"), "K": term("k_rad_s_sqrt_s"), "B": term("b_rad_s")}
            bank = banks.get(axis)
            if bank is not None:
                row["Q"], row["R"] = bank.get("q_hat"), bank.get("r_hat")
            out[axis] = row
        return out

    @property
    def q(self) -> _Optional[float]:
        """Q [(rad/s)^2 per sample]: identify's pooled bank's E[Q]; attitude's tuning of its EKF (the attitude
        bank's point, ``att_point``), not the bias channel's."""
        if self._summary.get("command") == "attitude":
            return ((self._summary.get("attitude_bank") or {}).get("tuning") or {}).get("q")
        return (self._summary.get("identification") or {}).get("q_hat")

    @property
    def r(self) -> _Optional[float]:
        """R [(rad/s)^2]: identify's pooled bank's E[R]; attitude's tuning of its EKF (as ``q``)."""
        if self._summary.get("command") == "attitude":
            return ((self._summary.get("attitude_bank") or {}).get("tuning") or {}).get("r")
        return (self._summary.get("identification") or {}).get("r_hat")

    @property
    def chosen_models(self) -> _Optional[_Dict[str, str]]:
        """Per axis the composite model chosen by ``model=...`` (identify), else None."""
        m = self._summary.get("models")
        if not m:
            return None
        return {a.get("axis"): a.get("chosen") for a in m.get("axes", [])}

    def figures(self) -> _Dict[str, bytes]:
        """The PNG figures the run wrote (it needs ``out=``, but for ``bench``), by file name, as bytes."""
        if self._figures is not None:
            return dict(self._figures)
        if self.out is None:
            return {}
        names = [f for f in self._summary.get("files", []) if f.endswith(".png")]
        return {n: open(_os.path.join(self.out, n), "rb").read() for n in names}

    def _repr_html_(self) -> str:
        import html

        return "<pre>" + html.escape(self.table) + "</pre>"

    def __repr__(self) -> str:
        return self.table


def read(path, topic: _Optional[str] = None, **options) -> _Tuple[_np.ndarray, _np.ndarray]:
    """Reads any input the CLI reads (the tool's CSV, EuRoC / ASL CSV, ``columns=`` for any other CSV, a
    ROS 1 bag, a ROS 2 bag folder or file, a PX4 ULog), through the same checks: ``(t, gyro)``, times [s]
    from the first reading, shape (n,), and rates [rad/s], shape (n, 3). Options as the CLI's input options
    (``topic``, ``time_source``, ``instance``, ``units``, ``time_unit``, ``max_gap``, ``columns``, ...)."""
    progress = options.pop("progress", None)
    argv = _argv("identify", dict(options, topic=topic), path)
    t, g, _source = _mmae.read(argv, progress)
    return _np.frombuffer(t, dtype="<f8").copy(), _np.frombuffer(g, dtype="<f8").reshape(-1, 3).copy()


def _is_path(x) -> bool:
    return isinstance(x, (str, _os.PathLike))


def _run(command: str, gyro, t, dt, name: str, options: dict, truth=None, measured=None) -> Result:
    """`command` on arrays, or on a file when `gyro` is a path (then read as the CLI reads it)."""
    progress = options.pop("progress", None)
    if _is_path(gyro):
        for what, given in (("t", t), ("truth", truth), ("measured", measured)):
            if given is not None:
                raise ValueError(f"{what}: a file brings its own columns")
        summary, table = _mmae.run_file(_argv(command, dict(options, dt=dt), gyro), progress)
    else:
        argv = _argv(command, dict(options, dt=dt), name)
        arrays = [_array(gyro, 3, "gyro"), _array(t, None, "t"), _array(truth, 4, "truth"), _array(measured, 4, "measured")]
        summary, table = _mmae.run(argv, *arrays, progress)
    return Result(summary, table, options.get("out"))


def identify(gyro, dt: _Optional[float] = None, t=None, model: _Optional[str] = None, backend: str = "auto", name: str = _ARRAY_NAME, **options) -> Result:
    """``mmae identify`` on rates ``gyro`` (n, 3) [rad/s] sampled every ``dt`` seconds or at times ``t``
    (n,) [s], or on a file (``gyro`` a path: any input the CLI reads): the pooled and per-axis banks, the Allan deviation's coefficients, composite models with
    ``model="auto"`` or ``"wn+rw+gm"``. ``out="dir"`` writes the CLI's files there. Returns a Result whose
    ``to_dict()`` is the CLI's summary._json."""
    return _run("identify", gyro, t, dt, name, dict(options, model=model, backend=backend))


def allan(gyro, dt: _Optional[float] = None, t=None, name: str = _ARRAY_NAME, **options) -> Result:
    """``mmae allan`` on rates ``gyro`` (n, 3) [rad/s]: the overlapping Allan deviation per axis with its
    intervals, and the IEEE 952 N, K, B found in it. Returns a Result (``to_dict()``: summary.json)."""
    return _run("allan", gyro, t, dt, name, options)


def attitude(gyro, t=None, truth=None, measured=None, dt: _Optional[float] = None, name: str = _ARRAY_NAME, **options) -> Result:
    """``mmae attitude``: the attitude EKF bank tuned from star readings, against the datasheet preset, on
    rates ``gyro`` (n, 3) [rad/s] at times ``t`` (n,) [s] (or every ``dt`` seconds), with the truth attitude
    ``truth`` (n, 4) and the measured attitude ``measured`` (n, 4) (a star tracker's or motion capture's
    readings), each a unit quaternion q_ref<-body, scalar first (w, x, y, z), on the gyro's rows, a NaN row
    where there is none: the CSV's ``qw..qz`` and ``mq_w..mq_z`` columns. Without ``measured`` the star
    readings are simulated from the truth (``star_rate``, ``star_sigma``). Or on a file the CLI reads
    (``gyro`` a path; a bag with ``attitude_topic=``). Returns a Result (``to_dict()``: summary.json)."""
    return _run("attitude", gyro, t, dt, name, options, truth, measured)


def simulate(out=None, **options) -> _Tuple[_np.ndarray, _np.ndarray]:
    """``mmae simulate``: a seeded record of the paper's gyro model (or ``noise_model=``), written to
    ``out`` (a CSV path; a temporary file without it) and returned as ``(t, gyro)`` [s, rad/s]. Options as
    the CLI's (``duration``, ``dt``, ``q``, ``r``, ``profile``, ``seed``, ``gyro_only``, ...)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = _os.fspath(out) if out is not None else _os.path.join(d, "simulated.csv")
        progress = options.pop("progress", None)
        _mmae.run_writing(_argv("simulate", dict(options, out=path)), progress)
        return read(path, progress=progress)


def bench(out=None, **options) -> Result:
    """``mmae bench``: throughput and latency of the banks against their size on this machine's engines
    (``n=[49, 4096]``, ``backends=["cpu", "gpu"]``, ``bank="attitude"``, ...), written to ``out`` (a
    temporary folder without it). Returns a Result: ``to_dict()`` is its summary.json, ``figures()`` its
    plots, ``table`` its CSV's text."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        folder = _os.fspath(out) if out is not None else _os.path.join(d, "bench")
        progress = options.pop("progress", None)
        _mmae.run_writing(_argv("bench", dict(options, out=folder)), progress)
        with open(_os.path.join(folder, "summary.json")) as f:
            summary = f.read()
        names = sorted(_os.listdir(folder))
        figures = {n: open(_os.path.join(folder, n), "rb").read() for n in names if n.endswith(".png")}
        csvs = [n for n in names if n.endswith(".csv")]
        table = open(_os.path.join(folder, csvs[0])).read() if csvs else ""
        return Result(summary, table, _os.fspath(out) if out is not None else None, figures)


def _fleet_unit(path: str, unit_id: str, argv: list) -> _Tuple[str, str]:
    """One recording of ``fleet``, on whichever process runs it (a cluster's worker): its record and its
    summary.json's text."""
    return _mmae.fleet_unit(argv, path, unit_id)


# fleet.csv's text columns (empty: none), and its marks (true, false, empty on a failed recording's row)
_FLEET_TEXT = ("file", "topic", "axis", "fit", "model", "warnings", "error")


def _fleet_table(pandas, path: str):
    """fleet.csv as a DataFrame: text columns as str ("" for none), numbers as float (NaN for none),
    ``outlier`` as True, False or None."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    numeric = [c for c in header if c not in _FLEET_TEXT and c != "outlier"]
    df = pandas.read_csv(path, dtype={c: str for c in (*_FLEET_TEXT, "outlier")}, keep_default_na=False, na_values={c: [""] for c in numeric})
    df["outlier"] = df["outlier"].map({"true": True, "false": False, "": None})
    return df


def fleet(paths, client=None, out=None, **options):
    """``mmae fleet``: ``identify`` on every recording of ``paths`` (a path or a list of them: files, folders,
    globs, as the CLI takes them), with identify's options applied to each, into the folder ``out`` (a
    temporary one without it): fleet.csv, each recording's summary.json under ``units/``, the batch rule's
    marks, figures, report.html. Resumable as the CLI's: a call on the same ``out`` skips the recordings done;
    one while another fleet run is writing into ``out`` (its ``fleet.lock``) raises ValueError.

    Without ``client`` the recordings run in this process, ``jobs`` at once. With a Dask
    ``distributed.Client`` each recording not yet done is one task on the cluster (``mmae._fleet_unit``: the
    worker reads the file by its path, identifies it with the GIL released, and sends back its rows and its
    summary), and this process stores each as it arrives and assembles the folder, so ``out`` need not be
    reachable from the workers; the workers need this package installed and the files at the same
    absolute paths (relative ones are made absolute here; the rows keep them as given).

    Returns a pandas DataFrame of fleet.csv's rows (``df.attrs["summary"]``: the fleet's summary.json), the
    same with or without a client."""
    import time
    import tempfile

    try:
        import pandas
    except ImportError as e:
        raise ImportError("mmae.fleet returns a pandas DataFrame: pip install pandas") from e
    progress = options.pop("progress", None)
    paths = [paths] if _is_path(paths) else list(paths)
    if not paths:
        raise ValueError("paths: no recording given")
    tmp = tempfile.TemporaryDirectory() if out is None else None
    try:
        folder = _os.fspath(out) if out is not None else _os.path.join(tmp.name, "fleet")
        argv = ["fleet"] + _flags(dict(options, out=folder)) + ["--"] + [_os.fspath(p) for p in paths]
        if client is None:
            summary, _table = _mmae.run_file(argv, progress)
        else:
            from distributed import as_completed

            t0 = time.monotonic()
            # the folder stays locked against another fleet run until it is assembled
            todo, lock = _mmae.fleet_plan(argv)
            try:
                # the workers get absolute paths (their working folder is not this one); the rows keep the plan's
                futures = client.map(_fleet_unit, [_os.path.abspath(p) for p, _ in todo], [i for _, i in todo], argv=argv, pure=False)
                named = {f.key: p for f, (p, _) in zip(futures, todo)}
                for future in as_completed(futures):
                    unit, unit_summary = future.result()
                    _mmae.fleet_store(argv, unit, unit_summary, named[future.key])
                summary, _table = _mmae.fleet_assemble(argv, len(todo), time.monotonic() - t0)
            finally:
                lock.release()
        df = _fleet_table(pandas, _os.path.join(folder, "fleet.csv"))
        df.attrs["summary"] = _json.loads(summary)
        return df
    finally:
        if tmp is not None:
            tmp.cleanup()


def _document(fn, command: str, given=()) -> None:
    """Appends ``command``'s options, as keyword arguments with their help and default, to ``fn``'s
    docstring (from the CLI's definitions: the same list as ``mmae COMMAND --help``)."""
    lines = []
    for name, text, default in _mmae.options(command):
        if name in given or name == "help":
            continue
        first = " ".join(text.split())
        lines.append(f"    {name}: {first}" + (f" [default: {default}]" if default is not None else ""))
    fn.__doc__ = (fn.__doc__ or "") + f"\n\n    Keyword arguments (the options of ``mmae {command}``):\n\n" + "\n".join(lines) + "\n"


_document(identify, "identify")
_document(allan, "allan")
_document(attitude, "attitude")
_document(simulate, "simulate", given=("out",))
_document(bench, "bench", given=("out",))
_document(fleet, "fleet", given=("out",))
del _document
