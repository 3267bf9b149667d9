"""The dashboard of ``aislemind serve --http HOST:PORT``: a web page, a JSON API and a WebSocket.

FastAPI (Starlette) under uvicorn, run inside the service's own asyncio loop, so every
handler reads the :class:`~aislemind.service.Engine` between two MQTT messages and needs
no lock. Nothing here is imported by ``import aislemind``: the web libraries (the ``web``
extra) are imported when a dashboard is built.

Live frames. A snapshot of the site (workers, robots, goals, cut edges) is built and
serialised once per tick (``fps`` per second, only while a page is open) and offered to
every WebSocket client. Each client holds at most one frame: a frame not yet sent when the
next one comes is dropped (counted), and the send waits on the socket's own flow control,
so a slow tab costs the service one pending frame, never a queue.

Goals. ``PUT /api/goals/{id}`` and ``DELETE /api/goals/{id}`` do not touch the engine:
they publish the retained goal message ``aislemind/v1/SITE/goals/ID`` (an empty payload
removes it), which every instance of the site, this one included, reads.

Security. Loopback by default. A token (``--http-token`` or ``AISLEMIND_HTTP_TOKEN``) is
required to bind any other address; when set, the API, ``/metrics`` and the WebSocket want
it as ``Authorization: Bearer TOKEN`` or ``?token=TOKEN``. The page and ``/healthz`` are
open (the page holds no data; it asks for the token).
"""

import asyncio
import contextlib
import hmac
import io
import ipaddress
import json
import logging
import math
import os
import socket
import time
from dataclasses import dataclass, field, replace
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np

from .._errors import GoalError, ParameterError
from .._validation import MAX_ID, cut, good_id
from ._messages import RESERVED_GOAL_IDS

if TYPE_CHECKING:
    import uvicorn

    from ..estimation import Estimator
    from ._engine import Engine
    from ._mqtt import BrokerSettings, Service

__all__ = ["TOKEN_ENV", "Dashboard", "HttpSettings", "listen", "parse_http", "serve_with_dashboard", "web_available"]

log = logging.getLogger("aislemind.service")

TOKEN_ENV = "AISLEMIND_HTTP_TOKEN"


@dataclass(frozen=True)
class HttpSettings:
    """Where the dashboard listens.

    Attributes
    ----------
    host : str
        Address to bind (``127.0.0.1`` by default; anything else needs ``token``).
    port : int
        TCP port (0: the OS picks one; :attr:`Dashboard.url` then tells which).
    token : str or None
        Bearer token required on the API, ``/metrics`` and the WebSocket.
    fps : float
        Live frames per second sent to each page.
    request_timeout : float
        Seconds a connection has to send a whole request (headers and body), from when it
        opens or its last response was sent; slower, it is closed.
    max_connections : int
        Connections open at once (WebSockets included); a new one beyond them is answered
        503 and closed at once.
    sock : socket.socket or None
        A listening socket already bound to ``host:port`` (see :func:`listen`).
    """

    host: str = "127.0.0.1"
    port: int = 8080
    token: str | None = None
    fps: float = 5.0
    request_timeout: float = 10.0
    max_connections: int = 256
    sock: socket.socket | None = field(default=None, repr=False, compare=False)

    @property
    def loopback(self) -> bool:
        return _is_loopback(self.host)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def parse_http(text: str, token: str | None = None, fps: float = 5.0) -> HttpSettings:
    """``HOST:PORT`` (or ``:PORT``, ``PORT``; IPv6 as ``[::1]:PORT``) as :class:`HttpSettings`.

    Parameters
    ----------
    text : str
        The ``--http`` value.
    token : str, optional
        ``--http-token``; None reads ``AISLEMIND_HTTP_TOKEN``.
    fps : float
        Live frames per second.

    Raises
    ------
    ParameterError
        A malformed address, or a non-loopback address without a token.
    """
    if token is None:
        token = os.environ.get(TOKEN_ENV) or None
    raw = text.strip()
    host, sep, port_s = raw.rpartition(":")
    if not sep:
        host, port_s = "", raw
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        raise ParameterError(f"--http must be HOST:PORT, e.g. 127.0.0.1:8080 (got {text!r})") from None
    if not 0 <= port <= 65535:
        raise ParameterError(f"--http: port must be 0..65535 (got {port})")
    if not (math.isfinite(fps) and 0 < fps <= 30):
        raise ParameterError(f"--http-fps must be in (0, 30] (got {fps})")
    if token is not None and (not token.strip() or len(token) < 8):
        raise ParameterError("--http-token must be at least 8 characters")
    settings = HttpSettings(host, port, token, fps)
    if not settings.loopback and token is None:
        raise ParameterError(
            f"--http {text}: binding beyond loopback needs a token (--http-token or {TOKEN_ENV})"
        )
    return settings


def listen(settings: HttpSettings, any_port: bool = False) -> HttpSettings:
    """``settings`` with a socket bound and listening, so that a taken port is a one-line
    error before the service starts.

    Parameters
    ----------
    settings : HttpSettings
    any_port : bool
        When the port is taken, listen on one the OS picks instead (``live-demo``).

    Raises
    ------
    ParameterError
        The address cannot be bound (taken, not an address of this machine, ...).
    """
    if settings.sock is not None:
        return settings
    host = settings.host
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    ports = [settings.port, 0] if any_port and settings.port != 0 else [settings.port]
    for k, port in enumerate(ports):
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            if k + 1 < len(ports):
                continue
            raise ParameterError(f"--http {host}:{settings.port}: cannot listen ({exc.strerror or exc})") from None
        sock.listen(128)
        sock.setblocking(False)
        return replace(settings, port=int(sock.getsockname()[1]), sock=sock)
    raise AssertionError("unreachable")  # pragma: no cover


def web_available() -> bool:
    """Whether the dashboard can run: the ``web`` extra is installed.

    Returns
    -------
    bool
        True when FastAPI, uvicorn and prometheus-client import.
    """
    try:
        import fastapi  # noqa: F401
        import prometheus_client  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError:
        return False
    return True


def _need_web() -> None:
    if not web_available():
        raise ParameterError("--http needs the web extra: pip install 'aislemind[web]'")


class _Client:
    """One WebSocket page: at most one frame waiting."""

    __slots__ = ("frame", "ready", "sent", "dropped")

    def __init__(self) -> None:
        self.frame: str | None = None
        self.ready = asyncio.Event()
        self.sent = 0
        self.dropped = 0

    def offer(self, frame: str) -> bool:
        """Hold ``frame`` for sending; returns False when it replaced one not yet sent."""
        replaced = self.frame is not None
        self.frame = frame
        self.ready.set()
        return not replaced


def _r(v: float, nd: int = 3) -> float:
    return round(float(v), nd)


def map_png(engine: "Engine") -> bytes:
    """The floorplan as a PNG, one pixel per cell, north up (row 0 of the grid at the bottom):
    free floor white, obstacles dark grey, unknown cells light grey."""
    from PIL import Image

    grid = engine.grid
    img = np.full(grid.shape, 70, np.uint8)
    if grid.unknown is not None:
        img[grid.unknown] = 190
    img[grid.free] = 255
    buf = io.BytesIO()
    Image.fromarray(img[::-1]).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def map_info(engine: "Engine", version: int) -> dict:
    """The static part of the page: the grid's geometry and the Voronoi graph (world metres)."""
    from ._path import thin

    g = engine.template.graph
    grid = engine.grid
    rows, cols = grid.shape
    tol = grid.resolution
    edges = []
    for poly in g.edge_polylines:
        pts = np.ascontiguousarray(poly, dtype=np.float64)
        if len(pts) > 2:
            pts = pts[thin(grid, pts, tol)]
        edges.append([[_r(x, 2), _r(y, 2)] for x, y in pts])
    return {
        "site": engine.config.site,
        "version": version,
        "rows": rows,
        "cols": cols,
        "resolution": grid.resolution,
        "origin": list(grid.origin),
        "robotRadius": engine.params.robot_radius,
        "nodes": [[_r(x, 2), _r(y, 2), k] for (x, y), k in zip(g.node_xy, g.node_kind)],
        "edges": edges,
    }


def worker_view(engine: "Engine", wid: str) -> dict:
    """One worker as the page and ``GET /api/workers`` show it: position, heading and the
    last intention (state, probabilities, predicted path), or nulls before the first one."""
    w = engine.workers[wid]
    est = w.est
    xy = est.position
    heading = est.heading
    it = engine.latest.get(wid)
    probs = None
    if it is not None:
        probs = {g: _r(p, 4) for g, p in it["goals"].items()}
        probs["unknown"] = _r(it["unknown"], 4)
        probs["irrational"] = _r(it["irrational"], 4)
    return {
        "id": wid,
        "x": None if xy is None else _r(xy[0]),
        "y": None if xy is None else _r(xy[1]),
        "heading": None if heading is None or not math.isfinite(heading) else _r(heading),
        "state": None if it is None else it["state"],
        "p": probs,
        "headerId": None if it is None else it["headerId"],
        "poseTimestamp": None if it is None else it["poseTimestamp"],
        "path": [] if it is None else [[_r(q["x"], 2), _r(q["y"], 2)] for q in it["predictedPath"]],
    }


def robots_view(engine: "Engine") -> list[dict]:
    """The robots now in force: id (``manufacturer/serialNumber``), position, offline flag."""
    return [
        {"id": rid, "x": _r(r.xy[0]), "y": _r(r.xy[1]), "offline": r.offline_since is not None}
        for rid, r in engine.robots.items()
    ]


def goals_view(engine: "Engine") -> list[dict]:
    """The goals asked for (the retained goal messages read), each with ``applied``: whether
    the estimators already use it at that position."""
    out = []
    for gid, g in engine.wanted.items():
        cur = engine.goals.get(gid)
        out.append({"id": gid, "x": _r(g.x), "y": _r(g.y), "applied": cur is not None and (cur.x, cur.y) == (g.x, g.y)})
    return out


class Dashboard:
    """The web page, API and WebSocket of one service.

    Parameters
    ----------
    engine : Engine
        The service's engine (read on the loop the dashboard runs on).
    broker : BrokerSettings
        Where goal changes are published.
    settings : HttpSettings
    service : Service, optional
        For ``/healthz`` (MQTT connected or not) and the reconnect count.
    """

    def __init__(self, engine: "Engine", broker: "BrokerSettings", settings: HttpSettings, service: "Service | None" = None) -> None:
        _need_web()
        self.engine = engine
        self.broker = broker
        self.settings = settings
        self.service = service
        self.clients: set[_Client] = set()
        self.frames_built = 0
        self.frames_sent = 0
        self.frames_dropped = 0
        self.frame_seconds = 0.0
        self.connections_refused = 0  # beyond max_connections: 503 at once
        self.requests_timed_out = 0  # no whole request within request_timeout: closed
        self.websockets_aborted = 0  # a WebSocket that would not read the pongs it asked for
        self.frame_bytes = 0  # size of the last live frame (one may be in a socket's output)
        self._graph_version = 0
        self._template: Estimator | None = None
        self._png: bytes | None = None
        self._map: dict | None = None
        self._server: uvicorn.Server | None = None
        self._sock: socket.socket | None = None
        self._port: int | None = None
        self._wcache: dict[str, tuple[tuple, str]] = {}  # worker id: ((last pose, headerId), its JSON)
        self.app = self._build_app()

    # -- state -----------------------------------------------------------------------
    @property
    def url(self) -> str:
        """``http://HOST:PORT/`` once bound (the port the OS picked for port 0)."""
        host, port = self.settings.host, self._port or self.settings.port
        shown = f"[{host}]" if ":" in host else host
        return f"http://{shown}:{port}/"

    def graph_version(self) -> int:
        """A number that changes whenever the engine installs a new template (goal set)."""
        if self.engine.template is not self._template:
            self._template = self.engine.template
            self._graph_version += 1
            self._map = None
        return self._graph_version

    def snapshot(self) -> dict:
        """One live frame: every worker, robot and goal, and the edges robots cut."""
        eng = self.engine
        version = self.graph_version()
        blocked = eng.template.distances.blocked
        return {
            "type": "frame",
            "t": time.time(),
            "graphVersion": version,
            "workers": [worker_view(eng, wid) for wid in eng.workers],
            "robots": robots_view(eng),
            "goals": goals_view(eng),
            "cut": [] if blocked is None else np.flatnonzero(blocked).tolist(),
            "intentionsOut": eng.stats.intentions,
            "fps": self.settings.fps,
        }

    def _frame_text(self) -> str:
        """:meth:`snapshot` as JSON text. Each worker's part is serialised once per pose (kept
        until the worker's next pose or intention), so a frame costs little more than a join."""
        t0 = time.perf_counter()
        eng = self.engine
        dump = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode
        cache, parts = self._wcache, []
        for wid, w in eng.workers.items():
            it = eng.latest.get(wid)
            key = (w.last_us, None if it is None else it["headerId"])
            hit = cache.get(wid)
            if hit is None or hit[0] != key:
                hit = (key, dump(worker_view(eng, wid)))
                cache[wid] = hit
            parts.append(hit[1])
        if len(cache) > len(eng.workers):
            for wid in [k for k in cache if k not in eng.workers]:
                del cache[wid]
        blocked = eng.template.distances.blocked
        rest = {
            "type": "frame",
            "t": time.time(),
            "graphVersion": self.graph_version(),
            "robots": robots_view(eng),
            "goals": goals_view(eng),
            "cut": [] if blocked is None else np.flatnonzero(blocked).tolist(),
            "intentionsOut": eng.stats.intentions,
            "fps": self.settings.fps,
        }
        text = dump(rest)[:-1] + ',"workers":[' + ",".join(parts) + "]}"
        self.frame_seconds += time.perf_counter() - t0
        self.frames_built += 1
        self.frame_bytes = len(text)
        return text

    # -- the app ---------------------------------------------------------------------
    def _authorized(self, headers, query) -> bool:
        token = self.settings.token
        if token is None:
            return True
        given = query.get("token")
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            given = auth[7:].strip()
        return given is not None and hmac.compare_digest(given.encode(), token.encode())

    def _build_app(self):
        from fastapi import FastAPI, WebSocket
        from fastapi.exceptions import RequestValidationError
        from fastapi.responses import JSONResponse, Response
        from pydantic import BaseModel, ConfigDict
        from starlette.exceptions import HTTPException as StarletteHTTPException
        from starlette.websockets import WebSocketDisconnect

        app = FastAPI(title="aislemind dashboard", docs_url=None, redoc_url=None, openapi_url=None)
        eng = self.engine

        class GoalBody(BaseModel):
            model_config = ConfigDict(extra="forbid", strict=True)  # true or "7.2" is no coordinate
            x: float
            y: float
            mapId: str | None = None  # (as in the MQTT goal message)

        class ApiError(Exception):
            def __init__(self, status: int, message: str) -> None:
                super().__init__(message)
                self.status, self.message = status, message

        def error(status: int, message: str) -> JSONResponse:
            return JSONResponse({"error": message}, status_code=status)

        @app.exception_handler(ApiError)
        async def _api_error(request, exc: ApiError):
            return error(exc.status, exc.message)

        @app.exception_handler(_Unavailable)
        async def _unavailable(request, exc: _Unavailable):
            return error(503, str(exc))

        @app.exception_handler(StarletteHTTPException)
        async def _http_error(request, exc):
            msg = {404: "not found", 405: "method not allowed"}.get(exc.status_code, str(exc.detail))
            return error(exc.status_code, msg)

        @app.exception_handler(RequestValidationError)
        async def _validation_error(request, exc: RequestValidationError):
            errs = exc.errors()
            ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
            if request.method in ("PUT", "POST") and ctype in ("application/x-www-form-urlencoded", "multipart/form-data"):
                # (curl -d sends a form: its JSON read as form fields gave a riddle of a message)
                return error(415, f"send the body as JSON (Content-Type: application/json), not {ctype}")
            if errs:
                e = errs[0]
                where = ".".join(str(p) for p in e.get("loc", ()) if p != "body") or "body"
                msg = f"{where}: {e.get('msg', 'invalid')}"
            else:
                msg = "invalid request"
            return error(422, msg.replace("\n", " "))

        @app.exception_handler(Exception)
        async def _bug(request, exc):  # noqa: ARG001 - logged, never shown
            log.exception("dashboard: internal error")
            return error(500, "internal error")

        static = resources.files("aislemind.service") / "static"

        def asset(name: str, media: str) -> Response:
            return Response((static / name).read_bytes(), media_type=media, headers={"Cache-Control": "no-cache"})

        @app.get("/", include_in_schema=False)
        async def index():
            return asset("index.html", "text/html; charset=utf-8")

        @app.get("/static/dashboard.js", include_in_schema=False)
        async def js():
            return asset("dashboard.js", "text/javascript; charset=utf-8")

        @app.get("/static/dashboard.css", include_in_schema=False)
        async def css():
            return asset("dashboard.css", "text/css; charset=utf-8")

        @app.get("/favicon.ico", include_in_schema=False)
        async def favicon():
            return Response(status_code=204)

        @app.get("/healthz")
        async def healthz():
            svc = self.service
            mqtt_ok = svc is None or svc.connected.is_set()
            body = {
                "status": "ok" if mqtt_ok else "degraded",
                "mqtt": "connected" if mqtt_ok else "disconnected",
                "site": eng.config.site,
                "workers": len(eng.workers),
                "robots": len(eng.robots),
                "goals": len(eng.goals),
                "uptime": round(eng.clock() - eng.started, 3),
            }
            return JSONResponse(body, status_code=200 if mqtt_ok else 503)

        @app.get("/metrics")
        async def metrics():
            from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

            return Response(generate_latest(self._registry), media_type=CONTENT_TYPE_LATEST)

        @app.get("/api/map")
        async def api_map():
            version = self.graph_version()
            if self._map is None or self._map["version"] != version:
                self._map = map_info(eng, version)
            return self._map

        @app.get("/api/map.png")
        async def api_map_png():
            if self._png is None:
                self._png = map_png(eng)
            return Response(self._png, media_type="image/png")

        @app.get("/api/workers")
        async def api_workers():
            return [worker_view(eng, wid) for wid in eng.workers]

        @app.get("/api/workers/{worker_id}")
        async def api_worker(worker_id: str):
            if worker_id not in eng.workers:
                raise ApiError(404, f"no worker {worker_id!r}")
            return worker_view(eng, worker_id)

        @app.get("/api/robots")
        async def api_robots():
            return robots_view(eng)

        @app.get("/api/goals")
        async def api_goals():
            return goals_view(eng)

        @app.get("/api/goals/{goal_id}")
        async def api_goal(goal_id: str):
            for g in goals_view(eng):
                if g["id"] == goal_id:
                    return g
            raise ApiError(404, f"no goal {goal_id!r}")

        @app.put("/api/goals/{goal_id}", status_code=202)
        async def put_goal(goal_id: str, body: GoalBody):
            if body.mapId is not None and eng.config.map_id is not None and body.mapId != eng.config.map_id:
                raise ApiError(422, f"mapId {cut(body.mapId)} differs from the service's map {eng.config.map_id!r}")
            try:
                x, y = self.check_goal(goal_id, body.x, body.y)
            except GoalError as exc:
                raise ApiError(409 if isinstance(exc, TooManyGoals) else 422, str(exc)) from None
            payload: dict[str, Any] = {"x": x, "y": y}
            if eng.config.map_id is not None:
                payload["mapId"] = eng.config.map_id
            await self.publish_goal(goal_id, json.dumps(payload).encode())
            await self._wait(lambda: (g := eng.wanted.get(goal_id)) is not None and (g.x, g.y) == (x, y))
            return {"id": goal_id, "x": x, "y": y, "topic": self.goal_topic(goal_id)}

        @app.delete("/api/goals/{goal_id}", status_code=202)
        async def delete_goal(goal_id: str):
            if goal_id not in eng.wanted and goal_id not in eng.waiting:  # (one waiting for room is retained too)
                raise ApiError(404, f"no goal {goal_id!r}")
            await self.publish_goal(goal_id, b"")
            await self._wait(lambda: goal_id not in eng.wanted and goal_id not in eng.waiting)
            return {"id": goal_id, "removed": True, "topic": self.goal_topic(goal_id)}

        @app.websocket("/ws")
        async def ws(websocket: WebSocket):
            if not self._authorized(websocket.headers, websocket.query_params):
                await websocket.close(code=1008)
                return
            await websocket.accept()
            client = _Client()
            self.clients.add(client)
            client.offer(self._frame_text())
            sender = asyncio.create_task(self._send_loop(websocket, client))
            try:
                while True:
                    msg = await websocket.receive()
                    if msg["type"] == "websocket.disconnect":
                        break
            except WebSocketDisconnect:
                pass
            finally:
                self.clients.discard(client)
                sender.cancel()
                with contextlib.suppress(BaseException):
                    await sender

        self._registry = self._make_registry()
        app.add_middleware(_Guard, authorized=self._authorized)
        return app

    def goal_topic(self, goal_id: str) -> str:
        return f"{self.engine.config.base}/goals/{goal_id}"

    def check_goal(self, goal_id: str, x: float, y: float) -> tuple[float, float]:
        """A goal the service would take: a valid topic level, not reserved, finite, on the free
        floor, within the model's goal count. Raises :class:`GoalError` otherwise
        (:class:`TooManyGoals` for the count)."""
        if not good_id(goal_id) or any(ch in goal_id for ch in "/+#"):  # (the rule of the MQTT topics and goals files)
            raise GoalError(f"goal id must be 1-{MAX_ID} printable characters, not blank, without / + # (got {cut(goal_id)})")
        if goal_id in RESERVED_GOAL_IDS:
            raise GoalError(f"goal id {goal_id!r} is reserved (the states 'unknown' and 'irrational')")
        if not (math.isfinite(x) and math.isfinite(y)):
            raise GoalError("goal x and y must be finite numbers")
        eng = self.engine
        xy = np.array([x, y])
        if not (bool(eng.grid.contains(xy)) and bool(eng.grid.is_free(xy))):
            raise GoalError(f"goal {goal_id!r} at ({x:g}, {y:g}) is off the map or inside an obstacle")
        if goal_id not in eng.wanted and len(eng.wanted) >= eng.params.max_goals:
            raise TooManyGoals(f"{len(eng.wanted)} goals already; the model holds at most {eng.params.max_goals}")
        return float(x), float(y)

    async def publish_goal(self, goal_id: str, payload: bytes) -> None:
        """Publish the retained goal message (QoS 1) on a short connection of its own."""
        import aiomqtt

        from ._mqtt import make_client

        try:
            async with make_client(self.broker) as c:
                await c.publish(self.goal_topic(goal_id), payload, qos=1, retain=True)
        except aiomqtt.MqttError as exc:
            raise _Unavailable(f"MQTT broker {self.broker.url}: {exc}") from None

    async def _wait(self, done, timeout: float = 2.0) -> bool:
        """Wait (a little) until the engine has read our own goal message back."""
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                return False
            await asyncio.sleep(0.01)
        return True

    # -- metrics ---------------------------------------------------------------------
    def _make_registry(self):
        from prometheus_client import CollectorRegistry
        from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, SummaryMetricFamily

        dash = self

        class _Collector:
            def collect(self):
                eng = dash.engine
                st = eng.stats
                c = CounterMetricFamily("aislemind_messages_in", "MQTT messages read, by kind", labels=["kind"])
                for k, v in sorted(st.messages_in.items()):
                    c.add_metric([k], v)
                yield c
                c = CounterMetricFamily("aislemind_messages_rejected", "Messages refused, by reason", labels=["reason"])
                for k, v in sorted(st.rejected.items()):
                    c.add_metric([k], v)
                yield c
                c = CounterMetricFamily("aislemind_messages_ignored", "Messages ignored, by reason", labels=["reason"])
                for k, v in sorted(st.ignored.items()):
                    c.add_metric([k], v)
                yield c
                yield CounterMetricFamily("aislemind_intentions", "Intentions published", value=st.intentions)
                yield CounterMetricFamily("aislemind_errors", "Updates that raised (a bug; the worker is kept)", value=st.errors)
                svc = dash.service
                yield CounterMetricFamily("aislemind_mqtt_reconnects", "MQTT reconnects", value=0 if svc is None else svc.reconnects)
                yield GaugeMetricFamily("aislemind_mqtt_connected", "1 while the MQTT session is up",
                                        value=1 if svc is None or svc.connected.is_set() else 0)
                yield GaugeMetricFamily("aislemind_workers", "Workers tracked", value=len(eng.workers))
                yield GaugeMetricFamily("aislemind_robots", "Robots in force", value=len(eng.robots))
                yield GaugeMetricFamily("aislemind_goals", "Goals in use", value=len(eng.goals))
                lat = np.fromiter(st.latency, float)
                yield SummaryMetricFamily("aislemind_update_latency_seconds",
                                          "Pose in to intention published, over the last 20000 updates",
                                          count_value=len(lat), sum_value=float(lat.sum()))
                yield GaugeMetricFamily("aislemind_dashboard_clients", "Open dashboard WebSockets", value=len(dash.clients))
                yield CounterMetricFamily("aislemind_dashboard_frames_built", "Live frames built", value=dash.frames_built)
                yield CounterMetricFamily("aislemind_dashboard_frames_sent", "Live frames sent to pages", value=dash.frames_sent)
                yield CounterMetricFamily("aislemind_dashboard_frames_dropped",
                                          "Live frames dropped for a page still busy with the previous one",
                                          value=dash.frames_dropped)
                yield CounterMetricFamily("aislemind_dashboard_frame_build_seconds", "Time spent building live frames",
                                          value=dash.frame_seconds)
                c = CounterMetricFamily("aislemind_dashboard_connections_closed", "HTTP connections the dashboard closed, by reason",
                                        labels=["reason"])
                c.add_metric(["too_many"], dash.connections_refused)
                c.add_metric(["request_timeout"], dash.requests_timed_out)
                c.add_metric(["websocket_not_reading"], dash.websockets_aborted)
                yield c

        reg = CollectorRegistry(auto_describe=False)
        reg.register(_Collector())
        return reg

    # -- running ---------------------------------------------------------------------
    async def _send_loop(self, websocket, client: _Client) -> None:
        while True:
            await client.ready.wait()
            client.ready.clear()
            frame, client.frame = client.frame, None
            if frame is None:
                continue
            await websocket.send_text(frame)
            client.sent += 1
            self.frames_sent += 1

    async def _broadcast(self) -> None:
        period = 1.0 / self.settings.fps
        loop = asyncio.get_running_loop()
        due = loop.time()
        while True:
            # on a fixed schedule (building a frame does not stretch the period); a late tick is skipped
            due += period
            now = loop.time()
            if due < now:
                due = now + period
            await asyncio.sleep(due - now)
            if not self.clients:
                continue
            frame = self._frame_text()
            for c in list(self.clients):
                if not c.offer(frame):
                    c.dropped += 1
                    self.frames_dropped += 1

    def bind(self) -> None:
        """Bind the listening socket now, if :func:`listen` has not (a taken port: :class:`ParameterError`)."""
        if self._sock is not None:
            return
        self.settings = listen(self.settings)
        self._sock = self.settings.sock
        self._port = self.settings.port

    async def run(self, stop: asyncio.Event) -> None:
        """Serve until ``stop`` is set (binds first if :meth:`bind` was not called)."""
        import uvicorn

        class _Server(uvicorn.Server):
            @contextlib.contextmanager
            def capture_signals(self):  # the CLI's loop owns SIGINT / SIGTERM
                yield

        self.bind()
        http, ws = _protocols(self)
        config = uvicorn.Config(
            self.app, log_level="warning", lifespan="off", http=http, ws=ws, ws_max_size=64 * 1024,
            log_config=None,  # its records go to the process's handlers (serve's: a line each), not its own
            access_log=False, timeout_graceful_shutdown=2,
            # connections at once (dashboards are a handful; each holds a file descriptor, and
            # thousands of idle ones ran the process out of them): beyond, a 503 and closed
            # (``_protocols``: at once, not when a request has come; uvicorn's own 503 comes at
            # this many *including* the one asking, so one more keeps it out of the way)
            limit_concurrency=self.settings.max_connections + 1,
        )
        self._server = server = _Server(config)
        assert self._sock is not None  # bound just above
        serving = asyncio.create_task(server.serve(sockets=[self._sock]))
        ticker = asyncio.create_task(self._broadcast())
        stopper = asyncio.create_task(stop.wait())
        try:
            await asyncio.wait({serving, stopper}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            ticker.cancel()
            server.should_exit = True
            stopper.cancel()
            with contextlib.suppress(BaseException):
                await asyncio.wait_for(serving, 5)
            if self._sock is not None:
                self._sock.close()
        if serving.done() and not serving.cancelled() and serving.exception() is not None:
            raise serving.exception()  # type: ignore[misc]


_WS_WRITE_LIMIT = 1 << 20
"""Bytes a WebSocket's unsent output may hold, beyond two live frames, when its client pings
(the pongs of a client that pings and never reads would otherwise pile up in memory)."""


def _protocols(dash: "Dashboard") -> tuple[type, type]:
    """uvicorn's h11 HTTP and websockets (sans-I/O) protocols, bounded for ``dash``.

    uvicorn closes an idle connection only after a response (its keep-alive timer, which
    every byte received resets): a connection that sends a request a byte at a time, or
    never, kept its file descriptor for ever, and 256 of them locked every page out (its
    concurrency limit answers 503 only once a request has arrived whole). Here a request
    must arrive whole within ``request_timeout`` seconds of the connection opening or of its
    last response, and a connection beyond ``max_connections`` is answered 503 at once and
    closed. A WebSocket client that pings while its unsent output exceeds
    :data:`_WS_WRITE_LIMIT` beyond two live frames (it does not read) is cut off: uvicorn writes each pong
    without looking at the buffer. Each is counted (``/metrics``) and logged, a line of its
    own kind (which the service's log filter, ``cli._NoFlood``, bounds as every line).
    """
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol
    from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

    settings = dash.settings
    body = json.dumps({"error": f"too many connections (at most {settings.max_connections} at once)"}).encode()
    too_many = (b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nconnection: close\r\n"
                b"content-length: " + str(len(body)).encode() + b"\r\n\r\n" + body)
    waiting = (h11.IDLE, h11.SEND_BODY)  # the client's request not yet whole

    class Http(H11Protocol):
        _timer: asyncio.TimerHandle | None = None
        _done = False  # refused, or upgraded to a WebSocket: no deadline any more

        def connection_made(self, transport) -> None:
            super().connection_made(transport)
            if len(self.connections) > settings.max_connections:
                self._done = True
                dash.connections_refused += 1
                log.warning("dashboard: a connection beyond %d open ones was refused (503)", settings.max_connections)
                transport.write(too_many)
                transport.close()
                return
            self._arm()

        def _arm(self) -> None:
            if self._timer is None and not self._done:
                self._timer = self.loop.call_later(settings.request_timeout, self._expired)

        def _disarm(self) -> None:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None

        def _expired(self) -> None:
            self._timer = None
            if not self.transport.is_closing():
                dash.requests_timed_out += 1
                log.warning("dashboard: a connection that sent no whole request in %g s was closed", settings.request_timeout)
                self.transport.close()

        def _follow(self) -> None:
            if self._done:
                return
            if self.conn.their_state in waiting:
                self._arm()
            else:
                self._disarm()

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            self._follow()

        def on_response_complete(self) -> None:
            super().on_response_complete()
            self._follow()

        def handle_websocket_upgrade(self, event) -> None:
            self._done = True
            self._disarm()
            super().handle_websocket_upgrade(event)

        def connection_lost(self, exc: Exception | None) -> None:
            self._done = True
            self._disarm()
            super().connection_lost(exc)

    class WebSocket(WebSocketsSansIOProtocol):
        def handle_ping(self) -> None:
            # beyond a live frame or two in flight (a slow reader's; the limit is for pongs)
            if self.transport.get_write_buffer_size() > _WS_WRITE_LIMIT + 2 * dash.frame_bytes:
                dash.websockets_aborted += 1
                log.warning("dashboard: a WebSocket that pinged without reading its replies was cut off")
                self.transport.abort()
                return
            super().handle_ping()

    return Http, WebSocket


class TooManyGoals(GoalError):
    """A goal beyond the number the model holds (answered 409)."""


NO_TOKEN = "missing or wrong token (Authorization: Bearer TOKEN or ?token=TOKEN)"

MAX_BODY = 64 * 1024
"""Largest request body read, bytes (a goal is a few dozen)."""


class _Guard:
    """Pure ASGI, before every route: a HEAD request is answered as its GET (FastAPI's routes
    take GET only; uvicorn leaves the body out); on ``/api`` and ``/metrics`` (the routes that need the
    token; the WebSocket checks its own) the token is checked, before the body is read (a 401, not a body of any size read first, nor its JSON checked for a
    caller without the token); a body must say its length (411) and be at most
    :data:`MAX_BODY` bytes (413)."""

    def __init__(self, app: Any, authorized: Any) -> None:
        self.app, self.authorized = app, authorized

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        from starlette.datastructures import Headers, QueryParams
        from starlette.responses import JSONResponse

        if scope["method"] == "HEAD":  # as GET, the body left out (uvicorn's own scope still says HEAD: it sends none)
            scope = {**scope, "method": "GET"}
        headers = Headers(scope=scope)
        refuse = None
        path = scope["path"]
        if (path.startswith("/api/") or path == "/metrics") and not self.authorized(headers, QueryParams(scope["query_string"])):
            refuse = (401, NO_TOKEN)
        elif "chunked" in headers.get("transfer-encoding", "").lower():
            refuse = (411, "a request body must give its Content-Length")
        else:
            length = headers.get("content-length")
            if length is not None and (not length.isdigit() or int(length) > MAX_BODY):
                refuse = (413, f"request body over {MAX_BODY} bytes")
        if refuse is not None:
            await JSONResponse({"error": refuse[1]}, status_code=refuse[0])(scope, receive, send)
            return
        await self.app(scope, receive, send)


class _Unavailable(Exception):
    """The broker could not take a goal message (answered 503)."""


async def serve_with_dashboard(service: "Service", settings: HttpSettings, stop: asyncio.Event,
                               announce=None) -> "Dashboard":
    """Run ``service`` and its dashboard on this loop until ``stop`` is set.

    Parameters
    ----------
    service : Service
    settings : HttpSettings
    stop : asyncio.Event
    announce : callable, optional
        Called with the dashboard's URL once it listens.

    Returns
    -------
    Dashboard
        The dashboard that ran (its counters).
    """
    dash = Dashboard(service.engine, service.broker, settings, service)
    dash.bind()
    if announce is not None:
        announce(dash.url)
    await asyncio.gather(service.run(stop), dash.run(stop))
    return dash
