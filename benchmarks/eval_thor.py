"""Top-1 accuracy on THÖR's real goal-to-goal walks: the estimator against the baselines.

    .venv/bin/python benchmarks/eval_thor.py [--thor DIR] [--output benchmarks/thor_accuracy.md] [--workers N]

The THÖR folder defaults to $AISLEMIND_THOR, else ``../shared/data/thor`` next to the
repository. Every method sees the same legs (see ``aislemind.evaluation.thor_legs``) with
no robots; each leg is replayed through a fresh recogniser.
"""

from __future__ import annotations

import argparse
import collections
import functools
import os
import sys
import time
import warnings
from pathlib import Path

import aislemind as am
from aislemind.estimation import PRESETS, Estimator
from aislemind.evaluation import (
    CostDifference,
    GridValueIteration,
    coarse_grid,
    evaluate_legs,
    load_thor,
    markdown_table,
    thor_legs,
)

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("AISLEMIND_THOR", str(ROOT.parent / "shared" / "data" / "thor"))
    ap.add_argument("--thor", type=Path, default=Path(default), help="THÖR folder (map.yaml, goals.yaml, *.csv)")
    ap.add_argument("--output", type=Path, default=ROOT / "benchmarks" / "thor_accuracy.md")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    ap.add_argument("--radius", type=float, default=1.5, help="goal zone radius for cutting legs, metres")
    ap.add_argument("--cell", type=float, default=0.05, help="coarsen THÖR's 1 cm map to this cell size, metres")
    args = ap.parse_args(argv)

    data = load_thor(args.thor)
    legs = thor_legs(data, args.radius)
    labels = collections.Counter(leg.label for leg in legs)
    grid = coarse_grid(data.grid, args.cell)
    notes = list(data.notes)
    graphs: dict[float | None, am.VoronoiGraph] = {}

    def graph(spacing: float | None) -> am.VoronoiGraph:
        if spacing not in graphs:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", am.AislemindWarning)
                graphs[spacing] = am.build_graph(grid, data.goals, node_spacing=spacing)
            notes.extend(f"coarse map: {w.message}" for w in caught if spacing == 1.0)
        return graphs[spacing]

    methods = [
        (
            "aislemind (default)",
            functools.partial(Estimator, params=PRESETS["default"]),
            PRESETS["default"].node_spacing,
        ),
        ("paper HMM (literal)", functools.partial(Estimator, params=PRESETS["paper"]), PRESETS["paper"].node_spacing),
        (
            "paper HMM, straight-line distances",
            functools.partial(Estimator, params=PRESETS["paper-euclidean"]),
            PRESETS["paper-euclidean"].node_spacing,
        ),
        ("cost difference, graph (β=1/m)", functools.partial(CostDifference, distance="graph", beta=1.0), 1.0),
        (
            "cost difference, straight line (β=1/m)",
            functools.partial(CostDifference, distance="euclidean", beta=1.0),
            1.0,
        ),
        ("value iteration, 0.4 m grid (β=2/m)", functools.partial(GridValueIteration, cell=0.4, beta=2.0), 1.0),
    ]
    tables = []
    for name, factory, spacing in methods:
        t0 = time.perf_counter()
        tab = evaluate_legs(factory, legs, graph(spacing), name=name, workers=args.workers, on_error="record")
        for r in tab.legs:
            if r.error:
                print(f"  {r.source}: {r.error}", file=sys.stderr)
        print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        tables.append(tab)

    dist = ", ".join(f"{k} {v}" for k, v in sorted(labels.items()))
    lines = [
        "# Top-1 accuracy on THÖR real walks",
        "",
        f"Produced by `.venv/bin/python benchmarks/eval_thor.py --radius {args.radius}` on the THÖR sample",
        f"(`{next(args.thor.glob('*.csv')).name}`, {len(data.tracks)} rows, {len(set(data.tracks[:, 1]))} tracklets);",
        f"the 1 cm map coarsened to {grid.resolution:.2f} m (a cell is free only when all its pixels are).",
        "",
        f"**Legs:** {len(legs)} goal-to-goal legs (labels: {dist}); {sum(len(leg.poses) for leg in legs)} poses at 2.5 Hz,",
        f"mean {sum(leg.duration for leg in legs) / len(legs):.1f} s and {sum(leg.length for leg in legs) / len(legs):.1f} m.",
        "Legs come from `aislemind.evaluation.thor_legs` (zone radius "
        f"{args.radius} m, G4 2.2 m, G2 once x >= 5.5 m). Repairs while loading:",
        *[f"- {n}" for n in notes],
        "",
        "Columns 10 % ... 90 %: mean top-1 credit when that fraction of each leg's duration has been",
        "observed (the last estimate at or before it; 1 when the true goal alone has the largest",
        "goal probability, 1/k when it is one of k tied, 0 before any estimate). *converged*: share of",
        "legs right at the end and from some point on; *conv. at*: median fraction after which the",
        "answer stays right; *unknown*: mean share of time in the unknown state (baselines: top two",
        "within 0.05); *ms/update*: mean wall time of one update call (building the recogniser",
        "is not counted); *failed*: legs where an update raised (scored on the estimates before).",
        "",
        markdown_table(tables),
        "",
    ]
    failures = [(tab.name, r.source, r.error) for tab in tables for r in tab.legs if r.error]
    if failures:
        lines += ["Updates that raised (the leg stops there and keeps its last estimate):", ""]
        lines += [f"- {name}, {src}: {err}" for name, src, err in failures]
        lines.append("")
    args.output.write_text("\n".join(lines))
    print(markdown_table(tables))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
