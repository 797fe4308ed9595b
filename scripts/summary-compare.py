#!/usr/bin/env python3
"""Compares two snapshots of scripts/summary-snapshot.sh: every summary.json value (timings and the
engine's wall-clock fields left out) and the converted file's hash. Exit 1 on any difference.
    scripts/summary-compare.py A B"""
import json
import pathlib
import sys

SKIP = ("timings_s", "seconds", "elapsed", "wall_s", "bank_s", "_per_s", "throughput")


def walk(a, b, path, diffs):
    if any(s in path.split(".")[-1] for s in SKIP):
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                diffs.append(f"{path}.{k}: only in {'B' if k not in a else 'A'}")
            else:
                walk(a[k], b[k], f"{path}.{k}", diffs)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            diffs.append(f"{path}: {len(a)} against {len(b)} items")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", diffs)
    elif a != b:
        diffs.append(f"{path}: {a!r} against {b!r}")


def main():
    a, b = (pathlib.Path(p) for p in sys.argv[1:3])
    diffs = []
    names = sorted(p.parent.name for p in a.glob("*/summary.json"))
    for name in names:
        other = b / name / "summary.json"
        if not other.exists():
            diffs.append(f"{name}: no summary.json in B")
            continue
        walk(json.loads((a / name / "summary.json").read_text()), json.loads(other.read_text()), name, diffs)
    for h in a.glob("*.sha256"):
        if (b / h.name).read_text() != h.read_text():
            diffs.append(f"{h.stem}: the converted file differs")
    for d in diffs:
        print(d)
    print(f"{len(names)} summaries compared: {len(diffs)} differences")
    sys.exit(1 if diffs else 0)


if __name__ == "__main__":
    main()
