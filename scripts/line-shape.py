"""Which spectral-line shape a gyro axis' short-tau Allan deviation needs (docs/composite.md;
BENCHMARKS.md, "Composite noise models"): a diagnostic for the catalogue, not part of `mmae identify`.

Usage: scripts/line-shape.sh FILE AXIS [DT] [FMIN]   (FILE: the CSV the `mmae` commands read, t_s then
three gyro columns, .gz allowed; AXIS x, y or z; DT the sample interval [s], default 0.01; FMIN [Hz],
default 1).

What it does. The readings' periodogram above FMIN is fitted by Whittle's likelihood (the frequency-domain
form of the exact Gaussian likelihood, asymptotically equal to it: Whittle 1953; Brockwell & Davis,
"Time Series: Theory and Methods", Sec. 10.8) with white noise R + the two-sample moving average Ma
(the catalogue's `wn` and `ma`) + one of these lines:
  osc      the catalogue's damped oscillation (isotropic 2-D AR(1): sigma^2, f, tau), as `mmae` fits it;
  osc+osc  two of them;
  zero     a line with the same poles and a free real zero (ARMA(2,1): one parameter more);
  zeros    a line with a free pair of zeros (ARMA(2,2): two more).
Each fit's implied overlapping Allan deviation at m = 1..10 samples (0.01-0.1 s at 100 Hz) is printed
against the data's in %, beside the data's 95 % interval half-width two ways: from SP 1065's
white-rate-noise EDF (what `mmae`'s intervals use at these taus) and model-free, from the data's own
second differences (EDF = N' r(0)^2 / sum_l r(l)^2 over |l| < max(200, 20 m), Isserlis' theorem for a
Gaussian process). Components below FMIN (random walk, Gauss-Markov terms) are left out of the fit; at
m <= 10 the Allan filter's weight below 1 Hz is under (pi f tau)^2 = 1 %, and the `osc` row reproduces
the bank's fit (ADIS16405 z: f 20.25 Hz, tau 0.244 s; Allan +1.86 % and +1.82 % at 0.03 and 0.04 s
against the bank's +1.90 % and +1.89 %).
"""
import gzip
import sys

import numpy as np
from scipy.optimize import minimize


def periodogram(y):
    """Raw periodogram at the Fourier frequencies lam in [0, pi], scaled so that E I(lam) = S(lam), the
    two-sided spectrum whose mean over (-pi, pi] is the variance."""
    n = len(y)
    return 2 * np.pi * np.fft.rfftfreq(n), np.abs(np.fft.rfft(y)) ** 2 / n


def ar2_inverse(rho, om, lam):
    """1 / |1 - 2 rho cos(om) e^{-i lam} + rho^2 e^{-2 i lam}|^2: the line's poles rho e^{+-i om}."""
    e = np.exp(-1j * lam)
    return 1.0 / np.abs(1 - 2 * rho * np.cos(om) * e + rho**2 * e**2) ** 2


def poles(logf, logtau, dt):
    return np.exp(-dt / np.exp(logtau)), 2 * np.pi * np.exp(logf) * dt


def osc(p, lam, dt):
    """The catalogue's oscillation (variance e^p0): the first state of s[k+1] = rho R(om) s[k] + w, w
    isotropic, whose spectrum is (1 + rho^2 - 2 rho cos(om) cos(lam)) / |AR|^2 up to scale; the scale is
    fixed by the stationary variance (the mean over (-pi, pi])."""
    rho, om = poles(p[1], p[2], dt)
    shape = lambda l: (1 + rho**2 - 2 * rho * np.cos(om) * np.cos(l)) * ar2_inverse(rho, om, l)
    grid = np.linspace(-np.pi, np.pi, 1 << 18, endpoint=False)
    return np.exp(p[0]) * shape(lam) / shape(grid).mean()


def arma_line(p, lam, dt, zeros):
    """A line with the same poles and `zeros` free MA coefficients: e^p0 |1 + b1 e^{-i lam} + b2 e^{-2 i
    lam}|^2 / |AR|^2 (p0 the drive's log variance)."""
    rho, om = poles(p[1], p[2], dt)
    b = list(p[3 : 3 + zeros]) + [0.0] * (2 - zeros)
    e = np.exp(-1j * lam)
    return np.exp(p[0]) * np.abs(1 + b[0] * e + b[1] * e**2) ** 2 * ar2_inverse(rho, om, lam)


SHAPES = {
    "osc": (3, lambda p, lam, dt: osc(p, lam, dt)),
    "osc+osc": (6, lambda p, lam, dt: osc(p[:3], lam, dt) + osc(p[3:], lam, dt)),
    "zero": (4, lambda p, lam, dt: arma_line(p, lam, dt, 1)),
    "zeros": (5, lambda p, lam, dt: arma_line(p, lam, dt, 2)),
}


def spectrum(p, shape, lam, dt):
    return np.exp(p[0]) + np.exp(p[1]) * 2 * (1 + np.cos(lam)) + SHAPES[shape][1](p[2:], lam, dt)


def fit(shape, start, lam, i, dt):
    nll = lambda p: np.sum(np.log(s := spectrum(p, shape, lam, dt)) + i / s)
    r = minimize(nll, start, method="Nelder-Mead", options={"maxiter": 40000, "maxfev": 40000, "xatol": 1e-7, "fatol": 1e-4})
    # a restart from the first optimum: Nelder-Mead's simplex collapses early in 6-8 dimensions
    r = minimize(nll, r.x, method="Nelder-Mead", options={"maxiter": 40000, "maxfev": 40000, "xatol": 1e-8, "fatol": 1e-5})
    return r.x, -r.fun


def oavar(c, m):
    """Overlapping Allan variance at m from the cumulative sum c (mmae's stats::allan definition)."""
    d = (c[2 * m :] - 2 * c[m:-m] + c[: -2 * m]) / m
    return d, 0.5 * np.mean(d**2)


def model_free_edf(d, m):
    nf = 1 << int(np.ceil(np.log2(2 * len(d))))
    r = np.fft.irfft(np.abs(np.fft.rfft(d, nf)) ** 2, nf)[: len(d)] / len(d)
    lags = max(200, 20 * m)
    return len(d) * r[0] ** 2 / (r[0] ** 2 + 2 * np.sum(r[1:lags] ** 2))


def main():
    path, axis = sys.argv[1], "xyz".index(sys.argv[2])
    dt = float(sys.argv[3]) if len(sys.argv) > 3 else 0.01
    fmin = float(sys.argv[4]) if len(sys.argv) > 4 else 1.0
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        y = np.loadtxt(f, delimiter=",", skiprows=1, usecols=(1 + axis,))
    y = y - y.mean()
    lam, per = periodogram(y)
    keep = (lam > 2 * np.pi * fmin * dt) & (lam < np.pi * 0.999)
    lam_fit, per_fit = lam[keep], per[keep]
    # start the line at the periodogram's peak above fmin, at a width of a few bins' smoothing
    smooth = np.convolve(per_fit, np.ones(501) / 501, mode="same")
    f0 = lam_fit[np.argmax(smooth)] / (2 * np.pi * dt)
    floor = np.median(per_fit)
    lv = np.log(max(smooth.max() - floor, floor) * 0.01)
    base = [np.log(floor * 0.8), np.log(floor * 0.1)]
    starts = {
        "osc": base + [np.log(floor), np.log(f0), np.log(0.25)],
        "osc+osc": base + [np.log(floor / 2), np.log(f0 * 0.98), np.log(0.4), np.log(floor / 2), np.log(f0 * 1.03), np.log(0.2)],
        "zero": base + [lv, np.log(f0), np.log(0.25), -0.3],
        "zeros": base + [lv, np.log(f0), np.log(0.25), -0.3, 0.0],
    }
    c = np.concatenate([[0.0], np.cumsum(y)])
    ms = list(range(1, 11))
    data = [oavar(c, m) for m in ms]
    n_phase = len(c)
    print(f"{path} axis {sys.argv[2]}: {len(y)} readings, Whittle fit over {fmin:g} Hz - Nyquist, line started at {f0:.2f} Hz")
    print("data's 95 % half-width [%], white-rate EDF (SP 1065) | model-free EDF:")
    for m, (d, _) in zip(ms, data):
        e0 = (3 * (n_phase - 1) / (2 * m) - 2 * (n_phase - 2) / n_phase) * (4 * m * m / (4 * m * m + 5))
        hw = lambda e: 100 * 1.96 * np.sqrt(2 / e) / 2
        print(f"  tau {m * dt:.2f} s: {hw(e0):.2f} | {hw(model_free_edf(d, m)):.2f}")
    grid = np.linspace(-np.pi, np.pi, 1 << 20, endpoint=False) + np.pi / (1 << 20)
    ref = None
    for shape in SHAPES:
        p, lnl = fit(shape, starts[shape], lam_fit, per_fit, dt)
        ref = lnl if ref is None else ref
        s = spectrum(p, shape, np.abs(grid), dt)
        dev = []
        for m, (_, av) in zip(ms, data):
            h = 2 * np.sin(grid * m / 2) ** 4 / (m**2 * np.sin(grid / 2) ** 2)
            dev.append(100 * (np.sqrt(np.mean(s * h) / av) - 1))
        k = SHAPES[shape][0]
        print(f"{shape}: {k + 2} parameters, Whittle ln L {lnl - ref:+.1f} against osc; R {np.exp(p[0]):.4e}, Ma {np.exp(p[1]):.4e}, "
              f"line f {np.exp(p[3]):.3f} Hz tau {np.exp(p[4]):.3f} s" + (f", MA {np.round(p[5:], 4).tolist()}" if shape in ("zero", "zeros") else "")
              + (f", second line f {np.exp(p[6]):.3f} Hz tau {np.exp(p[7]):.3f} s" if shape == "osc+osc" else ""))
        print("  Allan deviation against the data's [%], tau 0.01-0.10 s: " + " ".join(f"{v:+.2f}" for v in dev), flush=True)


if __name__ == "__main__":
    main()
