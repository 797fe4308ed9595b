"""How soon Ctrl-C ends a long Python call: `mmae.identify` on 1e7 readings of white noise (3 axes, 100 Hz,
seeded), SIGINT sent at 1, 6 and 15 s (the array checks, the bias bank's ML fit, its banks), and the time from
each signal to the KeyboardInterrupt, with any RuntimeWarning that the stopped run went on in the background.
Needs the package installed (scripts/python-tests.sh makes target/py-venv):
    target/py-venv/bin/python scripts/python-sigint-latency.py"""
import os
import signal
import threading
import time
import warnings

import numpy as np

import mmae

signal.signal(signal.SIGINT, signal.default_int_handler)
gyro = np.random.default_rng(1).normal(0, 0.01, (10**7, 3))
for delay in (1.0, 6.0, 15.0):
    timer = threading.Timer(delay, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.monotonic()
    timer.start()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            mmae.identify(gyro, dt=0.01, backend="cpu", quiet=True)
            print(f"finished after {time.monotonic() - t0:.1f} s, before the signal at {delay} s")
        except KeyboardInterrupt:
            late = time.monotonic() - t0 - delay
            print(f"SIGINT at {delay:4.1f} s: KeyboardInterrupt {late:.2f} s later; RuntimeWarnings: {[str(w.message) for w in caught]}")
