"""Estimator update latency on a large warehouse with 24 moving robots and 5 goals."""

from __future__ import annotations

import importlib.util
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


# where an update's time goes: (label, owner, attribute names) timed by wrapping them. The
# default's update is one compiled call up to the motion validation (Estimator._field_motion);
# the step-by-step stages (sight lines, alternatives, candidate nodes, robots' detours) run only
# where it does not apply (other distance modes, rotated grids)
_STAGES = (
    ("robot-cut path distances (PathDistances.update)", "dist", ("update",)),
    ("alternatives, field samples, robots' detours and discs, validation: one compiled call (_field_motion)", "est",
     ("_field_motion",)),
    ("step by step instead (_distances: sight lines, candidate nodes, detours, discs)", "est", ("_distances",)),
    ("rational evidence (_rational_evidence)", "est", ("_rational_evidence",)),
    ("emission + HMM step (_observe)", "est", ("_observe",)),
)


def _profile(g, params, poses, frames) -> list[dict]:
    """Share of the update time spent in each stage, by wall-clock timers around them
    (a profiler's per-call overhead would distort these microsecond calls)."""
    from aislemind.estimation import _jit

    est = Estimator(g, params)
    from aislemind.estimation import _estimator as estmod

    owners = {"est": est, "dist": est.distances, "jit": _jit, "estmod": estmod}
    spent = {label: 0.0 for label, _, _ in _STAGES}
    saved = []

    def timed(label, f):
        def wrapper(*a, **k):
            s = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[label] += time.perf_counter() - s
        return wrapper

    for label, owner, names in _STAGES:
        for name in names:
            obj = owners[owner]
            saved.append((obj, name, obj.__dict__.get(name)))
            setattr(obj, name, timed(label, getattr(obj, name)))
    total = 0.0
    try:
        for pose, robots in zip(poses, frames):
            s = time.perf_counter()
            est.update(*pose, robots)
            total += time.perf_counter() - s
    finally:
        for obj, name, old in saved:
            if old is None:
                delattr(obj, name)
            else:
                setattr(obj, name, old)
    rows = [{"section": SECTION, "case": "profile (default)", "metric": f"share: {label}",
             "median": 100.0 * t / total, "unit": "%", "note": "wall-clock timers around the stage, all updates"}
            for label, t in spent.items()]
    rows.append({"section": SECTION, "case": "profile (default)", "metric": "share: the rest (input checks, numpy glue)",
                 "median": 100.0 * (total - sum(spent.values())) / total, "unit": "%", "note": "total minus the stages above"})
    return rows


def _history(n_steps: int = 100_000) -> list[dict]:
    """Memory the Viterbi back-pointers keep per step, and the time to read the path back."""
    import tracemalloc

    from aislemind.estimation import IntentionHMM

    hmm = IntentionHMM([f"G{i}" for i in range(5)])
    b = np.full(7, 1 / 7)
    hmm.step(b, 0.1, 0.01, 0.01, 0.1)
    tracemalloc.start()
    for _ in range(n_steps):
        hmm.step(b, 0.1, 0.01, 0.01, 0.1)
    kept, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    times = []
    for _ in range(5):
        s = time.perf_counter()
        hmm.path()
        times.append(time.perf_counter() - s)
    shift = 8 * 3600 * 10  # an 8 h shift at 10 Hz
    return [
        {"section": SECTION, "case": "HMM history, 5 goals", "metric": "memory kept per step", "median": kept / n_steps, "unit": "B",
         "note": f"tracemalloc over {n_steps} steps; an 8 h shift at 10 Hz keeps {kept / n_steps * shift / 2**20:.1f} MiB"},
        {"section": SECTION, "case": "HMM history, 5 goals", "metric": f"most likely path over {n_steps} steps", "median": float(np.median(times)) * 1e3,
         "p99": float(np.max(times)) * 1e3, "unit": "ms", "note": "5 runs (p99 column: max)"},
    ]


def run() -> list[dict]:
    gb = _graph_bench()
    grid = am.rasterize(gb.big_warehouse(), 0.05)
    xmin, xmax, ymin, ymax = grid.extent
    goals = [am.Goal("G0", 2.0, 2.0), am.Goal("G1", 98.0, 58.0), am.Goal("G2", 50.0, 2.0), am.Goal("G3", 2.0, 58.0), am.Goal("G4", 52.0, 30.5)]
    rows: list[dict] = []
    poses = _walk([(2.0, 2.0), (2.0, 30.5), (60.0, 30.5), (60.0, 2.0)])
    # the default, the default as a point walker (the construction's ratio is what the body
    # costs), the default with a cautious worker's second way round the robots (the update's
    # ratio is what the second way costs, same run and robots), and the paper's model
    variants = [("default", Params.preset("default")), ("default as a point walker (body_radius 0)",
                Params.preset("default").replace(body_radius=0.0)), ("default with the cautious way (wide_berth 1.5)",
                Params.preset("default").replace(wide_berth=1.5)), ("paper", Params.preset("paper"))]
    point, cautious = variants[1][0], variants[2][0]
    medians: dict[str, float] = {}
    setup_of: dict[str, float] = {}
    worlds: dict[float | None, tuple] = {}  # node spacing -> graph and robot frames, the same for every variant on it
    for preset, params in variants:
        if params.node_spacing not in worlds:
            g = am.build_graph(grid, [am.Goal(x.id, *grid.nearest_free(np.array([x.x, x.y]))[0]) for x in goals], node_spacing=params.node_spacing)
            worlds[params.node_spacing] = (g, _robot_frames(g, 24, len(poses), np.random.default_rng(7)))
        g, frames = worlds[params.node_spacing]
        setups = []
        for _ in range(3):  # the one-off work per graph: visibility rasters, walking and path distances
            t0 = time.perf_counter()
            Estimator(g, params)
            setups.append(time.perf_counter() - t0)
        setup = setup_of[preset] = float(np.median(setups))  # the first also pays the process's imports and kernel loads
        passes = []
        full = []  # the calls that updated (returned an estimate)
        for _ in range(3):  # three walks, each with a fresh estimator: the spread shows the machine's noise
            est = Estimator(g, params)
            times = []
            for pose, robots in zip(poses, frames):
                s = time.perf_counter()
                e = est.update(*pose, robots)
                times.append(time.perf_counter() - s)
                if e is not None:
                    full.append(times[-1])
            passes.append(np.array(times[1:]))
        times = np.concatenate(passes)
        walks = ", ".join(f"{np.median(t) * 1e3:.3g}" for t in passes)
        medians[preset] = float(np.median(times))
        rows.append({"section": SECTION, "case": f"preset {preset} ({g.n_nodes} nodes)", "metric": "update time",
                     "median": float(np.median(times)) * 1e3, "p99": float(np.percentile(times, 99)) * 1e3, "unit": "ms",
                     "note": f"3 walks of {len(passes[0])} poses at 10 Hz ({est.updates} updates, {est.distances.recomputations} distance "
                             f"recomputations each); medians per walk {walks} ms; the calls that update: median "
                             f"{np.median(full) * 1e3:.3g} ms, p99 {np.percentile(full, 99) * 1e3:.3g} ms; target <= 0.5 ms median (default)"})
        if preset == cautious:
            rows[-1]["ratio"] = medians[cautious] / medians["default"]
            rows[-1]["note"] += "; ratio column: this median / the default's, same run and robots"
        what = (f"walking distance fields (5 goals, fast marching at 5 cm, body_radius {params.body_radius:g} m) and path distances"
                if params.distance == "field" else "path distances")
        rows.append({"section": SECTION, "case": f"preset {preset}", "metric": "Estimator construction (once per graph)",
                     "median": setup, "unit": "s",
                     "note": f"{what}; median of 3 on the same graph ({', '.join(f'{x:.3g}' for x in setups)} s: the first "
                             "also pays the process's imports and compiled-kernel loads); target <= 3 s (default)"})
        if preset == point:
            rows[-1]["ratio"] = setup / setup_of["default"]
            rows[-1]["note"] += "; ratio column: this median / the default's (the body's cost), same run"
        if preset == "default":
            rows.append(_construction_here(g, params, setup))
            rows += _profile(g, params, poses, frames)
            rows += _history()
    return rows


def _construction_here(g, params, setup: float) -> dict:
    """The default's construction with every field marched in this process, one after another
    (fast marching holds the GIL; by default the fields of a large grid are marched in forked
    worker processes, a core each): what the processes save, same run and graph."""
    from aislemind.graph import _field

    saved, _field._PROCESS_CELLS = _field._PROCESS_CELLS, sys.maxsize
    try:
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            Estimator(g, params)
            times.append(time.perf_counter() - t0)
    finally:
        _field._PROCESS_CELLS = saved
    return {"section": SECTION, "case": "preset default, fields marched in this process one after another (no worker processes)",
            "metric": "Estimator construction (once per graph)", "median": float(np.median(times)), "unit": "s",
            "ratio": float(np.median(times)) / setup,
            "note": f"median of 3 ({', '.join(f'{x:.3g}' for x in times)} s); ratio column: this median / the default's "
                    f"(marched side by side in worker processes, {_field._cores()} cores), same run"}


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    for r in run():
        print(r)
