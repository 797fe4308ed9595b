#!/usr/bin/env python3
"""Independent computations that mmae's tests compare against (tests/peers.rs).

  peer_checks.py allan FILE TAU0 M1,M2,...   allantools' oadev of each gyro axis at tau = m * tau0
  peer_checks.py ml FILE [HEAD]              statsmodels' exact maximum-likelihood fit of the paper's model
                                             per axis: UnobservedComponents('llevel') = random-walk level
                                             (variance Q per step) + irregular (variance R), on the
                                             first HEAD samples if given (the whole 1e6-sample ADIS16405
                                             record takes ~8 minutes on 2 cores)
  peer_checks.py ml-gm FILE DT HEAD [THETAS]  the same for wn+rw+gm: UnobservedComponents('llevel',
                                             autoregressive=1) = random-walk level + AR(1) + irregular;
                                             the AR(1) as mmae's Gauss-Markov term: variance
                                             sigma2.ar / (1 - phi^2), tau = -DT / ln(phi). THETAS
                                             ("R,Q,VAR,TAU;..." per axis, e.g. mmae's ML fit): also
                                             statsmodels' own log-likelihood at those parameters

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


def ml_gm(path, dt, head=None, thetas=None):
    import statsmodels
    from statsmodels.tsa.statespace.structural import UnobservedComponents

    out = []
    for a, y in enumerate(gyro(path, head)):
        t0 = time.perf_counter()
        # the readings scaled to unit white-noise variance (statsmodels' optimiser works on the raw
        # parameters: unscaled, variances of 1e-10 left the AR coefficient at its start), then the
        # variances scaled back
        d1 = np.mean(np.diff(y) ** 2)
        d2 = np.mean((y[2:] - y[:-2]) ** 2)
        r0 = max((2 * d1 - d2) / 2, 0.25 * d1)
        q0 = max(d1 - 2 * r0, 1e-6 * r0)
        ys = (y - y[0]) / np.sqrt(r0)
        mod = UnobservedComponents(ys, level="llevel", autoregressive=1)
        best = None
        for tau0 in (1.0, 30.0):
            phi0 = float(np.exp(-dt / tau0))
            # statsmodels' order: sigma2.irregular, sigma2.level, sigma2.ar, ar.L1
            res = mod.fit(start_params=[1.0, q0 / r0, 1e-2 * (1 - phi0 ** 2), phi0], disp=False, method="lbfgs", maxiter=1000)
            if best is None or res.llf > best.llf:
                best = res
        p = dict(zip(mod.param_names, best.params))
        phi = float(p["ar.L1"])
        at = None
        if thetas is not None:
            r, q, var, tau = thetas[a]
            ph = float(np.exp(-dt / tau))
            at = float(mod.loglike(np.array([r / r0, q / r0, var * (1 - ph ** 2) / r0, ph])))
        out.append({"llf_scaled_at_given": at, "r": float(p["sigma2.irregular"]) * r0, "q": float(p["sigma2.level"]) * r0,
                    "gm_var": float(p["sigma2.ar"]) * r0 / (1 - phi ** 2), "gm_tau": -dt / float(np.log(phi)) if 0 < phi < 1 else float("nan"),
                    "phi": phi, "llf_scaled": float(best.llf), "converged": bool(best.mle_retvals.get("converged", True)),
                    "seconds": time.perf_counter() - t0})
    return {"statsmodels_version": statsmodels.__version__, "axes": out}


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "allan":
        print(json.dumps(allan(sys.argv[2], float(sys.argv[3]), [int(m) for m in sys.argv[4].split(",")])))
    elif cmd == "ml":
        print(json.dumps(ml(sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else None)))
    elif cmd == "ml-gm":
        thetas = [[float(v) for v in t.split(",")] for t in sys.argv[5].split(";")] if len(sys.argv) > 5 else None
        print(json.dumps(ml_gm(sys.argv[2], float(sys.argv[3]), int(sys.argv[4]), thetas)))
    else:
        sys.exit(f"unknown command {cmd}")
