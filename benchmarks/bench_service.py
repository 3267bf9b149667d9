"""The live service under load: N workers at 10 Hz plus 24 robots at 10 Hz on the 100 m x 60 m hall.

Four processes, so that nobody's CPU is counted as another's:

- Mosquitto of our own on a free port (``set_tcp_nodelay true``; 127.0.0.1:1883 or
  ``AISLEMIND_TEST_MQTT`` when no mosquitto binary is installed);
- ``aislemind serve`` on the hall (``_hall.write_files``: the layout and its five goals), its own
  site and manufacturer, stats every second;
- the load generator (this file, ``--role generator``): every worker's pose (random walks on the
  aisle grid, 1.2 m/s, each worker at its own phase of the 100 ms period) and the 24 robots'
  VDA 5050 ``visualization`` messages at 10 Hz; a pose's ``timestamp`` is the wall-clock time
  it is published at;
- the receiver (``--role receiver``): every intention; latency = receipt time minus the
  intention's ``poseTimestamp`` (the same machine's clock).

Per N: p50 / p99 latency (poses of the first second, when every worker's estimator is
created, left out), lost messages (poses published minus poses the service counted, plus
intentions the service sent minus intentions received), messages per second (poses + robot
messages in, intentions out), the service's CPU per worker (CPU seconds per second / N) and
per pose, memory per worker (RSS growth / N), the service's engine time per update (its stats'
``engineMs`` p50) beside the offline ``Estimator.update`` on the same hall and walks, in this run.
N steps up until two N in a row miss p99 <= 50 ms or lose a message.

    .venv/bin/python benchmarks/bench_service.py --workers 25 50 100 200 300 500 --seconds 8
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
EXE = Path(sys.executable).with_name("aislemind")
SECTION = "Live service (100 m x 60 m hall, 5 goals, 24 robots at 10 Hz, N workers at 10 Hz, Mosquitto)"
WARMUP = 1.0  # seconds of poses at the start left out of the latency percentiles
NICE: int | None = None  # --nice: the niceness of the benchmark's own processes (None: inherited)
REALTIME = False  # --realtime: the benchmark's own processes under SCHED_RR (priority 1)


def _niced() -> None:
    """Popen's preexec_fn: this process (and every thread it starts) at niceness NICE, or
    round-robin real-time (the kernel's RT throttling still leaves others 5 % of each second)."""
    if NICE is not None:
        os.setpriority(os.PRIO_PROCESS, 0, NICE)
    if REALTIME:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(1))
P99_LIMIT_MS = 50.0


class _OwnMosquitto:
    """A Mosquitto of our own on a free port with ``set_tcp_nodelay true`` (as production
    should run it: without it Mosquitto holds small messages for the peer's delayed ACK)."""

    def __init__(self, tmp: Path) -> None:
        from aislemind.service._broker import free_port, port_in_use

        exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
        self.port = free_port()
        conf = tmp / "mosquitto.conf"
        conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\nset_tcp_nodelay true\n")
        self.proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_niced)
        for _ in range(100):
            if port_in_use("127.0.0.1", self.port):
                return
            time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


def _shared_broker() -> tuple[str, int] | None:
    from aislemind.service._broker import port_in_use

    url = os.environ.get("AISLEMIND_TEST_MQTT")
    if url and url != "embedded":
        p = urlsplit(url)
        return p.hostname or "127.0.0.1", p.port or 1883
    return ("127.0.0.1", 1883) if port_in_use("127.0.0.1", 1883) else None


# -- the load generator and the receiver (their own processes) ---------------------------------
async def _generator(host: str, port: int, site: str, manufacturer: str, n: int, seconds: float, seed: int) -> dict:
    import _hall
    import orjson

    from aislemind.service import format_timestamp
    from aislemind.service._wire import WireClient

    steps = int(seconds * _hall.RATE)
    net = _hall.AisleNet()
    walks = _hall.worker_walks(n, steps, seed=seed, net=net)
    robots = _hall.robot_walks(steps, seed=seed, net=net)
    sched = sorted([(j / _hall.N_ROBOTS, 0, j) for j in range(_hall.N_ROBOTS)] + [((w + 0.5) / n, 1, w) for w in range(n)])
    pose_topics = [f"aislemind/v1/{site}/workers/w{w}/pose" for w in range(n)]
    robot_topics = [f"uagv/v2/{manufacturer}/r{j}/visualization" for j in range(_hall.N_ROBOTS)]
    c = WireClient(host, port, client_id=f"{site}-gen")
    await c.connect()
    gc.collect()
    gc.freeze()  # no full collection pausing the load (as in the service)
    n_pose = n_robot = 0
    late = []
    t0 = time.perf_counter() + 0.05
    wall0 = time.time()
    cpu0 = time.process_time()
    events = [(s, phase, kind, j) for s in range(steps) for phase, kind, j in sched]
    i = 0
    while i < len(events):
        now = time.perf_counter()
        due = t0 + (events[i][0] + events[i][1]) / _hall.RATE
        if due > now:
            c.flush()
            await asyncio.sleep(due - now)
            continue
        late.append(now - due)
        while i < len(events):  # everything due now
            s, phase, kind, j = events[i]
            if t0 + (s + phase) / _hall.RATE > now:
                break
            i += 1
            if kind == 0:
                x, y = robots[s, j]
                c.publish_nowait(robot_topics[j], orjson.dumps({"agvPosition": {
                    "x": float(x), "y": float(y), "theta": 0.0, "mapId": "hall", "positionInitialized": True}}))
                n_robot += 1
            else:
                xy, th = walks[j]
                c.publish_nowait(pose_topics[j], orjson.dumps({
                    "timestamp": format_timestamp(time.time_ns() // 1000), "x": float(xy[s, 0]), "y": float(xy[s, 1]), "theta": float(th[s])}))
                n_pose += 1
        c.flush()
    elapsed = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    await asyncio.sleep(0.2)
    await c.disconnect()
    lt = np.array(late) * 1e3
    return {"poses": n_pose, "robots": n_robot, "elapsed": elapsed, "wall0": wall0,
            "late_p99_ms": float(np.percentile(lt, 99)) if len(lt) else 0.0, "cpu_s": cpu}


async def _receiver(host: str, port: int, site: str, out: str, shards: int = 1) -> dict:
    import orjson

    from aislemind.service import parse_timestamp
    from aislemind.service._wire import WireClient

    c = WireClient(host, port, client_id=f"{site}-recv")
    await c.connect()
    await c.subscribe([(f"aislemind/v1/{site}/workers/+/intention", 0), (f"aislemind/v1/{site}/service", 1),
                       (f"aislemind/v1/{site}/service/stats", 0)])
    gc.collect()
    gc.freeze()  # no full collection delaying receipts
    loop = asyncio.get_running_loop()
    commands: asyncio.Queue[str] = asyncio.Queue()
    loop.add_reader(sys.stdin.fileno(), lambda: commands.put_nowait(sys.stdin.readline().strip()))
    pose_us, lat_us = [], []
    by_shard: dict[str, dict] = {}  # the latest stats of each shard
    up: set[str] = set()

    async def consume():
        while True:
            batch = await c.next_batch()
            now = time.time_ns() // 1000  # the batch's receipt: late by the batch's parsing at most
            for m in batch:
                t = m.topic
                if t.endswith("/intention"):
                    us = parse_timestamp(orjson.loads(m.payload)["poseTimestamp"])
                    pose_us.append(us)
                    lat_us.append(now - us)
                elif t.endswith("/stats"):
                    st = orjson.loads(m.payload)
                    by_shard[st.get("shard", "1/1")] = st
                elif m.payload and len(up) < shards:
                    h = orjson.loads(m.payload)
                    if h.get("state") == "ONLINE":
                        up.add(h.get("shard", "1/1"))
                        if len(up) == shards:
                            print("online", flush=True)

    task = asyncio.create_task(consume())
    while True:
        cmd = await commands.get()
        if cmd.startswith("drain"):
            # until the service has counted every pose and we have every intention it sent,
            # in a stats message newer than that (or 10 s without progress: it fell behind)
            want = int(cmd.split()[1])
            seen, last_change = None, time.perf_counter()
            while time.perf_counter() - last_change < 10.0:
                await asyncio.sleep(0.2)
                stats = _merge(by_shard)
                counted = stats.get("messagesIn", {}).get("pose", 0)
                if len(by_shard) == shards and counted >= want and len(lat_us) >= stats.get("intentionsOut", 0):
                    break
                if (counted, len(lat_us)) != seen:
                    seen, last_change = (counted, len(lat_us)), time.perf_counter()
            print("drained", flush=True)
        elif cmd in ("stop", ""):
            break
    task.cancel()
    await c.disconnect()
    np.save(out, np.array([pose_us, lat_us], dtype=np.int64))
    return {"intentions": len(lat_us), "stats": _merge(by_shard), "shards": by_shard}


def _merge(by_shard: dict[str, dict]) -> dict:
    """The shards' stats as one service's: every shard reads every pose (the fewest counted is
    what reached all), intentions and errors add up, the engine times' medians averaged."""
    if not by_shard:
        return {}
    sts = list(by_shard.values())
    pose = min(st.get("messagesIn", {}).get("pose", 0) for st in sts)
    vis = min(st.get("messagesIn", {}).get("visualization", 0) for st in sts)
    rejected: dict = {}
    for st in sts:
        for k, v in (st.get("rejected") or {}).items():
            rejected[k] = rejected.get(k, 0) + v
    def pct(key: str) -> dict:
        eng = [st.get(key) or {} for st in sts]
        p50 = [e["p50"] for e in eng if e.get("p50") is not None]
        p99 = [e["p99"] for e in eng if e.get("p99") is not None]
        return {"p50": float(np.mean(p50)) if p50 else None, "p99": max(p99) if p99 else None}

    return {"messagesIn": {"pose": pose, "visualization": vis}, "intentionsOut": sum(st.get("intentionsOut", 0) for st in sts),
            "errors": sum(st.get("errors", 0) for st in sts), "rejected": rejected,
            "engineMs": pct("engineMs"), "engineUpdateMs": pct("engineUpdateMs")}


def _role(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--role", choices=["generator", "receiver"])
    ap.add_argument("--host")
    ap.add_argument("--port", type=int)
    ap.add_argument("--site")
    ap.add_argument("--manufacturer", default="bench")
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="")
    ap.add_argument("--shards", type=int, default=1)
    a = ap.parse_args(argv)
    if a.role == "generator":
        res = asyncio.run(_generator(a.host, a.port, a.site, a.manufacturer, a.workers, a.seconds, a.seed))
    else:
        res = asyncio.run(_receiver(a.host, a.port, a.site, a.out, a.shards))
    print(json.dumps(res), flush=True)
    return 0


# -- the orchestrator --------------------------------------------------------------------------
def offline_update_ms(files: tuple[Path, Path], n_walks: int = 3, steps: int = 600) -> dict:
    """Median ``Estimator.update`` time (ms) on the hall: the benchmark's worker walks, its robots
    moving at 10 Hz and applied to the distances before each update (as the service does), one
    estimator per walk; and the robots' ``PathDistances.update`` per frame."""
    import _hall

    from aislemind.estimation import Estimator, Params
    from aislemind.graph import build_graph, load_goals
    from aislemind.maps import load_map

    fp = load_map(files[0])
    goals = load_goals(files[1], fp.layout)
    params = Params()
    graph = build_graph(fp.grid, goals, node_spacing=params.node_spacing)
    template = Estimator(graph, params)
    net = _hall.AisleNet()
    walks = _hall.worker_walks(n_walks, steps, seed=99, net=net)
    robots = _hall.robot_walks(steps, seed=99, net=net)
    times, cut, updated = [], [], []
    for xy, th in walks:
        est = template.spawn()
        for s in range(steps):
            t0 = time.perf_counter()
            est.update_robots(robots[s])
            t1 = time.perf_counter()
            e = est.update(36000.0 + s / _hall.RATE, float(xy[s, 0]), float(xy[s, 1]), float(th[s]))
            t2 = time.perf_counter()
            times.append(t2 - t1)
            cut.append(t1 - t0)
            updated.append(e is not None)
    a = np.array(times[10:]) * 1e3
    u = a[np.array(updated[10:])]
    return {"update_ms": float(np.median(a)), "update_mean_ms": float(np.mean(a)), "update_p99_ms": float(np.percentile(a, 99)),
            "per_update_ms": float(np.median(u)), "per_update_p99_ms": float(np.percentile(u, 99)), "n_updated": len(u),
            "robots_ms": float(np.median(cut[10:]) * 1e3), "updates": len(a)}


def _python_role(role: str, **kw) -> subprocess.Popen:
    args = [sys.executable, str(Path(__file__).resolve()), "--role", role]
    for k, v in kw.items():
        args += [f"--{k}", str(v)]
    return subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, preexec_fn=_niced)


def one_run(host: str, port: int, files: tuple[Path, Path], n_workers: int, seconds: float, tmp: Path, shards: int = 1,
            broker_pid: int | None = None) -> dict:
    import psutil

    site = f"bench{uuid.uuid4().hex[:8]}"
    manufacturer = f"benchfleet{uuid.uuid4().hex[:6]}"
    serves = [subprocess.Popen(
        [str(EXE), "serve", "--map", str(files[0]), "--goals", str(files[1]), "--broker", f"mqtt://{host}:{port}",
         "--site", site, "--manufacturer", manufacturer, "--stats-interval", "1", "--quiet", "--worker-timeout", "600",
         "--shard", f"{i}/{shards}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_niced,
    ) for i in range(1, shards + 1)]
    lat_file = tmp / f"{site}.npy"
    recv = _python_role("receiver", host=host, port=port, site=site, out=lat_file, shards=shards)
    try:
        line = recv.stdout.readline()  # "online": the service is up (its retained health message)
        if line.strip() != "online":
            raise RuntimeError(f"service did not come up ({line!r})")
        procs = [psutil.Process(p.pid) for p in serves]
        time.sleep(1.0)

        def cpu_now() -> float:
            return sum(c.user + c.system for c in (p.cpu_times() for p in procs))

        others = [psutil.Process(recv.pid)] + ([psutil.Process(broker_pid)] if broker_pid else [])

        def cpu_of(p) -> float:
            c = p.cpu_times()
            return c.user + c.system

        def waited(pid: int) -> float:
            """Seconds the process's threads were runnable but waiting for a CPU (Linux schedstat; 0 elsewhere)."""
            total = 0.0
            try:
                for task in Path(f"/proc/{pid}/task").iterdir():
                    total += int((task / "schedstat").read_text().split()[1]) / 1e9
            except (OSError, ValueError, IndexError):
                pass
            return total

        def busy() -> float:  # CPU seconds the whole machine spent (every process)
            c = psutil.cpu_times()
            return c.user + c.nice + c.system + getattr(c, "irq", 0.0) + getattr(c, "softirq", 0.0) + getattr(c, "steal", 0.0)

        rss0 = sum(p.memory_info().rss for p in procs)
        cpu0, w0 = cpu_now(), time.perf_counter()
        others0 = [cpu_of(p) for p in others]
        busy0 = busy()
        wait0 = [waited(p.pid) for p in procs], waited(broker_pid) if broker_pid else 0.0
        gen = _python_role("generator", host=host, port=port, site=site, manufacturer=manufacturer,
                           workers=n_workers, seconds=seconds, seed=n_workers)
        g = json.loads(gen.communicate(timeout=seconds + 120)[0].strip().splitlines()[-1])
        recv.stdin.write(f"drain {g['poses']}\n")
        recv.stdin.flush()
        recv.stdout.readline()  # the service has caught up (or stopped making progress)
        cpu1, w1 = cpu_now(), time.perf_counter()
        others1 = [cpu_of(p) for p in others]
        busy1 = busy()
        wait1 = [waited(p.pid) for p in procs], waited(broker_pid) if broker_pid else 0.0
        rss1 = sum(p.memory_info().rss for p in procs)
        recv.stdin.write("stop\n")
        recv.stdin.flush()
        r = json.loads(recv.communicate(timeout=30)[0].strip().splitlines()[-1])
    finally:
        for serve in serves:
            serve.terminate()
        for serve in serves:
            try:
                serve.wait(20)
            except subprocess.TimeoutExpired:
                serve.kill()
        if recv.poll() is None:
            recv.kill()
    st = r["stats"]
    pose_us, lat_us = np.load(lat_file)
    keep = pose_us >= (g["wall0"] + WARMUP) * 1e6
    sec = ((pose_us - g["wall0"] * 1e6) // 1e6).astype(int)
    a = lat_us[keep] / 1e3 if keep.any() else np.array([np.nan])
    counted = st.get("messagesIn", {}).get("pose", 0)
    sent_out = st.get("intentionsOut", 0)
    cpu = cpu1 - cpu0
    window = w1 - w0
    return {
        "workers": n_workers, "shards": shards, "poses": g["poses"], "robot_msgs": g["robots"], "intentions": r["intentions"],
        "lost_in": g["poses"] - counted, "lost_out": sent_out - r["intentions"],
        "lost": (g["poses"] - counted) + (sent_out - r["intentions"]),
        "robots_counted": st.get("messagesIn", {}).get("visualization", 0),
        "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(np.max(a)),
        "msgs_per_s": (g["poses"] + g["robots"] + r["intentions"]) / g["elapsed"],
        "cpu_share": cpu / window, "cpu_per_worker_ms_per_s": cpu / window / n_workers * 1e3,
        "cpu_us_per_pose": cpu / max(1, g["poses"]) * 1e6,
        "mem_per_worker_kib": (rss1 - rss0) / n_workers / 1024,
        "engine_p50_ms": (st.get("engineMs") or {}).get("p50"), "engine_p99_ms": (st.get("engineMs") or {}).get("p99"),
        "engine_update_p50_ms": (st.get("engineUpdateMs") or {}).get("p50"),
        "engine_update_p99_ms": (st.get("engineUpdateMs") or {}).get("p99"),
        "receiver_cpu_share": (others1[0] - others0[0]) / window,
        "broker_cpu_share": (others1[1] - others0[1]) / window if broker_pid else None,
        "generator_cpu_share": g["cpu_s"] / g["elapsed"],
        # the rest of the machine in the same window: every process's CPU minus the service's, the broker's,
        # the receiver's and the generator's (its CPU over its own run, most of the window)
        # runnable but not running (waiting for a CPU), per second of the window
        "service_wait_ms_per_s": (sum(wait1[0]) - sum(wait0[0])) / window * 1e3,
        "broker_wait_ms_per_s": (wait1[1] - wait0[1]) / window * 1e3 if broker_pid else None,
        "foreign_cpu_share": max(0.0, (busy1 - busy0 - cpu - sum(b - a for a, b in zip(others0, others1)) - g["cpu_s"]) / (w1 - w0)),
        "gen_late_p99_ms": g["late_p99_ms"], "errors": st.get("errors"), "rejected": st.get("rejected"),
        "max_ms_by_second": [float(lat_us[sec == k].max() / 1e3) if (sec == k).any() else None
                             for k in range(int(seconds) + 1)] if len(lat_us) else [],
    }


def ok(r: dict) -> bool:
    return r["p99_ms"] <= P99_LIMIT_MS and r["lost"] == 0


def sweep(workers: list[int], seconds: float, shards: int = 1, fresh_broker: bool = False, every: bool = False,
          pause: float = 0.0) -> dict | None:
    """One run per N (``one_run``) on a Mosquitto of our own (one per N with ``fresh_broker``),
    until two N in a row fail (``every``: all of them), ``pause`` seconds idle before each."""
    import _hall

    tmp = Path(tempfile.mkdtemp(prefix="aislemind-bench-"))
    own = None
    mosquitto = bool(shutil.which("mosquitto") or Path("/usr/sbin/mosquitto").exists())
    try:
        if mosquitto:
            own = _OwnMosquitto(tmp)
            b = ("127.0.0.1", own.port)
        else:
            b = _shared_broker()
        if b is None:
            return None
        files = _hall.write_files(tmp)
        load0 = os.getloadavg()
        offline = offline_update_ms(files)
        rows = []
        for n in workers:
            if fresh_broker and own is not None and rows:
                own.stop()
                own = _OwnMosquitto(tmp)
                b = ("127.0.0.1", own.port)
            time.sleep(pause)
            r = one_run(*b, files, n, seconds, tmp, shards, broker_pid=own.proc.pid if own is not None else None)
            r["load"] = os.getloadavg()[0]
            rows.append(r)
            print(f"  N={n}: p99 {r['p99_ms']:.1f} ms, lost {r['lost']}, CPU {r['cpu_share']:.2f}, load {r['load']:.2f}", file=sys.stderr, flush=True)
            if not every and len(rows) >= 2 and not ok(rows[-1]) and not ok(rows[-2]):
                break  # two in a row: not one unlucky window on a shared machine
        return {"rows": rows, "offline": offline, "seconds": seconds, "shards": shards, "load_start": load0, "load_end": os.getloadavg(),
                "broker": ("own mosquitto (set_tcp_nodelay true)" + (", a fresh one per N" if fresh_broker else ", one for the sweep"))
                if own else f"{b[0]}:{b[1]}", "pause": pause}
    finally:
        if own is not None:
            own.stop()
        shutil.rmtree(tmp, ignore_errors=True)


def table(res: dict) -> str:
    rows, off = res["rows"], res["offline"]
    good = [r["workers"] for r in rows if ok(r)]
    head = ("| N | poses | lost (in + out) | p50 ms | p99 ms | msgs/s | service CPU (cores) | broker / generator / receiver CPU (cores) | other processes' CPU (cores) | service / broker waiting for a CPU (ms/s) | "
            "CPU per worker (ms/s) | CPU per pose (µs) | memory per worker (KiB) | engine ms per pose p50 / p99 | "
            "engine ms per update p50 / p99 | offline ms per update p50 / p99 | load avg |")
    out = [head, "|" + "---|" * 17]

    def ms(v):
        return "n/a" if v is None else f"{v:.3f}"

    def cores(v):
        return "n/a" if v is None else f"{v:.2f}"

    for r in rows:
        out.append(
            f"| {r['workers']} | {r['poses']} | {r['lost']} ({r['lost_in']} + {r['lost_out']}) | {r['p50_ms']:.2f} | "
            f"{r['p99_ms']:.2f} | {r['msgs_per_s']:.0f} | {r['cpu_share']:.2f} | "
            f"{cores(r.get('broker_cpu_share'))} / {cores(r.get('generator_cpu_share'))} / {cores(r.get('receiver_cpu_share'))} | "
            f"{cores(r.get('foreign_cpu_share'))} | {cores(r.get('service_wait_ms_per_s'))} / {cores(r.get('broker_wait_ms_per_s'))} | "
            f"{r['cpu_per_worker_ms_per_s']:.2f} | {r['cpu_us_per_pose']:.0f} | {r['mem_per_worker_kib']:.0f} | "
            f"{ms(r['engine_p50_ms'])} / {ms(r['engine_p99_ms'])} | {ms(r.get('engine_update_p50_ms'))} / {ms(r.get('engine_update_p99_ms'))} | "
            f"{off['per_update_ms']:.3f} / {off['per_update_p99_ms']:.3f} | {r['load']:.2f} |")
    best = max(good) if good else None
    notes = [
        "",
        f"- largest N with p99 <= {P99_LIMIT_MS:.0f} ms and nothing lost: **{best if best is not None else 'none'}** "
        f"(the sweep stops after two N in a row fail)",
        f"- {res['seconds']:.0f} s of load per N, {'a fresh `aislemind serve`' if res.get('shards', 1) == 1 else str(res['shards']) + ' fresh `aislemind serve --shard I/' + str(res['shards']) + '` processes (CPU and memory: their sums)'} per N; latency leaves out the first {WARMUP:.0f} s "
        "(every worker's estimator is created then); broker: " + res["broker"],
        "- engine ms: the service's own timer round each pose (estimator, predicted path, intention payload; "
        "robots applied before it, MQTT and JSON parsing outside it), over every pose and over the poses that updated the "
        "estimate (sent an intention; the default updates once the worker has walked 0.2 m: about half the poses at 10 Hz), "
        "the service's last 20 000 of each; CPU per pose is everything the service process spent "
        "(MQTT in and out, robots, stats) over the poses; broker, generator and receiver CPU in the same window, and every other process's on the machine (all CPU time minus these four); waiting for a CPU: the time the "
        "service's (the broker's) threads were runnable but not running (Linux schedstat), per second",
        f"- offline `Estimator.update` on the same hall and walks in this run (robots applied before, as the service does): "
        f"per update (the calls that returned an estimate, {off['n_updated']}) p50 {off['per_update_ms']:.3f} ms, p99 {off['per_update_p99_ms']:.3f} ms; "
        f"per call p50 {off['update_ms']:.3f} ms, mean {off['update_mean_ms']:.3f} ms, p99 {off['update_p99_ms']:.3f} ms over {off['updates']} calls; "
        f"robots' `PathDistances.update` per 10 Hz frame {off['robots_ms']:.3f} ms (once per robot message in the service)",
        ("- the broker, service, generator and receiver ran under SCHED_RR (real-time, priority 1): other work on the machine "
         "did not delay them (a diagnostic, not a deployment)" if res.get("realtime") else
         "- the broker, service, generator and receiver ran at niceness " + str(res["nice"]) + " (other work on the machine at 0 or niced)"
         if res.get("nice") is not None else "- the broker, service, generator and receiver ran at the niceness they inherited"),
        f"- load average (1 min) {res['load_start'][0]:.2f} at the start, {res['load_end'][0]:.2f} at the end "
        f"({os.cpu_count()} CPUs, shared with other work): the numbers move with it",
    ]
    return "\n".join(out + notes)


def run() -> list[dict]:
    """For benchmarks/run.py: the sweep N = 25, 50, 100, 200, 300, 500, 8 s each (about 3 minutes)."""
    res = sweep([25, 50, 100, 200, 300, 500, 700], 8.0)
    if res is None:
        return [{"section": SECTION, "case": "skipped", "metric": "no MQTT broker", "median": None, "unit": "", "note": "install mosquitto or set AISLEMIND_TEST_MQTT"}]
    return [{"section": SECTION, "markdown": table(res)}]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--role" in argv:
        return _role(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, nargs="+", default=[25, 50, 100, 200, 300, 500, 700])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--json", type=Path, help="also write the raw rows here")
    ap.add_argument("--shards", type=int, default=1, help="serve processes (--shard I/K each); CPU and memory are their sums")
    ap.add_argument("--fresh-broker", action="store_true", help="a fresh Mosquitto of our own for every N")
    ap.add_argument("--every", action="store_true", help="run every N given (not stopping after two failures)")
    ap.add_argument("--pause", type=float, default=0.0, help="seconds idle before each N")
    ap.add_argument("--nice", type=int, help="niceness of the broker, service, generator and receiver (e.g. -10, as root: "
                    "other work on a shared machine then takes the CPU only when they leave it)")
    ap.add_argument("--realtime", action="store_true", help="the broker, service, generator and receiver under SCHED_RR "
                    "(as root; a diagnostic: what the service does when other work on the machine never delays it)")
    args = ap.parse_args(argv)
    global NICE, REALTIME
    NICE, REALTIME = args.nice, args.realtime
    res = sweep(args.workers, args.seconds, args.shards, args.fresh_broker, args.every, args.pause)
    if res is not None:
        res["nice"], res["realtime"] = NICE, REALTIME
    if res is None:
        print("no MQTT broker (install mosquitto, or set AISLEMIND_TEST_MQTT / run one on 127.0.0.1:1883)")
        return 1
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    import shlex

    print(f"- command: `python {shlex.join([str(Path(sys.argv[0])), *argv])}` (from the repository root), "
          f"{time.strftime('%d %b %Y %H:%M UTC', time.gmtime())}\n")
    print(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
