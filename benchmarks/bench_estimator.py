"""Estimator update latency on a large warehouse with 24 moving robots and 5 goals."""

from __future__ import annotations

import cProfile
import importlib.util
import pstats
import sys
import time
from pathlib import Path

import numpy as np

import aislemind as am
from aislemind.estimation import Estimator, Params

HERE = Path(__file__).resolve().parent
SECTION = "Estimator update (100 m x 60 m warehouse, 5 cm, 24 moving robots, 5 goals)"


def _graph_bench():
    spec = importlib.util.spec_from_file_location("bench_graph", HERE / "bench_graph.py")
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def _walk(points, speed=1.4, rate=10.0):
    pts = np.asarray(points, float)
    out = []
    t = 0.0
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(np.hypot(*(b - a)) / (speed / rate)))
        th = float(np.arctan2(*(b - a)[::-1]))
        for s in np.arange(n) / n:
            p = a + (b - a) * s
            out.append((t, float(p[0]), float(p[1]), th))
            t += 1.0 / rate
    return out


def _robot_frames(graph, n_robots, n_frames, rng):
    """Robots stepping between neighbouring graph nodes, 0.1 s per frame."""
    adj = graph.adjacency().tolil().rows
    nodes = [i for i, k in enumerate(graph.node_kind) if k != "goal"]
    pos = rng.choice(nodes, n_robots, replace=False)
    frames = []
    for _ in range(n_frames):
        if rng.random() < 0.3:  # a robot reaches its next node about every 3 frames
            k = rng.integers(n_robots)
            nb = [j for j in adj[pos[k]] if graph.node_kind[j] != "goal"]
            if nb:
                pos[k] = rng.choice(nb)
        frames.append(graph.node_xy[pos].copy())
    return frames


def run() -> list[dict]:
    gb = _graph_bench()
    grid = am.rasterize(gb.big_warehouse(), 0.05)
    xmin, xmax, ymin, ymax = grid.extent
    goals = [am.Goal("G0", 2.0, 2.0), am.Goal("G1", 98.0, 58.0), am.Goal("G2", 50.0, 2.0), am.Goal("G3", 2.0, 58.0), am.Goal("G4", 52.0, 30.5)]
    rows: list[dict] = []
    rng = np.random.default_rng(7)
    poses = _walk([(2.0, 2.0), (2.0, 30.5), (60.0, 30.5), (60.0, 2.0)])
    for preset in ("default", "paper"):
        params = Params.preset(preset)
        g = am.build_graph(grid, [am.Goal(x.id, *grid.nearest_free(np.array([x.x, x.y]))[0]) for x in goals], node_spacing=params.node_spacing)
        t0 = time.perf_counter()
        _ = g.goal_sight if params.distance == "sight" else None
        setup = time.perf_counter() - t0
        frames = _robot_frames(g, 24, len(poses), rng)
        est = Estimator(g, params)
        times = []
        for pose, robots in zip(poses, frames):
            s = time.perf_counter()
            est.update(*pose, robots)
            times.append(time.perf_counter() - s)
        times = np.array(times[1:])
        rows.append({"section": SECTION, "case": f"preset {preset} ({g.n_nodes} nodes)", "metric": "update time",
                     "median": float(np.median(times)) * 1e3, "p99": float(np.percentile(times, 99)) * 1e3, "unit": "ms",
                     "note": f"{len(times)} poses at 10 Hz, {est.updates} updates, {est._dist.recomputations} distance recomputations; target <= 1 ms median"})
        if params.distance == "sight":
            rows.append({"section": SECTION, "case": f"preset {preset}", "metric": "goal visibility rasters (once per graph)",
                         "median": setup, "unit": "s", "note": "5 goals"})
        if preset == "default":
            est = Estimator(g, params)
            prof = cProfile.Profile()
            prof.enable()
            for pose, robots in zip(poses, frames):
                est.update(*pose, robots)
            prof.disable()
            st = pstats.Stats(prof)
            total = sum(v[3] for k, v in st.stats.items() if k[2] == "update" and "_estimator" in k[0])
            for key, label in (("line_of_sight", "sight lines to nodes"), ("update", "PathDistances.update (robots)"),
                               ("association", "association kernel"), ("_observe", "validation filter + HMM")):
                cum = sum(v[3] for k, v in st.stats.items() if k[2] == key and ("_distances" in k[0] or key != "update"))
                if key == "update":
                    cum = sum(v[3] for k, v in st.stats.items() if k[2] == "update" and "_distances" in k[0])
                rows.append({"section": SECTION, "case": "profile (default)", "metric": f"share: {label}",
                             "median": 100.0 * cum / total if total else 0.0, "unit": "%", "note": "cProfile cumulative time"})
    return rows


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    for r in run():
        print(r)
