"""Path distances from every node to every goal, kept current as robots move."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree
from skimage.measure import approximate_polygon

from .._errors import ParameterError
from ._graph import VoronoiGraph

__all__ = ["PathDistances", "segment_point_distance"]

_MAX_SEGMENT = 0.5  # metres; long segments are cut so the KD-tree query radius stays small


def segment_point_distance(a: NDArray[np.float64], b: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean distance from points p to segments a-b (all (..., 2), broadcast), metres."""
    ab = b - a
    ap = p - a
    denom = np.einsum("...i,...i->...", ab, ab)
    t = np.where(denom > 0, np.einsum("...i,...i->...", ap, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + ab * t[..., None]
    return np.hypot(*(p - closest).T).T


class PathDistances:
    """Shortest path distance along the graph from every node to every goal (n x g).

    Robots are discs; an edge whose polyline comes within ``robot_radius`` of a
    robot's centre is cut. :meth:`update` recomputes the distances only when the
    set of cut edges changed, with one Dijkstra search per goal on the graph
    (measured faster than an incremental search at these graph sizes: see
    ``make bench``). A goal cut off from a node is ``inf`` there, never an error.

    Parameters
    ----------
    graph : VoronoiGraph
    robot_radius : float
        Metres (the paper's 1 m by default).
    """

    def __init__(self, graph: VoronoiGraph, robot_radius: float = 1.0) -> None:
        if not (np.isfinite(robot_radius) and robot_radius >= 0):
            raise ParameterError(f"robot_radius must be a non-negative number of metres (got {robot_radius})")
        self.graph = graph
        self.robot_radius = float(robot_radius)
        a_list, b_list, owner = [], [], []
        tol = 0.25 * graph.grid.resolution
        for e, poly in enumerate(graph.edge_polylines):
            simple = approximate_polygon(poly, tolerance=tol) if len(poly) > 2 else poly
            for p, q in zip(simple[:-1], simple[1:]):
                n = max(1, int(np.ceil(np.hypot(*(q - p)) / _MAX_SEGMENT)))
                t = np.linspace(0.0, 1.0, n + 1)[:, None]
                pts = p + (q - p) * t
                a_list.append(pts[:-1])
                b_list.append(pts[1:])
                owner.append(np.full(n, e))
        if a_list:
            self._a = np.concatenate(a_list)
            self._b = np.concatenate(b_list)
            self._owner = np.concatenate(owner)
        else:
            self._a = self._b = np.zeros((0, 2))
            self._owner = np.zeros(0, dtype=np.intp)
        self._half = float(np.max(np.hypot(*(self._b - self._a).T), initial=0.0)) / 2
        self._tree = cKDTree((self._a + self._b) / 2) if len(self._a) else None
        self._blocked = np.zeros(graph.n_edges, dtype=bool)
        self._matrix = self._solve(self._blocked)
        self.recomputations = 0

    # -- queries ---------------------------------------------------------------
    @property
    def matrix(self) -> NDArray[np.float64]:
        """(n_nodes, n_goals) path distances, metres; ``inf`` where a goal is cut off."""
        return self._matrix

    @property
    def blocked(self) -> NDArray[np.bool_]:
        """(n_edges,) which edges robots currently cut."""
        return self._blocked

    def blocked_by(self, robots: ArrayLike | None) -> NDArray[np.bool_]:
        """Which edges discs at these robot positions ((k, 2), metres) would cut."""
        out = np.zeros(self.graph.n_edges, dtype=bool)
        pts = _robots_array(robots)
        if pts.size == 0 or self._tree is None:
            return out
        cand = self._tree.query_ball_point(pts, r=self.robot_radius + self._half)
        for p, idx in zip(pts, cand):
            if not idx:
                continue
            idx = np.asarray(idx)
            near = segment_point_distance(self._a[idx], self._b[idx], p) <= self.robot_radius
            out[self._owner[idx[near]]] = True
        return out

    def update(self, robots: ArrayLike | None) -> bool:
        """Set the robots' positions ((k, 2) metres, or None for none).

        Returns whether the cut edges, and so possibly the distances, changed.
        """
        blocked = self.blocked_by(robots)
        if np.array_equal(blocked, self._blocked):
            return False
        self._blocked = blocked
        self._blocked.setflags(write=False)
        self._matrix = self._solve(blocked)
        self.recomputations += 1
        return True

    def _solve(self, blocked: NDArray[np.bool_]) -> NDArray[np.float64]:
        g = self.graph
        if len(g.goal_nodes) == 0:
            m = np.zeros((g.n_nodes, 0))
        else:
            m = np.ascontiguousarray(dijkstra(g.adjacency(blocked), directed=False, indices=g.goal_nodes).T)
        m.setflags(write=False)
        return m


def _robots_array(robots: ArrayLike | None) -> NDArray[np.float64]:
    if robots is None:
        return np.zeros((0, 2))
    pts = np.asarray(robots, dtype=float).reshape(-1, 2)
    return pts[np.isfinite(pts).all(axis=1)]
