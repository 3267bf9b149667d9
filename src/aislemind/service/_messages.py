"""Parsing and building the service's messages: worker poses, goals, VDA 5050 robot messages.

Every parser takes the raw MQTT payload (bytes) and returns a small record, or raises
:class:`Rejected` with one of the stable reasons in :data:`REASONS`, which the service
counts in its stats. Nothing here touches an estimator.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from types import ModuleType

from .._errors import ParameterError
from .._validation import MAX_ID, good_id

_orjson: ModuleType | None
try:  # a fast JSON parser (Apache-2.0 OR MIT); the standard library's when it is missing
    import orjson as _orjson
except ImportError:  # pragma: no cover - orjson is a dependency
    _orjson = None

__all__ = [
    "MAX_PAYLOAD",
    "REASONS",
    "MAX_ID",
    "RESERVED_GOAL_IDS",
    "GoalMsg",
    "PoseMsg",
    "Rejected",
    "RobotMsg",
    "check_topic_level",
    "format_timestamp",
    "good_id",
    "parse_connection",
    "parse_goal",
    "parse_json",
    "parse_pose",
    "parse_robot_position",
    "parse_timestamp",
]

MAX_PAYLOAD = 64 * 1024  # bytes: larger payloads are refused unread

# stable keys of the stats' "rejected" counts (a message refused and counted)
REASONS = {
    "oversized": "payload over 64 KiB",
    "not_json": "payload is not a UTF-8 JSON document",
    "wrong_type": "not a JSON object, a field missing or of the wrong type",
    "non_finite": "a NaN or infinite number",
    "bad_timestamp": "timestamp not ISO 8601 UTC, or before 1970",
    "unknown_map_id": "mapId differs from the service's --map-id",
    "time_going_back": "pose timestamp not after the worker's previous pose",
    "pose_off_map": "pose outside the map",
    "pose_in_obstacle": "pose deep inside an obstacle (farther from free floor than the pose tolerance)",
    "pose_in_unknown": "pose deep inside the map's unmapped (unknown) space (farther from free floor than the pose tolerance)",
    "reserved_goal_id": "goal id 'unknown' or 'irrational'",
    "goal_not_on_floor": "goal off the map or inside an obstacle",
    "too_many_goals": "more live goals than the model holds",
    "too_many_workers": "a new worker beyond --max-workers",
    "too_many_robots": "a new robot beyond --max-robots",
    "bad_id": f"worker, goal or robot id in the topic not 1 to {MAX_ID} printable characters",
    "time_in_future": "pose stamped more than a day ahead of the service's clock",
    "bad_topic": "topic not in the service's topic tree",
}

def check_topic_level(option: str, value: str) -> None:
    """Refuse (one line, naming ``option``) a value that cannot be one MQTT topic level: empty,
    with / + #, or with a character that is not printable (a broker drops a client whose topic
    holds a control character, and the service would only reconnect for ever)."""
    if not value or any(ch in value for ch in "/+#") or not value.isprintable():
        raise ParameterError(f"{option} must be one topic level of printable characters without / + # (got {value!r})")

RESERVED_GOAL_IDS = frozenset({"unknown", "irrational"})
_OFFLINE = frozenset({"OFFLINE", "CONNECTIONBROKEN", "CONNECTION_BROKEN"})
_CONNECTION_STATES = _OFFLINE | {"ONLINE", "HIBERNATING"}


class Rejected(Exception):
    """A message refused; ``reason`` is a key of :data:`REASONS`."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def _no_constant(name: str) -> float:
    raise Rejected("non_finite")


def parse_json(payload: bytes) -> object:
    """The JSON document in ``payload``; NaN / Infinity literals and numbers that overflow
    to infinity are refused (``non_finite``), as are payloads over :data:`MAX_PAYLOAD`."""
    if len(payload) > MAX_PAYLOAD:
        raise Rejected("oversized")
    if _orjson is not None:
        # orjson accepts a subset of what json.loads does (no NaN / Infinity literals, no BOM,
        # no lone surrogates, UTF-8 only): anything it refuses goes to json.loads below, so the
        # verdict and its reason are the standard library's. An integer beyond 64 bits comes
        # back as a float: parse_pose re-reads a document whose headerId is one.
        try:
            return _orjson.loads(payload)
        except _orjson.JSONDecodeError:
            pass
    return _stdlib_json(payload)


def _stdlib_json(payload: bytes) -> object:
    try:
        return json.loads(payload, parse_constant=_no_constant)
    except Rejected:
        raise
    except (ValueError, UnicodeDecodeError, RecursionError):
        raise Rejected("not_json") from None


def _object(doc: object) -> dict:
    if not isinstance(doc, dict):
        raise Rejected("wrong_type")
    return doc


def _number(obj: dict, key: str, required: bool = True) -> float | None:
    v = obj.get(key)
    if v is None:
        if required:
            raise Rejected("wrong_type")
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise Rejected("wrong_type")
    f = float(v)
    if not math.isfinite(f):
        raise Rejected("non_finite")
    return f


def _string(obj: dict, key: str) -> str | None:
    v = obj.get(key)
    if v is None:
        return None
    if not isinstance(v, str):
        raise Rejected("wrong_type")
    return v


_EPOCH = datetime(1970, 1, 1, tzinfo=UTC)


def parse_timestamp(s: object) -> int:
    """An ISO 8601 timestamp (``2026-12-15T10:00:00.100Z``; an offset other than Z is
    converted to UTC) as integer microseconds since 1970-01-01 UTC.

    A timestamp without a zone is refused (``bad_timestamp``): VDA 5050 times are UTC.
    """
    if not isinstance(s, str):
        raise Rejected("wrong_type")
    text = s.strip()
    if text.endswith(("Z", "z")):
        text = text[:-1] + "+00:00"
    # Python 3.11 reads at most 6 fractional digits: cut longer fractions (sub-microsecond)
    if "." in text:
        head, _, rest = text.partition(".")
        digits = len(rest) - len(rest.lstrip("0123456789"))
        if digits > 6:
            text = f"{head}.{rest[:6]}{rest[digits:]}"
    try:
        dt = datetime.fromisoformat(text)
    except ValueError:
        raise Rejected("bad_timestamp") from None
    if dt.tzinfo is None or "T" not in text.upper():
        raise Rejected("bad_timestamp")
    delta = dt - _EPOCH
    us = (delta.days * 86400 + delta.seconds) * 1_000_000 + delta.microseconds
    if us < 0:  # a clock before 1970 (year 1, a zeroed RTC): no time an intention can carry back
        raise Rejected("bad_timestamp")
    return us


_SECONDS: dict[int, str] = {}  # whole seconds since 1970: their ISO 8601 text


def format_timestamp(us: int) -> str:
    """Integer microseconds since 1970 UTC as ISO 8601 with milliseconds or, when they do
    not suffice, microseconds: ``2026-12-15T10:00:00.100Z``."""
    s, frac = divmod(int(us), 1_000_000)
    base = _SECONDS.get(s)
    if base is None:  # once per second of poses (every intention formats two timestamps)
        if len(_SECONDS) >= 4096:
            _SECONDS.clear()
        base = _SECONDS[s] = datetime.fromtimestamp(s, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{base}.{frac // 1000:03d}Z" if frac % 1000 == 0 else f"{base}.{frac:06d}Z"


@dataclass(frozen=True)
class PoseMsg:
    """A worker pose: ``t_us`` microseconds since 1970 UTC, metres, radians."""

    t_us: int
    timestamp: str
    x: float
    y: float
    theta: float | None
    map_id: str | None
    header_id: int | None


def parse_pose(payload: bytes, map_id: str | None = None) -> PoseMsg:
    """A pose message ``{"timestamp", "x", "y", "theta"?, "mapId"?, "headerId"?}``.

    Raises :class:`Rejected` (``unknown_map_id`` when it names a map other than ``map_id``).
    """
    obj = _object(parse_json(payload))
    if isinstance(obj.get("headerId"), float) and _orjson is not None:
        obj = _object(_stdlib_json(payload))  # an integer beyond 64 bits, read as a float by orjson
    ts = obj.get("timestamp")
    t_us = parse_timestamp(ts)
    x, y = _number(obj, "x"), _number(obj, "y")
    theta = _number(obj, "theta", required=False)
    mid = _string(obj, "mapId")
    hid = obj.get("headerId")
    if hid is not None and (isinstance(hid, bool) or not isinstance(hid, int)):
        raise Rejected("wrong_type")
    if map_id is not None and mid is not None and mid != map_id:
        raise Rejected("unknown_map_id")
    return PoseMsg(t_us, ts, x, y, theta, mid, hid)  # type: ignore[arg-type]


@dataclass(frozen=True)
class GoalMsg:
    """A live goal: position in metres, or ``removed`` for an empty retained payload."""

    goal_id: str
    x: float | None
    y: float | None

    @property
    def removed(self) -> bool:
        return self.x is None


def parse_goal(goal_id: str, payload: bytes, map_id: str | None = None) -> GoalMsg:
    """A goal message ``{"x", "y", "mapId"?}``; an empty payload removes the goal."""
    if goal_id in RESERVED_GOAL_IDS:
        raise Rejected("reserved_goal_id")
    if not goal_id:
        raise Rejected("bad_topic")
    if not good_id(goal_id):
        raise Rejected("bad_id")
    if len(payload) == 0:
        return GoalMsg(goal_id, None, None)
    obj = _object(parse_json(payload))
    x, y = _number(obj, "x"), _number(obj, "y")
    mid = _string(obj, "mapId")
    if map_id is not None and mid is not None and mid != map_id:
        raise Rejected("unknown_map_id")
    return GoalMsg(goal_id, x, y)


@dataclass(frozen=True)
class RobotMsg:
    """A robot position from a VDA 5050 ``state`` or ``visualization`` message (metres);
    ``None`` fields when the message carries no usable position (``why`` says so)."""

    robot_id: str
    x: float | None
    y: float | None
    why: str | None = None  # no_position, not_localized


def parse_robot_position(robot_id: str, payload: bytes, map_id: str | None = None) -> RobotMsg:
    """The position in a VDA 5050 2.x (``agvPosition``, ``positionInitialized``) or 3.0
    (``mobileRobotPosition``, ``localized``) ``state`` / ``visualization`` message.

    The fields read are checked against the official schemas' types (an equivalent model
    of the part we use): x, y, theta numbers, mapId a string, the flag a boolean. A position
    on another map than ``map_id`` raises ``unknown_map_id``; a position not initialised /
    not localised is returned without coordinates (``why='not_localized'``).
    """
    obj = _object(parse_json(payload))
    pos = obj.get("agvPosition")
    flag_key = "positionInitialized"
    if pos is None:
        pos = obj.get("mobileRobotPosition")
        flag_key = "localized"
    if pos is None:
        return RobotMsg(robot_id, None, None, "no_position")
    pos = _object(pos)
    x, y = _number(pos, "x"), _number(pos, "y")
    _number(pos, "theta", required=False)
    mid = _string(pos, "mapId")
    flag = pos.get(flag_key)
    if flag is not None and not isinstance(flag, bool):
        raise Rejected("wrong_type")
    if map_id is not None and mid != map_id:
        raise Rejected("unknown_map_id")
    if flag is False:
        return RobotMsg(robot_id, None, None, "not_localized")
    return RobotMsg(robot_id, x, y)


def parse_connection(payload: bytes) -> str:
    """The ``connectionState`` of a VDA 5050 ``connection`` message: ``'online'`` (ONLINE,
    HIBERNATING: still there) or ``'offline'`` (OFFLINE, CONNECTIONBROKEN, CONNECTION_BROKEN)."""
    obj = _object(parse_json(payload))
    state = obj.get("connectionState")
    if not isinstance(state, str) or state not in _CONNECTION_STATES:
        raise Rejected("wrong_type")
    return "offline" if state in _OFFLINE else "online"
