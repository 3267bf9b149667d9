"""One method's per-leg top-1 in two ``legs.csv`` (two versions), paired over the legs both have.

Legs are matched by data set and source, and kept only where label and duration agree (a
changed generator can give a seed another walk). Prints, per data set, the mean top-1 at 25 / 50 / 75 / 90 % in each file and the difference
(second minus first) with its 95 % paired bootstrap interval (``paired_bootstrap``: 2000
resamples of the legs, seed 0) and its verdict; then, the same way, the false irrational
alarms per leg (with their totals) and the true and wrong goal's shares of the second halves,
each verdict in that measure's own direction (*better* / *worse*: fewer alarms and less
wrong-goal time are better).

Usage::

    git show 5f5ad3e:benchmarks/eval/legs.csv > /tmp/before.csv
    .venv/bin/python benchmarks/paired_legs.py /tmp/before.csv benchmarks/eval/legs.csv
"""

from __future__ import annotations

import argparse
import csv

import numpy as np

from aislemind.evaluation._stats import AHEAD, BEHIND, paired_bootstrap, verdict

FR = ("25", "50", "75", "90")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--method", default="aislemind (default)")
    ap.add_argument("--behaviour", help="only the legs of this behaviour")
    args = ap.parse_args(argv)
    rows = []
    for path in (args.before, args.after):
        with open(path, newline="") as fh:
            seen: dict[tuple[str, str], int] = {}
            table = {}
            for r in csv.DictReader(fh):
                if r["method"] != args.method or (args.behaviour and r["behaviour"] != args.behaviour):
                    continue
                k = (r["dataset"], r["source"])
                seen[k] = seen.get(k, 0) + 1
                table[(*k, seen[k])] = r  # a source named twice (THÖR) keeps both, in order
            rows.append(table)
    before, after = rows
    print(f"{args.method}: {args.after} minus {args.before}, legs both hold")
    print("| data set | legs | fraction | before | after | after minus before |")
    print("|---|---:|---:|---:|---:|---|")
    paired = {}
    for ds in dict.fromkeys(k[0] for k in after):
        # the same leg: same source, label and duration (a generator change can give a seed another walk)
        paired[ds] = keys = [
            k for k in after
            if k[0] == ds and k in before and all(before[k][c] == after[k][c] for c in ("label", "duration_s"))
        ]
        for f in FR:
            x = np.array([float(before[k][f"acc@{f}"]) for k in keys])
            y = np.array([float(after[k][f"acc@{f}"]) for k in keys])
            d, lo, hi = paired_bootstrap(y, x)
            print(f"| {ds} | {len(keys)} | {f} % | {x.mean():.2f} | {y.mean():.2f} | {d:+.2f} [{lo:+.2f}, {hi:+.2f}] {verdict(lo, hi)} |")
    print()
    print("| data set | legs | per leg | before | after | after minus before |")
    print("|---|---:|---|---:|---:|---|")
    # (name, column, whether more is better): the verdict says which way the change goes
    measures = (("false alarms", "alarms", False), ("true goal, 2nd half", "late_commit_true", True), ("wrong goal, 2nd half", "late_commit_wrong", False))
    for ds, keys in paired.items():
        for name, col, more_is_better in measures:
            x = np.array([_number(before[k][col]) for k in keys])
            y = np.array([_number(after[k][col]) for k in keys])
            if np.isnan(x).all() and np.isnan(y).all():
                continue  # a method without that measure
            d, lo, hi = paired_bootstrap(y, x)
            total = f" (in all {np.nansum(x):.0f} / {np.nansum(y):.0f})" if col == "alarms" else ""
            print(f"| {ds} | {len(keys)} | {name}{total} | {np.nanmean(x):.3f} | {np.nanmean(y):.3f} | "
                  f"{d:+.3f} [{lo:+.3f}, {hi:+.3f}] {_better(lo, hi, more_is_better)} |")
    return 0


def _better(lo: float, hi: float, more_is_better: bool) -> str:
    """The verdict on a change whose interval is [lo, hi]: 'better' / 'worse' where it
    excludes 0 (in the measure's own direction), else the usual 'not distinguishable'."""
    v = verdict(lo, hi)
    if v not in (AHEAD, BEHIND):
        return v
    return "better" if (v == AHEAD) == more_is_better else "worse"


def _number(text: str) -> float:
    """A legs.csv cell as a float (empty: NaN)."""
    return float(text) if text.strip() else float("nan")


if __name__ == "__main__":
    raise SystemExit(main())
