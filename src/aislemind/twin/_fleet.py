"""Robot fleets for the digital twin: planned paths, parked robots, the paper's random walk.

Every fleet ends up as an :class:`aislemind.io.RobotTrack` sampled at a fixed rate,
the same type the estimator reads from a robots JSON Lines file.

Planned paths (the paper's VR robots, "controlled by parsing a series of JSON
messages") are read from a JSON file::

    {"robots": [
      {"id": "r1", "speed": 0.8,
       "path": [{"node": "R106", "t": 0},
                {"node": "R106", "t": 4.0},
                {"node": "R107"},
                {"x": 14.0, "y": 13.6, "wait": 5}]}
    ]}

``path`` is the robot's timed sequence of waypoints, each a layout ``node`` id or
``x``/``y`` in metres. A waypoint's time ``t`` (seconds) is either given or, when
left out, follows from the previous waypoint at the robot's ``speed`` (m/s,
default 1.0); the first waypoint's time defaults to 0. ``wait`` (seconds) holds
the robot at a waypoint before it goes on. Between waypoints the position is
interpolated linearly; before the first and after the last the robot stands at
that end. A bare list of robots is accepted as well as ``{"robots": [...]}``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .._errors import InputError, ParameterError
from .._validation import validate
from ..io import RobotTrack

if TYPE_CHECKING:
    from ..maps import Layout

__all__ = [
    "PlannedPath",
    "RandomWalk",
    "combine_tracks",
    "corridor_groups",
    "load_planned_paths",
    "parked_track",
    "planned_paths_from_data",
    "planned_track",
    "random_walk",
]


# -- planned paths -------------------------------------------------------------


class _Waypoint(BaseModel):
    model_config = ConfigDict(extra="forbid")
    node: str | None = None
    x: float | None = None
    y: float | None = None
    t: float | None = None
    wait: float = Field(default=0.0, ge=0)

    @field_validator("node", mode="before")
    @classmethod
    def _str(cls, v: object) -> object:
        return str(v) if isinstance(v, int) else v

    @model_validator(mode="after")
    def _where(self) -> _Waypoint:
        has_xy = self.x is not None and self.y is not None
        if has_xy == (self.node is not None):
            raise ValueError("a waypoint needs either node, or x and y")
        for name in ("x", "y", "t"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{name} must be finite")
        return self


class _RobotPlan(BaseModel):
    model_config = ConfigDict(extra="forbid")
    id: str
    speed: float = Field(default=1.0, gt=0)
    path: list[_Waypoint] = Field(min_length=1)

    @field_validator("id", mode="before")
    @classmethod
    def _str(cls, v: object) -> object:
        return str(v) if isinstance(v, int) else v


class _Plans(BaseModel):
    model_config = ConfigDict(extra="forbid")
    robots: list[_RobotPlan] = Field(default_factory=list)

    @model_validator(mode="after")
    def _unique(self) -> _Plans:
        ids = [r.id for r in self.robots]
        for i in ids:
            if ids.count(i) > 1:
                raise ValueError(f"duplicate robot id {i!r}")
        return self


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """One robot's planned path: positions at times, interpolated linearly.

    Attributes
    ----------
    id : str
    times : (k,) ndarray of float, seconds, non-decreasing
    xy : (k, 2) ndarray of float, metres
    """

    id: str
    times: NDArray[np.float64]
    xy: NDArray[np.float64]

    def at(self, t: float | NDArray[np.float64]) -> NDArray[np.float64]:
        """Position(s) at time(s) ``t`` seconds: (2,) or (len(t), 2), metres."""
        tt = np.asarray(t, float)
        x = np.interp(tt, self.times, self.xy[:, 0])
        y = np.interp(tt, self.times, self.xy[:, 1])
        return np.stack([x, y], axis=-1)


def planned_paths_from_data(data: object, where: str, layout: Layout | None = None) -> tuple[PlannedPath, ...]:
    """Validate planned-path data (see the module docstring) and resolve node ids.

    Raises
    ------
    InputError
        Naming ``where`` and the field, for a malformed plan, an unknown node,
        or a time that goes backwards.
    """
    if isinstance(data, list):
        data = {"robots": data}
    plans = validate(_Plans, data, where, InputError)
    out = []
    for r, plan in enumerate(plans.robots):
        times: list[float] = []
        pts: list[tuple[float, float]] = []
        for w, wp in enumerate(plan.path):
            field = f"robots.{r}.path.{w}"
            if wp.node is not None:
                if layout is None:
                    raise InputError(
                        f"{where}: field '{field}.node': names node {wp.node!r}, but the map has no node network"
                    )
                try:
                    n = layout.node(wp.node)
                except KeyError:
                    raise InputError(f"{where}: field '{field}.node': the layout has no node {wp.node!r}") from None
                p = (n.x, n.y)
            else:
                assert wp.x is not None and wp.y is not None
                p = (wp.x, wp.y)
            if wp.t is not None:
                t = wp.t
                if times and t < times[-1]:
                    raise InputError(
                        f"{where}: field '{field}.t': time {t:g} s comes before the previous waypoint's {times[-1]:g} s"
                    )
            elif times:
                t = times[-1] + math.dist(pts[-1], p) / plan.speed
            else:
                t = 0.0
            times.append(t)
            pts.append(p)
            if wp.wait > 0:
                times.append(t + wp.wait)
                pts.append(p)
        xy = np.array(pts, float).reshape(-1, 2)
        tt = np.array(times, float)
        # np.interp needs strictly increasing abscissae for jumps; nudge equal times apart
        tt = tt + np.arange(len(tt)) * 1e-9
        xy.setflags(write=False)
        tt.setflags(write=False)
        out.append(PlannedPath(plan.id, tt, xy))
    return tuple(out)


def load_planned_paths(path: str | Path, layout: Layout | None = None) -> tuple[PlannedPath, ...]:
    """Read planned robot paths from a JSON file (format in the module docstring).

    Raises
    ------
    InputError
        When the file cannot be read, is not JSON, or is malformed.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read planned-path file ({exc.strerror or exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return planned_paths_from_data(data, str(path), layout)


def _frame_times(duration: float, rate: float, start: float = 0.0) -> NDArray[np.float64]:
    if not (math.isfinite(rate) and rate > 0):
        raise ParameterError(f"rate must be a positive number of Hz (got {rate})")
    if not (math.isfinite(duration) and duration >= 0):
        raise ParameterError(f"duration must be a non-negative number of seconds (got {duration})")
    n = int(math.floor(duration * rate + 1e-9)) + 1
    return start + np.arange(n) / rate


def _track(times: NDArray[np.float64], positions: NDArray[np.float64], ids: Sequence[str]) -> RobotTrack:
    """positions: (f, k, 2)."""
    frames = []
    for f in range(len(times)):
        a = np.ascontiguousarray(positions[f].reshape(-1, 2), dtype=float)
        a.setflags(write=False)
        frames.append(a)
    t = np.asarray(times, float).copy()
    t.setflags(write=False)
    return RobotTrack(t, tuple(frames), tuple(tuple(ids) for _ in range(len(times))))


def planned_track(paths: Sequence[PlannedPath], *, duration: float, rate: float = 10.0) -> RobotTrack:
    """Sample planned paths every ``1 / rate`` seconds from 0 to ``duration`` (s)."""
    times = _frame_times(duration, rate)
    pos = np.zeros((len(times), len(paths), 2))
    for k, p in enumerate(paths):
        pos[:, k] = p.at(times)
    return _track(times, pos, [p.id for p in paths])


def parked_track(
    positions: Sequence[tuple[float, float]], ids: Sequence[str], *, duration: float, rate: float = 10.0
) -> RobotTrack:
    """Robots that stand still at ``positions`` ((k, 2), metres) for the whole run."""
    times = _frame_times(duration, rate)
    pts = np.asarray(positions, float).reshape(-1, 2)
    if len(ids) != len(pts):
        raise ParameterError(f"{len(ids)} ids for {len(pts)} parked robots")
    return _track(times, np.broadcast_to(pts, (len(times),) + pts.shape), ids)


def combine_tracks(tracks: Sequence[RobotTrack]) -> RobotTrack:
    """One track with every robot of ``tracks`` (which must share their frame times)."""
    tracks = [t for t in tracks if len(t)]
    if not tracks:
        return RobotTrack(np.zeros(0), (), ())
    times = tracks[0].times
    for t in tracks[1:]:
        if len(t.times) != len(times) or not np.allclose(t.times, times, atol=1e-9):
            raise ParameterError("robot tracks to combine must have the same frame times")
    frames = []
    ids = []
    for f in range(len(times)):
        a = np.concatenate([t.frames[f] for t in tracks]).reshape(-1, 2)
        a.setflags(write=False)
        frames.append(a)
        ids.append(tuple(i for t in tracks for i in t.ids[f]))
    seen = ids[0] if ids else ()
    dup = {i for i in seen if seen.count(i) > 1}
    if dup:
        raise ParameterError(f"robot id {sorted(dup)[0]!r} is used by two fleets")
    return RobotTrack(times, tuple(frames), tuple(ids))


# -- the paper's random walk ---------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RandomWalk:
    """The discrete record of a random-walk fleet, and its motion in time.

    Attributes
    ----------
    node_ids : tuple of str
        The network nodes the walk used (indices below refer to this tuple).
    node_xy : (n, 2) ndarray of float, metres
    neighbours : tuple of tuple of int
        Adjacency of the network (restricted to the allowed node kinds).
    robot_ids : tuple of str
    steps : (s + 1, k) ndarray of int
        ``steps[i, r]`` is robot r's node after step i (row 0: the start).
    step_times : (s + 1,) ndarray of float, seconds
        When each step ends (row 0: 0). During step i the moving robots travel
        at ``speed`` from ``steps[i - 1]`` to ``steps[i]`` and then wait.
    speed : float, m/s
    """

    node_ids: tuple[str, ...]
    node_xy: NDArray[np.float64]
    neighbours: tuple[tuple[int, ...], ...]
    robot_ids: tuple[str, ...]
    steps: NDArray[np.intp]
    step_times: NDArray[np.float64]
    speed: float

    def positions(self, t: float | NDArray[np.float64]) -> NDArray[np.float64]:
        """Robot positions at time(s) ``t``: (k, 2) or (len(t), k, 2), metres."""
        tt = np.atleast_1d(np.asarray(t, float))
        i = np.clip(np.searchsorted(self.step_times, tt, side="right"), 1, len(self.step_times) - 1)
        last = tt >= self.step_times[-1]
        a = self.node_xy[self.steps[i - 1]]
        b = self.node_xy[self.steps[i]]
        seg = np.hypot(*(b - a).transpose(2, 0, 1))
        elapsed = (tt - self.step_times[i - 1])[:, None]
        frac = np.where(seg > 0, np.clip(elapsed * self.speed / np.where(seg > 0, seg, 1.0), 0.0, 1.0), 1.0)
        frac[last] = 1.0
        out = a + (b - a) * frac[..., None]
        return out[0] if np.ndim(t) == 0 else out

    def track(self, *, duration: float, rate: float = 10.0) -> RobotTrack:
        """Sample the walk every ``1 / rate`` seconds from 0 to ``duration`` (s)."""
        times = _frame_times(duration, rate)
        return _track(times, self.positions(times), self.robot_ids)


def _network(layout: Layout, kinds: Sequence[str]) -> tuple[list[str], NDArray[np.float64], list[list[int]]]:
    nodes = [n for n in layout.network.nodes if n.kind in kinds]
    index = {n.id: i for i, n in enumerate(nodes)}
    nb: list[list[int]] = [[] for _ in nodes]
    for a, b in layout.network.edges:
        if a in index and b in index and a != b:
            i, j = index[a], index[b]
            if j not in nb[i]:
                nb[i].append(j)
                nb[j].append(i)
    xy = np.array([(n.x, n.y) for n in nodes], float).reshape(-1, 2)
    return [n.id for n in nodes], xy, nb


def corridor_groups(
    layout: Layout, *, kinds: Sequence[str] = ("R", "P"), tolerance: float = 0.25
) -> tuple[tuple[str, ...], ...]:
    """The far-left, middle and far-right vertical corridors of the robot network.

    A corridor is a column of network nodes sharing one x (within ``tolerance``
    metres), sorted bottom to top. Returned: the leftmost column, the column
    nearest the middle of the layout, and the rightmost column (fewer when the
    network has fewer columns).
    """
    nodes = [n for n in layout.network.nodes if n.kind in kinds]
    if not nodes:
        raise ParameterError(f"{layout.name}: the layout's robot network has no node of kind {'/'.join(kinds)}")
    xs = sorted({n.x for n in nodes})
    cols: list[list[float]] = []
    for x in xs:
        if cols and x - cols[-1][-1] <= tolerance:
            cols[-1].append(x)
        else:
            cols.append([x])
    centres = [float(np.mean(c)) for c in cols]
    xmin, _, xmax, _ = layout.bounds()
    mid = int(np.argmin([abs(c - (xmin + xmax) / 2) for c in centres]))
    picks = list(dict.fromkeys([0, mid, len(cols) - 1]))
    out = []
    for p in picks:
        lo, hi = cols[p][0], cols[p][-1]
        members = [n for n in nodes if lo <= n.x <= hi]
        out.append(tuple(n.id for n in sorted(members, key=lambda n: n.y)))
    return tuple(out)


def random_walk(
    layout: Layout,
    count: int,
    *,
    duration: float,
    speed: float = 1.0,
    groups: Sequence[Sequence[str]] | None = None,
    kinds: Sequence[str] = ("R", "S", "P"),
    rng: np.random.Generator | None = None,
) -> RandomWalk:
    """The paper's 24-robot experiment, for any number of robots.

    Robots start in ``groups`` (default: :func:`corridor_groups`, the far-left,
    middle and far-right vertical corridors), split as evenly as possible and
    equally spaced along each group's nodes. Then, step after step, each robot
    in a random order picks uniformly a reachable adjacent node of the robot
    network -- one that no robot stands on -- never the node it just left unless
    that is its only choice; if another robot already picked the same node in
    this step, it waits. So no two robots ever share a node, and robots never
    swap places along an edge. A step lasts as long as its longest move takes at
    ``speed``; robots with shorter moves wait at their new node.

    Parameters
    ----------
    layout : Layout
        With a robot network (``layout.network``).
    count : int
        Number of robots.
    duration : float
        Seconds to simulate (the last step ends at or after it).
    speed : float
        m/s.
    groups : sequence of sequence of str, optional
        Node ids of the starting groups.
    kinds : sequence of str
        Node kinds the robots may use ('R', 'S' under racks, 'P').
    rng : numpy.random.Generator, optional
        Source of randomness (default: a fresh unseeded generator).

    Raises
    ------
    ParameterError
        Bad ``count``/``speed``/``duration``, more robots than starting nodes.
    """
    if not isinstance(count, (int, np.integer)) or count < 0:
        raise ParameterError(f"count must be a non-negative integer (got {count!r})")
    if not (math.isfinite(speed) and speed > 0):
        raise ParameterError(f"speed must be a positive number of m/s (got {speed})")
    if not (math.isfinite(duration) and duration >= 0):
        raise ParameterError(f"duration must be a non-negative number of seconds (got {duration})")
    rng = np.random.default_rng() if rng is None else rng
    ids, xy, nb = _network(layout, kinds)
    index = {nid: i for i, nid in enumerate(ids)}
    group_list = [list(g) for g in (groups if groups is not None else corridor_groups(layout))]
    for g in group_list:
        for nid in g:
            if nid not in index:
                raise ParameterError(
                    f"{layout.name}: starting node {nid!r} is not a robot-network node of kind {'/'.join(kinds)}"
                )
    # split robots over groups as evenly as possible, equally spaced along each
    n_groups = max(1, len(group_list))
    sizes = [count // n_groups + (1 if g < count % n_groups else 0) for g in range(n_groups)]
    start: list[int] = []
    for g, size in zip(group_list, sizes, strict=False):
        if size > len(g):
            raise ParameterError(f"{size} robots do not fit on a group of {len(g)} nodes")
        if size:
            pick = np.round(np.linspace(0, len(g) - 1, size)).astype(int) if size > 1 else np.array([len(g) // 2])
            start += [index[g[i]] for i in pick]
    if len(set(start)) != len(start):
        raise ParameterError("starting groups overlap: two robots would start on one node")
    k = len(start)
    lengths = [np.hypot(*(xy[nb_i] - xy[i]).T) if nb_i else np.zeros(0) for i, nb_i in enumerate(nb)]
    all_len = np.concatenate(lengths) if lengths else np.zeros(0)
    idle = float(np.median(all_len[all_len > 0])) / speed if np.any(all_len > 0) else 1.0
    cur = np.array(start, dtype=np.intp)
    prev = np.full(k, -1, dtype=np.intp)
    steps = [cur.copy()]
    times = [0.0]
    while times[-1] < duration and k:
        occupied = set(cur.tolist())
        picked: set[int] = set()
        new = cur.copy()
        longest = 0.0
        for r in rng.permutation(k):
            here = int(cur[r])
            options = [j for j in nb[here] if j not in occupied]
            # never back to the node just left, unless it is the only choice
            options = [j for j in options if j != prev[r]] or options
            if not options:
                continue
            j = int(options[rng.integers(len(options))])
            if j in picked:
                continue  # another robot picked it first: wait
            picked.add(j)
            new[r] = j
            longest = max(longest, float(np.hypot(*(xy[j] - xy[here]))))
        moved = new != cur
        prev = np.where(moved, cur, prev)
        cur = new
        steps.append(cur.copy())
        times.append(times[-1] + (longest / speed if longest > 0 else idle))
    ids_r = tuple(f"rw{i + 1}" for i in range(k))
    st = np.array(steps, dtype=np.intp).reshape(-1, k)
    tt = np.array(times, float)
    for a in (st, tt, xy):
        a.setflags(write=False)
    return RandomWalk(tuple(ids), xy, tuple(tuple(n) for n in nb), ids_r, st, tt, float(speed))
