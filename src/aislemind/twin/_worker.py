"""Simulated workers with ground truth: goal-directed walks, hesitation, detours, wandering.

A worker follows a *behaviour script*, a short list of steps::

    [{go: R117}, {wait: 2}, {go: R17, until_node: R103}, {wander: 5}]

- ``go: <target>`` walks the shortest path along the Voronoi graph to a target
  (a goal of the graph) and ends on arrival, or earlier with ``until_node``
  (within ``reach`` of a named place), ``until_time`` (absolute, seconds) or
  ``for`` (seconds since the step began). ``speed`` overrides the worker's
  speed (m/s); ``hesitate_at`` lists places where the worker surely hesitates
  (besides the random hesitations at crossings). When robots cut the path, the worker replans after its reaction
  time -- turning round if need be -- and stands when no way is left. The
  recorded truth is the target's id.
- ``wait: <seconds>`` stands still, looking around; truth ``'standing'``.
- ``wander: <seconds>`` walks a random walk along the graph that never gets more
  than ``wander_margin`` closer (by path distance) to any goal than where it
  began; truth ``'wandering'``.

Whatever the step, the body is a unicycle chasing a point ahead on its route
(pure pursuit), so turns are round and turning back is a U-turn; it swerves
sideways (an Ornstein-Uhlenbeck offset kept inside the aisle), changes speed
(another OU process), slows down and looks around at crossings with some
probability (hesitation), and its head -- the reported orientation -- looks
around the walking direction (OU gaze plus occasional glances). Pose noise of a
tracker is added afterwards (:class:`PoseNoise`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator
from scipy.spatial import cKDTree

from .._errors import InputError, ParameterError
from .._warnings import AislemindWarning
from ..graph import PathDistances, VoronoiGraph
from ..io import RobotTrack

__all__ = [
    "STANDING",
    "WANDERING",
    "GoStep",
    "PoseNoise",
    "Step",
    "WaitStep",
    "WanderStep",
    "WorkerParams",
    "WorkerTrajectory",
    "add_pose_noise",
    "read_trajectory_csv",
    "simulate_worker",
]

STANDING = "standing"
WANDERING = "wandering"

# -- the behaviour script ------------------------------------------------------


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


def _finite(v: float | None, name: str) -> float | None:
    if v is not None and not math.isfinite(v):
        raise ValueError(f"{name} must be finite")
    return v


class GoStep(_Frozen):
    """Walk to ``go`` (a goal id of the worker's graph)."""

    go: str
    until_node: str | None = None
    until_time: float | None = None
    for_: float | None = Field(default=None, alias="for", gt=0)
    speed: float | None = Field(default=None, gt=0)
    hesitate_at: tuple[str, ...] = ()

    @field_validator("hesitate_at", mode="before")
    @classmethod
    def _strs(cls, v: object) -> object:
        if isinstance(v, (str, int)):
            v = [v]
        return [str(x) if isinstance(x, int) else x for x in v] if isinstance(v, (list, tuple)) else v

    @field_validator("go", "until_node", mode="before")
    @classmethod
    def _str(cls, v: object) -> object:
        return str(v) if isinstance(v, int) else v

    @model_validator(mode="after")
    def _check(self) -> GoStep:
        _finite(self.until_time, "until_time")
        _finite(self.for_, "for")
        _finite(self.speed, "speed")
        return self


class WaitStep(_Frozen):
    """Stand still for ``wait`` seconds."""

    wait: float = Field(ge=0, allow_inf_nan=False)


class WanderStep(_Frozen):
    """Wander for ``wander`` seconds."""

    wander: float = Field(gt=0, allow_inf_nan=False)
    speed: float | None = Field(default=None, gt=0, allow_inf_nan=False)


def _step_kind(v: object) -> str | None:
    if isinstance(v, dict):
        keys = [k for k in ("go", "wait", "wander") if k in v]
        return keys[0] if len(keys) == 1 else None
    if isinstance(v, (GoStep, WaitStep, WanderStep)):
        return {GoStep: "go", WaitStep: "wait", WanderStep: "wander"}[type(v)]
    return None


Step = Annotated[
    Annotated[GoStep, Tag("go")] | Annotated[WaitStep, Tag("wait")] | Annotated[WanderStep, Tag("wander")],
    Discriminator(
        _step_kind,
        custom_error_type="step_kind",
        custom_error_message="a step needs exactly one of 'go', 'wait' or 'wander'",
    ),
]


class WorkerParams(_Frozen):
    """How a simulated worker walks. Lengths in metres, times in seconds, angles in degrees.

    Attributes
    ----------
    speed : float
        Preferred walking speed, m/s.
    speed_jitter : float
        Standard deviation of the relative speed changes (OU process, time
        constant ``speed_tau``); the factor stays within 0.6 .. 1.4.
    swerve : float
        Standard deviation of the sideways offset from the path, metres (OU,
        ``swerve_tau``), kept ``0.45`` m away from obstacles.
    gaze : float
        Standard deviation of the head's look-around angle, degrees (OU,
        ``gaze_tau``).
    glance_rate : float
        Glances per second (a quick look 30-80 degrees aside for about a second).
    hesitation : float
        Probability to hesitate at each crossing of the route.
    hesitation_time : (float, float)
        Range of a hesitation's length, seconds.
    reaction : float
        Delay between a robot cutting the route and the worker replanning, seconds.
    reach : float
        Distance at which a place counts as reached (``until_node``), metres.
    wander_margin : float
        A wandering worker never comes this much closer to any goal, metres.
    robot_radius : float
        Robots are discs of this radius, metres.
    notice : float
        The worker knows of a robot when it is within this distance and in
        line of sight, metres (``.inf``: knows the whole fleet). Unseen robots
        can cut the route without the worker noticing -- until it sees them.
    memory : float
        A robot seen and then out of sight is remembered where it was for this
        long, seconds, unless the worker sees that spot empty.
    """

    speed: float = Field(default=1.2, gt=0, allow_inf_nan=False)
    speed_jitter: float = Field(default=0.08, ge=0, allow_inf_nan=False)
    speed_tau: float = Field(default=4.0, gt=0, allow_inf_nan=False)
    swerve: float = Field(default=0.12, ge=0, allow_inf_nan=False)
    swerve_tau: float = Field(default=3.0, gt=0, allow_inf_nan=False)
    gaze: float = Field(default=6.0, ge=0, allow_inf_nan=False)
    gaze_tau: float = Field(default=1.0, gt=0, allow_inf_nan=False)
    glance_rate: float = Field(default=0.08, ge=0, allow_inf_nan=False)
    hesitation: float = Field(default=0.2, ge=0, le=1)
    hesitation_time: tuple[float, float] = (0.6, 1.6)
    reaction: float = Field(default=0.6, ge=0, allow_inf_nan=False)
    reach: float = Field(default=0.75, gt=0, allow_inf_nan=False)
    wander_margin: float = Field(default=2.0, ge=0, allow_inf_nan=False)
    robot_radius: float = Field(default=1.0, ge=0, allow_inf_nan=False)
    notice: float = Field(default=10.0, gt=0)
    memory: float = Field(default=30.0, ge=0)

    @field_validator("hesitation_time")
    @classmethod
    def _range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not (0 <= v[0] <= v[1] and math.isfinite(v[1])):
            raise ValueError("hesitation_time must be [min, max] seconds with 0 <= min <= max")
        return v


# -- result ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class WorkerTrajectory:
    """What a simulated worker did, sample by sample (noise-free).

    Attributes
    ----------
    t : (n,) ndarray of float, seconds
    xy : (n, 2) ndarray of float, metres
    theta : (n,) ndarray of float, radians in (-pi, pi]
        Head orientation (walking direction plus looking around).
    truth : tuple of str
        The worker's intention: a target id, ``'wandering'`` or ``'standing'``.
    step : (n,) ndarray of int
        Index of the script step in force (-1 after the script ended).
    events : tuple of (float, str)
        Notable moments (replanning, arrivals, hesitations), for reading and tests.
    """

    t: NDArray[np.float64]
    xy: NDArray[np.float64]
    theta: NDArray[np.float64]
    truth: tuple[str, ...]
    step: NDArray[np.intp]
    events: tuple[tuple[float, str], ...] = ()

    def __len__(self) -> int:
        return len(self.t)


# -- navigation on the graph -------------------------------------------------------


def _wrap(a: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    return (
        (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
        if isinstance(a, np.ndarray)
        else (a + math.pi) % (2 * math.pi) - math.pi
    )


PASS_WIDTH = 0.6
"""Free width beside a robot's disc, metres, through which a simulated worker walks round it
(narrower: the way is cut); the estimator's default ``worker_width``."""


class _Nav:
    """Graph queries for one simulated worker (all state local to it)."""

    def __init__(self, graph: VoronoiGraph, robot_radius: float) -> None:
        self.g = graph
        self.radius = robot_radius
        # a robot cuts a way only where the free width it leaves beside its disc is narrower
        # than a person (the estimator's default rule); elsewhere the route is bent round the
        # disc (``round_robots``). Until 25 Dec (third session) every edge the disc met was cut
        # (the paper's rule): a worker met a robot in a 5 m wide staging area by a detour of
        # 7 m and more, which a person walking round it would not make.
        self.dist = PathDistances(graph, robot_radius=robot_radius, worker_width=PASS_WIDTH)
        self.strict = PathDistances(graph, robot_radius=robot_radius, worker_width=None)  # updated when needed
        self.col = {gid: j for j, gid in enumerate(graph.goal_ids)}
        self.nb: list[list[tuple[int, int]]] = [[] for _ in range(graph.n_nodes)]
        for e, (u, v) in enumerate(graph.edge_nodes):
            self.nb[int(u)].append((int(v), e))
            self.nb[int(v)].append((int(u), e))
        pts, owner, pos = [], [], []
        for e, poly in enumerate(graph.edge_polylines):
            pts.append(poly)
            owner.append(np.full(len(poly), e))
            pos.append(np.arange(len(poly)))
        self.pts = np.concatenate(pts) if pts else np.zeros((0, 2))
        self.owner = np.concatenate(owner) if owner else np.zeros(0, dtype=np.intp)
        self.pos = np.concatenate(pos) if pos else np.zeros(0, dtype=np.intp)
        self.tree = cKDTree(self.pts) if len(self.pts) else None
        self.robots = np.zeros((0, 2))
        self.is_goal = np.array([k == "goal" for k in graph.node_kind], bool)

    def set_robots(self, robots: NDArray[np.float64]) -> bool:
        self.robots = robots
        return self.dist.update(robots)

    def round_robots(self, poly: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """``poly`` bent round the robots it passes: its points nearer a robot than
        ``radius + PASS_WIDTH / 2`` moved out onto that circle, on the side of the robot
        the route passes (the other if there is no room), each on the perpendicular of the
        route's chord through the disc (its first and last points stay). Robots whose
        circles overlap (parked side by side) are passed as one, round the circle that holds
        their discs. None where neither side leaves a person room (half of ``PASS_WIDTH``
        from walls), or where the way still meets a robot's disc."""
        if len(self.robots) == 0 or len(poly) == 0:
            return poly
        rs = self.radius + PASS_WIDTH / 2
        circles = [(np.asarray(c, float), rs) for c in self.robots]
        out = self._bend(np.array(poly, dtype=float), circles)
        if out is None or self.cut(out[1:], margin=0.05):
            # robots side by side: each group of overlapping circles as one circle round its discs
            out = self._bend(np.array(poly, dtype=float), _grouped(self.robots, rs))
            if out is None or self.cut(out[1:], margin=0.05):
                return None
        return _dedupe(out)

    def _bend(self, out: NDArray[np.float64], circles) -> NDArray[np.float64] | None:
        grid = self.g.grid
        for c, rs in circles:
            d = out - c
            near = np.flatnonzero(np.hypot(*d.T) < rs)
            near = near[(near > 0) & (near < len(out) - 1)]  # where the worker is and where it goes stay
            if len(near) == 0:
                continue
            a, b = out[max(near[0] - 1, 0)], out[min(near[-1] + 1, len(out) - 1)]
            chord = b - a
            n = math.hypot(*chord)
            tan = chord / n if n > 1e-9 else np.array([1.0, 0.0])
            nrm = np.array([-tan[1], tan[0]])
            u = np.clip(d[near] @ tan, -rs, rs)
            side = float(np.sign(np.mean(d[near] @ nrm))) or 1.0
            for sgn in (side, -side):
                moved = c + u[:, None] * tan + sgn * np.sqrt(rs**2 - u**2)[:, None] * nrm
                rc = np.floor(grid.world_to_continuous(moved)).astype(np.intp)
                inside = (rc[:, 0] >= 0) & (rc[:, 0] < grid.shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < grid.shape[1])
                if inside.all() and (grid.clearance[rc[:, 0], rc[:, 1]] >= PASS_WIDTH / 2).all():
                    out[near] = moved
                    break
            else:
                return None
        return out

    def cut(self, poly: NDArray[np.float64], margin: float = 0.0) -> bool:
        """Whether any robot disc, grown by ``margin`` metres, meets the polyline (checked at its vertices)."""
        if len(self.robots) == 0 or len(poly) == 0:
            return False
        d = np.hypot(*(poly[:, None, :] - self.robots[None, :, :]).transpose(2, 0, 1))
        return bool((d <= self.radius + margin).any())

    def oriented(self, e: int, start: int) -> NDArray[np.float64]:
        poly = self.g.edge_polylines[e]
        return poly if int(self.g.edge_nodes[e, 0]) == start else poly[::-1]

    def entries(self, p: NDArray[np.float64], k: int = 16) -> list[tuple[NDArray[np.float64], int]]:
        """Ways onto the graph from p: (polyline from p to a node, that node)."""
        if self.tree is None:
            return []
        k = min(k, len(self.pts))
        _, idx = self.tree.query(p, k=k)
        idx = np.atleast_1d(idx)
        vis = self.g.grid.line_of_sight(p, self.pts[idx])
        out = []
        seen: set[int] = set()
        for i in idx[vis]:
            e = int(self.owner[i])
            if e in seen:
                continue
            seen.add(e)
            poly = self.g.edge_polylines[e]
            at = int(self.pos[i])
            u, v = (int(n) for n in self.g.edge_nodes[e])
            for sub, node in ((poly[at::-1], u), (poly[at:], v)):
                out.append((np.vstack([p, sub]), node))
        return out

    def plan(self, p: NDArray[np.float64], target: str) -> NDArray[np.float64] | None:
        """Shortest route polyline from p to the goal ``target`` avoiding robots, or None."""
        route = self._plan(self.dist, p, target)
        if route is None and len(self.robots):
            # no way bends round the robots where the widths left beside them said it would
            # (a disc against a corner): the paper's rule, every edge a disc meets cut
            self.strict.update(self.robots)
            route = self._plan(self.strict, p, target)
        return route

    def _plan(self, dist: PathDistances, p: NDArray[np.float64], target: str) -> NDArray[np.float64] | None:
        D = dist.matrix[:, self.col[target]]
        ways = sorted(
            ((_length(sub) + D[node], k, sub, node) for k, (sub, node) in enumerate(self.entries(p)) if np.isfinite(D[node])),
            key=lambda w: w[:2],
        )
        goal = int(self.g.goal_nodes[self.col[target]])
        blocked = dist.blocked
        for _, _, sub, node in ways:  # the shortest way onto the graph that can be bent round the robots
            parts = [sub]
            for _ in range(self.g.n_nodes):
                if node == goal:
                    break
                step = min(
                    ((self.g.edge_length[e] + D[w], w, e) for w, e in self.nb[node] if not blocked[e]),
                    default=None,
                )
                if step is None or not np.isfinite(step[0]):
                    return None
                _, w, e = step
                parts.append(self.oriented(e, node)[1:])
                node = w
            route = self.round_robots(_dedupe(np.vstack(parts)))
            if route is not None:
                return route
        return None

    def distance_from(self, p: NDArray[np.float64], cols: Sequence[int]) -> NDArray[np.float64]:
        """Path distance from p (via its best entry) to the goals ``cols``, metres."""
        out = np.full(len(cols), np.inf)
        for sub, node in self.entries(p):
            out = np.minimum(out, _length(sub) + self.dist.matrix[node, cols])
        return out


def _grouped(robots: NDArray[np.float64], rs: float) -> list[tuple[NDArray[np.float64], float]]:
    """Robots whose circles of radius ``rs`` overlap, joined: per group, the circle round the
    middle of its robots that holds every one's circle (a lone robot keeps its own)."""
    from scipy.sparse.csgraph import connected_components

    near = np.hypot(*(robots[:, None, :] - robots[None, :, :]).transpose(2, 0, 1)) < 2 * rs
    n, label = connected_components(near, directed=False)
    out = []
    for k in range(n):
        members = robots[label == k]
        mid = members.mean(axis=0)
        out.append((mid, float(np.max(np.hypot(*(members - mid).T))) + rs))
    return out


def _length(poly: NDArray[np.float64]) -> float:
    return float(np.hypot(*np.diff(poly, axis=0).T).sum()) if len(poly) > 1 else 0.0


def _dedupe(poly: NDArray[np.float64]) -> NDArray[np.float64]:
    keep = np.ones(len(poly), bool)
    keep[1:] = np.hypot(*np.diff(poly, axis=0).T) > 1e-9
    return poly[keep]


@dataclass
class _Route:
    """A polyline being followed, with its cumulative arc length."""

    poly: NDArray[np.float64]
    cum: NDArray[np.float64] = field(init=False)
    s: float = 0.0
    end_node: int = -1
    prev_node: int = -1
    junctions: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.poly, axis=0).T))])

    @property
    def length(self) -> float:
        return float(self.cum[-1])

    def extend(self, more: NDArray[np.float64]) -> None:
        self.poly = _dedupe(np.vstack([self.poly, more]))
        self.cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.poly, axis=0).T))])

    def point(self, s: float) -> NDArray[np.float64]:
        s = min(max(s, 0.0), self.length)
        return np.array([np.interp(s, self.cum, self.poly[:, 0]), np.interp(s, self.cum, self.poly[:, 1])])

    def tangent(self, s: float) -> NDArray[np.float64]:
        a, b = self.point(s - 0.2), self.point(s + 0.2)
        d = b - a
        n = math.hypot(*d)
        return d / n if n > 0 else np.array([1.0, 0.0])

    def project(self, p: NDArray[np.float64]) -> None:
        """Advance s to the route point nearest p within a window ahead."""
        lo = np.searchsorted(self.cum, self.s - 0.3)
        hi = np.searchsorted(self.cum, self.s + 2.0, side="right")
        hi = max(hi, lo + 1)
        seg = self.poly[lo:hi]
        i = int(np.argmin(np.hypot(*(seg - p).T)))
        self.s = max(float(self.cum[lo + i]), self.s - 0.3)

    def remaining(self, ahead: float = math.inf) -> NDArray[np.float64]:
        lo = np.searchsorted(self.cum, self.s)
        hi = np.searchsorted(self.cum, self.s + ahead, side="right")
        return self.poly[max(lo - 1, 0) : max(hi, lo + 1)]


def _junction_arcs(graph: VoronoiGraph, poly: NDArray[np.float64]) -> list[float]:
    """Arc positions where a route passes a junction node of the graph."""
    kinds = np.array(graph.node_kind)
    jxy = graph.node_xy[kinds == "junction"]
    if len(jxy) == 0 or len(poly) < 2:
        return []
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poly, axis=0).T))])
    d, i = cKDTree(poly).query(jxy)
    return sorted(
        float(cum[k]) for dd, k in zip(d, i, strict=False) if dd < 0.5 * graph.grid.resolution + 1e-6 and cum[k] > 1.0
    )


# -- the simulation ------------------------------------------------------------------


class _Ou:
    """Ornstein-Uhlenbeck process with stationary standard deviation ``sigma``."""

    def __init__(self, sigma: float, tau: float, rng: np.random.Generator) -> None:
        self.sigma, self.tau, self.rng = sigma, tau, rng
        self.x = rng.normal(0.0, sigma) if sigma > 0 else 0.0

    def step(self, dt: float) -> float:
        if self.sigma > 0:
            a = math.exp(-dt / self.tau)
            self.x = a * self.x + math.sqrt(1 - a * a) * self.sigma * self.rng.normal()
        return self.x


def simulate_worker(
    graph: VoronoiGraph,
    script: Sequence[GoStep | WaitStep | WanderStep | Mapping[str, object]],
    *,
    start: ArrayLike,
    heading: float | None = None,
    robots: RobotTrack | Callable[[float], ArrayLike] | None = None,
    params: WorkerParams | None = None,
    places: Mapping[str, tuple[float, float]] | None = None,
    avoid: Sequence[str] | None = None,
    rate: float = 10.0,
    duration: float | None = None,
    rng: np.random.Generator | None = None,
) -> WorkerTrajectory:
    """Simulate one worker following ``script`` on ``graph`` among ``robots``.

    Parameters
    ----------
    graph : VoronoiGraph
        The worker's own graph; every ``go`` target must be one of its goals.
    script : sequence of steps
        :class:`GoStep`, :class:`WaitStep`, :class:`WanderStep` or their dicts.
    start : (2,) array_like, metres
    heading : float, optional
        Initial walking direction, radians (default: along the first route).
    robots : RobotTrack or callable, optional
        The fleet: a track, or a function of time (s) giving (k, 2) positions (m).
    params : WorkerParams, optional
    places : mapping of str to (x, y), optional
        Named places for ``until_node`` (besides the graph's goals), metres.
    avoid : sequence of str, optional
        Goals a wandering worker keeps away from (default: all graph goals).
    rate : float
        Samples per second of the output, Hz.
    duration : float, optional
        Seconds to simulate. Default: until the script ends (at most 30 min).
    rng : numpy.random.Generator, optional

    Raises
    ------
    ParameterError
        A target that is not a goal of the graph, a place that is unknown, a
        start outside the floor, a bad rate or duration.
    """
    params = params or WorkerParams()
    rng = np.random.default_rng() if rng is None else rng
    if not (math.isfinite(rate) and rate > 0):
        raise ParameterError(f"rate must be a positive number of Hz (got {rate})")
    if duration is not None and not (math.isfinite(duration) and duration >= 0):
        raise ParameterError(f"duration must be a non-negative number of seconds (got {duration})")
    steps: list[GoStep | WaitStep | WanderStep] = []
    for s in script:
        if isinstance(s, (GoStep, WaitStep, WanderStep)):
            steps.append(s)
        else:
            from pydantic import TypeAdapter, ValidationError

            try:
                steps.append(TypeAdapter(Step).validate_python(dict(s)))
            except ValidationError as exc:
                raise ParameterError(f"bad script step {dict(s)!r}: {exc.errors()[0]['msg']}") from None
    place_xy = {gid: (g.x, g.y) for gid, g in zip(graph.goal_ids, graph.goals, strict=False)}
    place_xy.update(places or {})
    for i, s in enumerate(steps):
        if isinstance(s, GoStep):
            if s.go not in graph.goal_ids:
                raise ParameterError(
                    f"script step {i}: target {s.go!r} is not a goal of the worker's graph (goals: {', '.join(graph.goal_ids)})"
                )
            for name in ((s.until_node,) if s.until_node is not None else ()) + s.hesitate_at:
                if name not in place_xy:
                    raise ParameterError(f"script step {i}: {name!r} is not a known place")
    p0 = np.asarray(start, float).reshape(2)
    if not graph.grid.is_free(p0):
        raise ParameterError(f"the worker's start ({p0[0]:.2f}, {p0[1]:.2f}) is not on the walkable floor")
    sim = _Walker(graph, steps, p0, heading, robots, params, place_xy, avoid, rate, rng)
    return sim.run(duration)


@dataclass
class _ScriptState:
    """Where a walker is in its script: the current step and what it is doing in it."""

    i_step: int = 0
    started: bool = False
    step_start: float = 0.0
    label: str = STANDING
    label_step: int = -1
    route: _Route | None = None
    pending: float | None = None  # replan at this time (after the reaction time)
    hes_until: float = -1.0
    next_junction: int = 0
    wander_ref: NDArray[np.float64] | None = None
    hesitated: set[str] = field(default_factory=set)
    finished_at: float | None = None


@dataclass
class _Recording:
    """The samples taken so far (time, position, heading, truth label, script step)."""

    t: list[float] = field(default_factory=list)
    xy: list[NDArray[np.float64]] = field(default_factory=list)
    theta: list[float] = field(default_factory=list)
    truth: list[str] = field(default_factory=list)
    step: list[int] = field(default_factory=list)

    def add(self, t: float, xy: NDArray[np.float64], theta: float, label: str, step: int) -> None:
        self.t.append(t)
        self.xy.append(xy.copy())
        self.theta.append(theta)
        self.truth.append(label)
        self.step.append(step)

    def trajectory(self, events: tuple[tuple[float, str], ...]) -> WorkerTrajectory:
        t_arr = np.array(self.t, float)
        xy = np.array(self.xy, float).reshape(-1, 2)
        th = np.array(self.theta, float)
        st = np.array(self.step, dtype=np.intp)
        for a in (t_arr, xy, th, st):
            a.setflags(write=False)
        return WorkerTrajectory(t_arr, xy, th, tuple(self.truth), st, events)


class _Walker:
    def __init__(
        self,
        graph: VoronoiGraph,
        steps: list[GoStep | WaitStep | WanderStep],
        p0: NDArray[np.float64],
        heading: float | None,
        robots: RobotTrack | Callable[[float], ArrayLike] | None,
        params: WorkerParams,
        places: dict[str, tuple[float, float]],
        avoid: Sequence[str] | None,
        rate: float,
        rng: np.random.Generator,
    ) -> None:
        self.g = graph
        self.steps = steps
        self.P = params
        self.places = places
        self.robots = robots
        self.rate = rate
        self.rng = rng
        self.nav = _Nav(graph, params.robot_radius)
        avoid_ids = list(graph.goal_ids if avoid is None else avoid)
        self.avoid_cols = [self.nav.col[a] for a in avoid_ids if a in self.nav.col]
        self.p = p0.copy()
        self.phi = math.nan if heading is None else float(heading)
        self.v = 0.0
        self.gaze = _Ou(math.radians(params.gaze), params.gaze_tau, rng)
        self.swerve = _Ou(params.swerve, params.swerve_tau, rng)
        self.speedf = _Ou(params.speed_jitter, params.speed_tau, rng)
        self.glance = 0.0
        self.glance_target = 0.0
        self.glance_until = -1.0
        self.events: list[tuple[float, str]] = []
        self.memory: dict[int, tuple[NDArray[np.float64], float]] = {}

    # -- helpers --------------------------------------------------------------
    def event(self, t: float, what: str) -> None:
        self.events.append((round(t, 3), what))

    def visible(self, pts: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which robot positions the worker sees: near, and the line to the robot's near side clear."""
        if len(pts) == 0:
            return np.zeros(0, bool)
        d = pts - self.p
        n = np.maximum(np.hypot(*d.T), 1e-9)
        edge = pts - d / n[:, None] * np.minimum(n, self.P.robot_radius * 0.9)[:, None]
        return (n <= self.P.notice) & self.g.grid.line_of_sight(self.p, edge)

    def robots_at(self, t: float) -> NDArray[np.float64]:
        """The robots the worker knows of at time t: those in sight, and those it saw
        where it cannot look now (for up to ``memory`` seconds)."""
        if self.robots is None:
            return np.zeros((0, 2))
        if isinstance(self.robots, RobotTrack):
            pts = np.asarray(self.robots.at(t), float).reshape(-1, 2)
        else:
            pts = np.asarray(self.robots(t), float).reshape(-1, 2)
        if len(pts) == 0 or not math.isfinite(self.P.notice):
            return pts
        seen = self.visible(pts)
        for k in np.flatnonzero(seen):
            self.memory[int(k)] = (pts[k].copy(), t)
        for i in [i for i in self.memory if i >= len(pts) or not seen[i]]:
            where, when = self.memory[i]
            # forget a robot when it has moved out of a spot the worker can see, or long ago
            if t - when > self.P.memory or self.visible(where[None])[0]:
                del self.memory[i]
        return np.array([m[0] for m in self.memory.values()], float).reshape(-1, 2)

    def new_route(self, poly: NDArray[np.float64] | None) -> _Route | None:
        if poly is None:
            return None
        r = _Route(poly)
        r.junctions = _junction_arcs(self.g, poly)
        if math.isnan(self.phi):
            self.phi = float(math.atan2(*r.tangent(0.5)[::-1]))
        return r

    # -- one integration step of the body --------------------------------------
    def move(self, t: float, dt: float, route: _Route | None, v_want: float, looking: bool) -> None:
        P = self.P
        if math.isnan(self.phi):
            self.phi = 0.0
        lateral = self.swerve.step(dt)
        factor = min(1.4, max(0.6, 1.0 + self.speedf.step(dt)))
        if route is not None and route.length > 0:
            route.project(self.p)
            la = 0.7
            s_c = min(route.s + la, route.length)
            carrot = route.point(s_c)
            tan = route.tangent(s_c)
            normal = np.array([-tan[1], tan[0]])
            room = max(0.0, float(_clearance(self.g, carrot)) - 0.45)
            if len(self.nav.robots):  # nor towards a robot the route bends round
                gap = float(np.min(np.hypot(*(self.nav.robots - carrot).T))) - self.nav.radius - 0.25
                room = min(room, max(0.0, gap))
            # fade the swerve out near the end so that the worker reaches the target
            fade = min(1.0, (route.length - s_c) / 1.5)
            carrot = carrot + normal * float(np.clip(lateral, -room, room)) * fade
            d = carrot - self.p
            dist_end = float(math.hypot(*(route.poly[-1] - self.p)))
            if math.hypot(*d) > 1e-6:
                err = _wrap(math.atan2(d[1], d[0]) - self.phi)
                self.phi = float(_wrap(self.phi + float(np.clip(5.0 * err * dt, -3.0 * dt, 3.0 * dt))))
                turn = math.cos(float(err)) if abs(float(err)) < math.pi / 2 else 0.0
                v_want = v_want * factor * max(0.15, turn)
                v_want = min(v_want, math.sqrt(2 * 0.8 * max(dist_end - 0.02, 0.0)))
            else:
                v_want = 0.0
        else:
            v_want = 0.0
        dv = float(np.clip(v_want - self.v, -1.2 * dt, 1.0 * dt))
        self.v = max(0.0, self.v + dv)
        nxt = self.p + self.v * dt * np.array([math.cos(self.phi), math.sin(self.phi)])
        if self.g.grid.is_free(nxt) and _clearance(self.g, nxt) > 0.2:
            self.p = nxt
        else:
            self.v = 0.0
        # the head: OU look-around plus glances, more of both when standing or hesitating
        rate = P.glance_rate * (6.0 if looking else 1.0)
        if t >= self.glance_until:
            self.glance_target = 0.0
            if rate > 0 and self.rng.random() < rate * dt:
                amp = math.radians(self.rng.uniform(30, 80 if not looking else 110))
                self.glance_target = amp * self.rng.choice([-1.0, 1.0])
                self.glance_until = t + self.rng.uniform(0.5, 1.3)
        self.glance += (self.glance_target - self.glance) * min(1.0, dt / 0.2)
        self.theta = float(_wrap(self.phi + self.gaze.step(dt) + self.glance))

    # -- the run ---------------------------------------------------------------
    def run(self, duration: float | None) -> WorkerTrajectory:
        """Walk the script: every 0.05 s (at most) start or finish steps, record a sample at
        the sampling rate, replan round robots, and move."""
        sub = max(1, math.ceil((1.0 / self.rate) / 0.05))
        dt = 1.0 / self.rate / sub
        cap = duration if duration is not None else 1800.0
        n_max = int(math.floor(cap * self.rate + 1e-9)) + 1
        rec = _Recording()
        s = _ScriptState()
        self.theta = 0.0
        k = 0  # integration step counter
        self.nav.set_robots(self.robots_at(0.0))
        while True:
            t = k * dt
            self._begin_step(s, t)
            cur = self._current(s)  # the step this instant belongs to, even if it ends now
            if self._finish_step(s, t, cur):
                continue  # start the next step at the same instant
            if k % sub == 0:
                rec.add(t, self.p, self.theta if k else (self.phi if not math.isnan(self.phi) else 0.0), s.label, s.label_step)
                if len(rec.t) >= n_max or (duration is None and s.finished_at is not None):
                    break
                self._replan(s, t, cur)
            v_want, looking = self._desired_speed(s, t, dt, cur)
            self.move(t, dt, s.route, v_want, looking)
            k += 1
        if s.finished_at is None and duration is None:
            warnings.warn(
                f"the worker's script did not finish within {cap:g} s; stopped there", AislemindWarning, stacklevel=3
            )
        return rec.trajectory(tuple(self.events))

    def _current(self, s: _ScriptState) -> GoStep | WaitStep | WanderStep | None:
        return self.steps[s.i_step] if s.i_step < len(self.steps) else None

    def _begin_step(self, s: _ScriptState, t: float) -> None:
        """Start the current step if it has not started: its label, route and events."""
        if s.i_step >= len(self.steps) or s.started:
            return
        s.started = True
        s.step_start = t
        s.label_step = s.i_step
        cur = self.steps[s.i_step]
        s.route, s.pending, s.next_junction = None, None, 0
        s.hesitated = set()
        if isinstance(cur, GoStep):
            s.label = cur.go
            s.route = self.new_route(self.nav.plan(self.p, cur.go))
            self.event(t, f"step {s.i_step}: go {cur.go}" + ("" if s.route else " (no way: standing)"))
        elif isinstance(cur, WaitStep):
            s.label = STANDING
            self.event(t, f"step {s.i_step}: wait {cur.wait:g} s")
        else:
            s.label = WANDERING
            s.wander_ref = self.nav.distance_from(self.p, self.avoid_cols)
            s.route = self.wander_route(None)
            self.event(t, f"step {s.i_step}: wander {cur.wander:g} s")

    def _finish_step(self, s: _ScriptState, t: float, cur: GoStep | WaitStep | WanderStep | None) -> bool:
        """End the current step when it is done; True when the next one starts at once."""
        done = False
        if cur is None:
            # after the script the worker stands (the sample at the last step's end keeps its label)
            if s.finished_at is not None and t > s.finished_at + 1.0 / self.rate - 1e-9:
                s.label, s.label_step = STANDING, -1
        elif isinstance(cur, GoStep):
            route = s.route
            if route is not None and route.length - route.s < 0.25 and math.hypot(*(route.poly[-1] - self.p)) < 0.3:
                done = True
                self.event(t, f"arrived at {cur.go}")
            if cur.until_node is not None and math.dist(self.p, self.places[cur.until_node]) <= self.P.reach:
                done = True
                self.event(t, f"reached {cur.until_node}")
            if cur.until_time is not None and t >= cur.until_time:
                done = True
            if cur.for_ is not None and t - s.step_start >= cur.for_:
                done = True
        elif isinstance(cur, WaitStep):
            done = t - s.step_start >= cur.wait
        else:
            done = t - s.step_start >= cur.wander
        if not done:
            return False
        s.i_step += 1
        s.started = False
        if s.i_step < len(self.steps):
            return True
        if s.finished_at is None:
            s.finished_at = t
        s.route = None
        return False

    def _replan(self, s: _ScriptState, t: float, cur: GoStep | WaitStep | WanderStep | None) -> None:
        """Take the robots' new positions; replan (after the reaction time) when they cut the
        route or open a much shorter way."""
        P = self.P
        changed = self.nav.set_robots(self.robots_at(t))
        if isinstance(cur, GoStep):
            if s.route is None:
                s.route = self.new_route(self.nav.plan(self.p, cur.go))
                if s.route is not None:
                    self.event(t, f"way to {cur.go} open again")
            elif self.nav.cut(s.route.remaining()):
                if s.pending is None:
                    s.pending = t + P.reaction
            elif changed:
                alt = self.nav.plan(self.p, cur.go)
                if alt is not None and _length(alt) < s.route.length - s.route.s - 2.0:
                    s.pending = t + P.reaction if s.pending is None else s.pending
            if s.pending is not None and t >= s.pending:
                s.pending = None
                s.route = self.new_route(self.nav.plan(self.p, cur.go))
                s.next_junction = 0
                self.event(t, f"replanned to {cur.go}" + ("" if s.route else ": no way, standing"))
        elif isinstance(cur, WanderStep) and s.route is not None and self.nav.cut(s.route.remaining(4.0)):
            s.route = self.wander_route(s.wander_ref, turn_back=True)

    def _desired_speed(
        self, s: _ScriptState, t: float, dt: float, cur: GoStep | WaitStep | WanderStep | None
    ) -> tuple[float, bool]:
        """The speed the worker wants now (m/s) and whether it is looking around (hesitating
        at a crossing or a named place, pausing while wandering, standing)."""
        P = self.P
        route = s.route
        if isinstance(cur, GoStep) and route is not None:
            v_want = cur.speed or P.speed
            while s.next_junction < len(route.junctions) and route.s > route.junctions[s.next_junction] - 0.8:
                s.next_junction += 1
                if self.rng.random() < P.hesitation:
                    s.hes_until = t + self.rng.uniform(*P.hesitation_time)
                    self.event(t, "hesitates at a crossing")
            for name in cur.hesitate_at:
                if name not in s.hesitated and math.dist(self.p, self.places[name]) <= P.reach:
                    s.hesitated.add(name)
                    s.hes_until = t + self.rng.uniform(*P.hesitation_time)
                    self.event(t, f"hesitates at {name}")
            if t < s.hes_until:
                return v_want * 0.15, True
            return v_want, False
        if isinstance(cur, WanderStep):
            v_want = cur.speed or 0.75 * P.speed
            if route is not None and route.length - route.s < 1.2:
                s.route = self.wander_route(s.wander_ref, extend=route)
            if t < s.hes_until:
                return v_want * 0.1, True
            if self.rng.random() < 0.08 * dt:
                s.hes_until = t + self.rng.uniform(0.5, 2.0)
            return v_want, False
        return 0.0, True

    # -- wandering ------------------------------------------------------------------
    def wander_route(
        self, ref: NDArray[np.float64] | None, *, extend: _Route | None = None, turn_back: bool = False
    ) -> _Route | None:
        """Start (or extend) a random walk along the graph that keeps away from the goals."""
        nav = self.nav
        if extend is None or turn_back:
            options = [(sub, node) for sub, node in nav.entries(self.p) if not nav.cut(sub) and not nav.is_goal[node]]
            if not options:
                return None
            heading = np.array([math.cos(self.phi), math.sin(self.phi)]) if not math.isnan(self.phi) else np.zeros(2)
            score = []
            for sub, _ in options:
                far = sub[min(len(sub) - 1, 8)] - sub[0]
                n = math.hypot(*far)
                ahead = float(far @ heading / n) if n > 0 else 0.0
                score.append(-ahead if turn_back else ahead)
            order = np.argsort(score)[::-1]
            pick = order[0] if self.rng.random() < 0.7 else order[self.rng.integers(len(order))]
            sub, node = options[int(pick)]
            r = _Route(_dedupe(sub))
            r.end_node, r.prev_node = node, -1
            return r
        route = extend
        here = route.end_node
        if here < 0:
            return route
        cand = [
            (w, e) for w, e in nav.nb[here] if not nav.is_goal[w] and not nav.dist.blocked[e] and w != route.prev_node
        ]
        if not cand:
            cand = [(w, e) for w, e in nav.nb[here] if not nav.is_goal[w] and not nav.dist.blocked[e]]
        if not cand:
            return route
        if ref is not None and len(self.avoid_cols):
            m = self.P.wander_margin
            gain = np.array([float(np.min(nav.dist.matrix[w, self.avoid_cols] - ref)) for w, _ in cand])
            ok = [c for c, gn in zip(cand, gain, strict=False) if gn >= -m]
            if ok:
                cand = ok
            else:
                cand = [cand[int(np.argmax(gain))]]
        w, e = cand[int(self.rng.integers(len(cand)))]
        route.extend(nav.oriented(e, here)[1:])
        route.prev_node, route.end_node = here, w
        return route


def _clearance(graph: VoronoiGraph, p: NDArray[np.float64]) -> float:
    grid = graph.grid
    rc = grid.world_to_cell(p)
    rows, cols = grid.shape
    if not (0 <= rc[0] < rows and 0 <= rc[1] < cols):
        return 0.0
    return float(grid.clearance[rc[0], rc[1]])


# -- tracker noise ----------------------------------------------------------------------


@dataclass(frozen=True)
class PoseNoise:
    """Tracking noise added to simulated poses.

    Parameters
    ----------
    position : float
        Standard deviation of white position noise per axis, metres.
    heading : float
        Standard deviation of white heading noise, radians.
    drift : float
        Standard deviation of a slowly wandering position offset (OU), metres.
    drift_tau : float
        Time constant of the drift, seconds.
    """

    position: float = 0.0
    heading: float = 0.0
    drift: float = 0.0
    drift_tau: float = 10.0

    @classmethod
    def preset(cls, name: Literal["none", "vr", "hololens"]) -> PoseNoise:
        """``'hololens'``: 2 cm white, 3 cm drift, 3 degrees (inside-out SLAM in a lab);
        ``'vr'``: the HTC Vive's 1.9 mm RMS and 0.3 degrees; ``'none'``."""
        if name == "hololens":
            return cls(position=0.02, heading=math.radians(3.0), drift=0.03, drift_tau=8.0)
        if name == "vr":
            return cls(position=0.0019, heading=math.radians(0.3))
        if name == "none":
            return cls()
        raise ParameterError(f"unknown noise preset {name!r} (known: none, vr, hololens)")


def add_pose_noise(
    t: NDArray[np.float64],
    xy: NDArray[np.float64],
    theta: NDArray[np.float64],
    noise: PoseNoise,
    rng: np.random.Generator,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Noisy copies of (n, 2) positions (metres) and (n,) headings (radians) at times t (s)."""
    n = len(t)
    out_xy = np.array(xy, float, copy=True)
    out_th: NDArray[np.float64] = np.array(theta, float, copy=True)
    if noise.drift > 0 and n:
        dts = np.diff(np.asarray(t, float), prepend=t[0])
        a = np.exp(-dts / noise.drift_tau)
        d = np.zeros((n, 2))
        d[0] = rng.normal(0.0, noise.drift, 2)
        kicks = rng.normal(0.0, 1.0, (n, 2))
        for i in range(1, n):
            d[i] = a[i] * d[i - 1] + np.sqrt(1 - a[i] ** 2) * noise.drift * kicks[i]
        out_xy += d
    if noise.position > 0:
        out_xy += rng.normal(0.0, noise.position, (n, 2))
    if noise.heading > 0:
        out_th = np.asarray(_wrap(out_th + rng.normal(0.0, noise.heading, n)), float)
    return out_xy, np.asarray(out_th, float)


# -- recorded trajectories ------------------------------------------------------------------


def read_trajectory_csv(path: str | Path) -> WorkerTrajectory:
    """Read a recorded walk: CSV with header ``t,x,y`` and optional ``theta`` (radians), ``truth``.

    Without ``theta`` the heading is the direction of motion. Without ``truth`` every
    sample is labelled ``'unlabelled'``.

    Raises
    ------
    InputError
        Unreadable file, missing columns, a bad number (naming the line), or time
        not increasing.
    """
    import csv

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read trajectory file ({exc.strerror or exc})") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise InputError(f"{path}: the trajectory file is empty")
    head = [h.strip() for h in rows[0]]
    for need in ("t", "x", "y"):
        if need not in head:
            raise InputError(f"{path}: the trajectory CSV needs a header with t, x, y (got {', '.join(head)})")
    it, ix, iy = head.index("t"), head.index("x"), head.index("y")
    ith = head.index("theta") if "theta" in head else None
    itr = head.index("truth") if "truth" in head else None
    t: list[float] = []
    xy: list[tuple[float, float]] = []
    th: list[float] = []
    tr: list[str] = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            vals = [float(row[i]) for i in (it, ix, iy)] + ([float(row[ith])] if ith is not None else [])
        except (ValueError, IndexError):
            raise InputError(
                f"{path}: line {lineno}: t, x, y{', theta' if ith is not None else ''} must be numbers"
            ) from None
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"{path}: line {lineno}: non-finite number")
        if t and vals[0] <= t[-1]:
            raise InputError(f"{path}: line {lineno}: time {vals[0]:g} s does not come after {t[-1]:g} s")
        t.append(vals[0])
        xy.append((vals[1], vals[2]))
        th.append(vals[3] if ith is not None else math.nan)
        tr.append(row[itr].strip() if itr is not None and itr < len(row) else "unlabelled")
    if not t:
        raise InputError(f"{path}: the trajectory file has no samples")
    t_arr = np.array(t)
    xy_arr = np.array(xy).reshape(-1, 2)
    th_arr = np.array(th)
    if ith is None:
        d = np.diff(xy_arr, axis=0, append=xy_arr[-1:])
        if len(d) > 1:
            d[-1] = d[-2]
        th_arr = np.arctan2(d[:, 1], d[:, 0])
    steps = np.full(len(t_arr), -1, dtype=np.intp)
    return WorkerTrajectory(t_arr, xy_arr, np.asarray(_wrap(th_arr), float), tuple(tr), steps)
