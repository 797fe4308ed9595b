"""Per-axis autocorrelation and Welch spectrum of a gyro record (docs/composite.md: the
ADIS16405's moving-average reading noise and its z axis' 20 Hz oscillation).

Usage: scripts/spectrum.sh FILE [DT]   (FILE: the CSV the `mmae` commands read, t_s then three gyro columns,
.gz allowed; DT the sample interval [s], default 0.01). Prints, per axis, the readings' autocorrelation at
lags 1-8 and the Welch power spectral density [(rad/s)^2 per rad/sample, two-sided, so that its mean
over (-pi, pi] is the variance] averaged in frequency bands: segments of 2^14 readings, Hann window,
half overlap, each segment's mean removed.
"""
import gzip
import sys

import numpy as np


def main():
    path = sys.argv[1]
    dt = float(sys.argv[2]) if len(sys.argv) > 2 else 0.01
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        d = np.loadtxt(f, delimiter=",", skiprows=1)
    nyq = 0.5 / dt
    edges = [x for x in [0.05, 0.5, 2, 5, 10, 15, 20, 25, 30, 35, 40, 45] if x < nyq] + [nyq * 1.0001]
    seg = 1 << 14
    for ax, name in enumerate("xyz"):
        y = d[:, 1 + ax] - d[:, 1 + ax].mean()
        g0 = y.var()
        acf = [float((y[:-l] * y[l:]).mean() / g0) for l in range(1, 9)]
        print(f"{name}: autocorrelation, lags 1-8: " + " ".join(f"{a:+.3f}" for a in acf))
        w = np.hanning(seg)
        segs = [y[i:i + seg] for i in range(0, len(y) - seg + 1, seg // 2)]
        p = np.mean([np.abs(np.fft.rfft((s - s.mean()) * w)) ** 2 for s in segs], axis=0) / (w ** 2).sum()
        f = np.fft.rfftfreq(seg, dt)
        bands = [f"{a:g}-{min(b, nyq):g} Hz {p[(f >= a) & (f < b)].mean():.3e}" for a, b in zip(edges[:-1], edges[1:])]
        print(f"{name}: Welch PSD by band: " + ", ".join(bands))


if __name__ == "__main__":
    main()
