"""How much Voronoi graph do obstacle specks make, and how much does the floor filter clear?

A 60 m x 40 m hall at 5 cm with rows of racks 1.2 m wide every 4 m, three goals, and a speck
(one obstacle cell) drawn at random in every ``1/density`` free cells. For each density: the
specks drawn, the graph's nodes on the map as drawn, and on ``walkable_floor``'s floor (specks
under ``min_obstacle`` cleared, except those within a person's width of another obstacle).

Usage::

    .venv/bin/python benchmarks/speck_check.py
"""

from __future__ import annotations

import warnings

import numpy as np

from aislemind.graph import Goal, build_graph
from aislemind.maps import OccupancyGrid, walkable_floor

RES = 0.05
W, H = 60.0, 40.0


def hall(density: float, seed: int = 0) -> tuple[OccupancyGrid, list[Goal], int]:
    rng = np.random.default_rng(seed)
    free = np.ones((int(H / RES), int(W / RES)), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    for x0 in np.arange(4.0, W - 4.0, 4.0):  # rack rows
        free[int(5 / RES) : int((H - 5) / RES), int(x0 / RES) : int((x0 + 1.2) / RES)] = False
    specks = rng.random(free.shape) < density
    free[specks] = False
    goals = [Goal("A", 2.0, 2.0), Goal("B", W - 2.0, H - 2.0), Goal("C", W / 2, 2.0)]
    for g in goals:  # a clear spot at each goal
        r, c = int(g.y / RES), int(g.x / RES)
        free[r - 3 : r + 4, c - 3 : c + 4] = True
    return OccupancyGrid(free=free, resolution=RES, origin=(0.0, 0.0, 0.0), source=f"hall, speck density {density:g}"), goals, int(specks.sum())


def main() -> int:
    print("| speck density | specks drawn | nodes as drawn | nodes on the floor | specks cleared (groups) |")
    print("|---:|---:|---:|---:|---:|")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for density in (0.0, 0.0005, 0.002):
            grid, goals, n = hall(density)
            floor, rep = walkable_floor(grid, goals=goals)
            print(f"| {density:g} | {n} | {build_graph(grid, goals).n_nodes} | {build_graph(floor, goals).n_nodes} | {rep.specks} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
