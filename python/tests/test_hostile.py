"""The extension module's functions called with wrong arguments: address-like integers, tuples that were
once (address, rows) pairs, wrong shapes and dtypes, None and objects where arrays and lists belong. Each
call must raise an exception; none may crash the interpreter. The calls run in a child interpreter, so a
crash (a segmentation fault, an abort) fails this test instead of ending pytest."""
import subprocess
import sys
import textwrap

CALLS = textwrap.dedent(
    """
    import sys
    import numpy as np
    from mmae import _mmae

    ok = np.zeros((100, 3))
    noise = np.random.default_rng(1).normal(size=(1000, 3)) * 1e-3  # a record identify reads
    argv = ["identify", "<array>", "--dt", "0.01"]
    calls = {
        "run(address pair)": lambda: _mmae.run(argv, (8, 10**9)),
        "run(null pair)": lambda: _mmae.run(argv, (0, 10**12)),
        "run(address)": lambda: _mmae.run(argv, 0x7FFF0000),
        "run(huge int)": lambda: _mmae.run(argv, 2**70),
        "run(t address)": lambda: _mmae.run(argv, ok, (8, 10**9)),
        "run(truth address)": lambda: _mmae.run(["attitude", "<array>", "--dt", "0.01"], ok, None, (16, 10**9)),
        "run(measured address)": lambda: _mmae.run(["attitude", "<array>", "--dt", "0.01"], ok, None, None, 8),
        "run(list)": lambda: _mmae.run(argv, [[0.0, 0.0, 0.0]] * 10),
        "run(float32)": lambda: _mmae.run(argv, ok.astype(np.float32)),
        "run(int64)": lambda: _mmae.run(argv, np.zeros((100, 3), dtype=np.int64)),
        "run(complex)": lambda: _mmae.run(argv, ok.astype(complex)),
        "run(width 2)": lambda: _mmae.run(argv, np.zeros((100, 2))),
        "run(3-d)": lambda: _mmae.run(argv, np.zeros((10, 10, 3))),
        "run(t 2-d)": lambda: _mmae.run(argv, ok, np.zeros((100, 3))),
        "run(truth width 3)": lambda: _mmae.run(["attitude", "<array>", "--dt", "0.01"], ok, None, np.zeros((100, 3))),
        "run(argv int)": lambda: _mmae.run(12345, ok),
        "run(argv address list)": lambda: _mmae.run([0x7FFF0000], ok),
        "run(progress int)": lambda: _mmae.run(argv, noise, progress=0x7FFF0000),
        "run(no args)": lambda: _mmae.run(),
        "run_file(int)": lambda: _mmae.run_file(0xDEADBEEF),
        "run_file(address list)": lambda: _mmae.run_file([8, 10**9]),
        "run_file(no file)": lambda: _mmae.run_file(["identify", "/nonexistent/x.csv"]),
        "run_file(progress int)": lambda: _mmae.run_file(["identify", "/nonexistent/x.csv"], 8),
        "run_writing(int)": lambda: _mmae.run_writing(8),
        "run_writing(identify)": lambda: _mmae.run_writing(["identify", "x"]),
        "read(int)": lambda: _mmae.read(0x7FFF0000),
        "read(address pair)": lambda: _mmae.read((8, 10**9)),
        "read(no file)": lambda: _mmae.read(["identify", "/nonexistent/x.csv"]),
        "options(int)": lambda: _mmae.options(0x7FFF0000),
        "options(no command)": lambda: _mmae.options("--help"),
    }
    failed = []
    for name, call in calls.items():
        try:
            call()
        except BaseException as e:  # what matters: an exception, not a crash
            print(f"{name}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
        else:
            failed.append(name)
    print(f"{len(calls)} calls, {len(failed)} without an exception: {failed}")
    sys.exit(1 if failed else 0)
    """
)


def test_hostile_arguments_raise_and_never_crash():
    out = subprocess.run([sys.executable, "-c", CALLS], capture_output=True, text=True, timeout=120)
    print(out.stdout)
    assert out.returncode == 0, f"exit status {out.returncode} (negative: killed by a signal)\n{out.stdout}\n{out.stderr}"
    assert "30 calls, 0 without an exception" in out.stdout, out.stdout


def test_quiet_silences_the_notes_too():
    """``quiet=True`` holds for the whole call: no progress lines, no notes (which backend ran, a
    software adapter's) and no warnings on stderr, the warnings in the result; without it the backend note
    and the warnings are printed. Each in a fresh interpreter, since a note is printed once per process.
    The record's bias walks far faster than any MEMS gyro's, which the tool always warns of."""
    code = textwrap.dedent(
        """
        import numpy as np, mmae
        rng = np.random.default_rng(2)
        g = rng.normal(size=(3000, 3)) * 1e-2 + np.cumsum(rng.normal(size=(3000, 3)) * 3e-3, axis=0)
        r = mmae.identify(g, dt=0.01, grid="8x8", w_ref="zero", quiet={quiet})
        print(len(r.warnings))
        """
    )
    quiet = subprocess.run([sys.executable, "-c", code.format(quiet=True)], capture_output=True, text=True, timeout=300)
    assert quiet.returncode == 0, quiet.stderr
    # a driver's own warnings may reach stderr; mmae's notes and progress lines may not
    assert "backend" not in quiet.stderr and "readings" not in quiet.stderr, quiet.stderr
    assert "warning: " not in quiet.stderr and int(quiet.stdout) > 0, (quiet.stdout, quiet.stderr)
    loud = subprocess.run([sys.executable, "-c", code.format(quiet=False)], capture_output=True, text=True, timeout=300)
    assert loud.returncode == 0, loud.stderr
    assert "backend auto" in loud.stderr, loud.stderr
    assert "warning: " in loud.stderr and "not the sensor's bias random walk" in loud.stderr, loud.stderr
