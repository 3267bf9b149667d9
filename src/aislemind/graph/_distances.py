"""Path distances from every node to every goal, kept current as robots move."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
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
    set of cut edges changed, and then only for the goals the change can affect:
    a goal is searched again (one Dijkstra search on the graph) when a newly cut
    edge is tight for it (``d_u + w <= d_v`` either way, so it may lie on a shortest
    path) or a newly freed edge is not strictly slack. Otherwise its column still
    solves the Bellman equations of the new graph exactly, so the result is
    bit-for-bit what a fresh Dijkstra gives (tested). A goal cut off from a node is
    ``inf`` there, never an error.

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
        # the full adjacency once, in CSR form, with the edge behind every stored entry:
        # a blocked set is then a mask over these arrays instead of a fresh matrix
        adj = graph.adjacency().tocsr()
        adj.sort_indices()
        self._csr_indptr = adj.indptr
        self._csr_indices = adj.indices
        self._csr_data = adj.data
        rows = np.repeat(np.arange(graph.n_nodes), np.diff(adj.indptr))
        eid = {(int(u), int(v)): e for e, (u, v) in enumerate(graph.edge_nodes)}
        eid.update({(v, u): e for (u, v), e in list(eid.items())})
        self._csr_edge = np.array([eid[(int(r), int(c))] for r, c in zip(rows, adj.indices, strict=True)], dtype=np.intp)
        self._csr_row = rows
        w = np.maximum(graph.edge_length, 1e-9)
        self._w = w
        self._blocked = np.zeros(graph.n_edges, dtype=bool)
        self._blocked.setflags(write=False)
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
        cand = self._tree.query_ball_point(pts, r=self.robot_radius + self._half, return_sorted=False)
        counts = np.fromiter((len(c) for c in cand), dtype=np.intp, count=len(cand))
        if counts.sum() == 0:
            return out
        seg = np.fromiter((i for c in cand for i in c), dtype=np.intp, count=int(counts.sum()))
        who = np.repeat(np.arange(len(pts)), counts)
        near = segment_point_distance(self._a[seg], self._b[seg], pts[who]) <= self.robot_radius
        out[self._owner[seg[near]]] = True
        return out

    def update(self, robots: ArrayLike | None) -> bool:
        """Set the robots' positions ((k, 2) metres, or None for none).

        Returns whether the cut edges, and so possibly the distances, changed.
        """
        blocked = self.blocked_by(robots)
        changed = blocked != self._blocked
        if not changed.any():
            return False
        cut = np.flatnonzero(changed & blocked)
        freed = np.flatnonzero(changed & ~blocked)
        m = self._matrix
        u, v = self.graph.edge_nodes[:, 0], self.graph.edge_nodes[:, 1]
        # (k, g): for each changed edge and goal, whether the old distances stay optimal
        with np.errstate(invalid="ignore"):
            du, dv, w = m[u[cut]], m[v[cut]], self._w[cut, None]
            cut_slack = ((du + w > dv) & (dv + w > du)) | (np.isinf(du) & np.isinf(dv))
            du, dv, w = m[u[freed]], m[v[freed]], self._w[freed, None]
            freed_slack = ((du + w > dv) & (dv + w > du)) | (np.isinf(du) & np.isinf(dv))
        stale = ~(cut_slack.all(axis=0) & freed_slack.all(axis=0))
        blocked.setflags(write=False)
        self._blocked = blocked
        if stale.any():
            self._matrix = self._solve(blocked, np.flatnonzero(stale))
            self.recomputations += 1
        return True

    def _adjacency(self, blocked: NDArray[np.bool_]) -> sparse.csr_matrix:
        """The graph without ``blocked`` edges: a mask over the precomputed CSR arrays."""
        keep = ~blocked[self._csr_edge]
        n = self.graph.n_nodes
        indptr = np.zeros(n + 1, dtype=self._csr_indptr.dtype)
        np.cumsum(np.bincount(self._csr_row[keep], minlength=n), out=indptr[1:])
        return sparse.csr_matrix((self._csr_data[keep], self._csr_indices[keep], indptr), shape=(n, n))

    def _solve(self, blocked: NDArray[np.bool_], goals: NDArray[np.intp] | None = None) -> NDArray[np.float64]:
        """Distances to all goals, or a copy of the current matrix with only ``goals`` (columns) redone."""
        g = self.graph
        if goals is None:
            m = np.empty((g.n_nodes, len(g.goal_nodes)))
            goals = np.arange(len(g.goal_nodes))
        else:
            m = self._matrix.copy()
        if len(goals):
            adj = self._adjacency(blocked)
            # the stored matrix holds both directions, so a directed search is the undirected
            # one without scipy symmetrising the matrix; one goal per call measured faster
            for j in goals:
                m[:, j] = dijkstra(adj, directed=True, indices=int(g.goal_nodes[j]))
        m.setflags(write=False)
        return m


def _robots_array(robots: ArrayLike | None) -> NDArray[np.float64]:
    if robots is None:
        return np.zeros((0, 2))
    pts = np.asarray(robots, dtype=float).reshape(-1, 2)
    return pts[np.isfinite(pts).all(axis=1)]
