"""A route-aware observer on the twin's plain walks (ties guessed): its top-1 beside the default's.

The twin's workers walk the shortest way on the floorplan's graph from where the leg starts
(``twin._worker._Nav.plan``, the rule that generates them). An observer who knows that rule
and the start keeps, at each fraction of the leg observed, the goals whose route passes
within ``--tol`` metres of every position seen so far (pose noise and the body's swerving
stay well inside 0.8 m), leaves out the goal the leg starts from, and names one of them at
random: top-1 credit ``1/k`` when the true goal is among the ``k`` left, 0 when it is not.
It treats the goals the way so far fits as equally likely, so it is not an upper bound: a
recogniser that breaks such ties by other cues can score more. Only ``plain`` legs (one
goal, no robots, no change of mind) qualify.

The default's top-1 on the same legs comes from the evaluation's own scoring
(:func:`~aislemind.evaluation.evaluate_suite`), with a paired bootstrap interval on the
difference (2000 resamples of the legs, seed 0).

Usage::

    .venv/bin/python benchmarks/ceiling.py -o benchmarks/eval/ceiling.md
"""

from __future__ import annotations

import argparse
import functools
import sys

import numpy as np
from scipy.spatial import cKDTree
from select_default import write_report

from aislemind.estimation import PRESETS, Estimator
from aislemind.evaluation import evaluate_suite, heldout_legs, paired_bootstrap, suite_legs, verdict
from aislemind.evaluation._suite import suite_graph
from aislemind.twin._worker import _Nav

FR = (0.25, 0.5, 0.75, 0.9)


def route_tree(nav: _Nav, p: np.ndarray, gid: str) -> cKDTree | None:
    """The twin's route from ``p`` to goal ``gid`` (its rule, ``_Nav.plan``), its segments
    sampled 8 times each, as a tree for the distance of positions to it; None without a route."""
    r = nav.plan(p, gid)
    if r is None or len(r) < 2:
        return None
    s = np.linspace(0.0, 1.0, 8)[:, None, None]
    return cKDTree((r[:-1][None] + s * (r[1:] - r[:-1])[None]).reshape(-1, 2))


def world_nav(cache: dict[str, tuple], world: str) -> tuple:
    """(graph, the twin's ``_Nav`` on it) of a suite world, kept in ``cache``."""
    if world not in cache:
        g = suite_graph(world, 1.0)
        cache[world] = (g, _Nav(g, 1.0))
    return cache[world]


def observer_credit(legs, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Per leg and fraction: the observer's credit, and whether the true goal stayed consistent."""
    navs: dict[str, tuple] = {}
    credit = np.zeros((len(legs), len(FR)))
    kept = np.zeros((len(legs), len(FR)), bool)
    for i, leg in enumerate(legs):
        g, nav = world_nav(navs, str(leg.meta["world"]))
        poses = leg.poses
        t = poses[:, 0]
        routes = {gid: tree for gid in g.goal_ids if (tree := route_tree(nav, poses[0, 1:3], gid)) is not None}
        for j, f in enumerate(FR):
            k = min(int(np.searchsorted(t, t[0] + f * (t[-1] - t[0]))), len(poses) - 1)
            seen = poses[: k + 1, 1:3]
            ok = [gid for gid, tree in routes.items() if gid != leg.start and np.max(tree.query(seen)[0]) <= tol]
            kept[i, j] = leg.label in ok
            credit[i, j] = 1.0 / len(ok) if kept[i, j] else 0.0
    return credit, kept


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="benchmarks/eval/ceiling.md")
    ap.add_argument("--tol", type=float, default=0.8, help="metres a position may lie off the route")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-heldout", action="store_true", help="training worlds only")
    args = ap.parse_args(argv)
    p = PRESETS["default"]
    sets = [
        ("training worlds, train seeds", suite_legs(split="train", behaviours=["plain"])),
        ("training worlds, test seeds", suite_legs(split="test", behaviours=["plain"])),
    ]
    if not args.no_heldout:
        sets.append(("held-out worlds", heldout_legs(behaviours=["plain"])))
    lines = [
        "# A route-aware observer on the twin's plain walks (ties guessed)",
        "",
        f"Produced by `.venv/bin/python benchmarks/ceiling.py {' '.join(argv if argv is not None else sys.argv[1:])}`."
        " Method: see the script's docstring.",
        "",
        "| legs | n | observer 25 % | 50 % | 75 % | 90 % | true goal kept at 50 % | default 25 % | 50 % | 75 % | 90 % "
        "| default − observer at 50 % |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for name, legs in sets:
        credit, kept = observer_credit(legs, args.tol)
        tab = evaluate_suite(functools.partial(Estimator, params=p), legs, node_spacing=p.node_spacing, workers=args.workers)
        idx = [tab.fractions.index(f) for f in FR]
        ours = np.array([np.asarray(r.correct)[idx] for r in tab.legs])
        d, lo, hi = paired_bootstrap(ours[:, 1], credit[:, 1])
        lines.append(
            f"| {name} | {len(legs)} | " + " | ".join(f"{x:.2f}" for x in credit.mean(0)) + f" | {kept[:, 1].mean():.2f} | "
            + " | ".join(f"{x:.2f}" for x in ours.mean(0)) + f" | {d:+.2f} [{lo:+.2f}, {hi:+.2f}] {verdict(lo, hi)} |"
        )
        print(lines[-1], file=sys.stderr)
    lines += [
        "",
        "*true goal kept*: share of legs whose true goal is still consistent with the way so far at 50 %"
        " (below 1 where the walker's own plan from its first pose differs from the route planned here).",
        "",
    ]
    write_report(args.output, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
