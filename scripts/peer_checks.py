#!/usr/bin/env python3
"""Independent computations that mmae's tests compare against (tests/peers.rs).

  peer_checks.py allan FILE TAU0 M1,M2,...   allantools' oadev of each gyro axis at tau = m * tau0
  peer_checks.py ml FILE [HEAD]              statsmodels' exact maximum-likelihood fit of the paper's model
                                             per axis: UnobservedComponents('llevel') = random-walk level
                                             (variance Q per step) + irregular (variance R), on the
                                             first HEAD samples if given (the whole 1e6-sample ADIS16405
                                             record takes ~8 minutes on 2 cores)

FILE: an mmae input CSV (optionally .gz) with columns t_s,gx_rad_s,gy_rad_s,gz_rad_s (extra columns
ignored, '#' comment lines skipped). Prints one JSON object on stdout with the seconds each axis took.
"""
import json
import sys
import time

import numpy as np
import pandas as pd


def gyro(path, head=None):
    df = pd.read_csv(path, comment="#", nrows=head)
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


def ml(path, head=None):
    import statsmodels
    from statsmodels.tsa.statespace.structural import UnobservedComponents

    out = []
    for y in gyro(path, head):
        t0 = time.perf_counter()
        # statsmodels' exact (prediction-error decomposition) likelihood with its default initialisation;
        # its steady-state switch (`ssm.tolerance`) is left at the default: raised to 1e-13 it moved the
        # optimum (ln L 13,000 nats lower on the ADIS16405 x axis)
        mod = UnobservedComponents(y, level="llevel")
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
        print(json.dumps(ml(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else None)))
    else:
        sys.exit(f"unknown command {cmd}")
