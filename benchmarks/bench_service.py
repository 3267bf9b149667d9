"""The live service under load: N workers at 10 Hz plus 24 robots at 10 Hz on the large hall.

``aislemind serve`` runs as its own process on a real broker (``AISLEMIND_TEST_MQTT`` or
127.0.0.1:1883; skipped when none listens). A load generator publishes every worker's
pose (the twin's large-24 worker walk, each worker offset in time) and the 24 robots'
VDA 5050 ``visualization`` messages at 10 Hz and receives the intentions. Per N: p99 latency
from pose publish to intention receipt, messages per second, lost poses (poses sent minus
poses the service counted), the service's CPU per worker (CPU seconds per second / N) and
memory per worker (RSS growth over the service with no worker / N), and the per-update engine
time beside the offline estimator's on the same walk, in the same run.

    .venv/bin/python benchmarks/bench_service.py --workers 25 50 100 200 --seconds 8
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np

HERE = Path(__file__).resolve().parent
EXE = Path(sys.executable).with_name("aislemind")


class _OwnMosquitto:
    """A Mosquitto of our own on a free port with ``set_tcp_nodelay true`` (as production
    should run it: without it Mosquitto holds small messages for the peer's delayed ACK)."""

    def __init__(self, tmp: Path) -> None:
        import shutil

        from aislemind.service._broker import free_port, port_in_use

        exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
        self.port = free_port()
        conf = tmp / "mosquitto.conf"
        conf.write_text(f"listener {self.port} 127.0.0.1\nallow_anonymous true\nset_tcp_nodelay true\n")
        self.proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(100):
            if port_in_use("127.0.0.1", self.port):
                return
            time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


def _broker() -> tuple[str, int] | None:
    from aislemind.service._broker import port_in_use

    url = os.environ.get("AISLEMIND_TEST_MQTT")
    if url:
        p = urlsplit(url)
        return p.hostname or "127.0.0.1", p.port or 1883
    return ("127.0.0.1", 1883) if port_in_use("127.0.0.1", 1883) else None


def _walks():
    from aislemind.twin import simulate

    r = simulate("large-24")
    return r


def offline_update_ms(result) -> float:
    """Median per-update time of the offline estimator on the walk (warm), milliseconds."""
    from aislemind.estimation import Estimator
    from aislemind.twin import estimator_graph

    est = Estimator(estimator_graph(result))
    track, frame, times = result.robots, -2, []
    for t, (x, y), th in zip(result.t, result.xy, result.theta):
        k = track.frame_index(float(t))
        rob = None
        if k != frame:
            frame, rob = k, track.at(float(t))
        t0 = time.perf_counter()
        est.update(float(t), float(x), float(y), float(th), rob)
        times.append(time.perf_counter() - t0)
    return float(np.median(times[10:]) * 1e3)


def one_run(host: str, port: int, result, n_workers: int, seconds: float) -> dict:
    import paho.mqtt.client as mqtt
    import psutil

    from aislemind.service._messages import format_timestamp

    site = f"bench{uuid.uuid4().hex[:8]}"
    serve = subprocess.Popen(
        [str(EXE), "serve", "--map", "large", "--broker", f"mqtt://{host}:{port}", "--site", site,
         "--stats-interval", "1", "--quiet", "--worker-timeout", "600"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    sent: dict[tuple[str, str], float] = {}
    lat: list[float] = []
    received = [0]
    stats: list[dict] = []
    online = threading.Event()

    def on_message(c, u, m):
        now = time.perf_counter()
        if m.topic.endswith("/intention"):
            d = json.loads(m.payload)
            t0 = sent.get((d["workerId"], d["poseTimestamp"]))
            if t0 is not None:
                lat.append(now - t0)
            received[0] += 1
        elif m.topic.endswith("/service/stats"):
            stats.append(json.loads(m.payload))
        elif m.topic.endswith("/service") and m.payload and json.loads(m.payload)["state"] == "ONLINE":
            online.set()

    sub = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"{site}-sub")
    sub.on_message = on_message
    sub.connect(host, port)
    sub.socket().setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sub.loop_start()
    sub.subscribe(f"aislemind/v1/{site}/#")
    pub = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"{site}-pub")
    pub.max_queued_messages_set(0)
    pub.connect(host, port)
    pub.socket().setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    pub.loop_start()
    try:
        if not online.wait(120):
            raise RuntimeError("service did not come up")
        proc = psutil.Process(serve.pid)
        time.sleep(1.0)
        rss0 = proc.memory_info().rss
        n = len(result.t)
        offsets = np.random.default_rng(0).integers(0, n, n_workers)
        track = result.robots
        base_us = time.time_ns() // 1000 // 1_000_000 * 1_000_000
        steps = int(seconds * 10)
        cpu0, wall0 = proc.cpu_times(), time.perf_counter()
        n_sent = n_robot = 0
        # every sender at its own phase within the 100 ms period (headsets and robots are not
        # synchronised): robot r at r/24 of the period, worker w at (w + 0.5)/N
        for s in range(steps):
            k = track.frame_index(float(result.t[s % n]))
            robots = list(zip(track.ids[k], track.frames[k]))
            sched = sorted([(j / max(1, len(robots)), 0, j) for j in range(len(robots))]
                           + [((w + 0.5) / n_workers, 1, w) for w in range(n_workers)])
            for phase, kind, j in sched:
                delay = wall0 + (s + phase) * 0.1 - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                if kind == 0:
                    rid, (x, y) = robots[j]
                    pub.publish(f"uagv/v2/bench/{rid}/visualization", json.dumps({
                        "agvPosition": {"x": float(x), "y": float(y), "theta": 0.0, "mapId": "large", "positionInitialized": True}}))
                    n_robot += 1
                    continue
                i = (offsets[j] + s) % n
                wid = f"w{j}"
                us = base_us + s * 100_000 + int(phase * 100_000)
                ts = format_timestamp(us)
                sent[(wid, ts)] = time.perf_counter()
                pub.publish(f"aislemind/v1/{site}/workers/{wid}/pose", json.dumps(
                    {"timestamp": ts, "x": float(result.xy[i, 0]), "y": float(result.xy[i, 1]), "theta": float(result.theta[i])}))
                n_sent += 1
        elapsed = time.perf_counter() - wall0
        cpu1 = proc.cpu_times()
        time.sleep(2.5)  # drain, and one more stats message
        rss1 = proc.memory_info().rss
        last = stats[-1] if stats else {}
        counted = last.get("messagesIn", {}).get("pose", 0)
        a = np.array(lat) * 1e3 if lat else np.array([np.nan])
        cpu = (cpu1.user + cpu1.system - cpu0.user - cpu0.system) / elapsed
        return {
            "workers": n_workers, "poses": n_sent, "robot_msgs": n_robot, "intentions": received[0],
            "lost": n_sent - counted, "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "msgs_per_s": (n_sent + n_robot + received[0]) / elapsed,
            "cpu_per_worker_ms_per_s": cpu / n_workers * 1e3, "cpu_total": cpu,
            "mem_per_worker_kib": (rss1 - rss0) / n_workers / 1024,
            "engine_p50_ms": (last.get("engineMs") or {}).get("p50"),
        }
    finally:
        serve.terminate()
        try:
            serve.wait(20)
        except subprocess.TimeoutExpired:
            serve.kill()
        for c in (pub, sub):
            c.publish(f"aislemind/v1/{site}/service", b"", qos=1, retain=True) if c is pub else None
            c.loop_stop()
            c.disconnect()


def table(rows: list[dict], offline_ms: float) -> str:
    head = "| N | poses | lost | p50 ms | p99 ms | msgs/s | CPU per worker (ms/s) | memory per worker (KiB) | engine ms/update | offline ms/update |"
    out = [head, "|" + "---|" * 10]
    for r in rows:
        out.append(f"| {r['workers']} | {r['poses']} | {r['lost']} | {r['p50_ms']:.2f} | {r['p99_ms']:.2f} | {r['msgs_per_s']:.0f} | "
                   f"{r['cpu_per_worker_ms_per_s']:.1f} | {r['mem_per_worker_kib']:.0f} | {r['engine_p50_ms'] or float('nan'):.3f} | {offline_ms:.3f} |")
    return "\n".join(out)


def sweep(workers: list[int], seconds: float) -> tuple[list[dict], float] | None:
    import shutil
    import tempfile

    own = None
    if shutil.which("mosquitto") or Path("/usr/sbin/mosquitto").exists():
        own = _OwnMosquitto(Path(tempfile.mkdtemp()))
        b = ("127.0.0.1", own.port)
    else:
        b = _broker()
    if b is None:
        return None
    try:
        return _sweep(b, workers, seconds)
    finally:
        if own is not None:
            own.stop()


def _sweep(b, workers: list[int], seconds: float) -> tuple[list[dict], float]:
    result = _walks()
    offline = offline_update_ms(result)
    rows = []
    for n in workers:
        r = one_run(*b, result, n, seconds)
        rows.append(r)
        if r["p99_ms"] > 50 or r["lost"] > 0:
            break
    return rows, offline


def run() -> list[dict]:
    """For benchmarks/run.py: a short sweep (N = 25, 50, 100), 5 s each."""
    res = sweep([25, 50, 100], 5.0)
    if res is None:
        return [{"section": "service", "case": "skipped", "metric": "no MQTT broker", "median": None, "unit": "", "note": "set AISLEMIND_TEST_MQTT"}]
    rows, offline = res
    out = []
    for r in rows:
        case = f"N={r['workers']} workers at 10 Hz + 24 robots"
        out += [
            {"section": "service", "case": case, "metric": "latency pose->intention", "median": r["p50_ms"], "p99": r["p99_ms"], "unit": "ms", "note": f"lost {r['lost']}"},
            {"section": "service", "case": case, "metric": "messages", "median": r["msgs_per_s"], "unit": "1/s"},
            {"section": "service", "case": case, "metric": "CPU per worker", "median": r["cpu_per_worker_ms_per_s"], "unit": "ms/s"},
            {"section": "service", "case": case, "metric": "memory per worker", "median": r["mem_per_worker_kib"], "unit": "KiB"},
            {"section": "service", "case": case, "metric": "engine update", "median": r["engine_p50_ms"], "unit": "ms", "note": f"offline {offline:.3f} ms"},
        ]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument("--seconds", type=float, default=8.0)
    args = ap.parse_args(argv)
    res = sweep(args.workers, args.seconds)
    if res is None:
        print("no MQTT broker (set AISLEMIND_TEST_MQTT or run Mosquitto on 127.0.0.1:1883)")
        return 1
    rows, offline = res
    print(table(rows, offline))
    return 0


if __name__ == "__main__":
    sys.exit(main())
