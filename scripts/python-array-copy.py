#!/usr/bin/env python3
"""What handing an array to the engine costs: `mmae._mmae.run` copies a (n, 3) float64 array while it
holds the GIL (rust-numpy, any strides). Timed here through a command line that parses and is then
refused after the copy (`demo` on an array), against numpy's own copy of the same array.
    target/py-venv/bin/python3 scripts/python-array-copy.py   (after scripts/python-tests.sh)"""
import time

import numpy as np
from mmae import _mmae


def best(f, repeat=7):
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return min(t)


def refused_after_copy(a):
    try:
        _mmae.run(["demo"], a)
    except ValueError:
        pass


for n in (10**5, 10**6, 10**7):
    a = np.random.default_rng(1).normal(size=(n, 3))
    strided = np.random.default_rng(1).normal(size=(n, 6))[:, ::2]
    print(
        f"n = {n:>8}: engine copy {best(lambda: refused_after_copy(a)) * 1e3:8.2f} ms "
        f"(strided {best(lambda: refused_after_copy(strided)) * 1e3:8.2f} ms), numpy copy {best(lambda: a.copy()) * 1e3:8.2f} ms"
    )
