#!/usr/bin/env python3
"""What a gyro's integration error against a reference attitude is made of: a windowed regression.

Over windows of T seconds where the reference is valid (and, if the file has BROAD's `moving` column,
the body moves), the gyro's integrated rotation is compared with the reference's; the error e (3 per
window, in the window's first body frame) is regressed on what each gyro error would add, each term
carried into that frame by the reference's own rotation (first order in the errors):
  b      a constant bias                          sum_k R_0k e_i dt
  M      scale factors and misalignments          sum_k R_0k e_i w_j dt            (w~ = (I + M) w + b)
  asym   scale-factor asymmetry                    sum_k R_0k e_i |w_i| dt
  nonlin scale-factor nonlinearity                 sum_k R_0k e_i |w_i| w_i dt
fitted on the first half of the windows and scored on the second (out of sample). Then the timing: a
global offset correction, and one offset per window where the rate changes by over 2 rad/s (by chance
alone such a one-parameter fit explains a third of a window's residual variance), and how those offsets
correlate between windows that share no reading (2 and more windows apart; Spearman's rank correlation):
near 0, the timing error is white (no filter state can track it), well above 0 it wanders slowly (a
time-offset state with a random walk could). Run it at a few T:
an error that does not grow with T is the reference's own, one that grows as sqrt(T) the gyro's white
noise, one that grows as T systematic.

    target/peers-venv/bin/python scripts/gyro_error_budget.py FILE.csv --offset 0.005892 --window 0.2

The CSV holds t_s, gx_rad_s, gy_rad_s, gz_rad_s and the reference qw, qx, qy, qz (q_ref<-body; rows
without one are NaN or have truth_ok = 0), as ../shared/data/broad/*.csv do. Needs numpy
(`mmae bench --peers` makes target/peers-venv with it). `--offset`: the gyro lags the reference by this
much [s] (mmae attitude reports it).
"""
import argparse

import numpy as np


def qmul(a, b):
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], 1)


def conj(a):
    return a * np.array([1, -1, -1, -1])


def rotm(a):
    w, x, y, z = a.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def log(a):
    a = a * np.where(a[:, :1] < 0, -1.0, 1.0)
    v = a[:, 1:]
    n = np.linalg.norm(v, axis=1)
    return v * (2 * np.arctan2(n, a[:, 0]) / np.maximum(n, 1e-300))[:, None]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--offset", type=float, default=0.0, help="gyro lag behind the reference [s]")
    ap.add_argument("--window", type=float, default=0.2, help="window length T [s]")
    a = ap.parse_args()
    d = np.genfromtxt(a.file, delimiter=",", names=True)
    t = d["t_s"]
    g = np.stack([d["gx_rad_s"], d["gy_rad_s"], d["gz_rad_s"]], 1)
    q = np.stack([d["qw"], d["qx"], d["qy"], d["qz"]], 1)
    ok = np.isfinite(q).all(1)
    if "truth_ok" in d.dtype.names:
        ok &= d["truth_ok"] > 0.5
    moving = d["moving"] > 0.5 if "moving" in d.dtype.names else np.ones(len(t), bool)
    dt = np.median(np.diff(t))
    # the reference at each gyro time t is the reference's at t - offset (interpolated, renormalised)
    qf = np.where(ok[:, None], q, 0.0)
    for k in range(1, len(qf)):  # one sign along the record, so interpolation does not cross -q
        if qf[k] @ qf[k - 1] < 0:
            qf[k] = -qf[k]
    qi = np.stack([np.interp(t - a.offset, t, qf[:, k]) for k in range(4)], 1)
    norm = np.linalg.norm(qi, axis=1, keepdims=True)
    qi = qi / np.where(norm > 0, norm, 1.0)
    oki = np.interp(t - a.offset, t, ok.astype(float)) > 0.999
    n = int(round(a.window / dt))
    rows = []
    for s0 in range(0, len(t) - n - 1, n):
        sl = slice(s0, s0 + n + 1)
        if not (oki[sl].all() and moving[sl].all()):
            continue
        r0k = rotm(qmul(np.repeat(conj(qi[s0])[None], n, 0), qi[s0:s0 + n]))
        qq = np.array([1.0, 0, 0, 0])
        for k in range(s0, s0 + n):
            w = g[k]
            nw = np.linalg.norm(w)
            dq = np.r_[np.cos(nw * dt / 2), np.sin(nw * dt / 2) / max(nw, 1e-300) * w]
            qq = qmul(qq[None], dq[None])[0]
        qref = qmul(conj(qi[s0])[None], qi[s0 + n][None])[0]
        e = log(qmul(conj(qref)[None], qq[None]))[0]
        w = g[s0:s0 + n]
        regs = {}
        for i in range(3):
            def carried(col):
                f = np.zeros((n, 3))
                f[:, i] = col
                return np.einsum("kab,kb->a", r0k, f) * dt
            for j in range(3):
                regs[f"M{i}{j}"] = carried(w[:, j])
            regs[f"b{i}"] = carried(1.0)
            regs[f"A{i}"] = carried(np.abs(w[:, i]))
            regs[f"N{i}"] = carried(np.abs(w[:, i]) * w[:, i])
        r01 = rotm(qmul(conj(qi[s0])[None], qi[s0 + n][None]))[0]
        rows.append((e, regs, r01 @ g[s0 + n] - g[s0], s0))
    if len(rows) < 20:
        raise SystemExit(f"{a.file}: only {len(rows)} windows of {a.window} s with a valid reference in motion")
    half = len(rows) // 2
    y = np.concatenate([r[0] for r in rows])
    train = np.arange(len(y)) < 3 * half

    def design(keys):
        return np.concatenate([np.stack([r[1][k] for k in keys], 1) for r in rows], 0)

    print(f"{a.file}: {len(rows)} windows of {n} samples ({n * dt:.3f} s), offset {a.offset * 1e3:.3f} ms")
    print("rms error per axis [rad], second half (fitted on the first):")
    print(f"  {'none':10s} {np.sqrt(np.mean(y[~train] ** 2)):.3e}")
    b = [f"b{i}" for i in range(3)]
    m = [f"M{i}{j}" for i in range(3) for j in range(3)]
    asym = [f"A{i}" for i in range(3)]
    nonlin = [f"N{i}" for i in range(3)]
    for name, keys in [("b", b), ("b+M", b + m), ("b+M+asym", b + m + asym), ("b+M+nonlin", b + m + nonlin),
                       ("b+M+both", b + m + asym + nonlin)]:
        x = design(keys)
        beta, *_ = np.linalg.lstsq(x[train], y[train], rcond=None)
        extra = ", ".join(f"{k} {v * 100:+.3f} %" for k, v in zip(keys, beta) if k[0] in "AN")
        print(f"  {name:10s} {np.sqrt(np.mean((y - x @ beta)[~train] ** 2)):.3e}  {extra}")
    x = design(b + m)
    beta, *_ = np.linalg.lstsq(x, y, rcond=None)
    res = (y - x @ beta).reshape(-1, 3)
    dw = np.array([r[2] for r in rows])
    xd = np.concatenate([x, -dw.reshape(-1)[:, None]], 1)
    bd, *_ = np.linalg.lstsq(xd, y, rcond=None)
    print(f"a global offset correction: {bd[-1] * 1e3:+.3f} ms (rms {np.sqrt(np.mean((y - xd @ bd) ** 2)):.3e} "
          f"against {np.sqrt(np.mean(res ** 2)):.3e} without)")
    big = np.linalg.norm(dw, axis=1) > 2.0
    if big.sum() >= 10:
        dl = -np.einsum("ij,ij->i", res, dw) / np.einsum("ij,ij->i", dw, dw)
        share = 1 - np.sum((res[big] + dl[big, None] * dw[big]) ** 2) / np.sum(res[big] ** 2)
        sd = 1.4826 * np.median(np.abs(dl[big] - np.median(dl[big])))
        print(f"one offset per window where the rate changes by over 2 rad/s ({big.sum()} windows): sd {sd * 1e3:.3f} ms "
              f"(MAD), explaining {share * 100:.1f} % of their residual variance (a third by chance)")
        # windows next to each other share a reading (one's end is the next one's start): from 2 apart on
        start = np.array([r[3] for r in rows])
        fast = np.flatnonzero(big)
        at = {start[i]: i for i in fast}
        for lag in (2, 5, 25):
            pairs = [(i, at[start[i] + lag * n]) for i in fast if start[i] + lag * n in at]
            if len(pairs) >= 10:
                i, j = np.array(pairs).T
                rank = lambda v: np.argsort(np.argsort(v))
                rho = np.corrcoef(rank(dl[i]), rank(dl[j]))[0, 1]
                print(f"  those offsets {lag} windows ({lag * n * dt:.2f} s) apart: rank correlation {rho:+.3f} "
                      f"({len(pairs)} pairs; sd {1 / np.sqrt(len(pairs) - 1):.3f} if white)")


if __name__ == "__main__":
    main()
