"""The dashboard of ``aislemind serve --http``: its API on a real broker, its WebSocket's
frame dropping, and the page itself in Debian's headless chromium driven by Playwright.

Each test uses a site of its own (``dash-test-<random>``) on the shared broker and clears
the retained messages it leaves. The browser tests skip, saying why, when chromium or
Playwright is missing.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi", reason="the dashboard needs the web extra (pip install 'aislemind[web]')")
pytest.importorskip("uvicorn", reason="the dashboard needs the web extra (pip install 'aislemind[web]')")
pytest.importorskip("prometheus_client", reason="the dashboard needs the web extra (pip install 'aislemind[web]')")

from _service import Probe, clear_retained, discover_broker, unique  # noqa: E402
from aislemind._errors import ParameterError  # noqa: E402
from aislemind.service import Engine, EngineConfig  # noqa: E402
from aislemind.service._http import Dashboard, HttpSettings, parse_http  # noqa: E402
from aislemind.service._messages import format_timestamp  # noqa: E402
from aislemind.twin import simulate  # noqa: E402

EXE = Path(sys.executable).with_name("aislemind")
CHROMIUM = "/usr/bin/chromium"
ROOT = Path(__file__).resolve().parents[1]


def _browser_missing() -> str | None:
    if not os.path.exists(CHROMIUM):
        return f"no {CHROMIUM}: Debian's chromium is not installed (apt-get install chromium chromium-driver)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install 'aislemind[web]')"
    return None


needs_browser = pytest.mark.skipif(_browser_missing() is not None, reason=_browser_missing() or "")


@pytest.fixture(scope="module")
def broker():
    info, emb = discover_broker()
    yield info
    if emb is not None:
        emb.stop()


@pytest.fixture(scope="module")
def lab1():
    return simulate("lab-1")


# ---- helpers --------------------------------------------------------------------------


class DashThread:
    """A service and its dashboard on their own event loop in a thread (port picked by the OS)."""

    def __init__(self, engine: Engine, host: str, port: int, token: str | None = None, fps: float = 5.0) -> None:
        from aislemind.service._mqtt import BrokerSettings, Service

        self.engine = engine
        self.service = Service(engine, BrokerSettings(host=host, port=port), stats_interval=1.0)
        self.settings = HttpSettings("127.0.0.1", 0, token, fps)
        self.url: str | None = None
        self.dash = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        assert self._ready.wait(30), "dashboard did not start"
        assert self.error is None, self.error
        end = time.monotonic() + 30
        while not self.service.connected.is_set():
            assert time.monotonic() < end, "service did not connect"
            time.sleep(0.05)

    def _run(self) -> None:
        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            self.dash = Dashboard(self.engine, self.service.broker, self.settings, self.service)
            self.dash.bind()
            self.url = self.dash.url
            self._ready.set()
            await asyncio.gather(self.service.run(self._stop), self.dash.run(self._stop))

        try:
            asyncio.run(main())
        except BaseException as exc:  # noqa: BLE001 - surfaced by the test
            self.error = exc
            self._ready.set()

    def call(self, fn):
        async def wrap():
            return fn()

        return asyncio.run_coroutine_threadsafe(wrap(), self._loop).result(10)

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None and self.thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(15)
        assert not self.thread.is_alive()


def http(method: str, url: str, body=None, token: str | None = None, raw: bytes | None = None, timeout: float = 10):
    """(status, headers, body bytes) of one request; never raises for an HTTP error status."""
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    if token is not None:
        req.add_header("Authorization", f"Bearer {token}")
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def assert_one_line_error(status: int, body: bytes, code: int, pattern: str) -> None:
    assert status == code, (status, body)
    text = body.decode()
    assert "\n" not in text.strip() and "Traceback" not in text
    doc = json.loads(text)
    assert list(doc) == ["error"] and pattern in doc["error"], doc


def pose(t_us: int, x: float, y: float, theta: float) -> dict:
    return {"timestamp": format_timestamp(t_us), "x": float(x), "y": float(y), "theta": float(theta), "mapId": "lab"}


def now_us() -> int:
    return time.time_ns() // 1_000_000 * 1000


class Crowd:
    """``n`` workers walking lab-1's simulated path (each shifted along it) as pose messages at ``hz``."""

    def __init__(self, probe: Probe, site: str, result, n: int, hz: float = 2.0) -> None:
        self.probe, self.site, self.n, self.hz = probe, site, n, hz
        self.xy, self.theta = np.asarray(result.xy), np.asarray(result.theta)
        self.step = 0
        self.t_us = now_us()

    def ids(self) -> list[str]:
        return [f"c{k:03d}" for k in range(self.n)]

    def tick(self) -> None:
        m = len(self.xy)
        self.t_us += round(1e6 / self.hz)
        for k, wid in enumerate(self.ids()):
            i = (self.step * 2 + 37 * k) % m
            self.probe.publish(f"aislemind/v1/{self.site}/workers/{wid}/pose", pose(self.t_us, *self.xy[i], self.theta[i]))
        self.step += 1

    def run(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            t0 = time.monotonic()
            self.tick()
            time.sleep(max(0.0, 1.0 / self.hz - (time.monotonic() - t0)))


def retained_goal_topics(site: str, ids) -> list[str]:
    return [f"aislemind/v1/{site}/goals/{g}" for g in ids]


# ---- settings and the command line ----------------------------------------------------


def test_parse_http_binds_loopback_unless_a_token_is_given(monkeypatch):
    monkeypatch.delenv("AISLEMIND_HTTP_TOKEN", raising=False)
    s = parse_http("127.0.0.1:8080")
    assert (s.host, s.port, s.token, s.loopback) == ("127.0.0.1", 8080, None, True)
    assert parse_http(":9000").host == "127.0.0.1" and parse_http("9000").port == 9000
    assert parse_http("[::1]:8080").host == "::1" and parse_http("localhost:1").loopback
    with pytest.raises(ParameterError, match="needs a token"):
        parse_http("0.0.0.0:8080")
    with pytest.raises(ParameterError, match="HOST:PORT"):
        parse_http("127.0.0.1:http")
    with pytest.raises(ParameterError, match="0..65535"):
        parse_http("127.0.0.1:70000")
    with pytest.raises(ParameterError, match="at least 8"):
        parse_http("0.0.0.0:8080", token="short")
    assert parse_http("0.0.0.0:8080", token="s3cret-token").token == "s3cret-token"
    monkeypatch.setenv("AISLEMIND_HTTP_TOKEN", "from-the-env")
    assert parse_http("0.0.0.0:8080").token == "from-the-env"


def test_serve_http_errors_are_one_line_at_startup(monkeypatch):
    from _cli import assert_one_line_error as one_line
    from _cli import run

    monkeypatch.delenv("AISLEMIND_HTTP_TOKEN", raising=False)
    one_line(run("serve", "--map", "lab", "--http", "0.0.0.0:8080", "--broker", "mqtt://127.0.0.1:1"), r"--http-token or AISLEMIND_HTTP_TOKEN")
    one_line(run("serve", "--map", "lab", "--http", "nowhere", "--broker", "mqtt://127.0.0.1:1"), "--http must be HOST:PORT")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        one_line(run("serve", "--map", "lab", "--http", f"127.0.0.1:{port}", "--broker", "mqtt://127.0.0.1:1"), "cannot listen")


def test_serve_cli_serves_the_dashboard_with_a_token(broker):
    site, token = unique("dash-test-"), "tok-" + unique()
    env = {**os.environ, "AISLEMIND_HTTP_TOKEN": token}
    proc = subprocess.Popen(
        [str(EXE), "serve", "--map", "lab", "--site", site, "--broker", broker.url, "--http", "127.0.0.1:0", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    try:
        url = None
        end = time.monotonic() + 60
        while url is None and time.monotonic() < end:
            line = proc.stderr.readline()
            if not line:
                break
            if "dashboard on " in line:
                url = line.split("dashboard on ", 1)[1].strip()
        assert url is not None, proc.stderr.read() if proc.poll() is not None else "no dashboard line"
        status, _, body = http("GET", url + "healthz")
        assert status in (200, 503) and json.loads(body)["site"] == site
        assert_one_line_error(*http("GET", url + "api/workers")[::2], 401, "token")
        assert_one_line_error(*http("GET", url + "api/workers", token="wrong-token")[::2], 401, "token")
        status, _, body = http("GET", url + "api/workers", token=token)
        assert (status, json.loads(body)) == (200, [])
        status, _, body = http("GET", url + f"api/goals?token={token}")
        assert status == 200 and {g["id"] for g in json.loads(body)} == {"R117", "R17", "R108"}
        status, headers, body = http("GET", url, token=None)
        assert status == 200 and b"dashboard.js" in body  # the page itself is open; it asks for the token
        from websockets.exceptions import InvalidStatus
        from websockets.sync.client import connect

        ws_url = url.replace("http://", "ws://") + "ws"
        with pytest.raises(InvalidStatus):
            connect(ws_url, open_timeout=5).close()
        with connect(f"{ws_url}?token={token}", open_timeout=5) as ws:
            frame = json.loads(ws.recv(timeout=5))
        assert frame["type"] == "frame" and frame["workers"] == [] and len(frame["goals"]) == 3
        proc.send_signal(signal.SIGTERM)
        out, errs = proc.communicate(timeout=30)
        assert proc.returncode == 0, errs
        assert out.strip().startswith("serve: ")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


# ---- the API on a live service ----------------------------------------------------------


def test_api_workers_robots_goals_metrics(broker, lab1):
    from prometheus_client.parser import text_string_to_metric_families

    site = unique("dash-test-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port)
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/#"])
    added = []
    try:
        base = dt.url
        status, _, body = http("GET", base + "healthz")
        assert status == 200 and json.loads(body)["mqtt"] == "connected"
        # a robot (VDA 5050 2.x visualization) and three workers
        probe.publish(f"uagv/v2/{site}/r9/visualization",
                      {"agvPosition": {"x": 12.0, "y": 11.0, "theta": 0.0, "mapId": "lab", "positionInitialized": True}})
        t = now_us()
        for k in range(3):
            wid = f"w{k}"
            for i in range(4):
                j = 40 * k + 3 * i
                probe.publish(f"aislemind/v1/{site}/workers/{wid}/pose", pose(t + i * 100_000, *lab1.xy[j], lab1.theta[j]))
        last = {}
        end = time.monotonic() + 20
        final = format_timestamp(t + 300_000)
        while len(last) < 3 or any(v["poseTimestamp"] != final for v in last.values()):
            _, p, _ = probe.wait_for(lambda tp, p, r: tp.endswith("/intention"), max(0.1, end - time.monotonic()))
            doc = json.loads(p)
            last[doc["workerId"]] = doc
        time.sleep(0.1)
        status, _, body = http("GET", base + "api/workers")
        workers = {w["id"]: w for w in json.loads(body)}
        assert status == 200 and set(workers) == {"w0", "w1", "w2"}
        for wid, it in last.items():
            w = workers[wid]
            assert w["headerId"] == it["headerId"] and w["state"] == it["state"]
            for g, p in it["goals"].items():
                assert abs(w["p"][g] - p) <= 5e-5
            assert abs(w["p"]["unknown"] - it["unknown"]) <= 5e-5
            assert len(w["path"]) == len(it["predictedPath"])
            j = 40 * int(wid[1:]) + 9
            assert (w["x"], w["y"]) == (round(lab1.xy[j][0], 3), round(lab1.xy[j][1], 3))
        status, _, body = http("GET", base + "api/workers/w1")
        assert status == 200 and json.loads(body)["id"] == "w1"
        assert_one_line_error(*http("GET", base + "api/workers/nobody")[::2], 404, "no worker")
        status, _, body = http("GET", base + "api/robots")
        assert json.loads(body) == [{"id": f"{site}/r9", "x": 12.0, "y": 11.0, "offline": False}]

        # goals: PUT publishes the retained message, the engine reads it back, the estimators take it
        status, _, body = http("PUT", base + "api/goals/dock", {"x": 13.8, "y": 13.5})
        added.append("dock")
        assert status == 202, body
        assert json.loads(body)["topic"] == f"aislemind/v1/{site}/goals/dock"
        _, p, retained = probe.wait_for(lambda tp, p, r: tp.endswith("/goals/dock"), 10)
        assert json.loads(p) == {"x": 13.8, "y": 13.5}
        end = time.monotonic() + 30
        while "dock" not in dt.call(lambda: dict(eng.goals)):
            assert time.monotonic() < end, "goal never installed"
            time.sleep(0.05)
        status, _, body = http("GET", base + "api/goals/dock")
        assert (status, json.loads(body)) == (200, {"id": "dock", "x": 13.8, "y": 13.5, "applied": True})
        # a fresh subscriber (another instance) gets it retained
        other = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/goals/+"])
        try:
            _, p, retained = other.wait_for(lambda tp, p, r: tp.endswith("/goals/dock"), 10)
            assert retained and json.loads(p)["x"] == 13.8
        finally:
            other.close()
        # move it
        status, _, _ = http("PUT", base + "api/goals/dock", {"x": 14.0, "y": 13.5})
        assert status == 202
        status, _, body = http("GET", base + "api/goals/dock")
        assert json.loads(body)["x"] == 14.0
        # remove it: an empty retained payload
        status, _, body = http("DELETE", base + "api/goals/dock")
        assert status == 202 and json.loads(body)["removed"] is True
        probe.wait_for(lambda tp, p, r: tp.endswith("/goals/dock") and p == b"", 10)
        assert_one_line_error(*http("GET", base + "api/goals/dock")[::2], 404, "no goal 'dock'")

        # bad input: 4xx, one line of JSON
        assert_one_line_error(*http("PUT", base + "api/goals/g1", raw=b"{not json")[::2], 422, "JSON")
        assert_one_line_error(*http("PUT", base + "api/goals/g1", {"x": "a", "y": 1})[::2], 422, "x:")
        assert_one_line_error(*http("PUT", base + "api/goals/g1", {"x": 1})[::2], 422, "y:")
        assert_one_line_error(*http("PUT", base + "api/goals/g1", {"x": 1, "y": 2, "z": 3})[::2], 422, "z:")
        assert_one_line_error(*http("PUT", base + "api/goals/g1", {"x": 1000, "y": 1})[::2], 422, "off the map")
        assert_one_line_error(*http("PUT", base + "api/goals/g1", raw=b'{"x": NaN, "y": 1}')[::2], 422, "")
        assert_one_line_error(*http("PUT", base + "api/goals/unknown", {"x": 13.8, "y": 13.5})[::2], 422, "reserved")
        assert_one_line_error(*http("PUT", base + "api/goals/a%2Bb", {"x": 13.8, "y": 13.5})[::2], 422, "goal id")
        assert_one_line_error(*http("PUT", base + "api/goals/" + "g" * 65, {"x": 13.8, "y": 13.5})[::2], 422, "goal id")
        assert_one_line_error(*http("DELETE", base + "api/goals/nope")[::2], 404, "no goal")
        assert_one_line_error(*http("POST", base + "api/goals/g1", {"x": 1, "y": 1})[::2], 405, "method not allowed")
        assert_one_line_error(*http("GET", base + "api/nothing")[::2], 404, "not found")
        assert "g1" not in dt.call(lambda: dict(eng.wanted))

        # metrics: Prometheus text with the engine's counters
        status, headers, body = http("GET", base + "metrics")
        assert status == 200 and headers["content-type"].startswith("text/plain")
        fams = {f.name: f for f in text_string_to_metric_families(body.decode())}
        pose_in = [s.value for s in fams["aislemind_messages_in"].samples if s.labels.get("kind") == "pose"]
        assert pose_in == [12.0]
        assert fams["aislemind_intentions"].samples[0].value == dt.call(lambda: eng.stats.intentions) == 9  # the first pose of each worker gives none
        assert fams["aislemind_workers"].samples[0].value == 3
        assert fams["aislemind_robots"].samples[0].value == 1
    finally:
        probe.close()
        dt.stop()
        clear_retained(broker.host, broker.port, retained_goal_topics(site, added) + [f"aislemind/v1/{site}/service"])
    assert dt.error is None, dt.error


def test_slow_websocket_client_gets_dropped_frames_not_a_queue(broker, lab1):
    """200 workers at 2 Hz, 20 frames/s; one page reads every frame, one never reads. Once the
    kernel's socket buffers of the stalled one are full (a few MB), its frames are dropped: it
    holds at most one; the reader keeps getting ~fps frames and the service's latency stays low."""
    from websockets.sync.client import connect

    site = unique("dash-test-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site))
    dt = DashThread(eng, broker.host, broker.port, fps=20.0)
    probe = Probe(broker.host, broker.port)
    ws_url = dt.url.replace("http://", "ws://") + "ws"
    stalled = socket.socket()
    try:
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a small window
        stalled.connect(("127.0.0.1", dt.dash.settings.port))
        stalled.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                        b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
        crowd = Crowd(probe, site, lab1, 200, hz=2.0)
        crowd.run(3.0)  # warm up: 200 workers known
        got = []
        with connect(ws_url, open_timeout=5, max_size=None) as reader:
            t0 = time.monotonic()
            stop = threading.Event()
            feeder = threading.Thread(target=lambda: [crowd.tick() or time.sleep(0.5) for _ in iter(lambda: stop.is_set(), True)])
            feeder.start()
            try:
                while time.monotonic() - t0 < 6.0:
                    got.append(json.loads(reader.recv(timeout=5)))
            finally:
                stop.set()
                feeder.join(10)
            elapsed = time.monotonic() - t0
        assert len(got[-1]["workers"]) == 200
        rate = len(got) / elapsed
        assert rate >= 12.0, f"the reading page got {rate:.1f} frames/s at fps 20"
        clients = dt.call(lambda: [(c.sent, c.dropped, c.frame is not None) for c in dt.dash.clients])
        print(f"frame {len(json.dumps(got[-1]))} bytes, reader {rate:.1f} frames/s, stalled (sent, dropped, pending): {clients}")
        assert len(clients) == 1  # the reader has gone, the stalled page is still there
        sent, dropped, _ = clients[0]
        assert dropped >= 0.3 * (sent + dropped), clients
        lat = dt.call(lambda: np.fromiter(eng.stats.latency, float)[-2000:])
        assert np.percentile(lat, 99) < 0.5, np.percentile(lat, 99)
    finally:
        stalled.close()
        probe.close()
        dt.stop()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service"])
