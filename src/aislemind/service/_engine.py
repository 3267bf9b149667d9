"""The service's engine: one site's template estimator, one spawned estimator per worker.

No network here: :meth:`Engine.handle` takes a topic and a raw payload and returns what to
publish, so the engine is tested without a broker and the MQTT adapter stays thin.

Sharing. The template :class:`~aislemind.estimation.Estimator` owns the graph, the robot-cut
path distances and the walking distance fields; each worker's estimator is spawned from it
and keeps only its belief. Robot messages only mark the fleet as changed; before the next
pose update the robots are applied once to the shared distances (not once per worker), and
every worker's estimator sees the same array. Live goals build a new template in the
background (the fields of goals that did not move are reused) and each worker's belief is
carried over to an estimator spawned from it.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
import zlib
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .._errors import GoalError, ParameterError
from .._validation import cut
from .._warnings import NarrowGapWarning
from ._messages import (
    RESERVED_GOAL_IDS,
    Rejected,
    check_topic_level,
    format_timestamp,
    good_id,
    parse_connection,
    parse_goal,
    parse_pose,
    parse_robot_position,
)
from ._path import PathMemo, goal_field
from ._path import warm as path_warm

log = logging.getLogger("aislemind.service")

#: goals refused for want of room kept to come in later (``Engine.waiting``)
MAX_WAITING = 1000

if TYPE_CHECKING:
    from ..estimation import Estimate, Estimator, Params
    from ..graph import Goal
    from ..maps import OccupancyGrid

__all__ = ["Engine", "EngineConfig", "Outgoing", "parse_shard", "shard_of"]

TOPIC_ROOT = "aislemind/v1"
DEFAULT_VDA_PREFIXES = ("uagv/v2", "vda5050/v3")
_DAY_US = 86_400 * 1_000_000


def shard_of(worker_id: str, n: int) -> int:
    """The shard (1..n) a worker id hashes into (CRC-32 of its UTF-8 bytes: stable across
    processes, machines and Python versions)."""
    return zlib.crc32(worker_id.encode("utf-8")) % n + 1


def parse_shard(text: str) -> tuple[int, int]:
    """``'I/N'`` (1 <= I <= N) as ``(I, N)``."""
    try:
        i_s, n_s = text.split("/")
        i, n = int(i_s), int(n_s)
    except ValueError:
        raise ParameterError(f"--shard must be I/N, e.g. 1/2 (got {text!r})") from None
    if not (n >= 1 and 1 <= i <= n):
        raise ParameterError(f"--shard I/N needs 1 <= I <= N (got {text!r})")
    return i, n


@dataclass(frozen=True)
class EngineConfig:
    """What the service is told on the command line.

    Attributes
    ----------
    site : str
        Our topics live under ``aislemind/v1/SITE/``.
    map_id : str or None
        Positions naming another ``mapId`` are refused; None accepts any.
    robot_stale : float
        Seconds a robot reported OFFLINE / CONNECTIONBROKEN stays an obstacle at its last position.
    worker_timeout : float
        Seconds without a pose after which a worker (and its belief) is dropped.
    shard : (int, int)
        ``(I, N)``: estimate only the workers whose id hashes into share I of N.
    corridor_width : float
        Width of the keep-out corridor round the predicted path, metres (sent in every intention).
    vda_prefixes : tuple of str
        VDA 5050 topic prefixes (``interfaceName/majorVersion``) to read robots from.
    manufacturers : tuple of str
        Read only these manufacturers' robots (the ``manufacturer`` topic level); empty: every
        robot on the broker. A broker shared by several fleets or sites needs it: otherwise
        another fleet's robots become obstacles here.
    """

    site: str = "default"
    map_id: str | None = None
    robot_stale: float = 10.0
    worker_timeout: float = 30.0
    shard: tuple[int, int] = (1, 1)
    corridor_width: float = 1.2
    vda_prefixes: tuple[str, ...] = DEFAULT_VDA_PREFIXES
    manufacturers: tuple[str, ...] = ()
    max_workers: int = 1000
    max_robots: int = 1000

    def __post_init__(self) -> None:
        check_topic_level("--site", self.site)
        for name in ("max_workers", "max_robots"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"--{name.replace('_', '-')} must be a whole number >= 1 (got {v!r})")
        for name in ("robot_stale", "worker_timeout", "corridor_width"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"--{name.replace('_', '-')} must be a positive number (got {v})")
        for p in self.vda_prefixes:
            if not p or any(ch in p for ch in "+#") or p.startswith(TOPIC_ROOT):
                raise ParameterError(f"bad VDA 5050 prefix {p!r}")
        for m in self.manufacturers:
            check_topic_level("--manufacturer", m)

    @property
    def base(self) -> str:
        return f"{TOPIC_ROOT}/{self.site}"

    def subscriptions(self) -> list[tuple[str, int]]:
        """(topic filter, QoS) the service subscribes to."""
        subs = [(f"{self.base}/workers/+/pose", 1), (f"{self.base}/goals/+", 1)]
        for p in self.vda_prefixes:
            for m in self.manufacturers or ("+",):
                subs += [(f"{p}/{m}/+/state", 0), (f"{p}/{m}/+/visualization", 0), (f"{p}/{m}/+/connection", 1)]
        return subs


@dataclass(frozen=True)
class Outgoing:
    """A message to publish: topic, JSON-able payload, QoS, retain."""

    topic: str
    payload: dict
    qos: int = 0
    retain: bool = False


@dataclass
class _Worker:
    est: Estimator
    seen: float  # monotonic seconds of the last accepted pose
    last_us: int  # timestamp of the last accepted pose
    header_id: int = 0
    memo: PathMemo = field(default_factory=PathMemo)  # the last predicted path's cell chain
    behind: list[int] = field(default_factory=list)  # timestamps of the poses refused in a row as far behind last_us
    counted: dict[str, int] = field(default_factory=dict)  # the estimator's report counts already taken, by reason
    counted_total: int = 0  # and their sum (an update that noted nothing is told by it alone)

    def news(self) -> dict[str, int]:
        """What the estimator's report counted since the last call, by reason (then taken)."""
        report = self.est.report
        if report.total == self.counted_total:
            return {}
        new = {r: n - self.counted.get(r, 0) for r, n in report.counts.items() if n > self.counted.get(r, 0)}
        self.counted, self.counted_total = dict(report.counts), report.total
        return new


_FUTURE_US = 86_400 * 1_000_000  # a pose stamped more than a day ahead of the service's clock is refused
_BEHIND_US = 2_000_000  # poses this far behind their worker's last, three in a row: the last was wrong

# the estimator's skip reasons for a pose off the floor -> the stats' rejected reasons
_OFF_FLOOR = {
    "pose outside the map": "pose_off_map",
    "pose deep inside an obstacle": "pose_in_obstacle",
    "pose deep inside unmapped space": "pose_in_unknown",
}


# the estimator's notes on a pose it took (or skipped as untrackable) -> the stats' ignored keys
_NOTED = {
    "pose jump faster than max_speed (taken as the new reference)": "tracking_jump",
    "pose after a tracking gap longer than max_gap (taken as the new reference)": "tracking_gap",
    "pose with no Voronoi node in sight (skipped)": "no_node_in_sight",
    "pose inside an obstacle (moved to the nearest free cell)": "pose_moved_to_floor",
    "pose inside unmapped space (moved to the nearest free cell)": "pose_moved_to_floor",
}


def _off_floor(news: dict[str, int]) -> str | None:
    """The rejected reason of a pose the estimator just skipped as off the floor (``news``:
    what its report counted for it, :meth:`_Worker.news`), else None."""
    for reason, key in _OFF_FLOOR.items():
        if reason in news:
            return key
    return None


@dataclass
class _Robot:
    xy: tuple[float, float]
    offline_since: float | None = None


@dataclass
class _Stats:
    messages_in: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)
    ignored: Counter = field(default_factory=Counter)
    intentions: int = 0
    errors: int = 0
    latency: deque = field(default_factory=lambda: deque(maxlen=20000))
    engine_time: deque = field(default_factory=lambda: deque(maxlen=20000))
    update_time: deque = field(default_factory=lambda: deque(maxlen=20000))  # engine_time of the poses that sent an intention


class Engine:
    """One site's estimators, robots and goals.

    Parameters
    ----------
    grid : OccupancyGrid
        The floorplan.
    goals : sequence of Goal
        The starting goal set (``--goals``).
    params : Params, optional
        Estimator parameters (default: ``Params.preset('default')``).
    config : EngineConfig, optional
    clock : callable, optional
        Monotonic seconds (default ``time.monotonic``), for the worker timeout and robot staleness.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        goals: tuple[Goal, ...] | list[Goal] = (),
        params: Params | None = None,
        config: EngineConfig | None = None,
        clock=time.monotonic,
    ) -> None:
        from ..estimation import Estimator, Params

        self.grid = grid
        self.params = params or Params()
        self.config = config or EngineConfig()
        self.clock = clock
        # how far off the map a robot still matters (its disc, and the sight lines that keep the
        # worker width or the wide berth from it, a cell more to be safe), and the map's size
        p = self.params
        reach = p.robot_radius + max(p.worker_width or 0.0, p.wide_berth or 0.0) + grid.resolution
        self._robot_reach = (reach, grid.shape[1] * grid.resolution, grid.shape[0] * grid.resolution)
        self.goals: dict[str, Goal] = {}
        for g in goals:
            self._check_goal_id(g.id)
            self.goals[g.id] = g
        if len(self.goals) > self.params.max_goals:
            raise GoalError(f"{len(self.goals)} goals; the model holds at most {self.params.max_goals}")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.template: Estimator = Estimator(self._graph(tuple(self.goals.values())), self.params)
        _log_cut_off(caught)
        path_warm(self.template)  # predicted paths' step directions and compiled code, not in the first intention
        self._warm_estimator()
        self.workers: dict[str, _Worker] = {}
        self.robots: dict[str, _Robot] = {}
        self._robots_arr = np.zeros((0, 2))
        self._robots_dirty = False
        self.wanted: dict[str, Goal] = dict(self.goals)  # the goal set asked for (applied by rebuild)
        # goals refused for want of room (too_many_goals), first come first served: they come
        # in as goals leave, so that an instance that saw the set grow and shrink holds what a
        # fresh one given the same retained goals holds (at most MAX_WAITING, the oldest dropped)
        self.waiting: dict[str, Goal] = {}
        self.origin_us: int | None = None
        self.stats = _Stats()
        self.started = clock()
        self.latest: dict[str, dict] = {}  # worker id: its last intention payload (for the dashboard)
        # observers (the recorder, the Foxglove bridge): on_input(topic, payload) before a message is
        # handled, on_output(Outgoing) after, on_goals(goals) when a goal set is installed,
        # on_goals_refused() when one asked for is given up, on_tick()
        self.taps: list = []

    def _warm_estimator(self) -> None:
        """A scratch worker walks a few metres of the graph past a robot, so that the estimator's
        compiled functions are loaded now, not in the first workers' updates (10-50 ms each the
        first time); the shared distances are then cut for no robots again, as they were."""
        g = self.template.graph
        if not self.goals or g.n_nodes < 3:
            return
        from scipy.sparse.csgraph import breadth_first_order

        none = np.zeros((0, 2))
        try:
            centre = int(np.argmin(np.hypot(*(g.node_xy - g.node_xy.mean(axis=0)).T)))  # inside the racks: narrow aisles
            order, pred = breadth_first_order(g.adjacency(), centre, directed=False, return_predecessors=True)
            chain = [int(order[min(len(order) - 1, 150)])]
            while pred[chain[-1]] >= 0:
                chain.append(int(pred[chain[-1]]))
            nodes = g.node_xy[chain]
            walk = [a + (b - a) * s for a, b in zip(nodes[:-1], nodes[1:])
                    for s in np.arange(0.0, 1.0, 0.12 / max(1e-9, float(np.hypot(*(b - a)))))]
            scratch = self.template.spawn()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                # robots on every node round the middle of the walk: ways cut, detours, association
                mid = nodes[len(nodes) // 2]
                scratch.update_robots(g.node_xy[np.hypot(*(g.node_xy - mid).T) < 4.0])
                for k, (x, y) in enumerate(walk[:200]):
                    scratch.update(0.1 * (k + 1), float(x), float(y))
        except Exception:  # noqa: BLE001 - only a warm-up: the first updates are then slower
            pass
        finally:
            self.template.update_robots(none)  # the scratch shared the template's robots

    # -- goals -----------------------------------------------------------------------
    @staticmethod
    def _check_goal_id(gid: str) -> None:
        if gid in RESERVED_GOAL_IDS:
            raise GoalError(f"goal id {gid!r} is reserved (the states 'unknown' and 'irrational')")

    def _graph(self, goals: tuple[Goal, ...]):
        from ..graph import build_graph

        return build_graph(self.grid, goals, node_spacing=self.params.node_spacing)

    @property
    def goals_pending(self) -> bool:
        """Whether the goal set asked for differs from the one in use."""
        return self.wanted != self.goals

    def build_template(self, goals: tuple[Goal, ...]) -> Estimator:
        """A new template estimator for ``goals``, reusing the walking distance fields of goals
        that did not move. Pure computation, safe in a worker thread while the loop goes on."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            # the same GVD with the goals relinked, as Estimator.add_goal does (the template's
            # belief is never updated: the new one starts fresh too)
            new = self.template.with_goals(goals)
        _log_cut_off(caught)
        path_warm(new)
        return new

    def install(self, goals: tuple[Goal, ...], template: Estimator) -> None:
        """Use ``template`` (built for ``goals`` by :meth:`build_template`) from now on; every
        worker's belief moves to an estimator spawned from it (goals added start fresh in it,
        goals removed give their probability to unknown, goals moved keep theirs)."""
        template.update_robots(self._robots_arr)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for w in self.workers.values():
                w.est = template.spawn(carry=w.est)  # the belief moves to the new graph
        self.template = template
        self.goals = {g.id: g for g in goals}
        for tap in self.taps:
            tap.on_goals(goals)

    def refuse_wanted(self) -> None:
        """Give up the goal set asked for (the graph could not take it): keep the one in use,
        count it as ``goal_not_on_floor``; the taps' ``on_goals_refused`` hear of it."""
        self.stats.rejected["goal_not_on_floor"] += 1
        self.wanted = dict(self.goals)
        for tap in self.taps:
            tap.on_goals_refused()

    def rebuild_now(self) -> bool:
        """Apply the goal set asked for, in this thread; returns whether anything changed."""
        if not self.goals_pending:
            return False
        goals = tuple(self.wanted.values())
        self.install(goals, self.build_template(goals))
        return True

    def _on_goal(self, gid: str, payload: bytes) -> None:
        from ..graph import Goal

        msg = parse_goal(gid, payload, self.config.map_id)
        if msg.removed:
            self.waiting.pop(gid, None)
            if self.wanted.pop(gid, None) is not None:
                while self.waiting and len(self.wanted) < self.params.max_goals:  # room: the first waiting comes in
                    first = next(iter(self.waiting))
                    self.wanted[first] = self.waiting.pop(first)
            return
        cur = self.wanted.get(gid)
        if cur is not None and (cur.x, cur.y) == (msg.x, msg.y):
            return
        xy = np.array([msg.x, msg.y])
        if not (bool(self.grid.contains(xy)) and bool(self.grid.is_free(xy))):
            self.waiting.pop(gid, None)  # (its place in the queue was for the old position)
            raise Rejected("goal_not_on_floor")
        assert msg.x is not None and msg.y is not None  # a goal not removed has both
        goal = Goal(gid, float(msg.x), float(msg.y))
        if cur is None and len(self.wanted) >= self.params.max_goals:
            if gid in self.waiting:
                self.waiting[gid] = goal  # moved while waiting: its place kept
            else:
                if len(self.waiting) >= MAX_WAITING:
                    del self.waiting[next(iter(self.waiting))]
                self.waiting[gid] = goal
            raise Rejected("too_many_goals")
        self.wanted[gid] = goal

    # -- robots ----------------------------------------------------------------------
    def _on_robot(self, rid: str, kind: str, payload: bytes) -> None:
        now = self.clock()
        if kind == "connection":
            state = parse_connection(payload)
            r = self.robots.get(rid)
            if r is not None:
                r.offline_since = (r.offline_since or now) if state == "offline" else None
            return
        manufacturer, _, serial = rid.partition("/")
        if not (good_id(manufacturer) and good_id(serial)):
            raise Rejected("bad_id")
        msg = parse_robot_position(rid, payload, self.config.map_id)
        if msg.x is None or msg.y is None:
            self.stats.ignored[msg.why or "no_position"] += 1
            return
        r = self.robots.get(rid)
        xy = (msg.x, msg.y)
        if not self._near_floor(msg.x, msg.y):
            # nowhere near the floor (another map's frame, a glitch): it blocks nothing here
            if r is not None:
                del self.robots[rid]
                self._robots_dirty = True
            self.stats.ignored["robot_off_map"] += 1
            return
        if r is None:
            if len(self.robots) >= self.config.max_robots:
                raise Rejected("too_many_robots")
            self.robots[rid] = _Robot(xy)
            self._robots_dirty = True
        else:
            r.offline_since = None
            if r.xy != xy:
                r.xy = xy
                self._robots_dirty = True

    def _near_floor(self, x: float, y: float) -> bool:
        """Whether a robot at (x, y) can matter to the map at all: the point in the map's own
        frame (its origin's yaw undone) within the robots' reach of the map's rectangle."""
        g = self.grid
        ox, oy, yaw = g.origin
        dx, dy = x - ox, y - oy
        if yaw:
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = c * dx + s * dy, -s * dx + c * dy
        reach, width, height = self._robot_reach
        return -reach <= dx <= width + reach and -reach <= dy <= height + reach

    def robot_positions(self) -> np.ndarray:
        """(k, 2) the robots now in force (first-seen order), metres."""
        return np.array([r.xy for r in self.robots.values()], dtype=float).reshape(-1, 2)

    def _apply_robots(self) -> None:
        """Robots changed since the last pose: cut the shared distances once."""
        if not self._robots_dirty:
            return
        self._robots_dirty = False
        arr = self.robot_positions()
        if np.array_equal(arr, self._robots_arr):
            return
        self._robots_arr = arr
        self.template.update_robots(arr)  # every worker's estimator shares the template's robots

    # -- workers ---------------------------------------------------------------------
    def owns(self, worker_id: str) -> bool:
        """Whether this instance's shard estimates ``worker_id``."""
        i, n = self.config.shard
        return n == 1 or shard_of(worker_id, n) == i

    def seconds(self, t_us: int) -> float:
        """A pose timestamp as estimator time: seconds since UTC midnight of the first pose's day
        (exact decimal fractions stay exact: 10:00:00.100 gives 36000.1, as a file would)."""
        if self.origin_us is None:
            self.origin_us = t_us - t_us % _DAY_US
        return (t_us - self.origin_us) / 1e6

    def _on_pose(self, wid: str, payload: bytes) -> Outgoing | None:
        if not self.owns(wid):
            self.stats.ignored["other_shard"] += 1
            return None
        if not good_id(wid):
            raise Rejected("bad_id")
        msg = parse_pose(payload, self.config.map_id)
        if msg.t_us > time.time_ns() // 1000 + _FUTURE_US:  # no clock is a day fast: a glitch
            raise Rejected("time_in_future")
        w = self.workers.get(wid)
        now = self.clock()
        if w is None and len(self.workers) >= self.config.max_workers:
            raise Rejected("too_many_workers")
        self._apply_robots()
        if w is not None and msg.t_us <= w.last_us:
            if not self._clock_was_wrong(w, msg.t_us):
                raise Rejected("time_going_back")
            old: _Worker | None = self.workers.pop(wid)  # its last poses were stamped ahead of its clock: start again from this one
            self.stats.ignored["worker_clock_reset"] += 1
            header = w.header_id  # (its intentions' headerId goes on: consumers key on it)
            w = None
        else:
            old, header = None, 0
        t = self.seconds(msg.t_us)
        t0 = time.perf_counter()
        if w is None:
            est = self.template.spawn()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                e = est.update(t, msg.x, msg.y, msg.theta)
            w = _Worker(est, now, msg.t_us)
            w.header_id = header
            news = w.news()
            off = _off_floor(news)
            if off is not None:  # no worker is made of a pose nobody can stand at
                if old is not None:  # (nor is the one whose clock was wrong lost for it: its headerId goes on)
                    self.workers[wid] = old
                raise Rejected(off)
            self.workers[wid] = w
        else:
            e = w.est.update(t, msg.x, msg.y, msg.theta)
            news = w.news()
            off = _off_floor(news)
            if off is not None:  # skipped by the estimator, which keeps its last pose
                w.seen = now
                raise Rejected(off)
        w.seen, w.last_us = now, msg.t_us
        w.behind.clear()
        for reason, n in news.items():  # what the estimator noted about the pose it took
            key = _NOTED.get(reason)
            if key is not None:
                self.stats.ignored[key] += n
        if e is None:
            self.stats.engine_time.append(time.perf_counter() - t0)
            return None
        out = self._intention(wid, w, e, msg.t_us)
        dt = time.perf_counter() - t0
        self.stats.engine_time.append(dt)
        self.stats.update_time.append(dt)
        return out

    def _clock_was_wrong(self, w: _Worker, t_us: int) -> bool:
        """Whether a pose refused as not after its worker's last shows that the last was stamped
        ahead of the worker's clock (a glitch, a device whose clock was set back): the third
        such pose in a row, each after the one before and each more than ``_BEHIND_US`` behind
        the last accepted pose. A pose stamped a moment ahead heals itself as the clock catches
        up (it costs those moments); without this, one stamped minutes ahead refused the
        worker's every pose until ``worker_timeout`` dropped it."""
        if t_us >= w.last_us - _BEHIND_US:  # a repeat or a moment behind: heals as the clock goes on
            w.behind.clear()
            return False
        if w.behind and t_us <= w.behind[-1]:
            w.behind.clear()  # not one clock going on: this pose starts the run afresh
        w.behind.append(t_us)
        return len(w.behind) >= 3

    def _intention(self, wid: str, w: _Worker, e: Estimate, t_us: int) -> Outgoing:
        path: list[tuple[float, float]] = []
        if e.state not in RESERVED_GOAL_IDS:
            est = w.est
            f = goal_field(est, e.state)
            xy = est.position
            if f is not None and xy is not None:
                goal = est.graph.goals[est.graph.goal_ids.index(e.state)]
                # predicted_path's points; the worker's last cell chain is reused when it can be
                # (the field is the same array while the graph stays: it keys the memo)
                path = w.memo.path(self.grid, f, xy, (goal.x, goal.y), f, 0)
        w.header_id += 1
        payload = {
            "headerId": w.header_id,
            "timestamp": format_timestamp(time.time_ns() // 1000),
            "poseTimestamp": format_timestamp(t_us),
            "workerId": wid,
            "state": e.state,
            "goals": {g: float(p) for g, p in zip(e.goal_ids, e.p_goals)},
            "unknown": float(e.p_unknown),
            "irrational": float(e.p_irrational),
            "predictedPath": [{"x": x, "y": y} for x, y in path],
            "corridorWidth": self.config.corridor_width,
        }
        if self.config.map_id is not None:
            payload["mapId"] = self.config.map_id
        self.stats.intentions += 1
        self.latest[wid] = payload
        return Outgoing(f"{self.config.base}/workers/{wid}/intention", payload)

    # -- the router ------------------------------------------------------------------
    def classify(self, topic: str) -> tuple[str, str] | None:
        """(kind, id) of a topic: kind pose / goal / state / visualization / connection and the
        worker, goal or robot (``manufacturer/serialNumber``) id; None for a foreign topic."""
        base = self.config.base + "/"
        if topic.startswith(base):
            rest = topic[len(base):].split("/")
            if len(rest) == 3 and rest[0] == "workers" and rest[2] == "pose" and rest[1]:
                return "pose", rest[1]
            if len(rest) == 2 and rest[0] == "goals":
                return "goal", rest[1]
            return None
        for p in self.config.vda_prefixes:
            if topic.startswith(p + "/"):
                rest = topic[len(p) + 1:].split("/")
                if len(rest) == 3 and rest[2] in ("state", "visualization", "connection"):
                    return rest[2], f"{rest[0]}/{rest[1]}"
        return None

    def handle(self, topic: str, payload: bytes) -> Outgoing | None:
        """Take one MQTT message; return the intention to publish, if any.

        Never raises for a bad message: it is counted in ``stats.rejected`` by reason
        (and a bug in an update is counted in ``stats.errors``, the worker kept).
        The :attr:`taps` see the message before and the intention after.
        """
        for tap in self.taps:
            tap.on_input(topic, payload)
        out = self._route(topic, payload)
        if out is not None:
            for tap in self.taps:
                tap.on_output(out)
        return out

    def _route(self, topic: str, payload: bytes) -> Outgoing | None:
        kind_id = self.classify(topic)
        if kind_id is None:
            self.stats.rejected["bad_topic"] += 1
            return None
        kind, ident = kind_id
        self.stats.messages_in[kind] += 1
        if kind not in ("pose", "goal") and self.config.manufacturers and ident.split("/", 1)[0] not in self.config.manufacturers:
            self.stats.ignored["other_manufacturer"] += 1
            return None
        try:
            if kind == "pose":
                return self._on_pose(ident, payload)
            if kind == "goal":
                self._on_goal(ident, payload)
            else:
                self._on_robot(ident, kind, payload)
        except Rejected as exc:
            self.stats.rejected[exc.reason] += 1
        except Exception as exc:  # noqa: BLE001 - a bug must not stop the service; counted, and said
            self.stats.errors += 1
            log.error("%s message on %s failed (counted in errors): %s: %s", kind, cut(topic), type(exc).__name__, cut(str(exc)))
        return None

    def tick(self) -> None:
        """Drop workers silent for ``worker_timeout`` and robots offline for ``robot_stale`` seconds."""
        for tap in self.taps:
            tap.on_tick()
        now = self.clock()
        for wid in [w for w, s in self.workers.items() if now - s.seen > self.config.worker_timeout]:
            del self.workers[wid]
            self.latest.pop(wid, None)
        for rid in [r for r, s in self.robots.items() if s.offline_since is not None and now - s.offline_since >= self.config.robot_stale]:
            del self.robots[rid]
            self._robots_dirty = True

    def stats_payload(self, reconnects: int = 0) -> dict:
        """The ``service/stats`` message: counters since start, latency percentiles (ms) over
        the last 20 000 updates."""
        s = self.stats

        def pct(d: deque) -> dict:
            if not d:
                return {"p50": None, "p99": None, "samples": 0}
            a = np.fromiter(d, float) * 1e3
            return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "samples": len(a)}

        i, n = self.config.shard
        return {
            "timestamp": format_timestamp(time.time_ns() // 1000),
            "site": self.config.site,
            "shard": f"{i}/{n}",
            "uptime": round(self.clock() - self.started, 3),
            "messagesIn": dict(s.messages_in),
            "rejected": dict(s.rejected),
            "ignored": dict(s.ignored),
            "intentionsOut": s.intentions,
            "errors": s.errors,
            "reconnects": reconnects,
            "workers": len(self.workers),
            "robots": len(self.robots),
            "goals": list(self.goals),
            "latencyMs": pct(s.latency),
            "engineMs": pct(s.engine_time),
            "engineUpdateMs": pct(s.update_time),
        }


def _log_cut_off(caught: list[warnings.WarningMessage]) -> None:
    """Log the warnings that a body closes floor off a point walks to (:class:`NarrowGapWarning`,
    the map's, once per map); the others building an estimator raises
    (a goal moved off a wall, ...) would repeat at every rebuild and stay silenced, as before."""
    for w in caught:
        if issubclass(w.category, NarrowGapWarning):
            log.warning("%s", w.message)
