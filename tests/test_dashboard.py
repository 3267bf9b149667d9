"""The dashboard of ``aislemind serve --http``: its API on a real broker, its WebSocket's
frame dropping, and the page itself in Debian's headless chromium driven by Playwright.

Each test uses a site of its own (``dash-test-<random>``) on the shared broker and clears
the retained messages it leaves. The browser tests skip, saying why, when chromium or
Playwright is missing.
"""

from __future__ import annotations

import asyncio
import json
import math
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

from _service import Probe, ServiceThread, clear_retained, unique  # noqa: E402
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
def lab1():
    return simulate("lab-1")


# ---- helpers --------------------------------------------------------------------------


class DashThread(ServiceThread):
    """A service and its dashboard on their own event loop in a thread (port picked by the OS)."""

    def __init__(self, engine: Engine, host: str, port: int, token: str | None = None, fps: float = 5.0, **settings) -> None:
        self.engine = engine
        self.settings = HttpSettings("127.0.0.1", 0, token, fps, **settings)
        self.url: str | None = None
        self.dash = None
        self._ready = threading.Event()
        super().__init__(engine, host, port, stats_interval=1.0)
        assert self._ready.wait(30), "dashboard did not start"
        assert self.error is None, self.error
        end = time.monotonic() + 30
        while not self.service.connected.is_set():
            assert time.monotonic() < end, "service did not connect"
            time.sleep(0.05)

    async def _serve(self) -> None:
        assert self._stop is not None
        self.dash = Dashboard(self.engine, self.service.broker, self.settings, self.service)
        self.dash.bind()
        self.url = self.dash.url
        self._ready.set()
        await asyncio.gather(self.service.run(self._stop), self.dash.run(self._stop))

    def _failed(self) -> None:
        self._ready.set()

    def stop(self) -> None:
        super().stop()
        assert not self.thread.is_alive()


def dashboard_url(proc: subprocess.Popen, timeout: float) -> str | None:
    """The URL a running ``serve --http`` / ``live-demo`` prints on stderr ("dashboard on URL"),
    or None when it ends or ``timeout`` seconds pass first."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            return None
        if "dashboard on " in line:
            return line.split("dashboard on ", 1)[1].strip()
    return None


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
        url = dashboard_url(proc, 60)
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
        # the live frame (workers serialised once per pose, cached) says what the API says
        for _ in range(2):
            frame = json.loads(dt.call(dt.dash._frame_text))
            snap = dt.call(dt.dash.snapshot)
            assert {w["id"]: w for w in frame["workers"]} == workers
            assert {k: v for k, v in frame.items() if k != "t"} == {k: v for k, v in snap.items() if k != "t"}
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
        assert_one_line_error(*http("PUT", base + "api/goals/" + "g" * 201, {"x": 13.8, "y": 13.5})[::2], 422, "goal id")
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
        n_out = sum(it["headerId"] for it in last.values())  # headerId counts each worker's intentions
        assert fams["aislemind_intentions"].samples[0].value == dt.call(lambda: eng.stats.intentions) == n_out
        assert fams["aislemind_workers"].samples[0].value == 3
        assert fams["aislemind_robots"].samples[0].value == 1
    finally:
        probe.close()
        dt.stop()
        clear_retained(broker.host, broker.port, retained_goal_topics(site, added) + [f"aislemind/v1/{site}/service"])
    assert dt.error is None, dt.error


@pytest.mark.serial  # measures rates and latency: run alone (see Makefile)
def _unread_websocket(port: int) -> socket.socket:
    """A raw socket with a small receive window (4 KiB), its ``/ws`` upgrade sent: a page that
    does not read (the caller reads what it wants, and closes it)."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a small window
    s.connect(("127.0.0.1", port))
    s.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
              b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
    return s


def test_slow_websocket_client_gets_dropped_frames_not_a_queue(broker, lab1):
    """200 workers at 2 Hz, 20 frames/s; one page reads every frame, one never reads. Once the
    kernel's socket buffers of the stalled one are full (a few MB), its frames are dropped: it
    holds at most one; the reader keeps getting ~fps frames and the service's latency stays low."""
    from websockets.sync.client import connect

    site = unique("dash-test-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port, fps=20.0)
    probe = Probe(broker.host, broker.port)
    ws_url = dt.url.replace("http://", "ws://") + "ws"
    stalled = _unread_websocket(dt.dash.settings.port)
    try:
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
        assert rate >= 8.0, f"the reading page got {rate:.1f} frames/s at fps 20"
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


# ---- the page in a real browser ---------------------------------------------------------

READ_PAGE = """() => ({
  workers: [...document.querySelectorAll('#workers .worker')].map((r) => ({
    id: r.dataset.id, header: r.dataset.header === '' ? null : Number(r.dataset.header), state: r.dataset.state,
    p: Object.fromEntries([...r.querySelectorAll('.seg')].map((s) => [s.dataset.k, Number(s.dataset.p)])),
  })),
  robots: [...document.querySelectorAll('#robots li')].map((li) => ({id: li.dataset.id, x: Number(li.dataset.x), y: Number(li.dataset.y)})),
  goals: [...document.querySelectorAll('#goals li')].map((li) => li.dataset.id),
  count: Number(document.getElementById('n-workers').textContent),
  drawn: window.dashboard.state.drawn,
  frames: window.dashboard.state.frames,
  renderMs: window.dashboard.state.renderMs,
})"""


class Recorder:
    """Everything a probe receives, with its arrival time (monotonic), read in a thread."""

    def __init__(self, probe: Probe) -> None:
        self.probe = probe
        self.intentions: dict[tuple[str, int], tuple[float, dict]] = {}
        self.robots: dict[str, list[tuple[float, float, float]]] = {}
        self.goals: dict[str, bytes] = {}
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        import queue

        while not self._stop.is_set():
            try:
                topic, payload, _ = self.probe.q.get(timeout=0.1)
            except queue.Empty:
                continue
            t = time.monotonic()
            with self.lock:
                if topic.endswith("/intention"):
                    doc = json.loads(payload)
                    self.intentions[(doc["workerId"], doc["headerId"])] = (t, doc)
                elif topic.endswith("/visualization"):
                    doc = json.loads(payload)
                    rid = f"{doc['manufacturer']}/{doc['serialNumber']}"
                    self.robots.setdefault(rid, []).append((t, doc["agvPosition"]["x"], doc["agvPosition"]["y"]))
                elif "/goals/" in topic:
                    self.goals[topic.rsplit("/", 1)[1]] = payload

    def wait_intention(self, wid: str, header: int, timeout: float = 1.0) -> dict:
        """The intention ``header`` of ``wid`` (waiting a little: the page and the probe race)."""
        end = time.monotonic() + timeout
        while True:
            with self.lock:
                got = self.intentions.get((wid, header))
            if got is not None:
                return got[1]
            assert time.monotonic() < end, f"the page shows intention {header} of {wid}, never published"
            time.sleep(0.01)

    def newest_header(self, wid: str, before: float) -> int | None:
        with self.lock:
            hs = [h for (w, h), (t, _) in self.intentions.items() if w == wid and t <= before]
        return max(hs) if hs else None

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(5)


def launch(p):
    return p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox", "--disable-gpu"])


def save_screenshot(page, tmp_path: Path, name: str) -> Path:
    """The page as a PNG in tmp_path, and in the folder ``AISLEMIND_DASHBOARD_SCREENSHOTS`` names
    when set (``=docs`` renews the README's pictures)."""
    shot = tmp_path / name
    page.screenshot(path=str(shot))
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    where = os.environ.get("AISLEMIND_DASHBOARD_SCREENSHOTS")
    if where:
        Path(where).mkdir(parents=True, exist_ok=True)
        (Path(where) / name).write_bytes(data)
    return shot


@pytest.mark.serial  # a browser beside the broker and the service: run alone (see Makefile)
@needs_browser
def test_page_shows_the_published_intentions_and_robots_and_adds_a_goal_by_click(broker, lab1, tmp_path):
    from playwright.sync_api import sync_playwright

    site = unique("dash-test-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port)
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/workers/+/intention", f"uagv/v2/{site}/+/visualization",
                                             f"aislemind/v1/{site}/goals/+"])
    rec = Recorder(probe)
    pub = subprocess.Popen([str(EXE), "publish", "lab-1", "--broker", broker.url, "--site", site, "--manufacturer", site,
                            "--worker-id", "w1", "--speed", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with sync_playwright() as p:
            browser = launch(p)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 720})
                errors: list[str] = []
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.goto(dt.url)
                page.wait_for_selector('#status[data-state="live"]', timeout=20_000)
                page.wait_for_selector('.worker[data-id="w1"]:not([data-header=""])', timeout=60_000)
                checked = 0
                for _ in range(25):
                    t = time.monotonic()
                    shown = page.evaluate(READ_PAGE)
                    assert shown["count"] == len(shown["workers"]) == shown["drawn"]["workers"] == 1
                    (w,) = shown["workers"]
                    it = rec.wait_intention("w1", w["header"])  # shown: one the service published
                    want = {**it["goals"], "unknown": it["unknown"], "irrational": it["irrational"]}
                    assert w["state"] == it["state"] and set(w["p"]) == set(want)
                    for k, v in want.items():
                        assert abs(w["p"][k] - v) <= 1e-4, (k, w["p"][k], v)
                    older = rec.newest_header("w1", t - 1.0)
                    assert older is None or w["header"] >= older, f"page {w['header']} is over a second behind {older}"
                    # robots: the ids published, each where it was at most a second ago
                    with rec.lock:
                        seen = {r: list(v) for r, v in rec.robots.items()}
                    settled = {r for r, v in seen.items() if v[0][0] <= t - 1.0}
                    ids = {r["id"] for r in shown["robots"]}
                    assert settled <= ids <= set(seen), (ids, set(seen))
                    for r in shown["robots"]:
                        hist = seen[r["id"]]
                        recent = [(x, y) for (tr, x, y) in hist if tr >= t - 1.0]
                        before = [(x, y) for (tr, x, y) in hist if tr < t - 1.0][-1:]
                        assert any(abs(r["x"] - x) < 1e-3 and abs(r["y"] - y) < 1e-3 for x, y in recent + before), r
                    assert shown["drawn"]["robots"] == len(shown["robots"]) >= 1
                    checked += 1
                    time.sleep(0.2)
                assert checked == 25
                # add a goal by clicking on the map
                page.click("#add-goal")
                page.fill("#goal-id", "clicked")
                box = page.locator("#map").bounding_box()
                sx, sy = page.evaluate("window.dashboard.worldToScreen(13.8, 13.5)")
                page.mouse.click(box["x"] + sx, box["y"] + sy)
                end = time.monotonic() + 30
                while True:
                    with rec.lock:
                        got = [d for (_, d) in rec.intentions.values() if "clicked" in d["goals"]]
                    if got:
                        break
                    assert time.monotonic() < end, "the clicked goal never reached the intentions"
                    time.sleep(0.1)
                goal = json.loads(rec.goals["clicked"])
                assert abs(goal["x"] - 13.8) < 0.1 and abs(goal["y"] - 13.5) < 0.1
                page.wait_for_selector('#goals li[data-id="clicked"]:not(.pending)', timeout=10_000)
                page.click('.worker[data-id="w1"]')
                page.wait_for_selector("#detail:not([hidden]) .bar", timeout=5_000)
                time.sleep(1.5)  # some history
                save_screenshot(page, tmp_path, "dashboard.png")
                # move it by dragging, then remove it with its x
                to = (11.0, 1.4)
                assert bool(eng.grid.is_free(np.array(to)))
                sx, sy = page.evaluate(f"window.dashboard.worldToScreen({goal['x']}, {goal['y']})")
                tx, ty = page.evaluate(f"window.dashboard.worldToScreen({to[0]}, {to[1]})")
                page.mouse.move(box["x"] + sx, box["y"] + sy)
                page.mouse.down()
                page.mouse.move(box["x"] + tx, box["y"] + ty, steps=5)
                page.mouse.up()
                end = time.monotonic() + 30
                while True:
                    with rec.lock:
                        moved = rec.goals["clicked"]
                    g = dt.call(lambda: eng.goals.get("clicked"))
                    if moved and abs(json.loads(moved)["x"] - to[0]) < 0.1 and g is not None and abs(g.x - to[0]) < 0.1:
                        break
                    assert time.monotonic() < end, "the dragged goal never moved in the engine"
                    time.sleep(0.1)
                page.click('#goals li[data-id="clicked"] button')
                end = time.monotonic() + 30
                while rec.goals["clicked"] != b"" or "clicked" in dt.call(lambda: dict(eng.goals)):
                    assert time.monotonic() < end, "the goal removed from the page stayed"
                    time.sleep(0.1)
                page.wait_for_function("!document.querySelector('#goals li[data-id=\"clicked\"]')", timeout=5_000)
                assert errors == []
            finally:
                browser.close()
    finally:
        if pub.poll() is None:
            pub.send_signal(signal.SIGINT)
            try:
                pub.wait(15)
            except subprocess.TimeoutExpired:
                pub.kill()
                pub.wait(5)
        rec.stop()
        probe.close()
        dt.stop()
        clear_retained(broker.host, broker.port, retained_goal_topics(site, ["clicked"]) + [f"aislemind/v1/{site}/service"]
                       + [f"uagv/v2/{site}/{r}/connection" for r in ("parked", "mobile")])


@pytest.mark.serial  # measures rates and latency: run alone (see Makefile)
@needs_browser
def test_page_with_200_workers(broker, lab1, tmp_path):
    from playwright.sync_api import sync_playwright

    site = unique("dash-test-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port, fps=5.0)
    probe = Probe(broker.host, broker.port)
    crowd = Crowd(probe, site, lab1, 200, hz=2.0)
    for serial, (x, y) in {"r1": (12.0, 11.0), "r2": (16.5, 13.6)}.items():
        probe.publish(f"uagv/v2/{site}/{serial}/visualization",
                      {"agvPosition": {"x": x, "y": y, "theta": 0.0, "mapId": "lab", "positionInitialized": True}})
    stop = threading.Event()

    def feed() -> None:
        while not stop.is_set():
            t0 = time.monotonic()
            crowd.tick()
            stop.wait(max(0.0, 0.5 - (time.monotonic() - t0)))

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        with sync_playwright() as p:
            browser = launch(p)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 720})
                errors: list[str] = []
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.goto(dt.url)
                page.wait_for_function("document.querySelectorAll('#workers .worker').length === 200", timeout=60_000)
                a = page.evaluate(READ_PAGE)
                t0 = time.monotonic()
                time.sleep(4.0)
                before = dt.call(lambda: {w: d["headerId"] for w, d in eng.latest.items()})
                b = page.evaluate(READ_PAGE)
                after = dt.call(lambda: {w: d["headerId"] for w, d in eng.latest.items()})
                rate = (b["frames"] - a["frames"]) / (time.monotonic() - t0)
                assert b["count"] == len(b["workers"]) == b["drawn"]["workers"] == 200
                assert sum(1 for w in b["workers"] if w["header"] is not None) == 200
                lat = dt.call(lambda: np.fromiter(eng.stats.latency, float))
                built = dt.call(lambda: dt.dash.frame_seconds / max(dt.dash.frames_built, 1))
                print(f"200 workers: page {rate:.1f} frames/s, render {b['renderMs']:.1f} ms, frame build {1e3 * built:.1f} ms, "
                      f"update latency p50 {1e3 * np.percentile(lat, 50):.1f} ms p99 {1e3 * np.percentile(lat, 99):.1f} ms")
                assert rate >= 3.0, rate  # of 5 frames/s (the 2 cores are shared with the feeder and the browser)
                assert b["renderMs"] < 100
                # each worker shown is at most a second (2 poses at 2 Hz) behind the service
                shown = {w["id"]: w["header"] for w in b["workers"]}
                behind = {w: (before[w], h, after[w]) for w, h in shown.items() if not before[w] - 2 <= h <= after[w]}
                assert not behind, behind
                assert b["drawn"]["robots"] == 2 and {r["id"] for r in b["robots"]} == {f"{site}/r1", f"{site}/r2"}
                page.click('.worker[data-id="c007"]')
                page.wait_for_selector("#detail:not([hidden]) .bar", timeout=5_000)
                time.sleep(2.0)
                save_screenshot(page, tmp_path, "dashboard-200.png")
                assert errors == []
            finally:
                browser.close()
    finally:
        stop.set()
        feeder.join(10)
        probe.close()
        dt.stop()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service"])


def test_import_aislemind_does_not_import_the_web_libraries():
    code = ("import sys, aislemind, aislemind.service, aislemind.cli, aislemind.service._http; "
            "print(sorted(m for m in ('fastapi', 'starlette', 'uvicorn', 'prometheus_client', 'playwright') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_live_demo_starts_the_dashboard_and_prints_its_url():
    proc = subprocess.Popen([str(EXE), "live-demo", "lab-1", "--speed", "0", "--site", unique("dash-test-"), "--keep-open"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 90
        url = dashboard_url(proc, 90)
        assert url is not None and url.startswith("http://127.0.0.1:"), proc.stderr.read() if proc.poll() is not None else url
        while time.monotonic() < end:
            line = proc.stdout.readline()
            assert line, "live-demo ended before the run finished"
            if line.startswith("live-demo: run finished"):
                break
        status, _, body = http("GET", url + "api/workers")
        (w,) = json.loads(body)
        assert status == 200 and w["id"] == "w1" and w["headerId"] > 100
        status, _, body = http("GET", url + "api/robots")
        assert status == 200 and len(json.loads(body)) >= 1
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0
        last = out.strip().splitlines()[-1]
        assert last.startswith("live-demo lab-1: 564 poses in, ")
        assert int(last.split(", ")[1].split()[0]) == w["headerId"]  # the page's worker had every intention
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def test_check_goal_refuses_what_the_service_would_refuse(lab1):
    from aislemind._errors import GoalError
    from aislemind.graph import Goal
    from aislemind.service._http import TooManyGoals
    from aislemind.service._mqtt import BrokerSettings

    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=unique("dash-test-")))
    dash = Dashboard(eng, BrokerSettings(), HttpSettings(port=0))
    assert dash.check_goal("dock", 13.8, 13.5) == (13.8, 13.5)
    assert dash.check_goal("d" * 200, 13.8, 13.5) == (13.8, 13.5)  # the ids MQTT and goals files take (64 until 25 Dec)
    with pytest.raises(GoalError, match="1-200 printable"):
        dash.check_goal("d" * 201, 13.8, 13.5)
    for gid, x, y, msg in [("unknown", 13.8, 13.5, "reserved"), ("a/b", 13.8, 13.5, "goal id"), ("", 13.8, 13.5, "goal id"),
                           ("tab\there", 13.8, 13.5, "goal id"), ("dock", math.nan, 13.5, "finite"),
                           ("dock", 10.0, 8.8, "off the map or inside an obstacle"), ("dock", -50.0, 1.0, "off the map")]:
        with pytest.raises(GoalError, match=msg):
            dash.check_goal(gid, x, y)
    eng.wanted = {f"g{i}": Goal(f"g{i}", 13.8, 13.5) for i in range(eng.params.max_goals)}
    with pytest.raises(TooManyGoals, match="at most"):
        dash.check_goal("one-more", 13.8, 13.5)
    assert dash.check_goal("g0", 14.0, 13.5) == (14.0, 13.5)  # moving one is fine


def test_the_token_is_checked_before_a_body_is_read_and_bodies_are_bounded(broker, lab1):
    """Without the token a request body is never read (401, not its size's worth of memory nor
    its JSON checked); a body over 64 KiB is refused unread (413), one that does not say its
    length too (411); a coordinate that is true or a string is no coordinate (422)."""
    import socket
    from urllib.parse import urlparse

    site, token = unique("dash-guard-"), "tok-" + unique()
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port, token=token)
    try:
        goal = dt.url + "api/goals/zz"
        assert_one_line_error(*http("PUT", goal, raw=b'{"x":1')[::2], 401, "token")  # not 422: no token, no parsing
        u = urlparse(dt.url)
        with socket.create_connection((u.hostname, u.port), timeout=10) as s:  # 400 MB announced, 16 bytes sent
            s.sendall(b"PUT /api/goals/zz HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                      b"Content-Length: 400000000\r\n\r\n{\"x\": 1, \"y\": 2}")
            head = s.recv(4096).decode()
        assert head.startswith("HTTP/1.1 401")
        assert_one_line_error(*http("PUT", goal, raw=b" " * 70_000, token=token)[::2], 413, "request body over 65536 bytes")
        for bad in ({"x": True, "y": False}, {"x": "7.2", "y": 4.4}):
            assert_one_line_error(*http("PUT", goal, body=bad, token=token)[::2], 422, "x: Input should be a valid number")
        with socket.create_connection((u.hostname, u.port), timeout=10) as s:
            s.sendall(b"PUT /api/goals/zz HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + token.encode()
                      + b"\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n10\r\n{\"x\": 4, \"y\": 1}\r\n0\r\n\r\n")
            head = s.recv(4096).decode()
        assert head.startswith("HTTP/1.1 411")
        # curl -d sends a form: said so (415), not a riddle about dictionaries
        req = urllib.request.Request(goal, data=b'{"x": 4, "y": 1}', method="PUT")
        req.add_header("Content-Type", "application/x-www-form-urlencoded")
        req.add_header("Authorization", f"Bearer {token}")
        try:
            urllib.request.urlopen(req, timeout=10)
            raise AssertionError("a form body was taken")
        except urllib.error.HTTPError as e:
            assert_one_line_error(e.code, e.read(), 415, "send the body as JSON (Content-Type: application/json)")
        assert "zz" not in eng.wanted
    finally:
        dt.stop()


def test_at_most_256_connections_are_served_at_once(broker, lab1):
    """Connections beyond 256 (idle ones included) get a 503; once they close, the dashboard answers."""
    import socket
    from urllib.parse import urlparse

    site = unique("dash-limit-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port)
    idle: list[socket.socket] = []
    try:
        u = urlparse(dt.url)
        assert http("GET", dt.url + "healthz")[0] == 200
        idle = [socket.create_connection((u.hostname, u.port), timeout=10) for _ in range(256)]
        time.sleep(0.5)  # the server has taken them all
        assert http("GET", dt.url + "healthz")[0] == 503
        for s in idle:
            s.close()
        idle = []
        end = time.monotonic() + 10
        while http("GET", dt.url + "healthz")[0] != 200:
            assert time.monotonic() < end, "the dashboard did not come back"
            time.sleep(0.1)
    finally:
        for s in idle:
            s.close()
        dt.stop()


def _closed_by_server(s: socket.socket, within: float) -> bool:
    """Whether the server closes ``s`` (EOF or reset) within ``within`` seconds (what it sends is read and dropped)."""
    s.settimeout(0.1)
    end = time.monotonic() + within
    while time.monotonic() < end:
        try:
            if s.recv(65536) == b"":
                return True
        except TimeoutError:
            continue
        except ConnectionError:
            return True
    return False


def test_half_sent_requests_are_closed_and_cannot_lock_the_dashboard_out(broker, lab1):
    """A connection that never finishes its request (headers cut short, or trickled a byte at a
    time, or a second request on a kept-alive connection cut short) is closed after
    ``request_timeout``; beyond ``max_connections`` a new one gets a one-line 503 at once; once
    the half-sent ones are gone, pages are served again. A request that is slow but whole in
    time, and a WebSocket open for longer than the timeout, are not cut."""
    from urllib.parse import urlparse

    from websockets.sync.client import connect

    site = unique("dash-slow-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port, request_timeout=1.5, max_connections=8)
    u = urlparse(dt.url)
    socks: list[socket.socket] = []
    try:
        with connect(dt.url.replace("http://", "ws://") + "ws", open_timeout=5) as page:
            # a request sent in two parts, 0.5 s apart: whole in time, served
            with socket.create_connection((u.hostname, u.port), timeout=10) as s:
                s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
                time.sleep(0.5)
                s.sendall(b"Connection: close\r\n\r\n")
                assert s.recv(4096).startswith(b"HTTP/1.1 200")
            with socket.create_connection((u.hostname, u.port), timeout=10) as trickle:  # a byte every 0.2 s
                t0, cut = time.monotonic(), False
                for ch in b"GET /healthz HTTP/1.1\r\nHost: xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx":
                    try:
                        trickle.sendall(bytes([ch]))
                    except OSError:
                        cut = True
                        break
                    time.sleep(0.2)
                assert cut or _closed_by_server(trickle, 1.0), "a trickled request was not cut off"
                assert time.monotonic() - t0 < 5.0
            opened = time.monotonic()
            for _ in range(5):  # headers never finished
                socks.append(socket.create_connection((u.hostname, u.port), timeout=10))
                socks[-1].sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
            socks.append(socket.create_connection((u.hostname, u.port), timeout=10))  # nothing sent at all
            kept = socket.create_connection((u.hostname, u.port), timeout=10)  # one whole request, then half of the next
            socks.append(kept)
            kept.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
            assert kept.recv(4096).startswith(b"HTTP/1.1 200")
            kept.sendall(b"GET /healthz HTTP/1.1\r\n")
            # 7 held + the page's WebSocket = 8: the next connection is refused at once, in one line
            with socket.create_connection((u.hostname, u.port), timeout=10) as s:
                s.settimeout(5)
                reply = s.recv(4096)
            head, _, body = reply.partition(b"\r\n\r\n")
            assert head.startswith(b"HTTP/1.1 503"), reply
            assert_one_line_error(503, body, 503, "too many connections (at most 8 at once)")
            for s in socks:
                assert _closed_by_server(s, 3.0), "a half-sent request's connection was kept"
            assert time.monotonic() - opened < 6.0
            assert http("GET", dt.url + "healthz")[0] == 200
            # the WebSocket, open all along (longer than the timeout), still gets frames
            assert json.loads(page.recv(timeout=5))["type"] == "frame"
        assert dt.dash.requests_timed_out >= 8
        assert dt.dash.connections_refused >= 1
        status, _, text = http("GET", dt.url + "metrics")
        assert status == 200
        assert 'aislemind_dashboard_connections_closed_total{reason="request_timeout"}' in text.decode()
    finally:
        for s in socks:
            s.close()
        dt.stop()


def test_head_is_answered_as_get_without_a_body(broker, lab1):
    """HEAD works wherever GET does (monitoring probes use it): the GET's status and headers, no body."""
    from urllib.parse import urlparse

    site = unique("dash-head-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port)
    try:
        for path in ("healthz", "api/workers", "", "api/map.png"):
            g_status, g_headers, g_body = http("GET", dt.url + path)
            h_status, h_headers, h_body = http("HEAD", dt.url + path)
            assert (h_status, h_body) == (g_status, b""), path
            assert h_headers.get("content-type") == g_headers.get("content-type"), path
            if path != "healthz":  # (its uptime changes length between the two requests)
                assert int(h_headers["content-length"]) == len(g_body), path
        assert http("HEAD", dt.url + "nothing-here")[0] == 404
        u = urlparse(dt.url)
        with socket.create_connection((u.hostname, u.port), timeout=10) as s:  # the connection stays usable after it
            s.sendall(b"HEAD /healthz HTTP/1.1\r\nHost: x\r\n\r\nGET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            data = b""
            while chunk := s.recv(65536):
                data += chunk
        assert data.count(b"HTTP/1.1 200") == 2 and data.rstrip().endswith(b"}")
    finally:
        dt.stop()


def _rss_mb() -> float:
    """This process's resident memory now, MB (not the peak: earlier tests may have set that)."""
    with open("/proc/self/status") as fh:
        return int(fh.read().split("VmRSS:")[1].split()[0]) / 1024


def test_a_websocket_that_pings_and_never_reads_is_cut_off(broker, lab1):
    """Pings from a client that reads nothing: the pongs would pile up in the service's memory
    (uvicorn writes each without looking); past 1 MiB unsent the connection is aborted, counted,
    and the dashboard serves on."""
    site = unique("dash-ping-")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    dt = DashThread(eng, broker.host, broker.port)
    s = _unread_websocket(dt.dash.settings.port)
    try:
        s.settimeout(10)
        assert s.recv(12) == b"HTTP/1.1 101"  # the handshake answered (and the socket not read after)
        ping = bytes([0x89, 0x80 | 125, 0, 0, 0, 0]) + b"p" * 125  # masked with a zero key: the payload as is
        before = _rss_mb()
        sent = 0
        try:
            for _ in range(400):  # up to 52 MB of pings; the server cuts the connection well before
                s.sendall(ping * 1000)
                sent += 1000
        except OSError:
            pass
        end = time.monotonic() + 10
        while dt.dash.websockets_aborted == 0:
            assert time.monotonic() < end, f"not cut off after {sent} pings"
            time.sleep(0.05)
        grown_mb = _rss_mb() - before
        assert grown_mb < 64, grown_mb  # (the test's process, now: the service runs in a thread of it)
        assert http("GET", dt.url + "healthz")[0] == 200
    finally:
        s.close()
        dt.stop()
