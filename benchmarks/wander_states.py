"""What the default says while the twin's training workers wander, and where it says *irrational* wrongly.

Runs the default (with any ``--param`` overrides) over the training worlds' train legs (the
selection's legs; no held-out world) and counts, over the updates whose truth is wandering,
how often the most likely state is a goal, *unknown* or *irrational*; then lists the legs with
updates in *irrational* while the truth is a goal (false alarms), by behaviour.

Usage::

    .venv/bin/python benchmarks/wander_states.py
    .venv/bin/python benchmarks/wander_states.py --param delta=0.5
"""

from __future__ import annotations

import argparse
import collections

import numpy as np
from _overrides import overrides

from aislemind.estimation import IRRATIONAL, PRESETS, UNKNOWN, Estimator
from aislemind.evaluation import suite_legs
from aislemind.evaluation._suite import suite_graph


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override of the default (repeatable)")
    args = ap.parse_args(argv)
    p = PRESETS["default"].replace(**overrides(args.param))
    while_wandering: collections.Counter[str] = collections.Counter()
    alarms: collections.Counter[tuple[str, str]] = collections.Counter()
    for leg in suite_legs(split="train"):
        est = Estimator(suite_graph(str(leg.meta["world"]), node_spacing=p.node_spacing), params=p)
        times = np.array([t for t, _ in leg.truth])
        for k, (t, x, y, th) in enumerate(leg.poses):
            e = est.update(float(t), float(x), float(y), float(th), None if leg.robots is None else leg.robots[k])
            if e is None:
                continue
            truth = leg.truth[int(np.searchsorted(times, t, side="right")) - 1][1]
            if truth == IRRATIONAL:
                while_wandering["irrational" if e.state == IRRATIONAL else "unknown" if e.state == UNKNOWN else "a goal"] += 1
            elif e.state == IRRATIONAL and truth != UNKNOWN:
                alarms[(str(leg.meta["behaviour"]), leg.source)] += 1
    n = sum(while_wandering.values())
    print(f"updates while the truth is wandering: {n}")
    for state in ("a goal", "unknown", "irrational"):
        print(f"  state {state}: {while_wandering[state]} ({while_wandering[state] / max(n, 1):.0%})")
    print("updates in 'irrational' while the truth is a goal, by leg:")
    for (behaviour, source), count in sorted(alarms.items()):
        print(f"  {behaviour:14s} {source:28s} {count}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
