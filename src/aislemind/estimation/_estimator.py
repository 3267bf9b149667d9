"""The online intention estimator: trigger, association, alternatives, validation, HMM."""

from __future__ import annotations

import copy
import math
import warnings
from collections import deque
from collections.abc import Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._buckets import bucket_points
from .._errors import GoalError, InputError, ParameterError
from .._validation import as_goal_arg, as_robots, check_estimator_args, cut
from .._warnings import AislemindWarning
from ..graph import Goal, PathDistances, VoronoiGraph, field_sample, sample_field, walking_distance_fields
from ..io import SkipReport
from . import _jit
from ._estimate import Estimate
from ._hmm import IntentionHMM
from ._kernels import emission
from ._params import Params

__all__ = ["Estimator"]

_WARN_GOALS = 5  # the paper found more goals rarely useful
_SWAY = 0.1  # metres: a move this much away from a goal still counts as standing at it
#: m/s: a worker moving slower than this between two updates is standing or shuffling (mostly
#: an update that came for the time, ``max_interval``): at no goal, no evidence (the belief holds)
STANDING_SPEED = 0.2
_RESTART_GAP = 5.0  # s: with max_gap None, how far behind the last pose a restarted clock is
_RESTART_POSES = 3  # poses in a row that far behind, advancing, that show the clock restarted
_ROUTE_CAP = 8.0  # nats: the most one way round the robots can lead the other (so either can come back)
# what Estimator.spawn shares: parameters and the per-graph work (an update writes only the
# robots' cuts, _dist, _dist_wide and _robot_box, which every estimator sharing them then sees)
_SHARED = frozenset(
    {"params", "_circle", "_no_turn", "_headings", "graph", "_dist", "_dist_wide", "_robot_box", "_goal_col", "_goal_xy", "_node_rc",
     "_node_buckets", "_fields", "_node_field", "_field_views", "_field_cache", "_scheduled"}
)


def _wrap(a: float) -> float:
    """:func:`wrap_angle` of one float, without numpy (the same operations, the same result)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _is_points(robots: object) -> bool:
    """Whether ``robots`` is one frame of robot positions ((k, 2) numbers) rather than a
    sequence of frames (one per pose, entries arrays or None)."""
    if isinstance(robots, np.ndarray):
        return robots.dtype != object and (robots.ndim == 2 or robots.size == 0)
    try:
        a = np.asarray(robots, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.ndim == 2 or a.size == 0


def _unknown_loglik(sample: NDArray[np.float64]) -> float:
    """The unknown state's log-likelihood ratio per direction sample, from the goals' (g,):
    the walker heads for one of the two best goals, undecided which (their even mixture;
    with one goal, it or a random walker; with none, a random walker, 0).

    Measured against two alternatives on the training data (25 Dec,
    ``benchmarks/unknown_mixture.py``): the even mixture of all goals and the belief-weighted
    one commit more of the second halves, about as much to a wrong goal as to the true one.
    """
    g = len(sample)
    if g >= 2:
        top = np.sort(sample)[-2:]
        return float(np.logaddexp(top[0], top[1]) - math.log(2.0))
    if g == 1:
        return float(np.logaddexp(sample[0], 0.0) - math.log(2.0))
    return 0.0


def _warn_if_many(n_goals: int) -> None:
    if n_goals > _WARN_GOALS:
        warnings.warn(
            f"{n_goals} active goals: the paper found more than {_WARN_GOALS} rarely useful "
            "(evidence spreads too thin and 'unknown' dominates)",
            AislemindWarning,
            stacklevel=4,
        )


class Estimator:
    """Online estimate of where a worker is heading: the paper's method (association with
    Voronoi nodes, alternative moves, motion validation, the goal / unknown / irrational HMM).

    Parameters
    ----------
    graph : VoronoiGraph
        The floorplan's graph with every goal that may ever be active. Goals with
        ``added_at`` / ``removed_at`` join and leave at those times.
    params : Params, optional
        Default: ``Params.preset('default')``.

    Notes
    -----
    Bad poses never raise: a non-finite value, time not after the previous pose, a
    pose outside the map or deep inside an obstacle is skipped; a pose slightly
    inside an obstacle (localisation noise) is moved to the nearest free cell. Each
    is counted in :attr:`report`.

    Examples
    --------
    >>> import aislemind as am
    >>> from aislemind.estimation import Estimator
    >>> fp = am.load_map("example")
    >>> graph = am.build_graph(fp.grid, [am.Goal("north", 15.0, 16.5)], node_spacing=1.0)
    >>> est = Estimator(graph)
    >>> out = est.run([(0.1 * k, 1.5, 2.0 + 0.14 * k, 1.5708) for k in range(20)])
    >>> round(sum(out[-1].probabilities.values()), 6)
    1.0
    """

    def __init__(self, graph: VoronoiGraph, params: Params | None = None) -> None:
        check_estimator_args(graph, params)  # InputError, not an AttributeError deep inside
        self.params = params or Params()
        p = self.params
        ang = 2.0 * np.pi * np.arange(p.n_positions) / p.n_positions
        self._circle = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # alternatives: unit circle around l'
        self._no_turn = np.ones(p.n_positions + 1)  # the turns of a walker who keeps no direction: any row count
        # slot 0 takes the real heading; the alternatives' headings follow
        self._headings = np.concatenate([[0.0], -np.pi + 2.0 * np.pi * np.arange(p.n_headings) / p.n_headings])
        self._set_graph(graph)
        self._fresh_belief()

    @property
    def _robots(self) -> NDArray[np.float64]:
        """(k, 2) robot positions the shared path distances are cut for, metres."""
        return self._robot_box[0]

    @_robots.setter
    def _robots(self, pts: NDArray[np.float64]) -> None:
        self._robot_box[0] = pts

    def spawn(self, carry: Estimator | None = None) -> Estimator:
        """A new estimator, for another worker, that shares this one's floorplan work.

        The graph, the robot-cut path distances and the walking distance fields are
        computed once and shared: robots given to any of the estimators (:meth:`update_robots`,
        or ``robots=`` in :meth:`update`) cut the shared distances and become the robots every
        one of them sees. The new estimator keeps only its own belief and pose history.
        Adding a goal that is not in the graph to one of them gives it a graph of its own.

        Parameters
        ----------
        carry : Estimator, optional
            An estimator of the same floorplan (typically spawned from an estimator this one
            replaces, e.g. one built by :meth:`with_goals` for a goal set changed live) whose
            belief and pose history the new estimator takes over. They are moved, not
            copied: ``carry`` is left with a fresh belief. Goals of ``carry``'s graph that
            this graph lacks are removed (their probability moves to unknown, as
            :meth:`remove_goal`); goals of this graph that ``carry``'s graph lacked are
            added (as :meth:`add_goal`); goals in both keep their probability, also when
            they moved. None (default): a fresh belief.

        Returns
        -------
        Estimator

        See Also
        --------
        with_goals : the same floorplan with another goal set, carrying a copy of the belief.
        """
        if carry is not None:
            if not isinstance(carry, Estimator):
                raise InputError(f"carry must be an Estimator, not {type(carry).__name__}")
            a, b = carry.graph.grid, self.graph.grid
            if a is not b and (a.shape != b.shape or a.resolution != b.resolution or a.origin != b.origin):
                raise InputError(
                    "carry was built on another floorplan (its grid differs in size, resolution or origin): "
                    "its worker's poses mean nothing here"
                )
        new = Estimator.__new__(Estimator)
        new.__dict__.update({k: v for k, v in self.__dict__.items() if k in _SHARED})
        new._fresh_belief()
        if carry is not None:
            state = carry._belief_state()
            carry._fresh_belief()
            new._take_belief(state, carry.graph.goal_ids)
        return new

    def with_goals(self, goals: Sequence[Goal]) -> Estimator:
        """This estimator on its floorplan's graph with another goal set, belief carried over.

        The goals are linked into the same Voronoi graph (as :meth:`add_goal` does for one
        goal); the walking distance fields of goals that did not move are reused, and the
        robots known now cut the new graph's path distances. The new estimator continues a
        copy of this one's belief and pose history (this one is unchanged): goals removed
        give their probability to unknown, goals added enter the model as in
        :meth:`add_goal`, goals kept (moved or not) keep their probability.
        Estimators spawned from the result share its graph, fields and robots, not this one's.

        Parameters
        ----------
        goals : sequence of Goal
            The whole new goal set (it replaces the graph's goals).

        Returns
        -------
        Estimator

        Raises
        ------
        GoalError
            A goal outside the map, deep inside an obstacle or seeing no Voronoi point
            (as :func:`~aislemind.graph.build_graph`), or more goals than the model holds.
        """
        new = Estimator.__new__(Estimator)
        # parameters and the per-graph work that does not depend on the goals (_set_graph
        # replaces the rest; the robots' positions and the field cache are taken along)
        new.__dict__.update({k: v for k, v in self.__dict__.items() if k in _SHARED})
        new._set_graph(self.graph.with_goals(tuple(goals)))
        new._fresh_belief()
        new._take_belief(copy.deepcopy(self._belief_state()), self.graph.goal_ids)
        return new

    def _belief_state(self) -> dict:
        """This estimator's own state: belief, pose history, report (everything not shared by :meth:`spawn`)."""
        return {k: v for k, v in self.__dict__.items() if k not in _SHARED}

    def _take_belief(self, state: dict, old_goals: tuple[str, ...]) -> None:
        """Continue ``state`` (a :meth:`_belief_state` of an estimator whose graph had the goals
        ``old_goals``) on this graph: goals this graph lacks are removed, goals it added are added."""
        self.__dict__.update(state)
        self._route.clear()  # the ways round the robots were weighed for the old goals' places: start afresh
        hmm = self._hmm
        if hmm is None:
            return
        new_ids = self.graph.goal_ids
        for gid in old_goals:
            if gid not in new_ids and gid in hmm.goal_ids:
                self.remove_goal(gid)
        for gid in new_ids:
            if gid not in old_goals and gid not in hmm.goal_ids:
                self.add_goal(gid)

    def _fresh_belief(self) -> None:
        self.report = SkipReport("poses")
        self._hmm: IntentionHMM | None = None
        self._last_xy: NDArray[np.float64] | None = None  # last accepted pose (for headings from motion)
        self._heading_from: NDArray[np.float64] | None = None  # where the heading was last given or measured
        self._last_t: float | None = None
        self._heading = 0.0
        self._heading_known = False  # whether _heading was given or seen in motion
        self._ref: tuple[float, NDArray[np.float64], float, tuple[int, int]] | None = None  # t, l', θ', cell at the last update
        self._vf: dict[str, float] = {}
        self._window: deque[tuple[float, dict[str, float]]] = deque()
        # per goal, where the cautious worker's way round the robots differs from the other:
        # log-odds of the cautious way given the walk so far, and when (t, updates) it was last updated
        self._route: dict[str, tuple[float, float, int]] = {}
        self._turn = np.ones(0)
        self._wander = 0.0  # the wandering walker's log-likelihood ratio of the last move (before ε)
        self._move_dir: float | None = None  # direction of the last validated move, radians
        self._behind: list[float] = []  # times of the poses in a row far behind the last (a restarted clock?)
        self.updates = 0

    # -- goals -----------------------------------------------------------------------
    def _set_graph(self, graph: VoronoiGraph) -> None:
        self.graph = graph
        self._goal_col = {gid: j for j, gid in enumerate(graph.goal_ids)}
        self._node_rc = graph.grid.world_to_continuous(graph.node_xy)  # (n, 2) continuous cells, for sight lines
        walk = None
        if self.params.distance == "field":
            # one-off rasters (about a second on a large hall): here, not in the first update,
            # so that every update costs the same
            self._fields = self._goal_fields(graph)
            # each node's walking distance to every goal (n, g): the robots' detour goes through
            # nodes, and the ways between them that the walker does not walk are closed
            self._node_field = walk = field_sample(self._fields, np.arange(len(self._fields)), self._node_rc)
            views = {}
            for gid, j in self._goal_col.items():
                views[gid] = view = self._fields[j]
                view.flags.writeable = False
            self._field_views = views  # goal_field's arrays: the same objects while the graph stays
        self._dist = PathDistances(graph, self.params.robot_radius, worker_width=self.params.worker_width, walk=walk)
        # a cautious worker's way round the robots (Params.wide_berth): cut where less than the
        # wide berth is left beside a robot; None: one way only (also where the berth would not
        # be wider than the usual way's, or the paper's rule already cuts every edge a disc meets)
        self._dist_wide = (
            PathDistances(graph, self.params.robot_radius, worker_width=self.params.wide_berth, walk=walk) if self._cautious() else None
        )
        # the robots the distances were cut for: one box, shared with spawned estimators as the
        # distances are (a new graph, for a goal added live, takes the positions along)
        self._robot_box = [getattr(self, "_robot_box", [np.zeros((0, 2))])[0]]
        if len(self._robot_box[0]):
            self._cut(self._robot_box[0])  # the new graph's distances cut by the robots known
        # goals that join or leave at set times: checked on every pose only when there are any
        self._scheduled = any(g.added_at is not None or g.removed_at is not None for g in graph.goals)
        self._goal_xy = np.array([[g.x, g.y] for g in graph.goals]).reshape(-1, 2)
        self._node_buckets = bucket_points(graph.node_xy, 2.0 * max(self.params.node_spacing or 1.0, graph.grid.resolution))
        # one-off rasters and distances (about a second on a large hall): computed here,
        # not in the first update, so that every update costs the same
        if self.params.distance in ("sight", "geodesic"):
            graph.goal_sight  # noqa: B018
        if self.params.distance == "geodesic":
            graph.goal_geodesic  # noqa: B018

    def _goal_fields(self, graph: VoronoiGraph) -> NDArray[np.float32]:
        """(g, rows, cols) walking distance fields of the graph's goals, metres. A goal
        already solved at the same place (a graph rebuilt for a goal added live) is reused."""
        cache = dict(getattr(self, "_field_cache", {}))
        stack = walking_distance_fields(graph.grid, [(g.x, g.y) for g in graph.goals], cache, body_radius=self.params.body_radius)
        self._field_cache = cache
        return stack

    @property
    def position(self) -> NDArray[np.float64] | None:
        """The last accepted pose's position (2,), metres (moved to the nearest free cell when it
        was slightly inside an obstacle); None before any pose."""
        return None if self._last_xy is None else self._last_xy.copy()

    @property
    def heading(self) -> float | None:
        """The last accepted pose's heading, radians (given, or from the motion); None while
        neither is known."""
        return self._heading if self._heading_known else None

    @property
    def distances(self) -> PathDistances:
        """The robot-cut path distances on the graph (shared with estimators made by :meth:`spawn`)."""
        return self._dist

    def walking_distance(self, goal_id: str, xy: ArrayLike) -> NDArray[np.float64]:
        """Walking distance from points (..., 2) to a goal of the graph, metres, read from the
        goal's distance field (the default ``distance='field'`` only; robots not counted)."""
        return sample_field(self.goal_field(goal_id), self.graph.grid, xy)

    def goal_field(self, goal_id: str) -> NDArray[np.float32]:
        """A goal's walking distance field, as the default ``distance='field'`` reads it.

        Parameters
        ----------
        goal_id : str
            A goal of the graph (active or not).

        Returns
        -------
        (rows, cols) ndarray of float32
            Walking distance to the goal from every cell of the grid, metres (``inf`` where
            the goal cannot be reached; robots not counted). Read-only, and the same array
            object on every call while the graph stays (estimators made by :meth:`spawn`
            share it), so it can key a cache.

        Raises
        ------
        ParameterError
            The estimator does not use ``distance='field'``.
        GoalError
            No such goal in the graph.
        """
        if self.params.distance != "field":
            raise ParameterError(f"walking distance fields need distance='field' (this estimator uses {self.params.distance!r})")
        if goal_id not in self._goal_col:
            raise GoalError(f"no goal {goal_id!r} in the graph")
        return self._field_views[goal_id]

    @property
    def active_goals(self) -> tuple[str, ...]:
        """Goals currently in the model, in the order of ``Estimate.p_goals``."""
        return tuple(self._hmm.goal_ids) if self._hmm else ()

    def add_goal(self, goal: Goal | str) -> None:
        """Make a goal active now (it enters the HMM at max(min_i P(G_i), 0.1)). A new :class:`Goal` is linked into the graph."""
        goal = as_goal_arg(goal)  # GoalError for anything but a Goal or an id
        gid = goal if isinstance(goal, str) else goal.id
        linked = gid not in self._goal_col
        if linked:
            if isinstance(goal, str):
                raise GoalError(f"goal {gid!r} is not in the graph; pass a Goal with its position")
            self._set_graph(self.graph.with_goals([*self.graph.goals, goal]))  # cut by the robots known
        hmm = self._ensure_hmm(None)
        if not (linked and gid in hmm.goal_ids):  # before the first update the HMM is made with it
            hmm.add_goal(gid, self.params.max_goals)
        _warn_if_many(len(hmm.goal_ids))

    def remove_goal(self, goal_id: str) -> None:
        """Drop an active goal; its probability moves to unknown (goal management, as in the paper).

        The goal stays in ``graph.goals`` (the graph and its fields are shared with spawned
        estimators, and ``add_goal(goal_id)`` brings it back without linking it again);
        ``active_goals`` lists the goals in the model."""
        hmm = self._ensure_hmm(None)
        hmm.remove_goal(goal_id)
        self._vf.pop(goal_id, None)
        self._route.pop(goal_id, None)

    def _cautious(self) -> bool:
        """Whether this estimator keeps the cautious worker's second way (``Params.wide_berth``)."""
        p = self.params
        return (
            p.wide_berth is not None and p.worker_width is not None and p.wide_berth > p.worker_width
            and p.distance == "field" and p.emission == "rational"
        )

    def _ensure_hmm(self, t: float | None) -> IntentionHMM:
        if self._hmm is None:
            start = [g.id for g in self.graph.goals if t is None or g.active(t)]
            if len(start) > self.params.max_goals:
                raise GoalError(f"{len(start)} goals active at once; the model holds at most {self.params.max_goals}")
            _warn_if_many(len(start))
            self._hmm = IntentionHMM(start, self.params.inference, floor=self.params.emission_floor)
        return self._hmm

    def _apply_schedule(self, t_prev: float | None, t: float, restart: bool = False) -> None:
        """Goals whose added_at / removed_at fell in (t_prev, t] join or leave; after the
        clock went back (``restart``), the goals active at ``t`` are those in force."""
        hmm = self._ensure_hmm(t)
        scheduled = [g for g in self.graph.goals if g.added_at is not None or g.removed_at is not None]
        if restart:  # (not scheduled: added or removed by hand, as it is)
            leave = [g for g in scheduled if g.id in hmm.goal_ids and not g.active(t)]
            join = [g for g in scheduled if g.id not in hmm.goal_ids and g.active(t)]
        elif t_prev is None:
            return
        else:
            leave = [g for g in scheduled if g.removed_at is not None and t_prev < g.removed_at <= t and g.id in hmm.goal_ids]
            join = [g for g in scheduled if g.added_at is not None and t_prev < g.added_at <= t
                    and g.id not in hmm.goal_ids and g.active(t)]
        for g in leave:  # the goals that leave first: those that join may need their room
            self.remove_goal(g.id)
        for g in join:
            self.add_goal(g.id)

    # -- the update ------------------------------------------------------------------
    def update(
        self, t: float, x: float, y: float, theta: float | None = None, robots: ArrayLike | None = None
    ) -> Estimate | None:
        """Take one pose; return an estimate, or None when the trigger is not met.

        Parameters
        ----------
        t : float
            Time, seconds; must increase from call to call (a pose whose time does not is
            skipped and counted in :attr:`report`; the third in a row more than ``max_gap``
            (5 s without one) behind the last, advancing, as after a glitch far ahead or a
            restarted clock, is taken as the new reference, the belief kept, so that the
            stream goes on).
        x, y : float
            Worker position, metres.
        theta : float, optional
            Heading, radians. None: the direction of motion since the last pose.
        robots : (k, 2) array_like, optional
            Robot positions, metres. None keeps the last known positions; an empty
            array means no robots.
        """
        p = self.params
        try:
            t, x, y = float(t), float(x), float(y)
            theta_f = None if theta is None else float(theta)
        except (TypeError, ValueError, OverflowError):
            shaped = any(isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.ndim > 0) for v in (t, x, y, theta))
            # (an array of one element is not taken for its number: numpy no longer converts it)
            self.report.add("pose with an array where one number belongs" if shaped else "pose with a non-numeric value")
            return None
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(y)) or (theta_f is not None and not math.isfinite(theta_f)):
            self.report.add("pose with a NaN or infinite value")
            return None
        restart = False
        if self._last_t is not None and t <= self._last_t:
            back = self._last_t - t
            gap = p.max_gap if p.max_gap is not None else _RESTART_GAP
            behind = self._behind
            if back > gap and (not behind or t > behind[-1]):
                behind.append(t)  # far behind the last pose and advancing: the clock restarted?
            else:
                behind.clear()
            if len(behind) < _RESTART_POSES:  # (a single late message is skipped, as it was)
                self.report.add("pose whose time does not advance")
                return None
            # three in a row far behind the last pose, advancing: the last was a glitch far ahead,
            # or the clock restarted; skipping every pose until the clock passes it again would
            # stop the estimate for good
            behind.clear()
            self.report.add("pose whose time went back by more than max_gap (the clock restarted: taken as the new reference)")
            restart = True
        else:
            self._behind.clear()
        if robots is not None:
            self.update_robots(robots)  # fleets often report unchanged positions: a no-op then
        grid = self.graph.grid
        xy = np.array([x, y])
        cell = grid.cell_of(x, y)
        rows, cols = grid.shape
        if not (0 <= cell[0] < rows and 0 <= cell[1] < cols):
            self.report.add("pose outside the map")
            return None
        if not grid.free[cell]:
            q, moved = grid.nearest_free(xy)
            # unmapped (a ROS map's unknown grey) is not an obstacle: said as what it is
            where = "unmapped space" if grid.unknown is not None and grid.unknown[cell] else "an obstacle"
            if moved > p.pose_tolerance:
                self.report.add(f"pose deep inside {where}")
                return None
            self.report.add(f"pose inside {where} (moved to the nearest free cell)")
            xy = np.asarray(q, float)
            cell = grid.cell_of(float(xy[0]), float(xy[1]))
        known = theta_f is not None
        if theta_f is None:
            # the direction of motion: since the last pose for the paper's trigger; with
            # ``min_step``, over at least that far (a few cm of tracker noise while the worker
            # stands carry no direction, and read as turns that triggered an update at every
            # pose; the worker's turns while walking are seen at each min_step anyway)
            if p.min_step is None:
                since, far = self._last_xy, 1e-6
            else:  # (steps of exactly min_step, less round-off, are measured)
                since, far = self._heading_from, p.min_step - 1e-9
            if since is not None and math.hypot(xy[0] - since[0], xy[1] - since[1]) > far:
                theta_f = math.atan2(xy[1] - since[1], xy[0] - since[0])
                known = True
                self._heading_from = xy
            else:
                theta_f, known = self._heading, self._heading_known
        if theta is not None or self._heading_from is None:
            self._heading_from = xy  # a heading given here, or the first pose: motion is measured from here
        theta_f = _wrap(theta_f)
        t_prev = self._last_t
        self._last_t, self._last_xy, self._heading, self._heading_known = t, xy, theta_f, known
        if restart:
            self._ref, self._move_dir, t_prev = None, None, None  # the way walked in between is not known
            self._heading_from = xy
            self._window.clear()  # (the paper emission's window holds times of the old clock)
            self._route.clear()
        if self._scheduled:
            self._apply_schedule(t_prev, t, restart)
        else:
            self._ensure_hmm(t)
        # the reference keeps NaN for a heading nobody gave and no motion showed yet: the
        # first heading seen is then no turn
        th_ref = theta_f if known else math.nan

        if self._ref is None:
            self._ref = (t, xy, th_ref, cell)
            return None
        t_ref, l_prev, th_prev, cell_prev = self._ref
        if p.max_gap is not None and t_prev is not None and t - t_prev > p.max_gap:
            self.report.add("pose after a tracking gap longer than max_gap (taken as the new reference)")
            self._ref = (t, xy, th_ref, cell)
            self._move_dir = None  # nor does the direction before the gap
            return None
        due = p.max_interval is not None and t - t_ref >= p.max_interval
        stepped = cell != cell_prev if p.min_step is None else math.hypot(xy[0] - l_prev[0], xy[1] - l_prev[1]) >= p.min_step
        turned = not math.isnan(th_prev) and abs(_wrap(theta_f - th_prev)) > p.trigger_turn
        if not stepped and not due and not turned:
            return None
        # (plus the localisation error a pose may have, pose_tolerance: 20 cm of tracker noise
        # at 10 Hz made one pose in six a jump, and the walk round a door irrational)
        if np.hypot(*(xy - l_prev)) > p.max_speed * (t - t_ref) + 2 * grid.resolution + p.pose_tolerance:
            self.report.add("pose jump faster than max_speed (taken as the new reference)")
            self._ref = (t, xy, th_ref, cell)
            self._move_dir = None  # the direction before the jump says nothing of the next move
            return None
        result = self._validate(xy, theta_f, l_prev)
        if result is None:
            self.report.add("pose with no Voronoi node in sight (skipped)")
            return None
        v, defined = result
        self._ref = (t, xy, th_ref, cell)
        return self._observe(t, t - t_ref, v, defined, float(np.hypot(*(xy - l_prev))))

    # -- motion validation: association, distances, alternatives, v ------------------------
    def _alternatives(self, l_prev: NDArray[np.float64], r: float) -> NDArray[np.float64]:
        pts = l_prev + r * self._circle
        grid = self.graph.grid
        return pts[_jit.free_points(grid.world_to_continuous(pts), grid.free)]  # impossible alternatives stay out of D

    def _distances(
        self, positions: NDArray[np.float64], headings: NDArray[np.float64], cols: NDArray[np.intp]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]] | None:
        """Modulated distance (P, H, g) for every position and heading, and which are defined."""
        p = self.params
        grid = self.graph.grid
        P, H = len(positions), len(headings)
        if p.distance == "euclidean":
            return np.broadcast_to(self._straight(positions, cols)[:, None, :], (P, H, len(cols))), np.ones((P, H), bool)
        if p.distance == "field":
            return self._field_distances(positions, headings, cols)
        centre = positions.mean(axis=0)
        spread = float(np.max(np.hypot(*(positions - centre).T)))
        rc = grid.world_to_continuous(np.vstack([positions, centre[None, :]]))  # continuous cells; last row: centre
        dist, idx = self._nearest(centre, p.max_candidates)
        # nodes much farther than the nearest carry no weight: below e^(-8) of it at 4 sigma
        idx = idx[dist <= dist[0] + 2 * spread + 4.0 * p.sigma]
        visible = self._sight(rc, spread, idx)
        if not visible[0].any():
            # nothing in sight among the nearest: widen the search once before giving up
            _, idx = self._nearest(centre, 8 * p.max_candidates)
            visible = self._sight(rc, spread, idx)
            if not visible[0].any():
                return None
        node_xy = self.graph.node_xy[idx]
        c, ok = _jit.association(positions, headings, node_xy, visible, p.sigma, p.use_heading)
        approach = np.hypot(node_xy[None, :, 0] - positions[:, None, 0], node_xy[None, :, 1] - positions[:, None, 1])  # (P, K)
        if p.distance in ("paper", "approach", "sight"):
            base = np.zeros((P, len(cols)))
            d = _jit.motion_distances(c, ok, self._dist.matrix[idx[:, None], cols], approach, p.distance != "paper", base)
        elif p.distance == "line":
            d = _jit.motion_distances(c, ok, self._detour(idx, cols), approach, False, self._straight(positions, cols))
        else:  # geodesic
            # walking distance without robots: the best visible node's way plus its own
            # (no association weighting, so it does not jump with heading or node spacing),
            # plus the detour robots force, weighted by the association (inf: cut off)
            walk = _jit.geodesic_walk(approach, visible, self.graph.goal_geodesic[idx[:, None], cols])
            d = _jit.motion_distances(c, ok, self._detour(idx, cols), approach, False, walk)
        if p.distance in ("sight", "geodesic") and len(cols):
            cells = np.clip(np.floor(rc[:-1]).astype(np.intp), 0, np.array(grid.shape) - 1)
            seen = self.graph.goal_sight[cols[None, :], cells[:, 0, None], cells[:, 1, None]]  # (P, g) lookups
            goals = self._goal_xy[cols]
            if len(self._robots):
                _jit.robots_hide(positions, goals, self._robots, p.robot_radius, seen)
            _jit.sight_shortcut(d, seen, positions, goals)
        return d, ok

    def _field_distances(
        self, positions: NDArray[np.float64], headings: NDArray[np.float64], cols: NDArray[np.intp],
        cut: PathDistances | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Walking distance (P, H, g) from the fields, plus what robots add: the graph detour
        where they block a way, and the way round a disc on the straight line to a goal in sight.
        ``cut``: the robot-cut distances to walk round the robots by (default: the estimator's)."""
        p = self.params
        cut = self._dist if cut is None else cut
        grid = self.graph.grid
        P, H = len(positions), len(headings)
        rc = grid.world_to_continuous(positions)
        walk = field_sample(self._fields, cols, rc)  # (P, g)
        ok = np.ones((P, H), bool)
        if not len(self._robots) or not len(cols):
            return np.broadcast_to(walk[:, None, :], (P, H, len(cols))), ok
        d = np.repeat(walk[:, None, :], H, axis=1)
        if cut.blocked.any():
            detour = self._robot_detour(positions, cols, walk, cut)
            if detour is not None:
                d += detour[:, None, :]
        _jit.round_discs(d, positions, self._goal_xy[cols], self._robots, p.robot_radius, walk)
        return d, ok

    def _robot_detour(
        self, positions: NDArray[np.float64], cols: NDArray[np.intp], walk: NDArray[np.float64], cut: PathDistances
    ) -> NDArray[np.float64] | None:
        """(P, g) extra walk that robots blocking ways of the graph force from each position.
        The shortest way through a Voronoi node in sight, straight to the node, then its
        walking distance and the walk robots force from it (``PathDistances.walking_detour``),
        against the same way without robots: where the robots make it longer, the position
        walks it, and what is added is that way minus the position's own walking distance
        ``walk`` (P, g); elsewhere 0 (also where no node is in sight); ``inf`` where every way
        in sight is cut off (:func:`_jit.visible_detour`). Heading-free (the evidence compares
        positions, not headings); while the same nodes stay in sight the way changes by at most
        the distance a position moves, where the association's weights could jump."""
        p = self.params
        grid = self.graph.grid
        centre = positions.mean(axis=0)
        spread = float(np.max(np.hypot(*(positions - centre).T)))
        rc = grid.world_to_continuous(np.vstack([positions, centre[None, :]]))
        dist, idx = self._nearest(centre, p.max_candidates)
        keep = dist <= dist[0] + 2 * spread + 4.0 * p.sigma
        idx, dist = idx[keep], dist[keep]
        detour = cut.walking_detour()[idx[:, None], cols]
        if not detour.any():  # no way from any node near here is longer for the robots: nothing to add
            return None
        visible = self._sight(rc, spread, idx)
        node_xy = self.graph.node_xy[idx]
        # a robot disc hides the nodes behind it: the worker cannot walk to the far side of
        # the robot that blocks the way. Only robots within reach of a sight line
        # (position -> node) can.
        visible = np.ascontiguousarray(visible)
        robots = self._robots
        near = np.hypot(*(robots - centre).T) <= dist[-1] + spread + p.robot_radius
        if near.any():
            _jit.robots_hide(positions, node_xy, np.ascontiguousarray(robots[near]), p.robot_radius, visible)
        if not visible.any():
            return None
        approach = np.hypot(node_xy[None, :, 0] - positions[:, None, 0], node_xy[None, :, 1] - positions[:, None, 1])  # (P, K)
        base = np.ascontiguousarray(self._node_field[idx[:, None], cols])
        return _jit.visible_detour(approach, visible, base, detour, np.ascontiguousarray(walk))

    def _nearest(self, xy: NDArray[np.float64], k: int) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """The k nodes nearest a point: distances (metres) and node indices, nearest first."""
        b = self._node_buckets
        return _jit.nearest_nodes(self.graph.node_xy, b.origin, b.cell, b.shape, b.start, b.order, float(xy[0]), float(xy[1]), k)

    def _straight(self, positions: NDArray[np.float64], cols: NDArray[np.intp]) -> NDArray[np.float64]:
        """(P, g) straight distance from each position to each active goal, metres."""
        return np.hypot(*(self._goal_xy[cols][None, :, :] - positions[:, None, :]).transpose(2, 0, 1))

    def _detour(self, idx: NDArray[np.intp], cols: NDArray[np.intp]) -> NDArray[np.float64]:
        """(K, g) extra path length robots force from each node along the Voronoi graph (``inf``
        where they cut a goal off, and where a node never reached the goal): the 'line' and
        'geodesic' distances' detour (the default's is ``PathDistances.walking_detour``)."""
        return self._dist.detour[idx[:, None], cols]

    def _sight(self, rc: NDArray[np.float64], spread: float, idx: NDArray[np.intp]) -> NDArray[np.bool_]:
        """(P, K) which of the nodes ``idx`` each position sees, from the positions' continuous
        cells ``rc`` (P + 1, 2), their centre last. A node whose sight line from the centre
        keeps ``spread`` metres of clearance is seen from every position (each position's
        sight line lies in that tube); only the others are traced one by one."""
        grid = self.graph.grid
        return _jit.visibility(rc[:-1], self._node_rc[idx], rc[-1], spread / grid.resolution, grid.free, grid.clearance_cells, 0.5)

    def _validate(
        self, xy: NDArray[np.float64], theta: float, l_prev: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]] | None:
        hmm = self._ensure_hmm(None)
        cols = np.array([self._goal_col[g] for g in hmm.goal_ids], dtype=np.intp)
        r = float(np.hypot(*(xy - l_prev)))
        out = self._field_motion(xy, theta, l_prev, r, cols) if self._fused and self.params.distance == "field" else None
        fused = out is not None  # None also on a rotated grid: the step-by-step path
        positions = headings = None
        if out is None:
            alts = self._alternatives(l_prev, r)
            positions = np.vstack([xy[None, :], alts])
            # the real pose with its own heading, the alternatives with the 8 headings:
            # one sight-line computation per position serves all its headings
            headings = self._headings.copy()
            headings[0] = theta
            dist = self._distances(positions, headings, cols)
            if dist is None:
                return None
            v, defined, real_ok = _jit.motion_validation(*dist, 1e-9)
            if not real_ok:
                return None
            out = (*dist, v, defined)
        d_all, ok, v, defined = out
        if self.params.emission == "rational":
            d_wide = None
            wide = self._dist_wide
            if wide is not None and not np.array_equal(wide.blocked, self._dist.blocked):  # (kept for 'field' only)
                # the cautious worker's way round the robots differs here: the same move's distances on it
                if fused:
                    d_wide = self._field_motion(xy, theta, l_prev, r, cols, wide)[0]  # type: ignore[index]
                else:
                    assert positions is not None and headings is not None
                    d_wide = self._field_distances(positions, headings, cols, wide)[0]
            self._evidence = self._rational_evidence(d_all, ok, xy, l_prev, cols, r, d_wide)
        return v, defined

    # the common case in one compiled call (_field_motion); False: always the step-by-step path
    # above (the tests compare the two)
    _fused = True

    def _field_motion(
        self, xy: NDArray[np.float64], theta: float, l_prev: NDArray[np.float64], r: float, cols: NDArray[np.intp],
        cut: PathDistances | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.bool_]] | None:
        """``_alternatives``, ``_field_distances`` and the motion validation in one compiled call
        (:func:`_jit.field_motion`: the same operations); None on a rotated grid (the step-by-step path).
        ``cut``: the robot-cut distances to walk round the robots by (default: the estimator's)."""
        grid = self.graph.grid
        if grid.origin[2] != 0.0:
            return None
        p = self.params
        cut = self._dist if cut is None else cut
        b = self._node_buckets
        ox, oy, _ = grid.origin
        return _jit.field_motion(
            xy, theta, l_prev, r, self._circle, self._headings, float(oy), float(ox), grid.resolution, grid.free,
            grid.clearance_cells, self._fields, cols, self._goal_xy, self._robots, p.robot_radius, cut.blocked,
            cut.walking_detour(), self.graph.node_xy, self._node_rc, self._node_field, b.origin, b.cell, b.shape, b.start,
            b.order, p.max_candidates, p.sigma,
        )  # fmt: skip

    def _rational_evidence(
        self,
        d_all: NDArray[np.float64],
        ok: NDArray[np.bool_],
        xy: NDArray[np.float64],
        l_prev: NDArray[np.float64],
        cols: NDArray[np.intp],
        r: float,
        d_wide: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.bool_], float, float]:
        """Per direction sample, the log-likelihood ratio (g,) of the move's direction under each
        goal against a random direction (see ``Params.emission``); the same on the cautious
        worker's way round the robots where ``d_wide`` (its distances, as ``d_all``) is given,
        else None; which goals the worker is arriving at (within ``arrival_radius`` walking
        metres and not walking away); how many direction samples the move is worth
        (metres walked / evidence_length); and the wandering walker's ratio per direction
        sample (0 without ``persistence``: a random direction)."""
        p = self.params
        if p.persistence > 0:
            self._turn, self._wander = self._turns(xy, l_prev, r, d_all.shape[0])
        wander = float(self._robust(self._wander)) if self._wander != 0.0 else 0.0  # (0 exactly: a random walker)
        loglik = self._direction_loglik(d_all, ok, r, xy, l_prev, cols)
        wide = None if d_wide is None else self._direction_loglik(d_wide, ok, r, xy, l_prev, cols)
        if p.distance == "field":
            # the bare walking distance at both ends of the move (robots' detours left out:
            # a worker standing at a goal beside a robot is still standing at it)
            grid = self.graph.grid
            ends = field_sample(self._fields, cols, grid.world_to_continuous(np.vstack([xy, l_prev])))
            here, before = ends[0], ends[1]
        else:
            # the alternatives lie on a circle round l': their mean distance stands for D(l')
            here = d_all[0, 0]
            alt = np.where(ok[1:, 1:, None], d_all[1:, 1:], np.nan)
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # no finite alternative: nan, no arrival
                before = np.nanmean(np.where(np.isfinite(alt), alt, np.nan).reshape(-1, len(cols)), axis=0)
        with np.errstate(invalid="ignore"):
            # within reach and not walking away (a tracked person standing sways by a few cm)
            arriving = (here <= p.arrival_radius) & (here <= before + _SWAY)
        return loglik, wide, arriving, r / p.evidence_length, wander

    def _turns(self, xy: NDArray[np.float64], l_prev: NDArray[np.float64], r: float, n_pos: int) -> tuple[NDArray[np.float64], float]:
        """The cosine (P,) of the turn from the last move's direction to the real move (row 0)
        and to each alternative (the free points of the circle round ``l_prev``, as the
        distances' rows), all 1 where no last direction is known (the first move, after a
        tracking jump, or no move); and the wandering walker's log-likelihood ratio of the
        real move's direction per direction sample: a walker who keeps its direction (von
        Mises of concentration ``persistence``) against a random one, before ``distraction``.
        Called only with ``persistence`` > 0."""
        prev = self._move_dir
        if r <= 1e-9:
            return self._no_turn, 0.0
        here = self._move_dir = math.atan2(xy[1] - l_prev[1], xy[0] - l_prev[0])
        if prev is None or n_pos < 2:
            return self._no_turn, 0.0
        p, grid = self.params, self.graph.grid
        # the alternatives of _alternatives, as the distances' rows (rc: the grid's own cells, any rotation)
        rc = grid.world_to_continuous(l_prev + r * self._circle)
        turn, wander = _jit.move_turns(rc, self._circle, here, prev, grid.free, p.persistence, p.reorientation)
        if len(turn) != n_pos:  # (not the distances' alternatives)
            return self._no_turn, 0.0
        return turn, float(wander)

    def _robust(self, x: ArrayLike) -> NDArray[np.float64]:
        """Log-likelihood ratios made robust to steps aimed elsewhere: ``log((1 − ε) e^x + ε)``."""
        eps = self.params.distraction
        x = np.asarray(x, dtype=np.float64)
        return np.logaddexp(math.log1p(-eps) + x, math.log(eps)) if eps > 0 else x

    def _direction_loglik(
        self, d_all: NDArray[np.float64], ok: NDArray[np.bool_], r: float,
        xy: NDArray[np.float64], l_prev: NDArray[np.float64], cols: NDArray[np.intp],
    ) -> NDArray[np.float64]:  # fmt: skip
        """(g,) log-likelihood ratio of the move's direction under each goal against a random
        direction, per direction sample, from the distances ``d_all`` (P, H, g) of the real pose
        (position 0, at ``xy``) and the alternatives round ``l_prev`` (see ``Params.emission``).

        A goal that no move round here reaches (robots close every way to it for now) can be
        walked towards only the usual way, up to the robots, to wait there or for them to move
        on: a move away from it on that way (the walking distance without robots) speaks
        against it as on open floor, and a move towards it is no evidence for it (the worker
        cannot get there that way now): ``min(x, w)`` of the von Mises walker's ratio without
        robots, ``w`` the wandering walker's ratio for the move (0, a ratio of 1, when the
        wanderer keeps no direction, ``persistence`` 0; else a walk straight up to the robots
        would favour the wanderer, who keeps its direction, over the closed goal). Where no
        alternative reaches a goal at all the ratio is ``w`` too. Counting every move as the worst, as before 18 Dec, made a worker
        walking up to the robot in the only corridor to the goal irrational; a ratio of 1 for
        every move made the closed goal explain any walk, a random walk included, and the
        full ratio without robots left the robot no effect on it at all. With the walking
        distance (``distance='field'``), where the map itself leaves no way either (a passage
        narrower than the body) the ratio is 1; the other distances have no way without robots
        to read, and a closed goal keeps the worst move there."""
        p = self.params
        if r <= 1e-9:
            return np.zeros(len(cols))
        loglik, defined = self._von_mises(d_all, ok, r)
        closed = ~defined & ~np.isfinite(d_all[0, 0]) & bool(ok[0, 0])
        if closed.any():  # (distances other than the fields: no way without robots to read, the worst move)
            loglik[closed] = self._closed_loglik(d_all, ok, r, xy, l_prev, cols[closed]) if p.distance == "field" else -2.0 * p.concentration
        return self._robust(loglik)

    def _closed_loglik(
        self, d_all: NDArray[np.float64], ok: NDArray[np.bool_], r: float,
        xy: NDArray[np.float64], l_prev: NDArray[np.float64], cols: NDArray[np.intp],
    ) -> NDArray[np.float64]:  # fmt: skip
        """``_direction_loglik`` for goals no move round here reaches: the move's ratio on the
        walking distance without robots where it speaks against the goal, else 0 (also where
        that distance reaches none of the moves either); the worst move where the real pose
        cannot reach the goal without robots while an alternative can."""
        positions = np.vstack([xy[None, :], self._alternatives(l_prev, r)])
        if len(positions) != d_all.shape[0]:
            # not the moves the distances were measured on (the compiled path builds the same
            # ones, so this does not happen): the rule before 18 Dec, not a ratio of 1 for all
            return np.full(len(cols), -2.0 * self.params.concentration)
        walk = field_sample(self._fields, cols, self.graph.grid.world_to_continuous(positions))  # (P, k)
        d_free = np.ascontiguousarray(np.broadcast_to(walk[:, None, :], (len(positions), d_all.shape[1], len(cols))))
        return np.minimum(self._von_mises(d_free, ok, r)[0], self._wander)

    def _von_mises(self, d: NDArray[np.float64], ok: NDArray[np.bool_], r: float) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The von Mises walker's log-likelihood ratio per goal (:func:`_jit.rational_loglik` on
        the distances ``d`` (P, H, k) of a move of ``r`` metres), the wandering walker's ratio
        where undefined (no evidence: the move as likely under the goal as under the wanderer;
        0 without persistence) and the worst move where the real pose is cut off while an
        alternative is not; and which are defined."""
        # von Mises on the progress per metre: exp(κ p) with p = −ΔD / r, i.e. exp(−(κ/r) D)
        turn = self._turn if len(self._turn) == d.shape[0] else self._no_turn
        p = self.params
        x, defined, cut = _jit.rational_loglik(d, ok, p.concentration / r, turn, p.persistence, p.reorientation)
        x = np.where(defined, x, self._wander)
        return np.where(cut, -2.0 * self.params.concentration, x), defined  # cut off here: below any move on open floor

    # -- HMM: emission and the goal / unknown / irrational step ----------------------------
    def _observe(self, t: float, dt: float, v: NDArray[np.float64], defined: NDArray[np.bool_], moved: float) -> Estimate:
        p = self.params
        hmm = self._ensure_hmm(None)
        if p.emission == "rational":
            return self._observe_rational(t, dt, v, moved)
        a = p.smoothing(dt)
        ids = hmm.goal_ids
        filtered: dict[str, float] = {}  # this update's filtered v of every goal validated so far
        for j, gid in enumerate(ids):
            prev = self._vf.get(gid)
            if defined[j]:
                self._vf[gid] = prev = float(v[j]) if prev is None else prev + a * (float(v[j]) - prev)
            if prev is not None:  # a tie keeps what we had; a goal never validated stays undefined
                filtered[gid] = prev
        if filtered:
            self._window.append((t, filtered))
        while self._window and self._window[0][0] < t - p.irrational_window - 1e-9:
            self._window.popleft()
        vf = np.array([filtered.get(gid, 0.5) for gid in ids])
        if self._window:
            phi = 0.0
            for gid in ids:
                vals = [w[gid] for _, w in self._window if gid in w]
                if vals:
                    phi = max(phi, sum(vals) / len(vals))
            b = emission(vf, phi, p.irrational_threshold)
            power = p.evidence_gain * (1.0 if p.evidence_step is None else min(1.0, moved / p.evidence_step))
            if power != 1.0:
                b = b**power
                b /= b.sum()
            hmm.step(b, *p.per_update(dt, len(ids)))
        else:
            # No goal validated yet (every alternative tied): no evidence. Stepping the
            # transitions alone would drift the belief towards 'irrational' (its
            # self-transition 1 - delta beats unknown's 1 - g beta - gamma), so hold it.
            hmm.hold()
        self.updates += 1
        return self._estimate(t, vf)

    def _observe_rational(self, t: float, dt: float, v: NDArray[np.float64], moved: float) -> Estimate:
        """HMM step with the rational walker's emission (see ``Params.emission``).

        An update of a worker standing or shuffling (slower than :data:`STANDING_SPEED` since
        the last update: mostly one that came for the time, ``max_interval``, or a turn on the
        spot) at no goal carries no evidence and holds the belief as it is (the paper's
        trigger gives no update then); a walk that slow gives none.
        Stepping the chain on such updates let the online Viterbi message drift, with no
        evidence at all, to the state it leaves least often: with five goals or more a goal
        (``g β > α``), the goal the tracker's noise favoured, so a worker standing still was
        named heading there."""
        p = self.params
        hmm = self._ensure_hmm(None)
        sample, wide, arriving, scale, wander = self._evidence
        if p.min_step is not None and moved < STANDING_SPEED * dt and not arriving.any():
            self._move_dir = None  # and who stood walks on in any direction
            hmm.hold()
            self.updates += 1
            return self._estimate(t, v)
        g = len(sample)
        if wide is not None:
            sample = self._mix_routes(t, hmm.goal_ids, sample, wide, scale)
        log_b = np.empty(g + 2)
        log_b[:g] = sample
        log_b[g] = _unknown_loglik(sample)
        log_b[g + 1] = wander
        log_b *= scale  # direction samples in this move: metres walked / evidence_length
        log_b[:g] += np.where(arriving, p.arrival_rate * dt, 0.0)
        b = np.exp(log_b - log_b.max())
        hmm.step(b / b.sum(), *p.per_update(dt, g))
        self.updates += 1
        return self._estimate(t, v)

    def _mix_routes(
        self, t: float, ids: Sequence[str], sample: NDArray[np.float64], wide: NDArray[np.float64], scale: float
    ) -> NDArray[np.float64]:
        """Each goal's evidence (per direction sample) averaged over the two ways round the
        robots, the usual one (``sample``) and the cautious worker's (``wide``), weighted by how
        well each has fitted this walk so far (a worker keeps to the way they chose); goals whose
        two ways give the same evidence here keep ``sample`` exactly. See ``Params.wide_berth``.

        The weights are the posterior of a route chosen once, from even odds: the log-odds
        ``o`` of the cautious way gain ``scale · (wide − sample)`` per update. They are
        forgotten as the goal states are (shrunk by ``e^(−α dt)``, or ``1 − α`` per update with
        ``rates='update'``), which tempers old evidence rather than modelling a switch of way,
        and kept within ±8 nats so that either way can come back."""
        p = self.params
        out = sample.copy()
        if scale <= 0:
            return out
        for j, gid in enumerate(ids):
            a, b = float(sample[j]), float(wide[j])
            if a == b:
                continue
            odds, t_was, n_was = self._route.get(gid, (0.0, t, self.updates))
            if p.rates == "second":
                odds *= math.exp(-p.alpha * max(t - t_was, 0.0))
            else:
                odds *= (1.0 - p.alpha) ** (self.updates - n_was)
            log_w = -np.logaddexp(0.0, -odds)  # log of the cautious way's weight, sigmoid(odds)
            log_u = -np.logaddexp(0.0, odds)
            out[j] = float(np.logaddexp(log_u + scale * a, log_w + scale * b)) / scale
            self._route[gid] = (min(max(odds + scale * (b - a), -_ROUTE_CAP), _ROUTE_CAP), t, self.updates)
        return out

    def _estimate(self, t: float, v: NDArray[np.float64]) -> Estimate:
        hmm = self._ensure_hmm(None)
        probs = hmm.probabilities
        g = len(hmm.goal_ids)
        return Estimate(
            t=t,
            goal_ids=tuple(hmm.goal_ids),
            p_goals=probs[:g],
            p_unknown=float(probs[g]),
            p_irrational=float(probs[g + 1]),
            state=hmm.most_likely(),
            v=v,
        )

    def run(self, poses: ArrayLike, robots: ArrayLike | Sequence[ArrayLike | None] | None = None) -> list[Estimate]:
        """Feed a whole walk, pose by pose, and return the estimates the trigger let through.

        The batch form of :meth:`update` (as filterpy's ``batch_filter``): the belief
        carries on from any earlier update, and later updates carry on from this one.

        Parameters
        ----------
        poses : (n, 3) or (n, 4) array_like
            Rows ``t [s], x [m], y [m]`` and optionally ``theta [rad]``; a NaN theta means
            the direction of motion (as ``theta=None`` in :meth:`update`).
        robots : None, (k, 2) array_like, or sequence of n of them
            None: the robots already known stay. One (k, 2) array: the same robots for
            every pose. A sequence (one entry per pose): each pose's robots, an entry
            None keeping the previous ones.

        Returns
        -------
        list of Estimate
        """
        if isinstance(poses, Iterator):  # a generator of rows: read it once
            poses = list(poses)
        try:
            rows = np.asarray(poses, dtype=float)
        except (TypeError, ValueError) as exc:  # ragged rows, text
            why = "rows of unequal length" if "inhomogeneous" in str(exc) else cut(str(exc))
            raise InputError(f"poses must be an (n, 3) or (n, 4) array of numbers t, x, y[, theta] ({why})") from None
        if rows.size == 0 and rows.ndim == 1:  # an empty list: no poses, no estimates
            rows = rows.reshape(0, 3)
        if rows.ndim != 2 or rows.shape[1] not in (3, 4):
            raise InputError(f"poses must be an (n, 3) or (n, 4) array of t, x, y[, theta] (got shape {rows.shape})")
        per_pose = robots is not None and not _is_points(robots)
        if per_pose:
            frames = list(robots)  # type: ignore[arg-type]
            odd = next((f for f in frames if isinstance(f, (Mapping, str, bytes))), None)
            if odd is not None:  # e.g. [{"id": ..., "x": ..., "y": ...}]: neither a frame nor frames
                raise InputError(f"robots must be (k, 2) positions x, y in metres, or one such frame per pose (got {cut(odd)})")
            if len(frames) != len(rows):
                raise InputError(f"{len(frames)} robot frames for {len(rows)} poses: give one per pose, or one for all")
        elif robots is not None:
            self.update_robots(robots)  # type: ignore[arg-type]  # one frame: _is_points said so
        out = []
        for k, row in enumerate(rows):
            theta = None if len(row) == 3 or math.isnan(row[3]) else float(row[3])
            e = self.update(float(row[0]), float(row[1]), float(row[2]), theta, frames[k] if per_pose else None)
            if e is not None:
                out.append(e)
        return out

    def update_robots(self, robots: ArrayLike) -> None:
        """Set the robots' positions ((k, 2) metres; empty: none) without a pose; the next
        :meth:`update` uses them. Path distances are recomputed only when they changed."""
        pts = as_robots(robots, self.report)  # InputError for a bad shape; NaN rows dropped and counted
        if not np.array_equal(pts, self._robots):
            if len(pts):
                # off the map by more than a disc: no effect on any way, and most likely another
                # unit (millimetres) or frame; counted, as poses off the map are
                grid = self.graph.grid
                rc = grid.world_to_continuous(pts)
                m = self.params.robot_radius / grid.resolution
                rows, cols = grid.shape
                off = (rc[:, 0] < -m) | (rc[:, 0] > rows + m) | (rc[:, 1] < -m) | (rc[:, 1] > cols + m)
                for _ in range(int(off.sum())):
                    self.report.add("robot position outside the map (no effect; metres in the map's frame?)")
            self._robots = pts
            self._cut(pts)

    def _cut(self, pts: NDArray[np.float64]) -> None:
        """Cut the shared path distances (and the cautious worker's, if kept) for robots at ``pts``."""
        self._dist.update(pts)
        if self._dist_wide is not None:
            self._dist_wide.update(pts)

    def most_likely_path(self) -> list[str]:
        """The most likely state sequence so far, one label per returned estimate (Viterbi)."""
        return self._ensure_hmm(None).path()

