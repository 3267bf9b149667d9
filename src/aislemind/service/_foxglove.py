"""``aislemind serve --foxglove [HOST:PORT]``: the live picture in Foxglove.

A Foxglove WebSocket server (the ``foxglove-sdk`` package, MIT) in the service's process,
fed by one of the engine's taps (:attr:`Engine.taps`), so a robotics team can watch the
floor in the tool it already uses. Channels (frame ``map``, metres):

======================  ==================  =============================================
topic                   schema              what
======================  ==================  =============================================
``/map``                ``foxglove.Grid``   the floorplan: 0 free, 100 not walkable, 50 unknown
``/graph``              ``SceneUpdate``     the Voronoi graph's edges and the goals (labelled)
``/robots``             ``SceneUpdate``     each robot's disc (``robot_radius``) and id; the
                                            ways it cuts, in red
``/workers``            ``SceneUpdate``     each worker: heading arrow, coloured by its most
                                            likely state, label with the probability, and
                                            its predicted path
``/aislemind/intention``  JSON              every intention as published (its JSON Schema)
``/aislemind/robots``   JSON                ``{"robots": [{"id", "x", "y"}]}``
``/aislemind/workers``  JSON                ``{"workers": [{"id", "x", "y", "theta", "state", "p"}]}``
``/aislemind/goals``    JSON                ``{"goals": [{"id", "x", "y"}]}``
======================  ==================  =============================================

The static channels (map, graph, goals) are sent again when a client subscribes to them
(Foxglove's server does not latch; the send reaches every client subscribed, so a burst of
subscriptions is answered by one send a second at most); the moving ones at most ``rate`` times a second,
and only while a client listens. Nothing is queued without bound: the server drops the
oldest messages for a slow client (``message_backlog_size``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from .._errors import ParameterError

if TYPE_CHECKING:
    import asyncio

    from ._engine import Engine, Outgoing

__all__ = ["DEFAULT_PORT", "FoxgloveBridge", "parse_host_port"]

log = logging.getLogger("aislemind.service")

DEFAULT_PORT = 8765
_STATIC_GAP = 1.0
"""Seconds between two sends of a static channel asked for by clients subscribing (each send
goes to every client subscribed to it: a crowd of N connecting at once got N maps each)."""
# goal colours (RGB 0..1); unknown grey, irrational red
_PALETTE = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.58, 0.4, 0.74), (0.55, 0.34, 0.29),
            (0.89, 0.47, 0.76), (0.74, 0.74, 0.13), (0.09, 0.75, 0.81)]
_GREY = (0.5, 0.5, 0.5)
_RED = (0.84, 0.15, 0.16)


def parse_host_port(text: str | None) -> tuple[str, int]:
    """The address of a :class:`FoxgloveBridge` from text (the ``--foxglove`` value).

    Parameters
    ----------
    text : str or None
        ``HOST:PORT``, ``:PORT`` or ``HOST`` (IPv6 as ``[::1]:PORT``); empty or None:
        127.0.0.1:8765.

    Returns
    -------
    host : str
    port : int

    Raises
    ------
    ParameterError
        A port that is not a number from 0 to 65535.
    """
    if not text:
        return "127.0.0.1", DEFAULT_PORT
    host, sep, port_s = text.rpartition(":")
    if not sep:
        host, port_s = text, str(DEFAULT_PORT)
    host = host.strip("[]") or "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        raise ParameterError(f"--foxglove must be HOST:PORT (got {text!r})") from None
    if not 0 <= port <= 65535:
        raise ParameterError(f"--foxglove: port out of range in {text!r}")
    return host, port


class FoxgloveBridge:
    """A Foxglove WebSocket server showing an :class:`~aislemind.service.Engine` live.

    Parameters
    ----------
    engine : Engine
    host : str
        Address to bind (loopback by default; the Foxglove protocol has no authentication).
    port : int
        0 picks a free port (see :attr:`port`).
    rate : float
        Most scene updates per second of the moving channels.

    Raises
    ------
    ParameterError
        When foxglove-sdk is missing or the server cannot bind.
    """

    def __init__(self, engine: Engine, host: str = "127.0.0.1", port: int = DEFAULT_PORT, rate: float = 5.0) -> None:
        from ._record import require

        require("foxglove", "--foxglove")
        import foxglove
        from foxglove.channels import GridChannel, SceneUpdateChannel

        from ._schemas import load_schema

        if not (math.isfinite(rate) and rate > 0):
            raise ParameterError(f"Foxglove update rate must be positive (got {rate})")
        self.engine = engine
        self.period = 1.0 / rate
        self._last = -math.inf
        self._dirty = True
        self._trailing: asyncio.TimerHandle | None = None
        self.ctx = foxglove.Context()
        self.map = GridChannel("/map", context=self.ctx)
        self.graph = SceneUpdateChannel("/graph", context=self.ctx)
        self.robots = SceneUpdateChannel("/robots", context=self.ctx)
        self.workers = SceneUpdateChannel("/workers", context=self.ctx)
        self.intention = foxglove.Channel("/aislemind/intention", schema=load_schema("intention"), context=self.ctx)
        self.robots_json = foxglove.Channel("/aislemind/robots", schema=_ROBOTS_SCHEMA, context=self.ctx)
        self.workers_json = foxglove.Channel("/aislemind/workers", schema=_WORKERS_SCHEMA, context=self.ctx)
        self.goals_json = foxglove.Channel("/aislemind/goals", schema=_GOALS_SCHEMA, context=self.ctx)
        self._static: dict[str, tuple[Any, object]] = {}  # topic: (its channel, of one of three classes; message)
        self._static_lock = threading.Lock()  # subscriptions come on the server's thread
        # held while a static message set is chosen and sent, and while a new one is built
        # and sent: a subscription's send on a timer thread that took the old goals cannot
        # log them after the new ones (the client would keep the stale goals)
        self._send_lock = threading.RLock()
        self._static_sent: dict[str, float] = {}  # topic: when a subscription last had it sent (monotonic s)
        self._static_timers: dict[str, threading.Timer] = {}  # topic: its trailing send, due
        self._closed = False
        self._build_static()
        try:
            self.server = foxglove.start_server(name=f"aislemind {engine.config.site}", host=host, port=port,
                                                context=self.ctx, server_listener=_listener(self))
        except Exception as exc:  # noqa: BLE001 - the SDK raises RuntimeError / OSError-like errors
            raise ParameterError(f"--foxglove {host}:{port}: cannot start the server ({exc})") from None
        self.host = host
        self.port = int(self.server.port)
        self._send_static()

    # -- lifecycle -------------------------------------------------------------------
    def attach(self) -> FoxgloveBridge:
        self.engine.taps.append(self)
        return self

    def close(self) -> None:
        with self._static_lock:
            self._closed = True
            for t in self._static_timers.values():
                t.cancel()
            self._static_timers.clear()
        if self._trailing is not None:
            self._trailing.cancel()
        if self in self.engine.taps:
            self.engine.taps.remove(self)
        self.server.stop()

    def __enter__(self) -> FoxgloveBridge:
        return self.attach()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # -- the engine's taps ---------------------------------------------------------
    def on_input(self, topic: str, payload: bytes) -> None:
        self._dirty = True
        self._maybe_publish()

    def on_output(self, out: Outgoing) -> None:
        self.intention.log(out.payload)
        self._dirty = True
        self._maybe_publish()

    def on_goals(self, goals) -> None:
        with self._send_lock:
            self._build_static()
            self._send_static()
        self._dirty = True

    def on_goals_refused(self) -> None:
        pass

    def on_tick(self) -> None:
        self._dirty = True
        self._maybe_publish(force=True)

    # -- static: map, graph, goals ---------------------------------------------------
    def _build_static(self) -> None:
        from foxglove.messages import (
            Color,
            Grid,
            LinePrimitive,
            LinePrimitiveLineType,
            PackedElementField,
            PackedElementFieldNumericType,
            SceneEntity,
            SceneUpdate,
            SpherePrimitive,
            TextPrimitive,
            Vector2,
            Vector3,
        )

        eng = self.engine
        grid = eng.grid
        occ = np.where(grid.free, 0, 100).astype(np.uint8)
        if grid.unknown is not None:
            occ[grid.unknown & ~grid.free] = 50
        rows, cols = grid.shape
        ox, oy, yaw = grid.origin
        gmsg = Grid(
            timestamp=_now(), frame_id="map", pose=_pose(ox, oy, yaw), column_count=cols,
            cell_size=Vector2(x=grid.resolution, y=grid.resolution), row_stride=cols, cell_stride=1,
            fields=[PackedElementField(name="occupancy", offset=0, type=PackedElementFieldNumericType.Uint8)],
            data=occ.tobytes(),
        )
        g = eng.template.graph
        pts = []
        for u, v in g.edge_nodes:
            (x0, y0), (x1, y1) = g.node_xy[u], g.node_xy[v]
            pts += [_p3(x0, y0, 0.02), _p3(x1, y1, 0.02)]
        entities = [SceneEntity(timestamp=_now(), frame_id="map", id="graph", lines=[LinePrimitive(
            type=LinePrimitiveLineType.LineList, thickness=0.05, points=pts, color=Color(r=0.2, g=0.4, b=0.9, a=0.8))])]
        goals = list(eng.goals.values())
        for k, gl in enumerate(goals):
            r, gg, b = _PALETTE[k % len(_PALETTE)]
            entities.append(SceneEntity(
                timestamp=_now(), frame_id="map", id=f"goal/{gl.id}",
                spheres=[SpherePrimitive(pose=_pose(gl.x, gl.y, 0.0, 0.3), size=Vector3(x=0.6, y=0.6, z=0.6),
                                         color=Color(r=r, g=gg, b=b, a=0.9))],
                texts=[TextPrimitive(pose=_pose(gl.x, gl.y, 0.0, 0.9), billboard=True, font_size=14.0, scale_invariant=True,
                                     color=Color(r=1.0, g=1.0, b=1.0, a=1.0), text=gl.id)],
            ))
        from foxglove.messages import SceneEntityDeletion, SceneEntityDeletionType

        self._static = {
            "/map": (self.map, gmsg),
            "/graph": (self.graph, SceneUpdate(deletions=[SceneEntityDeletion(type=SceneEntityDeletionType.All, timestamp=_now())],
                                               entities=entities)),
            "/aislemind/goals": (self.goals_json, {"goals": [{"id": gl.id, "x": gl.x, "y": gl.y} for gl in goals]}),
        }
        self._colors = {gl.id: _PALETTE[k % len(_PALETTE)] for k, gl in enumerate(goals)}

    def _send_static(self, topic: str | None = None) -> None:
        with self._send_lock:
            for t, (ch, msg) in list(self._static.items()):
                if topic is None or t == topic:
                    ch.log(msg)

    def _static_wanted(self, topic: str) -> None:
        """A client subscribed to the static channel ``topic``: send it again (the server does
        not latch), at once if it was not sent for a subscription within :data:`_STATIC_GAP`,
        else once when that has passed, for all who subscribed meanwhile. (The SDK cannot
        send to one client: a client's id is not its sink's.)"""
        with self._static_lock:
            if self._closed or topic in self._static_timers:
                return
            wait = self._static_sent.get(topic, -math.inf) + _STATIC_GAP - time.monotonic()
            if wait > 0:
                timer = threading.Timer(wait, self._static_due, (topic,))
                timer.daemon = True
                self._static_timers[topic] = timer
                timer.start()
                return
            self._static_sent[topic] = time.monotonic()
        self._send_static(topic)

    def _static_due(self, topic: str) -> None:
        with self._static_lock:
            self._static_timers.pop(topic, None)
            if self._closed:
                return
            self._static_sent[topic] = time.monotonic()
        try:
            self._send_static(topic)
        except Exception:  # noqa: BLE001 - a timer thread must not raise
            log.exception("foxglove: sending %s", topic)

    # -- moving: robots, workers -------------------------------------------------------
    def _maybe_publish(self, force: bool = False) -> None:
        now = time.monotonic()
        if not self._dirty:
            return
        if not force and now - self._last < self.period:
            self._schedule(self.period - (now - self._last))
            return
        self._last, self._dirty = now, False
        try:
            self.publish_now()
        except Exception:  # noqa: BLE001 - the picture must never stop the service
            log.exception("foxglove: publishing failed")

    def _schedule(self, delay: float) -> None:
        """A trailing update on the service's loop, so the last change is shown even when no
        message follows it (without a running loop, e.g. an engine driven directly, nothing)."""
        import asyncio

        if self._trailing is not None:
            return
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            return

        def fire() -> None:
            self._trailing = None
            self._maybe_publish(force=True)

        self._trailing = loop.call_later(max(delay, 0.0), fire)

    def publish_now(self) -> None:
        """Send the robots and workers as they are now (to the channels a client listens to)."""
        from foxglove.messages import (
            ArrowPrimitive,
            Color,
            CylinderPrimitive,
            LinePrimitive,
            LinePrimitiveLineType,
            SceneEntity,
            SceneEntityDeletion,
            SceneEntityDeletionType,
            SceneUpdate,
            TextPrimitive,
            Vector3,
        )

        eng = self.engine
        ts = _now()
        clear = [SceneEntityDeletion(type=SceneEntityDeletionType.All, timestamp=ts)]
        robots = [(rid, r.xy) for rid, r in eng.robots.items()]
        if self.robots.has_sinks() or self.robots_json.has_sinks():
            rr = eng.params.robot_radius
            ents = []
            for rid, (x, y) in robots:
                ents.append(SceneEntity(
                    timestamp=ts, frame_id="map", id=f"robot/{rid}",
                    cylinders=[CylinderPrimitive(pose=_pose(x, y, 0.0, 0.25), size=Vector3(x=2 * rr, y=2 * rr, z=0.5),
                                                 bottom_scale=1.0, top_scale=1.0, color=Color(r=0.95, g=0.6, b=0.1, a=0.6))],
                    texts=[TextPrimitive(pose=_pose(x, y, 0.0, 0.8), billboard=True, font_size=12.0, scale_invariant=True,
                                         color=Color(r=1.0, g=1.0, b=1.0, a=1.0), text=rid)],
                ))
            g = eng.template.graph
            blocked = np.asarray(eng.template.distances.blocked, dtype=bool)
            if blocked.any():
                pts = []
                for (u, v), b in zip(g.edge_nodes, blocked):
                    if b:
                        (x0, y0), (x1, y1) = g.node_xy[u], g.node_xy[v]
                        pts += [_p3(x0, y0, 0.05), _p3(x1, y1, 0.05)]
                ents.append(SceneEntity(timestamp=ts, frame_id="map", id="cut", lines=[LinePrimitive(
                    type=LinePrimitiveLineType.LineList, thickness=0.12, points=pts, color=Color(r=0.9, g=0.1, b=0.1, a=0.9))]))
            self.robots.log(SceneUpdate(deletions=clear, entities=ents))
            self.robots_json.log({"robots": [{"id": rid, "x": float(x), "y": float(y)} for rid, (x, y) in robots]})
        if self.workers.has_sinks() or self.workers_json.has_sinks():
            ents, rows = [], []
            for wid, w in eng.workers.items():
                xy = w.est.position
                if xy is None:
                    continue
                x, y = float(xy[0]), float(xy[1])
                th: float | None = w.est.heading
                th = float(th) if th is not None and math.isfinite(th) else None
                last = eng.latest.get(wid)
                state, p = "unknown", None
                if last is not None:
                    state = last["state"]
                    p = last["goals"][state] if state in last["goals"] else last.get(state)
                rgb = self._colors.get(state, _RED if state == "irrational" else _GREY)
                col = Color(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0)
                prims: dict = {
                    "texts": [TextPrimitive(pose=_pose(x, y, 0.0, 1.0), billboard=True, font_size=12.0, scale_invariant=True,
                                            color=Color(r=1.0, g=1.0, b=1.0, a=1.0),
                                            text=f"{wid}: {state}" + (f" {p:.2f}" if p is not None else ""))],
                    "arrows": [ArrowPrimitive(pose=_pose(x, y, th or 0.0, 0.1), shaft_length=0.5, shaft_diameter=0.1,
                                              head_length=0.25, head_diameter=0.25, color=col)],
                }
                path = last.get("predictedPath") if last is not None else None
                if path:
                    prims["lines"] = [LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.08,
                                                    points=[_p3(x, y, 0.05)] + [_p3(q["x"], q["y"], 0.05) for q in path],
                                                    color=Color(r=rgb[0], g=rgb[1], b=rgb[2], a=0.7))]
                ents.append(SceneEntity(timestamp=ts, frame_id="map", id=f"worker/{wid}", **prims))
                rows.append({"id": wid, "x": x, "y": y, "theta": th, "state": state, "p": p})
            self.workers.log(SceneUpdate(deletions=clear, entities=ents))
            self.workers_json.log({"workers": rows})


def _listener(bridge: FoxgloveBridge):
    """A server listener that sends the static channels again to a client subscribing to them."""
    from foxglove.websocket import ServerListener

    class _Listener(_ListenerMixin, ServerListener):
        pass

    obj = _Listener()
    obj.bridge = bridge
    return obj


class _ListenerMixin:
    bridge: FoxgloveBridge

    def on_subscribe(self, client, channel) -> None:
        try:
            if channel.topic in self.bridge._static:
                self.bridge._static_wanted(channel.topic)
            else:
                self.bridge._dirty = True
        except Exception:  # noqa: BLE001 - a callback from the server's thread must not raise
            log.exception("foxglove: on_subscribe")


def _now():
    from foxglove.messages import Timestamp

    return Timestamp.from_epoch_secs(time.time())


def _p3(x: float, y: float, z: float = 0.0):
    from foxglove.messages import Point3

    return Point3(x=float(x), y=float(y), z=float(z))


def _pose(x: float, y: float, yaw: float, z: float = 0.0):
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(position=Vector3(x=float(x), y=float(y), z=float(z)),
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))


_ROBOTS_SCHEMA = {
    "title": "aislemind.foxglove.robots", "type": "object", "required": ["robots"],
    "properties": {"robots": {"type": "array", "items": {"type": "object", "required": ["id", "x", "y"], "properties": {
        "id": {"type": "string"}, "x": {"type": "number"}, "y": {"type": "number"}}}}},
}
_WORKERS_SCHEMA = {
    "title": "aislemind.foxglove.workers", "type": "object", "required": ["workers"],
    "properties": {"workers": {"type": "array", "items": {"type": "object", "required": ["id", "x", "y", "state"], "properties": {
        "id": {"type": "string"}, "x": {"type": "number"}, "y": {"type": "number"}, "theta": {"type": ["number", "null"]},
        "state": {"type": "string"}, "p": {"type": ["number", "null"]}}}}},
}
_GOALS_SCHEMA = {
    "title": "aislemind.foxglove.goals", "type": "object", "required": ["goals"],
    "properties": {"goals": {"type": "array", "items": {"type": "object", "required": ["id", "x", "y"], "properties": {
        "id": {"type": "string"}, "x": {"type": "number"}, "y": {"type": "number"}}}}},
}
