"""The Python package against the CLI: every function gives what the `mmae` binary writes to summary.json
for the same input and options (each number to 1e-12 relative), its errors are the CLI's messages, and
float32 and strided arrays give what their float64 copy gives. The binary is $MMAE_BIN (scripts/python-tests.sh
sets target/release/mmae); records are made with `mmae simulate`; the shared data is used where present."""
import json
import math
import os
import pathlib
import subprocess

import numpy as np
import pytest

import mmae

MMAE = os.environ.get("MMAE_BIN", str(pathlib.Path(__file__).resolve().parents[2] / "target" / "release" / "mmae"))
SHARED = pathlib.Path(__file__).resolve().parents[3] / "shared" / "data"
# what differs between two runs of the same work: how long it took (the timings, a bank's and a search
# round's seconds), and the files a run wrote
NOT_COMPARED = {"timings_s", "files", "bank_s", "seconds"}


def cli(*args):
    """summary.json of `mmae ARGS --json --quiet`."""
    out = subprocess.run([MMAE, *args, "--json", "--quiet"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def assert_same(a, b, path="summary"):
    """Equal structures, numbers to 1e-12 relative (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        keys = set(a) - NOT_COMPARED
        assert keys == set(b) - NOT_COMPARED, f"{path}: keys {sorted(keys ^ (set(b) - NOT_COMPARED))}"
        for k in keys:
            assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: lengths"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)), f"{path}: {a!r} vs {b!r}"
        if not (math.isnan(a) and math.isnan(b)):
            assert a == pytest.approx(b, rel=1e-12, abs=0.0), f"{path}: {a!r} vs {b!r}"
    else:
        assert a == b, f"{path}: {a!r} vs {b!r}"


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """A 120 s static record of the paper's gyro model, 100 Hz."""
    f = tmp_path_factory.mktemp("rec") / "static.csv"
    subprocess.run([MMAE, "simulate", "--out", str(f), "--duration", "120", "--profile", "static", "--gyro-only", "--seed", "5"], check=True, capture_output=True)
    return f


def test_read_gives_the_files_readings(record):
    t, gyro = mmae.read(record)
    text = np.loadtxt(record, delimiter=",", skiprows=1)
    assert t.shape == (12000,) and gyro.shape == (12000, 3) and gyro.dtype == np.float64
    # the CSV's numbers exactly (written in their shortest round-trip form)
    assert np.array_equal(t, text[:, 0]) and np.array_equal(gyro, text[:, 1:4])


def test_identify_equals_the_cli(record):
    t, gyro = mmae.read(record)
    r = mmae.identify(gyro, t=t, name=str(record), grid="24x24", backend="cpu")
    assert_same(r.to_dict(), cli("identify", str(record), "--grid", "24x24", "--backend", "cpu"))
    # what people read most is what summary.json holds
    s = r.to_dict()
    assert r.q == s["identification"]["q_hat"] and r.r == s["identification"]["r_hat"]
    n = r.per_axis["x"]["N"]
    assert n["lo"] < n["value"] < n["hi"]
    assert n["value"] == s["allan"]["axes"][0]["coefficients"]["n_rad_sqrt_s"]["value"]
    assert "mmae identify" in r.table and "<pre>" in r._repr_html_()


def test_identify_with_dt_equals_the_times(record):
    t, gyro = mmae.read(record)
    a = mmae.identify(gyro, t=t, grid="16x16", backend="cpu").to_dict()
    b = mmae.identify(gyro, dt=0.01, grid="16x16", backend="cpu").to_dict()
    assert_same(a["identification"], b["identification"])


def test_allan_equals_the_cli(record):
    t, gyro = mmae.read(record)
    r = mmae.allan(gyro, t=t, name=str(record), backend="cpu")
    assert_same(r.to_dict(), cli("allan", str(record), "--backend", "cpu"))


def test_float32_and_strided_arrays_give_their_float64_copy(record):
    t, gyro = mmae.read(record)
    g32 = gyro.astype(np.float32)
    assert_same(mmae.allan(g32, t=t, no_model=True).to_dict(), mmae.allan(g32.astype(np.float64), t=t, no_model=True).to_dict())
    wide = np.zeros((len(t), 6))
    wide[:, ::2] = gyro
    strided = wide[:, ::2]
    assert not strided.flags["C_CONTIGUOUS"]
    assert_same(mmae.allan(strided, t=t, no_model=True).to_dict(), mmae.allan(gyro, t=t, no_model=True).to_dict())
    fortran = np.asfortranarray(gyro)
    assert_same(mmae.allan(fortran, dt=0.01, no_model=True).to_dict(), mmae.allan(gyro, dt=0.01, no_model=True).to_dict())


def test_errors_are_the_clis_messages(record):
    t, gyro = mmae.read(record)
    bad = gyro.copy()
    bad[41, 1] = np.nan
    with pytest.raises(ValueError, match=r"<array>: field 'gy_rad_s': row 41: "):  # the arrays' row, from 0
        mmae.identify(bad, t=t)
    with pytest.raises(ValueError, match="grid") as e:
        mmae.identify(gyro, t=t, grid="0x5")
    assert "--" not in str(e.value), e.value  # the keyword argument's name, not the CLI's option
    with pytest.raises(ValueError, match="^unexpected keyword argument 'no_such_option'$"):
        mmae.identify(gyro, t=t, no_such_option=3)
    # a negative value is a value, not an option; a name is a name, whatever it holds
    with pytest.raises(ValueError, match="dt") as e:
        mmae.identify(gyro, dt=-0.01)
    assert "unexpected argument" not in str(e.value), e.value
    assert mmae.allan(gyro, t=t, no_model=True, name="--help").to_dict()["source"].startswith("--help")
    with pytest.raises(ValueError, match="shape"):
        mmae.identify(gyro[:, :2], t=t)
    with pytest.raises(ValueError, match="dt"):
        mmae.identify(gyro)
    with pytest.raises(ValueError, match="cannot open"):
        mmae.read(record.parent / "missing.csv")


def test_outputs_and_figures(record, tmp_path):
    t, gyro = mmae.read(record)
    out = tmp_path / "out"
    r = mmae.identify(gyro, t=t, grid="16x16", backend="cpu", out=str(out))
    figs = r.figures()
    assert "allan.png" in figs and all(b[:8] == b"\x89PNG\r\n\x1a\n" for b in figs.values())
    assert_same(json.loads((out / "summary.json").read_text()), r.to_dict())


@pytest.mark.skipif(not (SHARED / "ros" / "adis16405_imu1_ros1.bag").exists(), reason="../shared/data/ros is not beside this checkout")
def test_a_bag_reads_as_the_cli_reads_it():
    bag = SHARED / "ros" / "adis16405_imu1_ros1.bag"
    t, gyro = mmae.read(bag)
    assert len(t) == 12001 and t[0] == 0.0
    r = mmae.allan(gyro, t=t, name=str(bag), backend="cpu")
    cli_summary = cli("allan", str(bag), "--backend", "cpu")
    # the bag's source names its topic; the array's is the name given
    cli_summary["source"] = r.to_dict()["source"]
    assert_same(r.to_dict(), cli_summary)


def test_files_and_simulate_equal_the_cli(tmp_path):
    # simulate: the same seeded record the binary writes
    f = tmp_path / "moving.csv"
    t, gyro = mmae.simulate(out=f, duration=60, seed=9)
    g = tmp_path / "moving_cli.csv"
    subprocess.run([MMAE, "simulate", "--out", str(g), "--duration", "60", "--seed", "9"], check=True, capture_output=True)
    assert f.read_bytes() == g.read_bytes() and len(t) == 6000 and gyro.shape == (6000, 3)
    # a file given by its path runs as the CLI runs on it
    assert_same(mmae.identify(f, grid="16x16", backend="cpu").to_dict(), cli("identify", str(f), "--grid", "16x16", "--backend", "cpu"))
    a = mmae.attitude(f, backend="cpu", att_grid="7x9")
    assert_same(a.to_dict(), cli("attitude", str(f), "--backend", "cpu", "--att-grid", "7x9"))
    assert a.to_dict()["attitude"]["rms_error_rad"]["mmae"] > 0
    # the same record as arrays: gyro, times and truth from the file's columns
    text = np.loadtxt(f, delimiter=",", skiprows=1)
    header = f.read_text().splitlines()[0].split(",")
    col = {c: i for i, c in enumerate(header)}
    truth = text[:, [col["qw"], col["qx"], col["qy"], col["qz"]]]
    b = mmae.attitude(text[:, 1:4], t=text[:, 0], truth=truth, name=str(f), backend="cpu", att_grid="7x9")
    assert_same(b.to_dict(), cli("attitude", str(f), "--backend", "cpu", "--att-grid", "7x9"))
    with pytest.raises(ValueError, match="field 'truth': 5999 rows for 6000 gyro readings"):
        mmae.attitude(gyro, t=t, truth=truth[1:])
    with pytest.raises(ValueError, match="unexpected keyword argument 'truth'"):
        mmae.identify(gyro, t=t, truth=truth)


def test_attitude_on_measured_arrays_equals_the_cli(tmp_path):
    """Measured attitude rows (a star tracker's, NaN between its readings) as the CSV's mq_* columns: the
    same summary as the CLI on that CSV, a reading that is not a unit quaternion refused naming its row."""
    f = tmp_path / "moving.csv"
    t, gyro = mmae.simulate(out=f, duration=60, seed=4)
    text = np.loadtxt(f, delimiter=",", skiprows=1)
    col = {c: i for i, c in enumerate(f.read_text().splitlines()[0].split(","))}
    truth = text[:, [col["qw"], col["qx"], col["qy"], col["qz"]]]
    measured = np.full_like(truth, np.nan)
    measured[::20] = truth[::20]  # 5 Hz readings of the truth itself, on the gyro's rows
    g = tmp_path / "measured.csv"
    rows = np.column_stack([text[:, :4], measured])
    np.savetxt(g, rows, delimiter=",", fmt="%.17g", header="t_s,gx_rad_s,gy_rad_s,gz_rad_s,mq_w,mq_x,mq_y,mq_z", comments="")
    a = mmae.attitude(gyro, t=t, measured=measured, name=str(g), backend="cpu", att_grid="7x9")
    assert_same(a.to_dict(), cli("attitude", str(g), "--backend", "cpu", "--att-grid", "7x9"))
    bad = measured.copy()
    bad[40] = [0.5, 0, 0, 0]
    with pytest.raises(ValueError, match="row 40: measured quaternion norm 0.500000 is not 1"):
        mmae.attitude(gyro, t=t, measured=bad)


def test_progress_goes_to_the_callback(record):
    """progress=: every stage's reports reach the callback on the calling thread, each stage ending with its
    finished report, whose line is the CLI's; an exception the callback raises stops the run and is raised."""
    import threading

    t, gyro = mmae.read(record)
    events, threads = [], set()

    def cb(e):
        events.append(e)
        threads.add(threading.get_ident())

    r = mmae.identify(gyro, t=t, grid="24x24", backend="cpu", progress=cb)
    assert_same(r.to_dict(), mmae.identify(gyro, t=t, grid="24x24", backend="cpu", quiet=True).to_dict())
    assert threads == {threading.get_ident()}
    finished = [e for e in events if e["finished"]]
    assert any(e["what"].startswith("pooled: ") for e in finished), [e["what"] for e in finished]
    for e in finished:
        assert e["line"].startswith(e["what"] + ": done, ") and e["elapsed_s"] >= 0, e
        if e["total"] is not None:
            assert e["done"] == e["total"], e

    class Stop(Exception):
        pass

    def stop(e):
        raise Stop(e["what"])

    with pytest.raises(Stop):
        mmae.identify(gyro, t=t, grid="24x24", backend="cpu", progress=stop)
    # the next run reports to stderr again and runs as usual
    assert_same(mmae.identify(gyro, t=t, grid="24x24", backend="cpu", quiet=True).to_dict(), r.to_dict())


def test_threads_have_runs_of_their_own(record):
    """Three calls on three threads at once: each progress callback gets its own call's reports only, and one
    call's raising callback stops that call alone (the others end as a lone call would)."""
    import threading

    t, gyro = mmae.read(record)

    class Stop(Exception):
        pass

    def raising(e):
        raise Stop()

    got = {"plain": [], "model": []}
    out = {}

    def call(key, **kw):
        try:
            out[key] = mmae.identify(gyro, t=t, grid="24x24", backend="cpu", **kw)
        except Stop:
            out[key] = "stopped"
        except Exception as e:  # noqa: BLE001 -- reported by the assertions below
            out[key] = e

    threads = [
        threading.Thread(target=call, args=("raising",), kwargs=dict(progress=raising)),
        threading.Thread(target=call, args=("plain",), kwargs=dict(progress=got["plain"].append)),
        threading.Thread(target=call, args=("model",), kwargs=dict(model="wn+rw", model_axes=["x"], progress=got["model"].append)),
    ]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert out["raising"] == "stopped", out
    assert isinstance(out["plain"], mmae.Result), out["plain"]
    assert isinstance(out["model"], mmae.Result), out["model"]
    assert_same(out["plain"].to_dict(), mmae.identify(gyro, t=t, grid="24x24", backend="cpu", quiet=True).to_dict())
    plain = {e["what"] for e in got["plain"]}
    model = {e["what"] for e in got["model"]}
    # the composite model's stages ("axis x: ML fit wn+rw") are the model call's alone
    assert plain and not any("wn+rw" in w for w in plain), sorted(plain)
    assert any("wn+rw" in w for w in model), sorted(model)


@pytest.fixture
def sigint_raises():
    """Python's own SIGINT handler for the test: a process started with SIGINT ignored (a background job
    of a non-interactive shell) never installs it, and Ctrl-C would then not reach the interpreter at all."""
    import signal

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_ctrl_c_stops_a_long_run(tmp_path, sigint_raises):
    """A SIGINT sent from the pooled bank's first progress report raises KeyboardInterrupt once the run has
    stopped, the bank's reports stop short of its whole, the run writes none of its files, and the next call
    runs as usual (no clock is read: the reports say where the work stood)."""
    import signal

    t, gyro = mmae.simulate(duration=3000, profile="static", gyro_only=True, seed=2)
    out = tmp_path / "stopped"
    seen = []

    def interrupt_in_the_bank(e):
        seen.append(e)
        if e["what"].startswith("pooled: bank") and len([x for x in seen if x["what"].startswith("pooled: bank")]) == 1:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        # 90,000 hypotheses over 3e5 readings: about 10 s of bank work on 2 cores
        mmae.identify(gyro, t=t, grid="300x300", backend="cpu", out=str(out), progress=interrupt_in_the_bank)
    bank = [e for e in seen if e["what"].startswith("pooled: bank")]
    assert bank, sorted({e["what"] for e in seen})
    assert all(e["total"] is None or e["done"] < e["total"] for e in bank), bank[-1]
    assert not any(e["what"].startswith("axis ") for e in seen), "the per-axis banks after the stop"
    written = list(out.glob("*")) if out.exists() else []
    assert written == [], written
    r = mmae.allan(gyro[:20000], dt=0.01, no_model=True)
    assert r.per_axis["x"]["N"]["value"] > 0


def test_ctrl_c_stops_a_composite_fit(sigint_raises):
    """A SIGINT during a composite model's ML fit (work outside the banks) stops it too: KeyboardInterrupt,
    and no RuntimeWarning that the stopped run goes on in the background (the binding waits for the stopped
    work, and warns where it has not ended). The signal is sent when the fit's first progress report
    arrives, so it lands inside the fit."""
    import signal
    import warnings

    t, gyro = mmae.simulate(duration=3000, profile="static", gyro_only=True, seed=3)
    sent = []

    def interrupt_in_the_fit(e):
        if "ML fit wn+rw+gm+gm" in e["what"] and not e["finished"] and not sent:
            sent.append(e)
            os.kill(os.getpid(), signal.SIGINT)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(KeyboardInterrupt):
            # the ML fit of wn+rw+gm+gm on 3e5 readings: tens of seconds
            mmae.identify(gyro, t=t, model="wn+rw+gm+gm", model_axes=["x"], backend="cpu", progress=interrupt_in_the_fit)
    assert sent, "no progress report from the ML fit"
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]

def test_bench_times_the_banks():
    r = mmae.bench(n=[16, 49], backends=["cpu"], mode="batch", budget=0.01)
    rows = r.to_dict()["rows"]
    assert sorted(x["n"] for x in rows) == [16, 49] and all(x["hyp_steps_per_s"] > 0 and math.isfinite(x["hyp_steps_per_s"]) for x in rows)
    assert "bench_throughput.png" in r.figures() and r.table.startswith("backend,n,")


def test_the_namespace_and_the_docstrings():
    """``dir(mmae)`` shows the package's own names only; each command's docstring lists its keyword arguments
    with their help and defaults, as the CLI's --help does."""
    public = {n for n in dir(mmae) if not n.startswith("_")}
    assert public == set(mmae.__all__), sorted(public - set(mmae.__all__))
    doc = mmae.identify.__doc__
    assert "Keyword arguments (the options of ``mmae identify``)" in doc
    assert "    block: Samples per block" in doc and "[default: 100]" in doc, doc
    assert "    max_gap: " in doc and "    model_axes: " in doc
    assert "    star_rate: " in mmae.attitude.__doc__ and "    quiet: " in mmae.simulate.__doc__
    assert "    out: " not in mmae.simulate.__doc__  # given as the first argument
