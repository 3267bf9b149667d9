"""How soon a change of mind can be told from the way walked: a route-aware observer on the twin's changes of mind.

The twin's workers walk the shortest way on the floorplan's graph (``twin._worker._Nav.plan``,
the rule that generates them); at a change of mind the worker plans anew from where it is.
An observer who knows that rule *and the moment of the change* (which no recogniser is
told) keeps, from the change on, the goals whose way from the position at the change passes
within ``--tol`` metres of every position seen since (the old goal included: it cannot know
the worker did not carry on). The change is *told* once the new goal alone is left; its
delay is the time from the change until then (never, counted as infinitely late, when the
next change or the end of the leg comes first). A recogniser that breaks ties by other cues
could tell some sooner, so this is not a bound, but a delay that the way walked forces on any
recogniser that goes by where the worker walks.

Beside it: the default's delay on the same changes (the evaluation's own: the first estimate
whose most likely state is the new goal, :func:`~aislemind.evaluation.evaluate_suite`).

Usage::

    .venv/bin/python benchmarks/mind_ceiling.py -o benchmarks/eval/mind-ceiling.md
"""

from __future__ import annotations

import argparse
import functools
import sys

import numpy as np
from ceiling import route_tree, world_nav
from select_default import write_report

from aislemind.estimation import PRESETS, Estimator
from aislemind.evaluation import evaluate_suite, heldout_legs, suite_legs
from aislemind.evaluation._report import change_kinds


def observer_delays(legs, tol: float) -> list[list[float]]:
    """Per leg, per truth change of kind 'mind' (in order): the observer's delay, seconds."""
    navs: dict[str, tuple] = {}
    out = []
    for leg in legs:
        g, nav = world_nav(navs, str(leg.meta["world"]))
        t, xy = leg.poses[:, 0], leg.poses[:, 1:3]
        truth = [(a, b) for a, b in leg.truth]
        changes = [(t1, b) for (t0, a), (t1, b) in zip(truth[:-1], truth[1:], strict=False) if a != b]
        kinds = change_kinds(leg.truth)
        mine = []
        for k, ((tc, new), kind) in enumerate(zip(changes, kinds, strict=True)):
            if kind != "mind":
                continue
            t_end = changes[k + 1][0] if k + 1 < len(changes) else t[-1]
            i0 = int(np.searchsorted(t, tc))
            if i0 >= len(t):
                mine.append(np.inf)
                continue
            trees = {gid: tr for gid in g.goal_ids if (tr := route_tree(nav, xy[i0], gid)) is not None}
            told = np.inf
            alive = set(trees)
            for i in range(i0, len(t)):
                if t[i] > t_end:
                    break
                alive = {gid for gid in alive if trees[gid].query(xy[i])[0] <= tol}
                if alive == {new}:
                    told = t[i] - tc
                    break
            mine.append(told)
        out.append(mine)
    return out


def _median(x) -> str:
    x = np.asarray(x, float)
    m = float(np.median(x)) if len(x) else float("nan")
    return "never" if np.isinf(m) else f"{m:.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="benchmarks/eval/mind-ceiling.md")
    ap.add_argument("--tol", type=float, default=0.8, help="metres a position may lie off the route")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    p = PRESETS["default"]
    sets = [
        ("training worlds, train seeds", suite_legs(split="train", behaviours=["change-of-mind"])),
        ("training worlds, test seeds", suite_legs(split="test", behaviours=["change-of-mind"])),
        ("held-out worlds", heldout_legs(behaviours=["change-of-mind"])),
    ]
    lines = [
        "# How soon a change of mind can be told from the way walked (the twin's changes of mind)",
        "",
        f"Produced by `.venv/bin/python benchmarks/mind_ceiling.py {' '.join(argv if argv is not None else sys.argv[1:])}`."
        " Method: see the script's docstring. Delays in seconds from the change; *within 2 s*: share of the changes"
        " told (observer) or noticed (default) within 2 s, the issue's target for the median.",
        "",
        "| legs | changes | observer: median delay | within 2 s | never | default: median delay | within 2 s | never |"
        " default noticed before the observer could tell |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, legs in sets:
        obs = observer_delays(legs, args.tol)
        tab = evaluate_suite(functools.partial(Estimator, params=p), legs, node_spacing=p.node_spacing, workers=args.workers)
        ours = [[d for kind, d in zip(change_kinds(leg.truth), r.delays, strict=True) if kind == "mind"]
                for leg, r in zip(legs, tab.legs, strict=True)]
        o = np.array([d for row in obs for d in row], float)
        m = np.array([d for row in ours for d in row], float)
        assert len(o) == len(m)
        lines.append(
            f"| {name} | {len(o)} | {_median(o)} | {np.mean(o <= 2.0):.2f} | {np.mean(np.isinf(o)):.2f} | {_median(m)} | "
            f"{np.mean(m <= 2.0):.2f} | {np.mean(np.isinf(m)):.2f} | {np.mean(m < o):.2f} |"
        )
        print(lines[-1], file=sys.stderr)
    write_report(args.output, [*lines, ""])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
