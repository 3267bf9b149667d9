"""Replanning after robots move: aislemind's PathDistances.update against GridValueIteration.replan.

Both see the same warehouse, goals and robot positions, frame after frame (the paper's
random walk). PathDistances cuts the graph edges the robot discs block and re-searches
only the goals whose distances that can change; the grid MDP baseline (the authors' 2018
approach) recomputes every goal's values whenever the set of blocked cells changes.
"""

from __future__ import annotations

import gc
import time

import numpy as np

from aislemind.evaluation import GridValueIteration
from aislemind.evaluation._suite import suite_graph, suite_world
from aislemind.graph import PathDistances
from aislemind.twin import random_walk

SECTION = "Replanning after robots move"
FRAMES = 200


def _case(world: str, robots: int, rng: np.random.Generator) -> list[dict]:
    w = suite_world(world)
    g = suite_graph(world, 1.0)
    layout = w.floorplan.layout
    walk = random_walk(layout, robots, duration=FRAMES / 2.0 + 5, kinds=("R", "P"), rng=rng)
    frames = [np.asarray(walk.positions(0.5 * k), float).reshape(-1, 2) for k in range(FRAMES)]
    dist = PathDistances(g)
    gvi = GridValueIteration(g, cell=0.4, beta=2.0)
    t_pd, t_vi, vi_recomputed = [], [], []
    gc.collect()
    gc.disable()
    try:
        for xy in frames:
            t = time.perf_counter()
            dist.update(xy)
            t_pd.append(time.perf_counter() - t)
            t = time.perf_counter()
            spent = gvi.replan(xy)
            t_vi.append(time.perf_counter() - t)
            if spent > 0:
                vi_recomputed.append(t_vi[-1])
    finally:
        gc.enable()
    pd_ms, vi_ms = 1e3 * np.array(t_pd), 1e3 * np.array(t_vi)
    case = (
        f"{world}: {robots} robots on the random walk, {len(g.goal_ids)} goals, "
        f"{FRAMES} frames 0.5 s apart ({g.n_nodes} nodes; {gvi.static_free.shape[0]} x {gvi.static_free.shape[1]} cells of 0.4 m)"
    )
    ratio = float(np.median(vi_ms) / np.median(pd_ms))
    rows = [
        {
            "section": SECTION,
            "case": case,
            "metric": "PathDistances.update",
            "median": float(np.median(pd_ms)),
            "p99": float(np.percentile(pd_ms, 99)),
            "unit": "ms",
            "note": f"goals re-searched {dist.recomputations} times",
        },
        {
            "section": SECTION,
            "case": case,
            "metric": "GridValueIteration.replan",
            "median": float(np.median(vi_ms)),
            "p99": float(np.percentile(vi_ms, 99)),
            "unit": "ms",
            "ratio": ratio,
            "note": f"recomputed all goals in {len(vi_recomputed)} of {FRAMES} frames; ratio: replan / update medians, same run",
        },
    ]
    if 0 < len(vi_recomputed) < FRAMES:  # otherwise the same numbers as the row above
        rows.append(
            {
                "section": SECTION,
                "case": case,
                "metric": "GridValueIteration.replan, frames that recompute",
                "median": float(1e3 * np.median(vi_recomputed)),
                "p99": float(1e3 * np.percentile(vi_recomputed, 99)),
                "unit": "ms",
                "ratio": float(1e3 * np.median(vi_recomputed) / np.median(pd_ms)),
                "note": "ratio: against the PathDistances.update median",
            }
        )
    return rows


def run() -> list[dict]:
    rng = np.random.default_rng(2018)
    rows: list[dict] = []
    for world, robots in (("large", 24), ("gen-4x5", 12)):
        rows += _case(world, robots, rng)
    return rows


if __name__ == "__main__":
    for r in run():
        print(r)
