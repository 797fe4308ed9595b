#!/usr/bin/env python3
"""Markdown tables for BENCHMARKS.md from the summary.json that `mmae bench` writes.

Usage: python3 scripts/bench-tables.py mmae-bench/summary.json
"""
import json
import sys

v = json.load(open(sys.argv[1]))
rows = v["rows"]
backends = list(dict.fromkeys(r["backend"] for r in rows))
ns = sorted({r["n"] for r in rows})


def cell(b, n, mode, key, scale=1.0, fmt="{:.2e}"):
    for r in rows:
        if r["backend"] == b and r["n"] == n and r["mode"] == mode and r.get(key) is not None:
            return fmt.format(r[key] / scale)
    return "-"


print(f"Machine: {v['machine']}\n")
print("Batch throughput [hypothesis-steps/s] (blocks of 1000 samples, after the warm-up):\n")
print("| N | " + " | ".join(backends) + " |")
print("|---:|" + "---:|" * len(backends))
for n in ns:
    print(f"| {n} | " + " | ".join(cell(b, n, "batch", "hyp_steps_per_s") for b in backends) + " |")
print("\nCold start [hypothesis-steps/s] (the warm-up: 20 000 samples, or fewer where that took over 5 s, through the covariance transient):\n")
print("| N | " + " | ".join(backends) + " |")
print("|---:|" + "---:|" * len(backends))
for n in ns:
    print(f"| {n} | " + " | ".join(cell(b, n, "batch", "warmup_hyp_steps_per_s") for b in backends) + " |")
print("\nStreaming latency per sample [us], median / p99 (one sample per block, moments after each):\n")
print("| N | " + " | ".join(backends) + " |")
print("|---:|" + "---:|" * len(backends))
for n in ns:
    cells = []
    for b in backends:
        m = cell(b, n, "streaming", "latency_median_s", 1e-6, "{:.3g}")
        p = cell(b, n, "streaming", "latency_p99_s", 1e-6, "{:.3g}")
        cells.append(f"{m} / {p}")
    print(f"| {n} | " + " | ".join(cells) + " |")
if any(r.get("gpu_wait_s") is not None for r in rows):
    print("\nGPU per-block host time [us], median: upload (queue writes) / submit-to-mapped (GPU work + sync) / readback copy:\n")
    print("| N | batch | streaming |")
    print("|---:|---:|---:|")
    for n in ns:
        c = []
        for mode in ("batch", "streaming"):
            c.append(" / ".join(cell("gpu", n, mode, k, 1e-6, "{:.3g}") for k in ("gpu_upload_s", "gpu_wait_s", "gpu_readback_s")))
        print(f"| {n} | {c[0]} | {c[1]} |")
peers = v.get("peers") or {}
if peers:
    print("\nPeers in the same run (../shared/peers), and the ratio of the fast `cpu` engine's batch throughput:\n")
    print("| N | numpy | cpu / numpy | filterpy | cpu / filterpy |")
    print("|---:|---:|---:|---:|---:|")
    pn = {p["n"]: p for p in peers.get("numpy", [])}
    pf = {p["n"]: p for p in peers.get("filterpy", [])}
    for n in ns:
        if n not in pn and n not in pf:
            continue
        ours = next((r["hyp_steps_per_s"] for r in rows if r["backend"] == "cpu" and r["n"] == n and r["mode"] == "batch"), None)
        def pc(d):
            if n not in d:
                return "-", "-"
            x = d[n]["hyp_steps_per_s"]
            return f"{x:.2e} ({d[n]['steps']} steps, {d[n]['validation']})", (f"{ours / x:.3g}" if ours else "-")
        a, ar = pc(pn)
        b, br = pc(pf)
        print(f"| {n} | {a} | {ar} | {b} | {br} |")
print("\nMemory [bytes per hypothesis]: " + ", ".join(f"{b} {next(r['bytes_per_hypothesis'] for r in rows if r['backend'] == b):.1f}" for b in backends))
if v.get("notes"):
    print("\nNotes: " + "; ".join(v["notes"]))
