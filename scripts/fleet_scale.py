#!/usr/bin/env python3
"""The fleet at scale, for BENCHMARKS.md ("A fleet of recordings"): standard library only.

1. 200 simulated units of 1e5 readings (1000 s at 100 Hz; Q 1e-10, R 1e-4 per axis; seeds 1-200), three of
   them planted outside the batch: unit 50 with three times the white noise (R 9e-4), unit 120 with ten
   times the bias random walk (Q 1e-9), unit 180 with twice the white noise (R 4e-4). `mmae fleet` on them
   (default jobs: the machine's cores): its wall time and peak memory, against the sum of 200 single
   `mmae identify` runs and one run's peak memory; which units it marks.
2. The fleet's cost as it grows: 10, 100 and 1000 units of 1e4 readings: wall time per recording, the
   identifications' own time per recording, and the time spent outside them (planning, storing, the
   assembly of fleet.csv, the figures and report.html).

usage: scripts/fleet_scale.py [WORKDIR] [--skip-singles]   (default WORKDIR target/fleet-scale; the
recordings take about 2.4 GB there). Prints a JSON line per measurement and the tables for BENCHMARKS.md.
"""
import json
import os
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
MMAE = ROOT / "target" / "release" / "mmae"
PLANTED = {50: ("--r", "9e-4"), 120: ("--q", "1e-9"), 180: ("--r", "4e-4")}


def peak_mb(args):
    """Peak resident memory [MB] of one run of `args` (os.wait4 on it)."""
    p = subprocess.Popen([str(a) for a in args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = status
    if status != 0:
        sys.exit(f"{' '.join(map(str, args))} failed with status {status}")
    return usage.ru_maxrss / 1024.0


def simulate(folder, n, duration, planted=None):
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(1, n + 1):
        f = folder / f"unit{i:04d}.csv"
        if f.exists():
            continue
        extra = list((planted or {}).get(i, ()))
        q = ["--q", "1e-10"] if "--q" not in extra else []
        r = ["--r", "1e-4"] if "--r" not in extra else []
        subprocess.run([MMAE, "simulate", "--out", f, "--duration", str(duration), "--profile", "static", "--gyro-only", "--seed", str(i), *q, *r, *extra, "--quiet"],
                       check=True, stdout=subprocess.DEVNULL)


def fleet(folder, out):
    if out.exists():
        subprocess.run(["rm", "-rf", str(out)], check=True)
    args = [MMAE, "fleet", folder, "--out", out, "--quiet"]
    t0 = time.monotonic()
    mb = peak_mb(args)
    wall = time.monotonic() - t0
    s = json.loads((out / "summary.json").read_text())
    return wall, mb, s


def main():
    argv = [a for a in sys.argv[1:] if not a.startswith("--")]
    work = pathlib.Path(argv[0]) if argv else ROOT / "target" / "fleet-scale"
    skip_singles = "--skip-singles" in sys.argv
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    cores = os.cpu_count()
    print(f"machine: {cores} cores; mmae {subprocess.run([MMAE, '--version'], capture_output=True, text=True).stdout.strip()}")

    big = work / "units-1e5"
    simulate(big, 200, 1000.0, PLANTED)
    wall, mb, s = fleet(big, work / "out-1e5")
    marked = sorted(pathlib.Path(o["file"]).name for o in s["batch"]["outliers"])
    row = {"what": "200 x 1e5", "fleet_wall_s": wall, "fleet_peak_mb": mb, "identify_sum_s": s["timings_s"]["identify_sum_s"],
           "assemble_s": s["timings_s"]["assemble_s"], "marked": marked, "planted": [f"unit{i:04d}.csv" for i in sorted(PLANTED)]}
    one = big / "unit0001.csv"
    row["single_peak_mb"] = peak_mb([MMAE, "identify", one, "--quiet"])
    if not skip_singles:
        t0 = time.monotonic()
        for f in sorted(big.glob("unit*.csv")):
            subprocess.run([MMAE, "identify", f, "--quiet"], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        row["single_runs_sum_s"] = time.monotonic() - t0
    print(json.dumps(row))

    growth = []
    for n in (10, 100, 1000):
        folder = work / f"units-1e4-{n}"
        simulate(folder, n, 100.0)
        wall, mb, s = fleet(folder, work / f"out-1e4-{n}")
        g = {"what": f"{n} x 1e4", "n": n, "fleet_wall_s": wall, "fleet_peak_mb": mb, "identify_sum_s": s["timings_s"]["identify_sum_s"],
             "assemble_s": s["timings_s"]["assemble_s"], "marked": len(s["batch"]["outliers"])}
        print(json.dumps(g))
        growth.append(g)

    print()
    print(f"| recordings | fleet wall [s] | peak memory [MB] | single `identify` runs, summed [s] | identifications' own time, summed [s] | assembly [s] | marked |")
    print("|---|---:|---:|---:|---:|---:|---|")
    print(f"| 200 x 1e5 readings | {row['fleet_wall_s']:.1f} | {row['fleet_peak_mb']:.0f} (one `identify`: {row['single_peak_mb']:.0f}) | "
          f"{row.get('single_runs_sum_s', float('nan')):.1f} | {row['identify_sum_s']:.1f} | {row['assemble_s']:.2f} | {', '.join(row['marked'])} |")
    print()
    print("| recordings of 1e4 readings | fleet wall [s] | wall per recording [s] | identification per recording [s] | outside the identifications, per recording [s] | assembly [s] | peak memory [MB] |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for g in growth:
        per = g["fleet_wall_s"] / g["n"]
        own = g["identify_sum_s"] / g["n"]
        outside = g["fleet_wall_s"] - g["identify_sum_s"] / cores
        print(f"| {g['n']} | {g['fleet_wall_s']:.1f} | {per:.3f} | {own:.3f} | {outside / g['n']:.4f} | {g['assemble_s']:.2f} | {g['fleet_peak_mb']:.0f} |")


if __name__ == "__main__":
    main()
