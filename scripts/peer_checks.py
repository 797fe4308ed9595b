#!/usr/bin/env python3
"""Independent computations that mmae's tests compare against (tests/peers.rs).

  peer_checks.py allan FILE TAU0 M1,M2,...   allantools' oadev of each gyro axis at tau = m * tau0
  peer_checks.py ml FILE                     statsmodels' exact maximum-likelihood fit of the paper's model
                                             per axis: UnobservedComponents('llevel') = random-walk level
                                             (variance Q per step) + irregular (variance R)

FILE: an mmae input CSV (optionally .gz) with columns t_s,gx_rad_s,gy_rad_s,gz_rad_s (extra columns
ignored, '#' comment lines skipped). Prints one JSON object on stdout with the seconds each axis took.
"""
import json
import sys
import time

import numpy as np
import pandas as pd


def gyro(path):
    df = pd.read_csv(path, comment="#")
    return [df[c].to_numpy(dtype=float) for c in ("gx_rad_s", "gy_rad_s", "gz_rad_s")]


def allan(path, tau0, ms):
    import allantools

    rate = 1.0 / tau0
    taus = np.array(ms, dtype=float) * tau0
    out = []
    for y in gyro(path):
        t0 = time.perf_counter()
        t, adev, _, n = allantools.oadev(y, rate=rate, data_type="freq", taus=taus)
        out.append({"tau_s": t.tolist(), "adev": adev.tolist(), "n": n.tolist(), "seconds": time.perf_counter() - t0})
    return {"allantools_version": allantools.__version__ if hasattr(allantools, "__version__") else "?", "axes": out}


def ml(path):
    import statsmodels
    from statsmodels.tsa.statespace.structural import UnobservedComponents

    out = []
    for y in gyro(path):
        t0 = time.perf_counter()
        # the Kalman filter switched to its steady state once P has converged (statsmodels' `tolerance`,
        # default 1e-19, never triggers here): the same exact likelihood to ~1e-13, faster on 1e6 samples
        mod = UnobservedComponents(y, level="llevel")
        mod.ssm.tolerance = 1e-13
        # start from the moment estimates (as mmae does), so the optimiser starts near the optimum
        d1 = np.mean(np.diff(y) ** 2)
        d2 = np.mean((y[2:] - y[:-2]) ** 2)
        r0 = max((2 * d1 - d2) / 2, 0.25 * d1)
        q0 = max(d1 - 2 * r0, 1e-6 * r0)
        res = mod.fit(start_params=[r0, q0], disp=False, method="lbfgs", maxiter=200)
        p = dict(zip(mod.param_names, res.params))
        r, q = float(p["sigma2.irregular"]), float(p["sigma2.level"])
        out.append({"r": r, "q": q, "llf": float(res.llf), "converged": bool(res.mle_retvals.get("converged", True)),
                    "seconds": time.perf_counter() - t0})
    return {"statsmodels_version": statsmodels.__version__, "axes": out}


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "allan":
        print(json.dumps(allan(sys.argv[2], float(sys.argv[3]), [int(m) for m in sys.argv[4].split(",")])))
    elif cmd == "ml":
        print(json.dumps(ml(sys.argv[2])))
    else:
        sys.exit(f"unknown command {cmd}")
