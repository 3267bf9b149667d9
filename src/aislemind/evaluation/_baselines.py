"""Baseline goal recognisers with the estimator's online interface.

* :class:`CostDifference` -- cost-difference goal recognition (Ramirez & Geffner 2010;
  Masters & Sardina 2017) on the Voronoi-graph path distances or on straight lines.
* :class:`ProgressRule` -- the one-line rules the estimator must beat: the goal with the
  most walking-distance progress over the last seconds, or with the largest fraction of
  its starting walking distance covered.
* :class:`GridValueIteration` -- value iteration on a grid MDP with a Boltzmann policy
  and a Bayesian filter over goals (Petkovic et al. 2018, the authors' earlier approach),
  which must replan whenever a robot moves.

Each has ``update(t, x, y, theta=None, robots=None) -> Estimate | None`` like
:class:`aislemind.estimation.Estimator`. None of them has an *unknown* or *irrational*
state of its own: ``p_unknown = p_irrational = 0`` and ``state`` is the most probable
goal, or ``'unknown'`` when the two most probable goals are within ``margin``.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi
from scipy.spatial import cKDTree

from .._errors import NumericalError, ParameterError
from .._validation import as_robots
from ..estimation import UNKNOWN, Estimate
from ..graph import PathDistances, VoronoiGraph
from ..maps import OccupancyGrid

__all__ = ["CostDifference", "GridValueIteration", "ProgressRule", "coarse_free", "coarse_grid", "value_iteration"]


def _finite_pose(t: float, x: float, y: float) -> NDArray[np.float64] | None:
    """The position (2,) metres, or None when the time or a coordinate is NaN or infinite."""
    p = np.array([x, y], dtype=float)
    return p if np.isfinite(p).all() and np.isfinite(t) else None


def _check_positive(name: str, value: float, *, zero: bool = False) -> float:
    value = float(value)
    ok = np.isfinite(value) and (value >= 0 if zero else value > 0)
    if not ok:
        raise ParameterError(f"{name} must be a {'non-negative' if zero else 'positive'} finite number (got {value})")
    return value


def _posterior(log_w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Normalise log-weights; all -inf (no goal possible) gives the uniform distribution."""
    top = np.max(log_w, initial=-np.inf)
    if not np.isfinite(top):
        return np.full(log_w.shape, 1.0 / max(len(log_w), 1))
    w = np.exp(log_w - top)
    return w / w.sum()


def _estimate(
    t: float, goal_ids: tuple[str, ...], p: NDArray[np.float64], v: NDArray[np.float64], margin: float
) -> Estimate:
    """An Estimate without unknown/irrational mass: the best goal, or 'unknown' on a near tie."""
    if len(p) == 0:
        state = UNKNOWN
    else:
        order = np.argsort(p)[::-1]
        tie = len(p) > 1 and p[order[0]] - p[order[1]] <= margin
        state = UNKNOWN if tie else goal_ids[int(order[0])]
    return Estimate(
        t=float(t),
        goal_ids=goal_ids,
        p_goals=np.asarray(p, float).copy(),
        p_unknown=0.0,
        p_irrational=0.0,
        state=state,
        v=np.asarray(v, float).copy(),
    )


# ---------------------------------------------------------------------------
# cost difference
# ---------------------------------------------------------------------------
_Samples = tuple[
    NDArray[np.float64], NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]
]


def _edge_samples(graph: VoronoiGraph, spacing: float) -> _Samples:
    """Points along every edge every ``spacing`` metres, plus every node.

    Returns (xy (P, 2), u (P,), v (P,), s_u (P,), s_v (P,), edge (P,)): for a point on edge
    (u, v), its path length to u and to v, in the units of ``edge_length``; nodes have
    u = v = themselves, lengths 0 and edge -1.
    """
    spacing = _check_positive("spacing", spacing)
    xy = [graph.node_xy]
    n = graph.n_nodes
    u = [np.arange(n)]
    v = [np.arange(n)]
    su = [np.zeros(n)]
    sv = [np.zeros(n)]
    edge = [np.full(n, -1)]
    for e, poly in enumerate(graph.edge_polylines):
        seg = np.hypot(*np.diff(poly, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = cum[-1]
        if total <= spacing:
            continue
        s = np.arange(spacing, total - spacing / 2, spacing)
        pts = np.stack([np.interp(s, cum, poly[:, 0]), np.interp(s, cum, poly[:, 1])], axis=1)
        scale = graph.edge_length[e] / total  # the raw polyline is a pixel staircase
        a, b = graph.edge_nodes[e]
        xy.append(pts)
        u.append(np.full(len(s), a))
        v.append(np.full(len(s), b))
        su.append(s * scale)
        sv.append((total - s) * scale)
        edge.append(np.full(len(s), e))
    return (
        np.concatenate(xy),
        np.concatenate(u).astype(np.intp),
        np.concatenate(v).astype(np.intp),
        np.concatenate(su),
        np.concatenate(sv),
        np.concatenate(edge).astype(np.intp),
    )


class CostDifference:
    """Cost-difference goal recognition.

    ``P(g | obs) ∝ exp(-beta * (travelled + cost(l -> g) - cost(s -> g)))``: the distance
    walked so far along the observed path plus the remaining cost from the current
    position l to goal g, minus the optimal cost from the start s to g (Masters &
    Sardina 2017, their eq. for "cost difference"; Ramirez & Geffner 2010). The start is
    the first valid pose. Both costs use the current robots, so a robot that blocks the
    way changes the optimal cost too.

    Parameters
    ----------
    graph : VoronoiGraph
        Its ``goals`` are the hypotheses.
    beta : float
        Rationality, 1/m: a detour of 1/beta metres divides the odds by e.
    distance : {'graph', 'euclidean', 'field'}
        'graph': the cost from a point p is ``|p - q| + min(s + F[u, g], L - s + F[v, g])``
        minimised over the ``k_nodes`` nearest points q of the graph visible from p
        (sampled every ``spacing`` metres along the edges and at every node; all of them
        when none is visible): q lies on edge (u, v) of length L at arc length s from u,
        F are the path distances of :class:`~aislemind.graph.PathDistances`, cut by
        robots (points on a cut edge are left out). Attaching to edge points rather than
        to the nodes alone matters: junctions can be 10 m apart along a rack.
        'euclidean': the straight-line distance, robots and walls ignored.
        'field': the walking distance (a fast-marching distance field per goal, see
        ``aislemind.graph._field.walking_distance_field``: straight on open floor, the
        shortest way round obstacles), plus the detour robots force on the graph
        (through the graph points in sight: each node's walking distance plus the walk the
        robots force from it, ``PathDistances.walking_detour``, minus the same without robots).
    robot_radius : float
        Metres, for the graph's robot-cut distances (a robot cuts an edge only where it
        leaves less than a worker's width, 0.6 m, beside it: the estimator's rule).
    body_radius : float
        Metres the walker's centre keeps from walls in the 'field' distance, as the
        estimator's ``Params.body_radius`` (0, the default here: a point; the evaluation
        passes the default preset's, 0.2); read, and checked, only with ``distance='field'``.
    k_nodes : int
        How many nearest graph points to try for the attachment (graph variant).
    spacing : float
        Metres between the sampled graph points (graph variant).
    margin : float
        Probability margin under which the two best goals count as a tie ('unknown').

    Attributes
    ----------
    skipped : int
        Poses ignored because they were not finite.
    """

    def __init__(
        self,
        graph: VoronoiGraph,
        *,
        beta: float = 1.0,
        distance: Literal["graph", "euclidean", "field"] = "graph",
        robot_radius: float = 1.0,
        body_radius: float = 0.0,
        k_nodes: int = 16,
        spacing: float = 0.25,
        margin: float = 0.05,
    ) -> None:
        if distance not in ("graph", "euclidean", "field"):
            raise ParameterError(f"distance must be 'graph', 'euclidean' or 'field' (got {distance!r})")
        self.graph = graph
        self.beta = _check_positive("beta", beta)
        self.distance = distance
        self.margin = _check_positive("margin", margin, zero=True)
        if int(k_nodes) < 1:
            raise ParameterError(f"k_nodes must be at least 1 (got {k_nodes})")
        self.k_nodes = int(k_nodes)
        self.goal_ids = graph.goal_ids
        self._goal_xy = np.array([[g.x, g.y] for g in graph.goals], dtype=float).reshape(-1, 2)
        self._dist = PathDistances(graph, robot_radius) if distance == "graph" else None
        self._fields = None
        if distance == "field":
            from ..graph import field_sample, walking_distance_fields

            r = _check_positive("body_radius", body_radius, zero=True)
            self._fields = walking_distance_fields(graph.grid, [(g.x, g.y) for g in graph.goals], body_radius=r)
            self._cols = np.arange(len(graph.goals), dtype=np.intp)
            # each node's walking distance: the robots' detour is walked from the nodes as the
            # estimator's is (PathDistances.walking_detour)
            self._node_walk = field_sample(self._fields, self._cols, graph.grid.world_to_continuous(graph.node_xy))
            # and the ways between nodes that the walker does not walk are closed, as the estimator's are
            self._dist = PathDistances(graph, robot_radius, walk=self._node_walk)
        if self._dist is not None:
            self._samples = _edge_samples(graph, spacing)
            self._tree = cKDTree(self._samples[0]) if len(self._samples[0]) else None
            if self._tree is None:
                raise ParameterError("the graph has no nodes: the 'graph' distance needs a Voronoi graph")
        self._start: NDArray[np.float64] | None = None
        self._start_idx: NDArray[np.intp] | None = None
        self._last: NDArray[np.float64] | None = None
        self.travelled = 0.0
        self.skipped = 0

    def _attach(self, p: NDArray[np.float64]) -> NDArray[np.intp]:
        """Indices of the nearest graph sample points visible from point p."""
        assert self._tree is not None
        xy = self._samples[0]
        k = min(self.k_nodes, len(xy))
        _, idx = self._tree.query(p, k=k)
        idx = np.atleast_1d(idx)
        vis = self.graph.grid.line_of_sight(p, xy[idx])
        return idx[vis] if vis.any() else idx  # nothing in sight (inside an obstacle): the nearest anyway

    def _cost(self, p: NDArray[np.float64], where: NDArray[np.intp] | None = None) -> NDArray[np.float64]:
        """(g,) remaining cost to each goal from point p (metres; inf where unreachable)."""
        if self._dist is None:
            return np.hypot(*(self._goal_xy - p).T)
        idx = self._attach(p) if where is None else where
        if self._fields is None:
            return self._graph_cost(p, idx, self._dist.matrix, self._dist.blocked)
        from ..graph import field_sample

        walk = field_sample(self._fields, self._cols, self.graph.grid.world_to_continuous(p[None, :]))[0]
        if not self._dist.blocked.any():
            return walk
        with_robots = self._graph_cost(p, idx, self._node_walk + self._dist.walking_detour(), self._dist.blocked)
        free = self._graph_cost(p, idx, self._node_walk, np.zeros_like(self._dist.blocked))
        with np.errstate(invalid="ignore"):
            detour = np.where(np.isfinite(with_robots), np.maximum(with_robots - free, 0.0), np.inf)
        return walk + np.where(np.isnan(detour), np.inf, detour)

    def _graph_cost(
        self, p: NDArray[np.float64], idx: NDArray[np.intp], F: NDArray[np.float64], blocked: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        xy, u, v, s_u, s_v, edge = self._samples
        via = np.minimum(s_u[idx, None] + F[u[idx]], s_v[idx, None] + F[v[idx]])
        # a point inside a cut edge cannot be left along it (nodes, edge -1, always can)
        cut = (edge[idx] >= 0) & blocked[np.maximum(edge[idx], 0)]
        via = np.where(cut[:, None], np.inf, via)
        return np.min(np.hypot(*(xy[idx] - p).T)[:, None] + via, axis=0)

    def cost_difference(self) -> NDArray[np.float64]:
        """(g,) current cost difference in metres (inf for an unreachable goal)."""
        if self._start is None or self._last is None:
            return np.zeros(len(self.goal_ids))
        remaining = self._cost(self._last)
        optimal = self._cost(self._start, self._start_idx)
        with np.errstate(invalid="ignore"):
            cd = self.travelled + remaining - optimal
        # a goal unreachable from the start but reachable now: judge it by what is left
        cd = np.where(np.isinf(optimal) & np.isfinite(remaining), self.travelled + remaining, cd)
        return np.where(np.isnan(cd), np.inf, cd)

    def update(
        self, t: float, x: float, y: float, theta: float | None = None, robots: ArrayLike | None = None
    ) -> Estimate | None:
        """Take one pose (metres, seconds; ``theta`` is ignored) and return the estimate."""
        p = _finite_pose(t, x, y)
        if p is None:
            self.skipped += 1
            return None
        if self._dist is not None:
            self._dist.update(as_robots(robots))
        if self._start is None:
            self._start = p
            self._start_idx = None if self._dist is None else self._attach(p)
        else:
            assert self._last is not None
            self.travelled += float(np.hypot(*(p - self._last)))
        self._last = p
        cd = self.cost_difference()
        log_w = -self.beta * cd
        prob = _posterior(log_w)
        score = np.exp(-self.beta * np.maximum(cd, 0.0))
        return _estimate(t, self.goal_ids, prob, score, self.margin)


# ---------------------------------------------------------------------------
# one-line rules on walking distances
# ---------------------------------------------------------------------------
class ProgressRule:
    """The goal a one-line rule on walking distances picks: a floor any model must clear.

    Both rules read the walking distance ``D_g`` to each goal from a fast-marching
    distance field per goal (the estimator's default distance, robots ignored).

    * ``rule='recent'``: the goal with the most progress ``D_g(x(t - window)) − D_g(x(t))``
      over the last ``window`` seconds (the oldest pose at most ``window`` old).
    * ``rule='covered'``: the goal with the largest share of its starting walking distance
      already covered, ``(D_g(x_0) − D_g(x(t))) / D_g(x_0)``.

    The picked goal gets probability 1 (shared on an exact tie); there is no unknown or
    irrational state, ``state`` is the picked goal (``'unknown'`` on a tie).

    Parameters
    ----------
    graph : VoronoiGraph
        Its ``goals`` are the hypotheses and its grid the floorplan.
    rule : {'recent', 'covered'}
    window : float
        Seconds of recent walk for ``rule='recent'``.
    body_radius : float
        Metres the walker's centre keeps from walls in the walking distance, as the
        estimator's ``Params.body_radius`` (0, the default here: a point; the evaluation
        passes the default preset's, 0.2).

    Attributes
    ----------
    skipped : int
        Poses ignored because they were not finite or not on the map.
    """

    def __init__(
        self, graph: VoronoiGraph, *, rule: Literal["recent", "covered"] = "recent", window: float = 1.5, body_radius: float = 0.0
    ) -> None:
        if rule not in ("recent", "covered"):
            raise ParameterError(f"rule must be 'recent' or 'covered' (got {rule!r})")
        from ..graph import walking_distance_fields

        self.graph = graph
        self.rule = rule
        self.window = _check_positive("window", window)
        self.goal_ids = graph.goal_ids
        r = _check_positive("body_radius", body_radius, zero=True)
        self._fields = walking_distance_fields(graph.grid, [(g.x, g.y) for g in graph.goals], body_radius=r)
        self._cols = np.arange(len(graph.goals), dtype=np.intp)
        self._history: deque[tuple[float, NDArray[np.float64]]] = deque()
        self._start: NDArray[np.float64] | None = None
        self.skipped = 0

    def _walking(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        from ..graph import field_sample

        return field_sample(self._fields, self._cols, self.graph.grid.world_to_continuous(p[None, :]))[0]

    def update(
        self, t: float, x: float, y: float, theta: float | None = None, robots: ArrayLike | None = None
    ) -> Estimate | None:
        """Take one pose (metres, seconds; ``theta`` and ``robots`` are ignored) and return the estimate."""
        p = _finite_pose(t, x, y)
        d = None if p is None else self._walking(p)
        if d is None or not np.isfinite(d).any():
            self.skipped += 1
            return None
        if self._start is None:
            self._start = d
        self._history.append((float(t), d))
        while len(self._history) > 1 and self._history[1][0] <= t - self.window:
            self._history.popleft()
        with np.errstate(invalid="ignore", divide="ignore"):
            if self.rule == "recent":
                score = self._history[0][1] - d
            else:
                score = (self._start - d) / self._start
        score = np.where(np.isfinite(score), score, -np.inf)
        prob = np.zeros(len(score))
        if len(score) and np.isfinite(score.max()):
            best = score >= score.max()
            prob[best] = 1.0 / best.sum()
        else:
            prob[:] = 1.0 / max(len(score), 1)
        return _estimate(t, self.goal_ids, prob, prob, 0.0)


# ---------------------------------------------------------------------------
# value iteration on a grid MDP
# ---------------------------------------------------------------------------
# 8 moves as (d_row, d_col); the order fixes the last axis of Q and of the policy
MOVES = np.array([(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)], dtype=np.intp)
_STEP = np.hypot(MOVES[:, 0], MOVES[:, 1])


def coarse_free(grid: OccupancyGrid, cell: float) -> tuple[NDArray[np.bool_], int]:
    """Walkable mask of a coarser grid: a coarse cell is free only when all its fine cells are.

    Requiring every fine cell keeps thin walls closed at any coarseness. Returns the mask
    (row 0 at the bottom, as the grid) and the block size in fine cells.
    """
    k = max(1, int(round(cell / grid.resolution)))
    rows, cols = grid.shape
    r, c = -(-rows // k) * k, -(-cols // k) * k
    padded = np.zeros((r, c), dtype=bool)
    padded[:rows, :cols] = grid.free
    blocks = padded.reshape(r // k, k, c // k, k)
    return np.asarray(blocks.all(axis=(1, 3)), dtype=bool), k


def coarse_grid(grid: OccupancyGrid, cell: float) -> OccupancyGrid:
    """The grid at a coarser resolution (about ``cell`` metres, a whole number of cells).

    A coarse cell is free only when all its fine cells are (:func:`coarse_free`), so
    walls stay closed. Same origin; yaw kept.
    """
    free, k = coarse_free(grid, cell)
    if k == 1:
        return grid
    return OccupancyGrid(
        free=free, resolution=grid.resolution * k, origin=grid.origin, source=f"{grid.source} (coarsened x{k})"
    )


def _shift(a: NDArray[np.float64], dr: int, dc: int, fill: float) -> NDArray[np.float64]:
    """out[..., r, c] = a[..., r + dr, c + dc] (fill outside)."""
    out = np.full_like(a, fill)
    R, C = a.shape[-2:]
    rs = slice(max(0, -dr), R - max(0, dr))
    cs = slice(max(0, -dc), C - max(0, dc))
    rd = slice(max(0, dr), R - max(0, -dr))
    cd = slice(max(0, dc), C - max(0, -dc))
    out[..., rs, cs] = a[..., rd, cd]
    return out


def move_allowed(free: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(8, R, C): whether each move from each cell is allowed.

    A move needs a free source and target; a diagonal also needs both orthogonal
    cells it passes between to be free (no cutting wall corners).
    """
    out = np.zeros((len(MOVES),) + free.shape, dtype=bool)
    for a, (dr, dc) in enumerate(MOVES):
        ok = free & _shift(free.astype(float), dr, dc, 0.0).astype(bool)
        if dr and dc:
            ok &= _shift(free.astype(float), dr, 0, 0.0).astype(bool) & _shift(free.astype(float), 0, dc, 0.0).astype(
                bool
            )
        out[a] = ok
    return out


def value_iteration(
    free: NDArray[np.bool_],
    goals_rc: NDArray[np.intp],
    cell: float,
    *,
    tol: float = 1e-9,
    max_iter: int | None = None,
) -> tuple[NDArray[np.float64], int]:
    """Optimal values of reaching each goal on an 8-connected grid, by value iteration.

    Rewards are minus the metric step length (``cell`` or ``cell * sqrt 2``); the goal
    cell is absorbing with value 0. ``V_g(s) = max_a [-c(a) + V_g(s + a)]`` is iterated
    for all goals at once until no value changes by more than ``tol``.

    Parameters
    ----------
    free : (R, C) ndarray of bool
    goals_rc : (g, 2) ndarray of int
        Goal cells (must be free; a blocked goal is unreachable: -inf everywhere).
    cell : float
        Cell size, metres.

    Returns
    -------
    V : (g, R, C) ndarray of float
        Minus the shortest path length in metres; -inf where the goal cannot be reached.
    iterations : int
    """
    goals_rc = np.asarray(goals_rc, dtype=np.intp).reshape(-1, 2)
    g = len(goals_rc)
    allowed = move_allowed(free)
    V = np.full((g,) + free.shape, -np.inf)
    is_goal = np.zeros_like(V, dtype=bool)
    for i, (r, c) in enumerate(goals_rc):
        if free[r, c]:
            V[i, r, c] = 0.0
            is_goal[i, r, c] = True
    limit = max_iter if max_iter is not None else 4 * free.size + 10
    cost = _STEP * cell
    for it in range(1, limit + 1):
        best = np.full_like(V, -np.inf)
        for a, (dr, dc) in enumerate(MOVES):
            q = _shift(V, int(dr), int(dc), -np.inf) - cost[a]
            np.maximum(best, np.where(allowed[a], q, -np.inf), out=best)
        new = np.where(is_goal, 0.0, best)
        fin = np.isfinite(new) | np.isfinite(V)
        changed = np.any(np.isfinite(new) != np.isfinite(V)) or (
            fin.any() and np.max(np.abs(np.where(fin, new, 0.0) - np.where(fin, V, 0.0)), initial=0.0) > tol
        )
        V = new
        if not changed:
            return V, it
    raise NumericalError(f"value iteration did not converge in {limit} iterations (tolerance {tol})")


def boltzmann_log_policy(
    V: NDArray[np.float64], allowed: NDArray[np.bool_], cell: float, beta: float
) -> NDArray[np.float64]:
    """(g, 8, R, C) log pi_g(a | s) ∝ beta (Q_g(s, a) - V_g(s)) over the allowed moves.

    -inf for a disallowed move, and for every move where no allowed move reaches the goal.
    """
    cost = _STEP * cell
    Q = np.stack(
        [
            np.where(allowed[a], _shift(V, int(dr), int(dc), -np.inf) - cost[a], -np.inf)
            for a, (dr, dc) in enumerate(MOVES)
        ],
        axis=1,
    )
    with np.errstate(invalid="ignore"):
        z = beta * (Q - V[:, None])
    top = np.max(z, axis=1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        lse = np.log(np.sum(np.exp(z - top), axis=1, keepdims=True)) + top
    out = z - lse
    return np.where(np.isfinite(lse) & ~np.isnan(out), out, -np.inf)


def _line_cells(a: NDArray[np.intp], b: NDArray[np.intp]) -> NDArray[np.intp]:
    """8-connected cells from a to b inclusive (Bresenham-like: one step per cell)."""
    n = int(np.max(np.abs(b - a)))
    if n == 0:
        return a[None].copy()
    t = np.arange(n + 1) / n
    return np.rint(a + (b - a) * t[:, None]).astype(np.intp)


class GridValueIteration:
    """Goal recognition by value iteration on a grid MDP with a Boltzmann policy.

    The floor is coarsened to ``cell`` metres (:func:`coarse_free`); for every goal,
    ``V_g`` is computed by :func:`value_iteration` and the worker's moves are scored by the
    Boltzmann policy ``pi_g(a | s) ∝ exp(beta (Q_g(s, a) - V_g(s)))``. A move across
    several cells in one update is split into 8-connected steps along the straight line.
    The belief over goals is the Bayesian product of the step likelihoods, each mixed with
    ``epsilon`` of the uniform move so that a goal never becomes impossible for good.

    Robots block the coarse cells their discs touch; when that set changes, all values
    are recomputed (:meth:`replan`), which is the replanning cost this baseline pays.
    A step that starts in a blocked or unwalkable cell carries no evidence.

    Parameters
    ----------
    graph : VoronoiGraph
        Only its grid and goals are used.
    cell : float
        Coarse cell size, metres.
    beta : float
        Boltzmann rationality, 1/m (Q - V is minus the detour in metres).
    epsilon : float
        Weight of the uniform move in every step likelihood, in [0, 1).
    robot_radius : float
        Metres.
    margin : float
        Probability margin under which the two best goals count as a tie ('unknown').

    Attributes
    ----------
    replans : int
        How many times the values were recomputed after the first time.
    replan_seconds : list of float
        Wall time of every computation of the values (the first included).
    skipped : int
        Poses ignored because they were not finite or outside the map.
    """

    def __init__(
        self,
        graph: VoronoiGraph,
        *,
        cell: float = 0.4,
        beta: float = 2.0,
        epsilon: float = 0.05,
        robot_radius: float = 1.0,
        margin: float = 0.05,
    ) -> None:
        self.graph = graph
        grid = graph.grid
        self.beta = _check_positive("beta", beta)
        self.margin = _check_positive("margin", margin, zero=True)
        self.robot_radius = _check_positive("robot_radius", robot_radius, zero=True)
        epsilon = float(epsilon)
        if not (0.0 <= epsilon < 1.0):
            raise ParameterError(f"epsilon must be in [0, 1) (got {epsilon})")
        self.epsilon = epsilon
        _check_positive("cell", cell)
        self.static_free, self._k = coarse_free(grid, cell)
        self.cell = self._k * grid.resolution
        if not self.static_free.any():
            raise ParameterError(
                f"no coarse cell of {self.cell} m is entirely free on {grid.source}; use a smaller cell"
            )
        # nearest free coarse cell of every coarse cell: poses and goals in walls snap to it
        _, self._snap = ndi.distance_transform_edt(~self.static_free, return_indices=True)
        self.goal_ids = graph.goal_ids
        goal_xy = np.array([[g.x, g.y] for g in graph.goals], dtype=float).reshape(-1, 2)
        self.goals_rc = np.array([self._cell_of(p, snap=True) for p in goal_xy], dtype=np.intp).reshape(-1, 2)
        self._blocked = np.zeros_like(self.static_free)
        self.replans = -1
        self.replan_seconds: list[float] = []
        self.iterations = 0
        self._compute()
        self._log_b = np.zeros(len(self.goal_ids))
        self._prev: NDArray[np.intp] | None = None
        self.skipped = 0

    # -- geometry ------------------------------------------------------------
    def _cell_of(self, p: NDArray[np.float64], *, snap: bool) -> NDArray[np.intp] | None:
        rc = self.graph.grid.world_to_cell(p) // self._k
        R, C = self.static_free.shape
        if not (0 <= rc[0] < R and 0 <= rc[1] < C):
            return None
        if snap:
            rc = np.array([self._snap[0][rc[0], rc[1]], self._snap[1][rc[0], rc[1]]])
        return rc.astype(np.intp)

    def cell_centres(self) -> NDArray[np.float64]:
        """(R, C, 2) world coordinates of the coarse cell centres, metres."""
        R, C = self.static_free.shape
        rr, cc = np.meshgrid(np.arange(R), np.arange(C), indexing="ij")
        fine = np.stack([(rr + 0.5) * self._k, (cc + 0.5) * self._k], axis=-1)
        return self.graph.grid.cell_to_world(fine)

    def blocked_by(self, robots: ArrayLike | None) -> NDArray[np.bool_]:
        """(R, C) coarse cells that robot discs ((k, 2) metres) touch."""
        pts = as_robots(robots)
        out = np.zeros_like(self.static_free)
        if len(pts) == 0:
            return out
        centres = self.cell_centres()
        half = self.cell / 2
        for p in pts:
            # distance from the robot centre to the cell square (yaw-free approximation)
            dx = np.maximum(np.abs(centres[..., 0] - p[0]) - half, 0.0)
            dy = np.maximum(np.abs(centres[..., 1] - p[1]) - half, 0.0)
            out |= np.hypot(dx, dy) < self.robot_radius
        return out

    # -- planning ------------------------------------------------------------
    @property
    def free(self) -> NDArray[np.bool_]:
        """(R, C) coarse cells walkable now (static floor minus robots)."""
        return self.static_free & ~self._blocked

    def _compute(self) -> float:
        t0 = time.perf_counter()
        free = self.free
        self.V, self.iterations = value_iteration(free, self.goals_rc, self.cell)
        self._allowed = move_allowed(free)
        self._log_pi = boltzmann_log_policy(self.V, self._allowed, self.cell, self.beta)
        if self.epsilon > 0:
            with np.errstate(divide="ignore"):
                self._log_pi = np.logaddexp(np.log1p(-self.epsilon) + self._log_pi, np.log(self.epsilon / len(MOVES)))
        dt = time.perf_counter() - t0
        self.replan_seconds.append(dt)
        self.replans += 1
        return dt

    def replan(self, robots: ArrayLike | None) -> float:
        """Block the cells under these robots and recompute all values if that changed anything.

        Returns the seconds the recomputation took (0.0 when nothing changed).
        """
        blocked = self.blocked_by(robots)
        if np.array_equal(blocked, self._blocked):
            return 0.0
        self._blocked = blocked
        return self._compute()

    # -- filtering -----------------------------------------------------------
    def step_log_likelihood(self, a: NDArray[np.intp], b: NDArray[np.intp]) -> NDArray[np.float64]:
        """(g,) log-likelihood of walking from coarse cell a to b under each goal's policy."""
        out = np.zeros(len(self.goal_ids))
        cells = _line_cells(a, b)
        free = self.free
        for s, s2 in zip(cells[:-1], cells[1:], strict=True):
            if not free[s[0], s[1]]:
                continue  # no policy in a blocked cell: no evidence
            move = s2 - s
            idx = int(np.flatnonzero((MOVES == move).all(axis=1))[0])
            out += self._log_pi[:, idx, s[0], s[1]]
        return out

    def update(
        self, t: float, x: float, y: float, theta: float | None = None, robots: ArrayLike | None = None
    ) -> Estimate | None:
        """Take one pose (metres, seconds; ``theta`` is ignored) and return the estimate."""
        p = _finite_pose(t, x, y)
        if p is None:
            self.skipped += 1
            return None
        rc = self._cell_of(p, snap=False)
        if rc is None:
            self.skipped += 1
            return None
        self.replan(robots)
        if self._prev is not None and not np.array_equal(rc, self._prev):
            self._log_b = self._log_b + self.step_log_likelihood(self._prev, rc)
            self._log_b -= np.max(self._log_b, initial=0.0) if np.isfinite(self._log_b).any() else 0.0
        self._prev = rc
        prob = _posterior(self._log_b)
        return _estimate(t, self.goal_ids, prob, np.zeros(len(prob)), self.margin)
