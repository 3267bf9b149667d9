"""The default estimator's update time for one or more checkouts' ``src`` in the same run
(alternate them): ``make bench``'s warehouse (100 m x 60 m at 5 cm, 24 moving robots, 5 goals,
the walk of ``bench_estimator.py``).

Each SRC runs in a process of its own (so two versions of the package never meet); per SRC,
5 walks with a fresh estimator each (the graph, robots and a first warm-up walk outside the
timer), each walk's median over its calls, and the median of those.

Usage (against an older commit in a git worktree)::

    git worktree add /tmp/old 5a8e764
    .venv/bin/python benchmarks/estimator_checkouts.py /tmp/old/src src /tmp/old/src src
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import _checkouts

HERE = Path(__file__).resolve().parent


def _one(src: str) -> str:
    sys.path.insert(0, src)
    sys.path.insert(1, str(HERE))
    import bench_estimator as b
    import numpy as np

    import aislemind as am
    from aislemind.estimation import Estimator, Params

    grid = am.rasterize(b._graph_bench().big_warehouse(), 0.05)
    goals = [am.Goal("G0", 2.0, 2.0), am.Goal("G1", 98.0, 58.0), am.Goal("G2", 50.0, 2.0), am.Goal("G3", 2.0, 58.0), am.Goal("G4", 52.0, 30.5)]
    poses = b._walk([(2.0, 2.0), (2.0, 30.5), (60.0, 30.5), (60.0, 2.0)])
    params = Params.preset("default")
    g = am.build_graph(grid, [am.Goal(x.id, *grid.nearest_free(np.array([x.x, x.y]))[0]) for x in goals], node_spacing=params.node_spacing)
    frames = b._robot_frames(g, 24, len(poses), np.random.default_rng(7))
    medians = []
    for k in range(6):
        est = Estimator(g, params)
        times = []
        for pose, robots in zip(poses, frames):
            t0 = time.perf_counter()
            est.update(*pose, robots)
            times.append(time.perf_counter() - t0)
        if k:  # the first walk warms the compiled kernels and caches
            medians.append(statistics.median(times[1:]))
    walks = ", ".join(f"{m * 1e3:.3f}" for m in medians)
    return f"| {src} | {am.__file__} | {statistics.median(medians) * 1e3:.3f} | {walks} |"


def main(argv: list[str]) -> int:
    return _checkouts.main(__file__, __doc__ or "", "| src | package imported | median ms per update call | per walk |\n|---|---|---:|---|", _one, argv)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
