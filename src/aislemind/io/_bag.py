"""ROS bags in, without ROS: worker poses, robot positions and the floorplan via ``rosbags``.

Reads rosbag2 (sqlite3 and MCAP storage, a directory or its single file) and ROS 1 ``.bag``
files with the pure-Python `rosbags` package (Apache-2.0). Message definitions come from
the bag where it has them (MCAP, ROS 1) and from the ROS 2 Humble type store otherwise
(sqlite3); ``people_msgs/People`` is known even when the bag does not define it.

=================================  ===================================================
topic                              messages
=================================  ===================================================
``--pose-topic``                   ``geometry_msgs/PoseStamped``,
                                   ``geometry_msgs/PoseWithCovarianceStamped``,
                                   ``nav_msgs/Odometry`` (one worker), or
                                   ``people_msgs/People`` (one worker per person name;
                                   no heading)
``--robots-topic`` (repeatable)    ``nav_msgs/Odometry``, ``PoseStamped`` or
                                   ``PoseWithCovarianceStamped`` (one robot per topic,
                                   named by the topic), or ``geometry_msgs/PoseArray``
                                   (every robot in each message, named by the topic and
                                   the index)
``--map-topic``                    ``nav_msgs/OccupancyGrid`` (the first message)
=================================  ===================================================

Time. A message's time is its header stamp (the bag's receive time when the stamp is
zero), in seconds since UTC midnight of the first pose's day, as the live service counts
it: ROS stamps are seconds since 1970, too large for exact fractions of a second in a
double. The robots' fleet changes at every robot message and holds until the next
(:class:`~aislemind.io.RobotTrack`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._errors import InputError, MapError, ParameterError
from ._poses import Poses
from ._report import SkipReport
from ._robots import RobotTrack

__all__ = ["BagData", "POSE_TYPES", "ROBOT_TYPES", "occupancy_grid_from_msg", "read_bag"]

POSE_TYPES = ("geometry_msgs/PoseStamped", "geometry_msgs/PoseWithCovarianceStamped", "nav_msgs/Odometry", "people_msgs/People")
ROBOT_TYPES = ("nav_msgs/Odometry", "geometry_msgs/PoseStamped", "geometry_msgs/PoseWithCovarianceStamped", "geometry_msgs/PoseArray")
MAP_TYPE = "nav_msgs/OccupancyGrid"
_DAY_NS = 86_400 * 1_000_000_000

# people_msgs (wg-perception/people, BSD): not in the ROS 2 type stores
PEOPLE_MSGS = {
    "people_msgs/msg/Person": (
        "string name\ngeometry_msgs/Point position\ngeometry_msgs/Point velocity\nfloat64 reliability\n"
        "string[] tagnames\nstring[] tags\n"
    ),
    "people_msgs/msg/People": "std_msgs/Header header\npeople_msgs/Person[] people\n",
}


@dataclass
class BagData:
    """What :func:`read_bag` found.

    Attributes
    ----------
    workers : dict of str to Poses
        Each worker's poses in bag order (one entry, named by the pose topic, unless the topic
        holds ``people_msgs/People``: then one per person name, in first-seen order).
    robots : RobotTrack or None
        None when no robots topic was asked for.
    grid : OccupancyGrid or None
        The floorplan from the map topic (None when none was asked for).
    origin_ns : int
        Times are seconds after this (UTC midnight of the first pose's day), nanoseconds since 1970.
    report : SkipReport
        Messages skipped (no usable position).
    people : bool
        Whether the poses came from ``people_msgs/People`` (one worker per person).
    """

    workers: dict[str, Poses]
    robots: RobotTrack | None
    grid: object | None
    origin_ns: int
    report: SkipReport = field(default_factory=lambda: SkipReport("bag"))
    people: bool = False


def _plain(msgtype: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs/PoseStamped``."""
    return msgtype.replace("/msg/", "/")


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _stamp_ns(msg, bag_ns: int) -> int:
    h = getattr(msg, "header", None)
    if h is None:
        return bag_ns
    ns = int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec)
    return ns if ns > 0 else bag_ns


def _pose_of(msg, kind: str):
    """The ``geometry_msgs/Pose`` inside a pose-like message."""
    if kind == "geometry_msgs/PoseStamped":
        return msg.pose
    return msg.pose.pose  # PoseWithCovarianceStamped, Odometry


def _float32_decimal(v: float) -> float:
    """A float32 field as the decimal it was written from (0.05, not 0.0500000007)."""
    return float(np.format_float_positional(np.float32(v), unique=True, trim="-"))


def occupancy_grid_from_msg(msg, source: str, free_thresh: float = 0.196, occupied_thresh: float = 0.65,
                            max_cells: int | None = None):
    """A ``nav_msgs/OccupancyGrid`` message as an :class:`~aislemind.maps.OccupancyGrid`.

    The rules of a ROS map file (map_server's trinary mode with the default thresholds):
    a cell is free when its occupancy probability (value / 100) is below ``free_thresh``,
    occupied above ``occupied_thresh``, unknown otherwise and at -1; only free cells are
    walkable. Row 0 of the message's data is the row at the origin, as in the grid. The
    resolution, a float32 in the message, is read as the decimal it was written from. A map
    beyond ``max_cells`` (default: ``$AISLEMIND_MAX_CELLS`` or the project's limit) or beyond
    float precision is refused with :class:`MapError`.
    """
    from .._validation import check_map_frame, check_map_size
    from ..maps import OccupancyGrid

    info = msg.info
    w, h = int(info.width), int(info.height)
    res = _float32_decimal(info.resolution)
    if not (math.isfinite(res) and res > 0):
        raise MapError(f"{source}: OccupancyGrid resolution must be positive (got {info.resolution})")
    check_map_size(source, h, w, res, max_cells)
    if w <= 0 or h <= 0 or len(msg.data) != w * h:
        raise MapError(f"{source}: OccupancyGrid of {w} x {h} cells holds {len(msg.data)} values")
    data = np.asarray(msg.data, dtype=np.int16)
    v = data.reshape(h, w)
    occ = v / 100.0
    known = v >= 0
    free = known & (occ < free_thresh) & ~(occ > occupied_thresh)
    unknown = ~known | (~free & ~(occ > occupied_thresh))
    o = info.origin
    origin = (float(o.position.x), float(o.position.y), _yaw(o.orientation))
    if not all(math.isfinite(c) for c in origin):
        raise MapError(f"{source}: OccupancyGrid origin must be finite")
    check_map_frame(source, res, origin, h, w)
    return OccupancyGrid(free=free, resolution=res, origin=origin, unknown=unknown, source=source)


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in PEOPLE_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def _open(path: Path):
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise InputError(f"{path}: no such bag")
    try:
        reader = AnyReader([path], default_typestore=_typestore())
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds (AnyReaderError, ReaderError, yaml, sqlite)
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: cannot read bag ({first})") from None
    return reader


def _connections(reader, path: Path, topic: str, allowed: Sequence[str], what: str):
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        have = ", ".join(sorted({f"{c.topic} ({_plain(c.msgtype)})" for c in reader.connections})) or "none"
        raise InputError(f"{path}: no topic {topic!r} for the {what} (topics: {have})")
    kinds = {_plain(c.msgtype) for c in conns}
    bad = kinds - set(allowed)
    if bad or len(kinds) != 1:
        raise InputError(f"{path}: topic {topic!r} holds {', '.join(sorted(kinds))}; the {what} must be one of "
                         f"{', '.join(allowed)}")
    return conns, kinds.pop()


def read_bag(
    path: str | Path,
    pose_topic: str,
    robots_topics: Sequence[str] = (),
    map_topic: str | None = None,
    max_cells: int | None = None,
) -> BagData:
    """Read worker poses, robots and the floorplan from a ROS 1 or ROS 2 bag.

    Parameters
    ----------
    path : str or Path
        A rosbag2 directory (or its ``.mcap`` / ``.db3`` file) or a ROS 1 ``.bag`` file.
    pose_topic : str
        The worker's poses (see the module's table for the message types).
    robots_topics : sequence of str
        Robot position topics.
    map_topic : str, optional
        A ``nav_msgs/OccupancyGrid`` topic.
    max_cells : int, optional
        Refuse a larger map (see :func:`occupancy_grid_from_msg`).

    Raises
    ------
    InputError
        The bag cannot be read, a topic is missing, or holds a message type not listed.
    MapError
        The map message is inconsistent.
    """
    path = Path(path)
    if not pose_topic:
        raise ParameterError("--pose-topic is required with --bag")
    from ._poses import Poses

    report = SkipReport(path.name)
    reader = _open(path)
    try:
        pose_conns, pose_kind = _connections(reader, path, pose_topic, POSE_TYPES, "worker poses")
        robot_conns = {}
        for rt in dict.fromkeys(robots_topics):
            robot_conns[rt] = _connections(reader, path, rt, ROBOT_TYPES, "robots")
        map_conns = _connections(reader, path, map_topic, (MAP_TYPE,), "map")[0] if map_topic else []

        grid = None
        if map_conns:
            for conn, _ts, raw in reader.messages(connections=map_conns):
                grid = occupancy_grid_from_msg(_deserialize(reader, raw, conn, path), f"{path}:{map_topic}",
                                              max_cells=max_cells)
                break
            if grid is None:
                raise InputError(f"{path}: topic {map_topic!r} has no message")

        # worker poses: (ns, x, y, theta) per worker
        rows: dict[str, list[tuple[int, float, float, float]]] = {}
        for conn, bag_ns, raw in reader.messages(connections=pose_conns):
            msg = _deserialize(reader, raw, conn, path)
            ns = _stamp_ns(msg, bag_ns)
            if pose_kind == "people_msgs/People":
                for k, person in enumerate(msg.people):
                    name = person.name or f"person{k}"
                    rows.setdefault(name, []).append((ns, float(person.position.x), float(person.position.y), math.nan))
            else:
                p = _pose_of(msg, pose_kind)
                rows.setdefault(pose_topic.strip("/") or pose_topic, []).append(
                    (ns, float(p.position.x), float(p.position.y), _yaw(p.orientation)))
        if not rows:
            raise InputError(f"{path}: topic {pose_topic!r} has no pose")
        first_ns = min(r[0][0] for r in rows.values())
        origin = first_ns - first_ns % _DAY_NS
        workers = {}
        for name, rs in rows.items():
            a = np.array([(ns - origin) / 1e9 for ns, *_ in rs])
            xy = np.array([(x, y, th) for _, x, y, th in rs], dtype=float).reshape(-1, 3)
            workers[name] = Poses(a, xy[:, 0].copy(), xy[:, 1].copy(), xy[:, 2].copy(), has_theta=pose_kind != "people_msgs/People")

        track = None
        if robot_conns:
            events: list[tuple[int, int, str, list[tuple[str, float, float]]]] = []
            seq = 0
            for rt, (conns, kind) in robot_conns.items():
                name = rt.strip("/") or rt
                for conn, bag_ns, raw in reader.messages(connections=conns):
                    msg = _deserialize(reader, raw, conn, path)
                    ns = _stamp_ns(msg, bag_ns)
                    if kind == "geometry_msgs/PoseArray":
                        pts = [(f"{name}/{k}", float(p.position.x), float(p.position.y)) for k, p in enumerate(msg.poses)]
                    else:
                        p = _pose_of(msg, kind)
                        pts = [(name, float(p.position.x), float(p.position.y))]
                    events.append((ns, seq, rt, pts))
                    seq += 1
            track = _track(events, origin, kind_of={rt: k for rt, (_, k) in robot_conns.items()}, report=report)
    finally:
        reader.close()
    return BagData(workers, track, grid, origin, report, people=pose_kind == "people_msgs/People")


def _deserialize(reader, raw: bytes, conn, path: Path):
    try:
        return reader.deserialize(raw, conn.msgtype)
    except Exception as exc:  # noqa: BLE001 - a broken message body
        raise InputError(f"{path}: cannot decode a {_plain(conn.msgtype)} message on {conn.topic!r} ({exc})") from None


def _track(events, origin: int, kind_of: dict[str, str], report: SkipReport) -> RobotTrack:
    """The fleet after each robot message (messages at the same time make one frame)."""
    events.sort(key=lambda e: (e[0], e[1]))
    current: dict[str, tuple[float, float]] = {}
    arrays: dict[str, list[str]] = {}  # a PoseArray topic's robots (replaced whole by each message)
    times: list[float] = []
    frames: list[np.ndarray] = []
    ids: list[tuple[str, ...]] = []
    for i, (ns, _, rt, pts) in enumerate(events):
        if kind_of[rt] == "geometry_msgs/PoseArray":
            for old in arrays.get(rt, []):
                current.pop(old, None)
            arrays[rt] = [n for n, _, _ in pts]
        for n, x, y in pts:
            if math.isfinite(x) and math.isfinite(y):
                current[n] = (x, y)
            else:
                current.pop(n, None)
                report.add("robot position that is not finite (dropped)")
        if i + 1 < len(events) and events[i + 1][0] == ns:
            continue  # the frame is complete after the last message at this time
        times.append((ns - origin) / 1e9)
        frames.append(np.array(list(current.values()), dtype=float).reshape(-1, 2))
        ids.append(tuple(current))
    for f in frames:
        f.setflags(write=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return RobotTrack(np.array(times, dtype=float), tuple(frames), tuple(ids))
