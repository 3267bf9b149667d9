"""Where a service update's time goes, in process (no broker): the benchmark's load on the hall
fed straight into ``Engine.handle`` / ``Engine.handle_batch``, with wall-clock timers around
each stage (a profiler's per-call overhead would distort these microsecond calls), then the
same run under cProfile when ``--cprofile`` is given.

    .venv/bin/python benchmarks/profile_service.py --workers 200 --seconds 5 [--cprofile]

Stages: topic routing, pose parse + checks, robot messages (parse), robots applied to the shared
distances, ``Estimator.update``, predicted path, intention payload, JSON serialisation.
The MQTT receive and publish are measured on the wire by ``bench_service.py --mqtt-clients``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import _hall  # noqa: E402


def messages(n_workers: int, seconds: float, base_us: int = 1_797_292_800_000_000):
    """(topic, payload bytes) in the benchmark's order: each sender at its own phase of 100 ms."""
    from aislemind.service import format_timestamp

    steps = int(seconds * _hall.RATE)
    net = _hall.AisleNet()
    walks = _hall.worker_walks(n_workers, steps, net=net)
    robots = _hall.robot_walks(steps, net=net)
    sched = sorted([(j / _hall.N_ROBOTS, 0, j) for j in range(_hall.N_ROBOTS)] + [((w + 0.5) / n_workers, 1, w) for w in range(n_workers)])
    out = []
    for s in range(steps):
        for phase, kind, j in sched:
            if kind == 0:
                x, y = robots[s, j]
                out.append((f"uagv/v2/bench/r{j}/visualization", json.dumps({"agvPosition": {
                    "x": float(x), "y": float(y), "theta": 0.0, "mapId": "hall", "positionInitialized": True}}).encode()))
            else:
                xy, th = walks[j]
                us = base_us + s * 100_000 + int(phase * 100_000)
                out.append((f"aislemind/v1/default/workers/w{j}/pose", json.dumps({
                    "timestamp": format_timestamp(us), "x": float(xy[s, 0]), "y": float(xy[s, 1]), "theta": float(th[s])}).encode()))
    return out


def engine():
    from aislemind.maps import rasterize
    from aislemind.service import Engine

    lay = _hall.layout()
    grid = rasterize(lay, lay.resolution)
    return Engine(grid, _hall.goals(grid))


def _dump_fn():
    from aislemind.service import _mqtt

    return getattr(_mqtt, "dump_payload", None) or _mqtt._dump


def stage_times(eng, msgs, warm: int) -> dict[str, float]:
    """Microseconds per pose message spent in each stage (after ``warm`` messages)."""
    from aislemind import service
    from aislemind.estimation import Estimator
    from aislemind.service import _engine, _path

    spent: dict[str, float] = {}
    patches = []

    def wrap(owner, name, label):
        f = getattr(owner, name)

        def timed(*a, **k):
            s = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - s
        patches.append((owner, name, f))
        setattr(owner, name, timed)

    wrap(_engine, "parse_pose", "pose parse + checks")
    wrap(_engine, "parse_robot_position", "robot message parse + checks")
    wrap(eng.template.distances, "update", "robots applied (PathDistances.update)")
    wrap(Estimator, "update", "Estimator.update")
    if hasattr(_path, "PathMemo"):
        wrap(_path.PathMemo, "path", "predicted path")
    else:
        wrap(_path, "predicted_path", "predicted path")
    wrap(_engine, "format_timestamp", "intention payload: timestamps")
    dump = _dump_fn()
    handle = getattr(eng, "handle_batch", None)
    n_pose = n_out = 0
    total = 0.0
    t_dump = 0.0
    try:
        for i, (topic, payload) in enumerate(msgs):
            if i == warm:
                spent.clear()
                n_pose, n_out, total, t_dump = 0, 0, 0.0, 0.0
            s = time.perf_counter()
            if handle is not None:
                outs = handle([(topic, payload)])
            else:
                o = eng.handle(topic, payload)
                outs = [] if o is None else [o]
            m = time.perf_counter()
            for o in outs:
                dump(o.payload)
            e = time.perf_counter()
            total += e - s
            t_dump += e - m
            n_pose += topic.endswith("/pose")
            n_out += len(outs)
    finally:
        for owner, name, f in patches:
            setattr(owner, name, f)
    spent["JSON serialisation"] = t_dump
    spent["routing, intention dict, the rest"] = total - sum(spent.values())
    res = {k: v / n_pose * 1e6 for k, v in spent.items()}
    res["total per pose"] = total / n_pose * 1e6
    res["_intentions per pose"] = n_out / n_pose
    res["_engine_p50_us"] = float(np.median(eng.stats.engine_time)) * 1e6 if eng.stats.engine_time else float("nan")
    del service
    return res


def pauses(msgs, seconds: float) -> None:
    """Feed every message to a fresh engine (startup objects frozen, as ``Service.run`` does) and
    print the slowest messages and the garbage collector's pauses by generation."""
    import gc

    eng = engine()
    gc.collect()
    gc.freeze()
    spans: list[tuple[int, float]] = []
    began = [0.0]

    def watch(phase, info):
        if phase == "start":
            began[0] = time.perf_counter()
        else:
            spans.append((info["generation"], time.perf_counter() - began[0]))

    gc.callbacks.append(watch)
    took = np.empty(len(msgs))
    t0 = time.perf_counter()
    try:
        for i, (topic, payload) in enumerate(msgs):
            s = time.perf_counter()
            eng.handle(topic, payload)
            took[i] = time.perf_counter() - s
    finally:
        gc.callbacks.remove(watch)
        gc.unfreeze()
    wall = time.perf_counter() - t0
    print(f"{len(msgs)} messages ({seconds:g} s of load, all of them from the first) in {wall:.2f} s: "
          f"{wall / seconds:.2f} of a core; longest message {took.max() * 1e3:.1f} ms, p99.9 {np.percentile(took, 99.9) * 1e3:.2f} ms")
    for g in range(3):
        d = [t * 1e3 for gen, t in spans if gen == g]
        if d:
            print(f"  garbage collector generation {g}: {len(d)} collections, longest {max(d):.2f} ms, {sum(d):.1f} ms in all")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--cprofile", action="store_true")
    ap.add_argument("--pauses", action="store_true", help="also: a fresh engine (startup frozen out of the garbage "
                    "collector, as the service does) fed every message: the longest message and the collector's pauses")
    args = ap.parse_args(argv)
    msgs = messages(args.workers, args.seconds)
    warm = len(msgs) // 5
    eng = engine()
    res = stage_times(eng, msgs, warm)
    n = sum(t.endswith("/pose") for t, _ in msgs[warm:])
    print(f"{args.workers} workers, {n} poses timed (+ robots at 10 Hz); microseconds per pose message:")
    for k, v in res.items():
        print(f"  {k:45s} {v:8.1f}")
    if args.pauses:
        pauses(msgs, args.seconds)
    if args.cprofile:
        import cProfile
        import pstats

        eng = engine()
        dump = _dump_fn()
        handle = getattr(eng, "handle_batch", None)
        pr = cProfile.Profile()
        pr.enable()
        for topic, payload in msgs:
            outs = handle([(topic, payload)]) if handle else [o for o in [eng.handle(topic, payload)] if o is not None]
            for o in outs:
                dump(o.payload)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
