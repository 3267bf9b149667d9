"""Graph build (GVD + graph) and robot-cut distance updates on generated warehouses."""

from __future__ import annotations

import gc
import time
import tracemalloc

import numpy as np

from aislemind.graph import Goal, PathDistances, build_graph
from aislemind.maps import rasterize
from aislemind.twin import generate_warehouse

SECTION_BUILD = "Graph build (GVD + graph)"
SECTION_UPDATE = "Distance update after robots move"


def big_warehouse():
    """10 x 8 rack blocks: 100 m x 60 m (blocks 8 x 2.5 m, aisles 3 m, cross aisles 4 m, border 4 m)."""
    return generate_warehouse(10, 8, block_depth=2.5, border=4.0)


def lab():
    """A 20 m x 15 m lab: 3 x 2 blocks of 6 x 2 m (border 2.5 m) -> 21 m x 15 m."""
    return generate_warehouse(3, 2, block_width=6.0, block_depth=2.0, aisle=2.5, cross_aisle=4.0, border=2.5)


def _time_build(make_grid, repeats):
    """Build times and the peak memory of one build, each on a fresh grid from ``make_grid``
    (made outside the timer): a grid caches its clearance raster, which a build on a grid
    already used would not pay for (before 18 Dec every build but the first, and the memory
    measurement, ran on a grid that had it)."""
    times = []
    for _ in range(repeats):
        grid = make_grid()
        gc.collect()
        t = time.perf_counter()
        g = build_graph(grid)
        times.append(time.perf_counter() - t)
    grid = make_grid()
    gc.collect()
    tracemalloc.start()
    build_graph(grid)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return np.array(times), peak, g, grid


def run() -> list[dict]:
    rows: list[dict] = []
    wh = big_warehouse()
    per_cell = {}
    for res in (0.10, 0.05, 0.02):
        t, peak, g, grid = _time_build(lambda res=res: rasterize(wh, res), 5 if res >= 0.05 else 3)
        cells = grid.free.size
        per_cell[res] = (cells, float(np.median(t)))
        case = f"100 m x 60 m warehouse, {res * 100:.0f} cm ({grid.shape[0]} x {grid.shape[1]} cells)"
        note = f"{len(t)} runs, each on a fresh grid; {g.n_nodes} nodes, {g.n_edges} edges, cycle rank {g.cycle_rank()}"
        if res == 0.05:
            note += "; target <= 1 s"
        rows.append({"section": SECTION_BUILD, "case": case, "metric": "build time", "median": float(np.median(t)), "p99": float(np.max(t)), "unit": "s", "note": note + " (p99 column: max)"})
        rows.append({"section": SECTION_BUILD, "case": case, "metric": "peak memory", "median": peak / 2**20, "unit": "MiB", "note": "tracemalloc peak during one build on a fresh grid (numpy buffers included)"})
    for a, b in ((0.10, 0.05), (0.05, 0.02)):
        (ca, ta), (cb, tb) = per_cell[a], per_cell[b]
        rows.append({
            "section": SECTION_BUILD, "case": f"growth {a * 100:.0f} cm -> {b * 100:.0f} cm", "metric": "time ratio",
            "median": tb / ta, "unit": "x", "ratio": cb / ca, "note": "ratio column: cell-count ratio (linear growth: equal)",
        })
    lab_layout = lab()
    t, peak, g, grid = _time_build(lambda: rasterize(lab_layout, 0.005), 3)
    case = f"20 m x 15 m lab, 5 mm ({grid.shape[0]} x {grid.shape[1]} cells)"
    rows.append({"section": SECTION_BUILD, "case": case, "metric": "build time", "median": float(np.median(t)), "p99": float(np.max(t)), "unit": "s", "note": f"3 runs; the paper's cell size; {g.n_nodes} nodes, cycle rank {g.cycle_rank()} (p99 column: max)"})
    rows.append({"section": SECTION_BUILD, "case": case, "metric": "peak memory", "median": peak / 2**20, "unit": "MiB", "note": "tracemalloc peak during one build on a fresh grid"})

    # -- 24 robots random-walking on the graph nodes, 5 goals ---------------------
    grid = rasterize(wh, 0.05)
    goals = [Goal("G0", 2.0, 2.0), Goal("G1", 98.0, 58.0), Goal("G2", 50.0, 2.0), Goal("G3", 2.0, 58.0), Goal("G4", 52.0, 30.5)]
    g = build_graph(grid, goals, node_spacing=1.0)
    dist = PathDistances(g)
    rng = np.random.default_rng(2026)
    nbr = [[] for _ in range(g.n_nodes)]
    for u, v in g.edge_nodes:
        nbr[u].append(int(v))
        nbr[v].append(int(u))
    walk = np.flatnonzero(np.array(g.node_kind) != "goal")
    pos = rng.choice(walk, size=24, replace=False)
    prev = pos.copy()
    times, changed = [], 0
    for _ in range(1000):
        # each robot steps to a random neighbour, never straight back (the paper's fleet rule)
        new = []
        for p, q in zip(pos, prev, strict=False):
            options = [n for n in nbr[p] if n != q and g.node_kind[n] != "goal"] or [q]
            new.append(options[rng.integers(len(options))])
        prev, pos = pos, np.array(new)
        xy = g.node_xy[pos]
        t = time.perf_counter()
        changed += dist.update(xy)
        times.append(time.perf_counter() - t)
    ms = np.array(times) * 1e3
    rows.append({
        "section": SECTION_UPDATE,
        "case": f"24 robots, 5 goals, 100 m x 60 m at 5 cm, node_spacing 1 m ({g.n_nodes} nodes, {g.n_edges} edges)",
        "metric": "PathDistances.update", "median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "unit": "ms",
        "note": f"1000 steps, cut set changed in {changed}, goals re-searched {dist.recomputations} times; target <= 1 ms median",
    })
    return rows
