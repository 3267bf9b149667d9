"""Where the default names a wrong goal in the second halves of THÖR's walks, and at 50 %.

Training data (THÖR exp-1, 43 goal-to-goal walks). For each walk, the time after half of it
that the most likely state is a goal other than the walk's own, summed by start -> goal ->
the goal named; the walks whose largest goal probability at half the walk is another goal,
by start -> goal -> the goal named; with ``--walk SOURCE`` one walk's estimates, update by update.

Usage::

    .venv/bin/python benchmarks/thor_wrong_goal.py --thor ../shared/data/thor
    .venv/bin/python benchmarks/thor_wrong_goal.py --thor ../shared/data/thor --walk thor:12048
"""

from __future__ import annotations

import argparse
import collections

from _overrides import default_with

from aislemind.estimation import Estimator
from aislemind.evaluation import thor_setup


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thor", required=True)
    ap.add_argument("--walk", help="print this walk's estimates (a source such as thor:12048)")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override a parameter of the default (repeatable)")
    args = ap.parse_args(argv)
    params = default_with(args.param)
    legs, graph_for, _, _ = thor_setup(args.thor)
    graph = graph_for(params.node_spacing)
    shares = collections.Counter()
    wrong: collections.Counter[tuple[str | None, str, str]] = collections.Counter()
    at_half: collections.Counter[tuple[str | None, str, str]] = collections.Counter()  # walks wrong at 50 %
    for leg in legs:
        est = Estimator(graph, params)
        out = [e for e in (est.update(float(t), float(x), float(y), float(th)) for t, x, y, th in leg.poses) if e is not None]
        mid = leg.t0 + 0.5 * (leg.t1 - leg.t0)
        held = [e for e in out if e.t <= mid]  # the estimate in force at half the walk
        named = held[-1].goal_ids[int(held[-1].p_goals.argmax())] if held else "none"
        if named != leg.label:
            at_half[(leg.start, leg.label, named)] += 1
        for i, e in enumerate(out):
            a = max(e.t, mid)
            b = min(out[i + 1].t if i + 1 < len(out) else leg.t1, leg.t1)
            if b <= a:
                continue
            kind = "true goal" if e.state == leg.label else e.state if e.state in ("unknown", "irrational") else "wrong goal"
            shares[kind] += b - a
            if kind == "wrong goal":
                wrong[(leg.start, leg.label, e.state)] += b - a
        if args.walk == leg.source:
            print(f"{leg.source}: {leg.start} -> {leg.label}")
            for e in out:
                probs = " ".join(f"{g}:{p:.2f}" for g, p in zip(e.goal_ids, e.p_goals))
                frac = (e.t - leg.t0) / (leg.t1 - leg.t0)
                print(f"  {frac:4.2f} of the walk  {e.state:10s} unknown {e.p_unknown:.2f}  {probs}")
    total = sum(shares.values())
    print("second halves, share of the time: " + ", ".join(f"{k} {v / total:.3f}" for k, v in shares.most_common()))
    print("| start | goal | named | seconds |")
    print("|---|---|---|---:|")
    for (s, g, n), v in wrong.most_common():
        print(f"| {s} | {g} | {n} | {v:.1f} |")
    print(f"\nwalks whose largest goal probability at 50 % is not their goal: {sum(at_half.values())} of {len(legs)}")
    print("| start | goal | named | walks |")
    print("|---|---|---|---:|")
    for (s, g, n), v in sorted(at_half.items(), key=lambda kv: (kv[0][1], -kv[1], str(kv[0]))):
        print(f"| {s} | {g} | {n} | {v} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
