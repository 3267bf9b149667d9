"""``aislemind publish``: a digital-twin run played onto an MQTT broker.

Robots become VDA 5050 2.1.0 messages under ``uagv/v2/MANUFACTURER/ID/``: ``visualization``
at every fleet frame, ``state`` once a second (and at the first frame), ``connection``
ONLINE at the start and OFFLINE at the end, retained, from one small connection per robot
whose last will is CONNECTIONBROKEN. The worker becomes pose messages on
``aislemind/v1/SITE/workers/ID/pose`` and the simulated truth goes to ``.../truth``.

Order. Robot frames and poses leave on one connection in time order, a frame before the
poses at or after its time, so a subscriber sees the fleet exactly as ``aislemind estimate``
does at every pose (``RobotTrack.at``).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from .._errors import ParameterError
from ._engine import TOPIC_ROOT
from ._messages import format_timestamp
from ._mqtt import BrokerSettings, make_client

__all__ = ["PublishPlan", "plan_messages", "publish_run", "vda_connection", "vda_state", "vda_visualization"]

VDA_VERSION = "2.1.0"


def _position(x: float, y: float, theta: float, map_id: str) -> dict:
    return {"x": float(x), "y": float(y), "theta": float(theta), "mapId": map_id, "positionInitialized": True}


def vda_visualization(header_id: int, ts: str, manufacturer: str, serial: str, x: float, y: float, theta: float,
                      v: tuple[float, float], map_id: str) -> dict:
    """A VDA 5050 2.1.0 ``visualization`` message (velocity in the robot's frame, m/s)."""
    return {
        "headerId": header_id, "timestamp": ts, "version": VDA_VERSION, "manufacturer": manufacturer,
        "serialNumber": serial, "agvPosition": _position(x, y, theta, map_id),
        "velocity": {"vx": float(v[0]), "vy": float(v[1]), "omega": 0.0},
    }


def vda_state(header_id: int, ts: str, manufacturer: str, serial: str, x: float, y: float, theta: float,
              v: tuple[float, float], map_id: str) -> dict:
    """A VDA 5050 2.1.0 ``state`` message with every required field (an idle robot's order state)."""
    return {
        "headerId": header_id, "timestamp": ts, "version": VDA_VERSION, "manufacturer": manufacturer,
        "serialNumber": serial, "orderId": "", "orderUpdateId": 0, "lastNodeId": "", "lastNodeSequenceId": 0,
        "nodeStates": [], "edgeStates": [], "driving": bool(abs(v[0]) > 1e-6), "actionStates": [],
        "batteryState": {"batteryCharge": 80.0, "charging": False}, "operatingMode": "AUTOMATIC", "errors": [],
        "safetyState": {"eStop": "NONE", "fieldViolation": False},
        "agvPosition": _position(x, y, theta, map_id), "velocity": {"vx": float(v[0]), "vy": float(v[1]), "omega": 0.0},
    }


def vda_connection(header_id: int, ts: str, manufacturer: str, serial: str, state: str) -> dict:
    """A VDA 5050 2.1.0 ``connection`` message (ONLINE, OFFLINE or CONNECTIONBROKEN)."""
    return {"headerId": header_id, "timestamp": ts, "version": VDA_VERSION, "manufacturer": manufacturer,
            "serialNumber": serial, "connectionState": state}


@dataclass(frozen=True)
class PublishPlan:
    """Every message of a run in sending order: ``(t, topic, payload)`` with ``t`` the run's
    time in seconds; ``robots`` are the robot serial numbers."""

    messages: list[tuple[float, str, dict]]
    robots: tuple[str, ...]
    manufacturer: str
    site: str
    worker_id: str
    map_id: str
    start_us: int


def plan_messages(result, *, site: str = "default", worker_id: str = "w1", manufacturer: str = "twin",
                  map_id: str | None = None, start_us: int | None = None, state_every: float = 1.0) -> PublishPlan:
    """The messages that play ``result`` (a :class:`~aislemind.twin.SimulationResult`).

    Parameters
    ----------
    site, worker_id, manufacturer : str
        Topic levels.
    map_id : str, optional
        ``mapId`` in every position (default: the scenario's warehouse name).
    start_us : int, optional
        Wall-clock time of the run's t = 0, microseconds since 1970 UTC (default: now, to the ms).
    state_every : float
        Seconds between a robot's ``state`` messages (``visualization`` goes at every frame).
    """
    map_id = map_id or str(result.scenario.warehouse)
    if start_us is None:
        start_us = time.time_ns() // 1_000_000 * 1000
    ts = lambda t: format_timestamp(start_us + round(float(t) * 1e6))  # noqa: E731
    base = f"{TOPIC_ROOT}/{site}/workers/{worker_id}"
    track = result.robots
    msgs: list[tuple[float, str, dict]] = []
    headers: dict[tuple[str, str], int] = {}

    def hid(serial: str, kind: str) -> int:
        headers[(serial, kind)] = headers.get((serial, kind), -1) + 1
        return headers[(serial, kind)]

    robots: list[str] = []
    for frame in track.ids:
        robots += [r for r in frame if r not in robots]
    last_state: dict[str, float] = {}
    prev: dict[str, tuple[float, float, float]] = {}  # serial: x, y, t
    heading: dict[str, float] = {}
    events = sorted([(float(t), 0, k) for k, t in enumerate(track.times)] + [(float(t), 1, i) for i, t in enumerate(result.t)])
    present: set[str] = set()
    for t, kind, k in events:
        if kind == 0:
            ids, pts = track.ids[k], track.frames[k]
            for serial in sorted(present - set(ids)):
                msgs.append((t, f"uagv/v2/{manufacturer}/{serial}/connection",
                             vda_connection(hid(serial, "c"), ts(t), manufacturer, serial, "OFFLINE")))
            present = set(ids)
            for serial, (x, y) in zip(ids, pts):
                v = (0.0, 0.0)
                if serial in prev:
                    px, py, pt = prev[serial]
                    d = math.hypot(x - px, y - py)
                    if d > 1e-6 and t > pt:
                        heading[serial] = math.atan2(y - py, x - px)
                        v = (d / (t - pt), 0.0)
                prev[serial] = (float(x), float(y), t)
                th = heading.get(serial, 0.0)
                msgs.append((t, f"uagv/v2/{manufacturer}/{serial}/visualization",
                             vda_visualization(hid(serial, "v"), ts(t), manufacturer, serial, x, y, th, v, map_id)))
                if serial not in last_state or t - last_state[serial] >= state_every - 1e-9:
                    last_state[serial] = t
                    msgs.append((t, f"uagv/v2/{manufacturer}/{serial}/state",
                                 vda_state(hid(serial, "s"), ts(t), manufacturer, serial, x, y, th, v, map_id)))
        else:
            x, y = result.xy[k]
            pose = {"headerId": k, "timestamp": ts(t), "x": float(x), "y": float(y), "theta": float(result.theta[k]), "mapId": map_id}
            msgs.append((t, f"{base}/pose", pose))
            msgs.append((t, f"{base}/truth", {"timestamp": ts(t), "workerId": worker_id, "truth": str(result.truth[k]),
                                              "x": float(result.true_xy[k][0]), "y": float(result.true_xy[k][1])}))
    return PublishPlan(msgs, tuple(robots), manufacturer, site, worker_id, map_id, start_us)


async def publish_run(plan: PublishPlan, broker: BrokerSettings, speed: float = 1.0,
                      on_progress: Callable[[int], None] | None = None) -> int:
    """Send ``plan`` at ``speed`` times real time (0: as fast as possible); returns the number
    of messages sent (connection messages included)."""
    if not (math.isfinite(speed) and speed >= 0):
        raise ParameterError(f"--speed must be a number >= 0 (got {speed})")
    n = 0
    now = lambda: format_timestamp(time.time_ns() // 1000)  # noqa: E731
    conn_topic = lambda s: f"uagv/v2/{plan.manufacturer}/{s}/connection"  # noqa: E731
    async with contextlib.AsyncExitStack() as stack:
        side = {}
        for k, serial in enumerate(plan.robots):
            will = json.dumps(vda_connection(0, now(), plan.manufacturer, serial, "CONNECTIONBROKEN")).encode()
            cid = f"{broker.client_id or 'aislemind-publish'}-{plan.manufacturer}-{serial}-{k}"
            c = await stack.enter_async_context(make_client(broker, will=(conn_topic(serial), will), client_id=cid))
            side[serial] = c
            await c.publish(conn_topic(serial), json.dumps(vda_connection(0, now(), plan.manufacturer, serial, "ONLINE")), qos=1, retain=True)
            n += 1
        main = await stack.enter_async_context(make_client(broker))
        t_first = plan.messages[0][0] if plan.messages else 0.0
        wall0 = time.monotonic()
        for i, (t, topic, payload) in enumerate(plan.messages):
            if speed > 0:
                delay = wall0 + (t - t_first) / speed - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
            retain = topic.endswith("/connection")
            await main.publish(topic, json.dumps(payload), qos=1 if retain else 0, retain=retain)
            n += 1
            if on_progress is not None and i % 500 == 0:
                on_progress(i)
        for serial in plan.robots:
            await side[serial].publish(conn_topic(serial), json.dumps(vda_connection(1, now(), plan.manufacturer, serial, "OFFLINE")), qos=1, retain=True)
            n += 1
    return n


def start_time(text: str | None) -> int | None:
    """The wall-clock start of a published run (the ``--start`` value).

    Parameters
    ----------
    text : str or None
        An ISO 8601 UTC time such as ``2026-12-15T10:00:00Z``; None: now.

    Returns
    -------
    int or None
        Microseconds since 1970 UTC (``start_us`` of :func:`plan_messages`), None for now.

    Raises
    ------
    ParameterError
        Not such a time.
    """
    if text is None:
        return None
    from ._messages import Rejected, parse_timestamp

    try:
        return parse_timestamp(text)
    except Rejected:
        raise ParameterError(f"--start must be an ISO 8601 UTC time such as 2026-12-15T10:00:00Z (got {text!r})") from None

