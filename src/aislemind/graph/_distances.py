"""Path distances from every node to every goal, kept current as robots move."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse
from scipy.sparse.csgraph import dijkstra

from .._errors import ParameterError
from .._validation import as_robots
from ._graph import VoronoiGraph

__all__ = ["PathDistances", "segment_point_distance"]

_MAX_SEGMENT = 0.5  # metres; long segments are cut so the KD-tree query radius stays small
_SIGHT_REACH = 5.0  # metres: the walking detour's straight moves join nodes in sight up to this far apart
_CLOSE_BLOCK = 1 << 16  # ways tested at once for the walker's closure (_not_walked)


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

    Robots are discs of ``robot_radius``. A robot cuts an edge only where it blocks
    the way: where the edge's polyline passes within ``robot_radius`` of the robot's
    centre p *and* the free width left beside the disc there is narrower than a
    worker (``worker_width``). The edges of the Voronoi graph run along the middle of
    the free space, so at a point x of an edge with clearance c(x) (distance to the
    nearest obstacle, from the grid's distance transform) the free space reaches
    about c(x) to either side; a disc at offset o = |x - p| from x leaves
    ``c - o - r`` on its own side and ``c + o - r`` on the other, the wider side.
    An edge is cut when, at some point x of it inside the disc,

    ``c(x) + |x - p| - robot_radius < worker_width``.

    - In a corridor c is constant, and the least value is at the foot of the
      perpendicular from p: ``c + o - r`` with o the robot's offset from the centre
      line. A robot centred in a 2 m aisle (c = 1) leaves nothing beside it and cuts;
      one in a 6 m aisle leaves 2 m and does not; one against a wall of a 3 m aisle
      (o = 0.45) leaves 0.95 m on the far side and does not.
    - At a junction c is the distance to the nearest corner, so the gap is measured
      to the corner the worker would have to squeeze past.
    - In an open area c is large and nothing is cut. As c changes by at most 1 m per
      metre, ``c(x) + |x - p| >= c(p)``: a robot whose centre is at least
      ``robot_radius + worker_width`` from every obstacle never cuts an edge.
    - The links from goals to the skeleton do not run down the middle of the free
      space; there c underestimates the wide side and the rule errs towards cutting,
      as the paper's rule does.

    The minimum is taken along every segment (at most 0.5 m) of the simplified
    polylines, with c interpolated linearly between the segment's ends (bilinearly
    from the clearance map, which is accurate to about a cell). A cut edge is simply
    removed; the short detour round a disc that cuts nothing is the caller's to add.
    With ``worker_width = 0`` a robot cuts only where its disc reaches the walls on
    both sides (the estimated gap is negative); with ``worker_width=None`` every edge
    the disc meets is cut (the paper's rule, regardless of the room beside it).

    :meth:`update` recomputes the distances only when the set of cut edges changed,
    and then only for the goals the change can affect: a goal is searched again (one
    Dijkstra search on the graph) when a newly cut edge is tight for it
    (``d_u + w <= d_v`` either way, to within rounding, so it may lie on a shortest
    path) or a newly freed edge is not strictly slack. Otherwise its column still
    solves the Bellman equations of the new graph exactly, so the result is
    bit-for-bit what a fresh Dijkstra gives (tested). A goal cut off from a node is
    ``inf`` there, never an error.

    Parameters
    ----------
    graph : VoronoiGraph
    robot_radius : float
        Metres (the paper's 1 m by default).
    worker_width : float or None
        The narrowest gap a worker can pass through, metres (0.6 m by default);
        None: the paper's rule, every edge the disc meets is cut.
    walk : (n_nodes, n_goals) array_like, optional
        The walker's own distance from each node to each goal without robots, metres (the
        estimator's walking distance fields, which a body of ``body_radius`` walks, read at
        the nodes). Where it shows that the walker does not pass along an edge or a sight
        line of :meth:`walking_detour` on its way to a goal (a Voronoi edge through a hole a
        cell wide in a drawn wall, which the body's field goes round: the walking distances
        at the way's two ends differ by more than its length and a metre, or only one of them
        is finite: a node inside a gap the body does not pass), that way is closed for that
        goal whatever the robots (:attr:`closed`), and its paths, :attr:`free_matrix`
        included, go round as the walker does. Closed per goal: a node inside a hole a cell
        wide reads each goal's distance from that goal's nearer side, so it keeps one way out
        for each; a goal in a niche that other goals' walkers cannot enter keeps its own ways.
        A node that the walker reaches but the graph's open ways do not is given no detour
        (:attr:`detour` 0 there: the graph cannot say what the robots do to its way).
        None: every edge is open.

    Raises
    ------
    ParameterError
        If ``robot_radius`` or ``worker_width`` is negative or not finite.
    """

    def __init__(
        self, graph: VoronoiGraph, robot_radius: float = 1.0, worker_width: float | None = 0.6, *, walk: ArrayLike | None = None
    ) -> None:
        if not (np.isfinite(robot_radius) and robot_radius >= 0):
            raise ParameterError(f"robot_radius must be a non-negative number of metres (got {robot_radius})")
        if worker_width is not None and not (np.isfinite(worker_width) and worker_width >= 0):
            raise ParameterError(
                f"worker_width must be a non-negative number of metres, or None for the paper's rule (got {worker_width})"
            )
        self.graph = graph
        self.robot_radius = float(robot_radius)
        self.worker_width = None if worker_width is None else float(worker_width)
        # imported here: skimage.measure pulls in scipy.signal (~1 s), which `import aislemind` need not pay
        from skimage.measure import approximate_polygon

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
        self._clear_a, self._clear_b = _clearance_at(graph, self._a), _clearance_at(graph, self._b)
        self._half = float(np.max(np.hypot(*(self._b - self._a).T), initial=0.0)) / 2
        self._bucket_segments()
        w = np.maximum(graph.edge_length, 1e-9)
        self._w = w
        self._contract()
        self._blocked = np.zeros(graph.n_edges, dtype=bool)
        self._blocked.setflags(write=False)
        n_goals = len(graph.goal_nodes)
        self._walk_given: NDArray[np.float64] | None = None
        closed = np.zeros((graph.n_edges, n_goals), dtype=bool)
        if walk is not None:
            given = _node_walk(walk, graph.n_nodes, n_goals)
            closed = _not_walked(given, graph.edge_nodes, graph.edge_length)
            self._walk_given = given
        closed.setflags(write=False)
        self._closed = closed
        # the goals by the set of edges closed to them, found once: (those edges, the goals), or
        # None where nothing is closed (every goal one search)
        self._edge_groups: list[tuple[NDArray[np.bool_], NDArray[np.intp]]] | None = None
        if closed.any():
            sets, inverse = np.unique(closed.T, axis=0, return_inverse=True)
            inverse = inverse.ravel()
            self._edge_groups = [(sets[k], np.flatnonzero(inverse == k)) for k in range(len(sets))]
        self._matrix = self._solve(self._blocked)
        self.free_matrix = self._matrix  # distances with no robot: the reference for detours
        # nodes the walker reaches and the open ways do not: no detour (see :attr:`detour`)
        self._no_verdict: NDArray[np.bool_] | None = None
        if self._walk_given is not None:
            none = np.isinf(self.free_matrix) & np.isfinite(self._walk_given)
            self._no_verdict = none if none.any() else None
        self.recomputations = 0
        self._detour: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None  # (for matrix, detour)
        self._robots = np.zeros((0, 2))  # the positions the cuts were last set for
        # the walking detour: its graph (sight pairs and CSR adjacency, _walk_graph), built once
        # on first use, and its last result
        self._walk: dict[str, Any] | None = None
        self._walk_detour: dict[str, Any] | None = None

    # -- queries ---------------------------------------------------------------
    @property
    def matrix(self) -> NDArray[np.float64]:
        """(n_nodes, n_goals) path distances, metres; ``inf`` where a goal is cut off."""
        return self._matrix

    @property
    def detour(self) -> NDArray[np.float64]:
        """(n_nodes, n_goals) extra path length robots force, ``matrix - free_matrix``, metres;
        ``inf`` where they cut a goal off (and where a node never reached it). Computed once
        per change of the distances, for every estimator that shares them."""
        if self._detour is None or self._detour[0] is not self._matrix:
            with np.errstate(invalid="ignore"):
                d = self._matrix - self.free_matrix
            d = np.where(np.isnan(d), np.inf, d)
            if self._no_verdict is not None:  # the walker reaches it, the open ways do not: no verdict
                d[self._no_verdict] = 0.0
            d.setflags(write=False)
            self._detour = (self._matrix, d)
        return self._detour[1]

    def walking_detour(self, walk: ArrayLike | None = None) -> NDArray[np.float64]:
        """(n_nodes, n_goals) extra walking distance the robots force from each node, metres.

        :attr:`detour` measures the way round a robot along the Voronoi graph, which
        meanders through wide aisles (on a way round a closed aisle it came out 9 m longer
        than the true walk). Here the way round is walked: from a node whose path distance
        the robots lengthen (:attr:`detour` above rounding), the shortest way along the
        uncut edges and straight between nodes in sight of each other (up to 5 m apart, the
        segment passing no robot closer than ``robot_radius + worker_width``, so not through
        a gap the robot leaves too narrow) to a node whose path distance the robots leave
        unchanged, plus that node's walking distance ``walk``; minus the node's own walking
        distance. A node whose path the robots do not lengthen has no detour.

        Parameters
        ----------
        walk : (n_nodes, n_goals) array_like, optional
            Walking distance from each node to each goal without robots, metres (the goals'
            distance fields read at the nodes). Default: the ``walk`` these distances were
            built with (a ``ParameterError`` without one); given as well, it must equal it.

        Returns
        -------
        (n_nodes, n_goals) ndarray of float64
            Read-only, at least 0; ``inf`` where the robots cut a goal off (:attr:`detour`
            is ``inf``) and where ``walk`` is not finite. Kept, for every estimator that
            shares these distances, and searched again only when the cuts change or robots
            that moved open or close a sight line the search may use.
        """
        walk = self._detour_walk(walk)
        c = self._walk_detour
        same_cuts = c is not None and c["matrix"] is self._matrix and c["blocked"] is self._blocked and c["walk"] is walk
        # no node's way is longer for the robots: where they stand does not matter; otherwise
        # robots that moved may open or close sight lines without changing the cuts
        if c is not None and same_cuts and (c["keep"] is None or np.array_equal(c["robots"], self._robots)):
            return c["out"]
        det = self.detour
        out = np.where(np.isfinite(walk), 0.0, np.inf)
        dirty = np.isfinite(walk) & ~(det <= 1e-9 * (1.0 + walk))
        keep = None
        if dirty.any():
            from . import _jit

            w = self._walk_graph()
            allowed, keep = self._open_entries(w)
            # the sight lines the search can take: those with an end at a node it searches
            pairs = w["pairs"]
            on = np.asarray(dirty.any(axis=1))
            used = on[pairs[:, 0]] | on[pairs[:, 1]]
            if c is not None and same_cuts and c["keep"] is not None and np.array_equal(keep[used], c["keep"][used]):
                c["robots"] = self._robots  # the same sight lines open where it searches: the same search
                return c["out"]
            _jit.walk_round(
                w["indptr"], w["nbr"], w["length"], allowed, w["src"], w["walked"], w["pattern"], np.ascontiguousarray(walk, dtype=float),
                dirty, out,
            )  # fmt: skip
            out[np.isinf(det)] = np.inf  # cut off on the graph (the rule's verdict): cut off here too
        out.setflags(write=False)
        self._walk_detour = {"matrix": self._matrix, "blocked": self._blocked, "walk": walk, "robots": self._robots, "keep": keep, "out": out}
        return out

    def _detour_walk(self, walk: ArrayLike | None) -> NDArray[np.float64]:
        """The node walking distances :meth:`walking_detour` reads: ``walk``, or the ones given
        at construction (the same array object, so that its result is kept between calls)."""
        own = self._walk_given
        if walk is None:
            if own is None:
                raise ParameterError("walking_detour needs walk= (these PathDistances were built without one)")
            return own
        if own is not None and walk is not own:
            given = np.asarray(walk, dtype=float)
            if given.shape != own.shape or not np.array_equal(given, own, equal_nan=True):
                raise ParameterError("walking_detour: walk differs from the walk= these PathDistances were built with")
            return own
        return _node_walk(walk, self.graph.n_nodes, self.free_matrix.shape[1])

    def _walk_graph(self) -> dict[str, Any]:
        """The walk's graph, built on first use: the sight pairs (nodes in sight up to 5 m
        apart, their ends and a bucketing of their midpoints for the robots' test) and the
        CSR adjacency of the edges and the pairs, both directions (``src``: each entry's
        edge e, or pair ``n_edges + q``)."""
        if self._walk is not None:
            return self._walk
        from scipy.spatial import cKDTree

        from .._buckets import bucket_points

        g = self.graph
        xy = g.node_xy
        pairs = cKDTree(xy).query_pairs(r=_SIGHT_REACH, output_type="ndarray") if g.n_nodes > 1 else np.zeros((0, 2), np.intp)
        if len(pairs):
            pairs = pairs[g.grid.line_of_sight(xy[pairs[:, 0]], xy[pairs[:, 1]])]
        pairs = pairs.reshape(-1, 2)
        ends = np.concatenate([g.edge_nodes, pairs])
        length = np.concatenate([self._w, np.hypot(*(xy[pairs[:, 0]] - xy[pairs[:, 1]]).T)])
        src = np.concatenate([np.arange(len(ends)), np.arange(len(ends))])
        a, b = np.concatenate([ends[:, 0], ends[:, 1]]), np.concatenate([ends[:, 1], ends[:, 0]])
        order = np.argsort(a, kind="stable")
        indptr = np.zeros(g.n_nodes + 1, dtype=np.intp)
        np.cumsum(np.bincount(a, minlength=g.n_nodes), out=indptr[1:])
        a_xy, b_xy = xy[pairs[:, 0]], xy[pairs[:, 1]]
        half = float(np.max(length[len(g.edge_nodes) :], initial=0.0)) / 2
        reach = self.robot_radius + (self.worker_width or 0.0)
        # whether the walker walks each way (edges, then pairs) at all: one column per set of
        # closed ways, shared by the goals with that set (``pattern``)
        n_goals = self._closed.shape[1]
        walked = np.ones((len(ends), 1), dtype=bool)
        pattern = np.zeros(n_goals, dtype=np.intp)
        if self._walk_given is not None:
            shut = np.concatenate([self._closed, _not_walked(self._walk_given, pairs, length[len(g.edge_nodes) :])])
            if shut.any():
                sets, inverse = np.unique(shut.T, axis=0, return_inverse=True)
                walked = np.ascontiguousarray(~sets.T)
                pattern = np.ascontiguousarray(inverse.ravel(), dtype=np.intp)
            del shut
        self._walk = {
            "pairs": pairs, "a_xy": a_xy, "b_xy": b_xy, "reach": reach, "half": half, "walked": walked, "pattern": pattern,
            # the pairs bucketed by midpoint, as the edges' segments are for discs_cut
            "buckets": bucket_points((a_xy + b_xy) / 2, reach + half, max_cells=1 << 20),
            "indptr": indptr, "nbr": b[order].astype(np.intp), "length": length[src[order]], "src": src[order],
        }  # fmt: skip
        return self._walk

    def _open_entries(self, w: dict[str, Any]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Which adjacency entries of the walk's graph ``w`` are open now (uncut edges, sight
        pairs no robot comes within ``robot_radius + worker_width`` of), and which pairs (the
        ways the walker does not walk are ``w['walked']``'s)."""
        n_pairs = len(w["pairs"])
        if n_pairs and len(self._robots):
            from . import _jit

            b = w["buckets"]
            none = np.zeros(n_pairs)
            keep = ~_jit.discs_cut(
                w["a_xy"], w["b_xy"], none, none, np.arange(n_pairs), n_pairs, b.start, b.order, b.origin, b.cell,
                b.shape, w["reach"] + w["half"], self._robots, w["reach"], np.inf,
            )  # fmt: skip
        else:
            keep = np.ones(n_pairs, dtype=bool)
        return np.concatenate([~self._blocked, keep])[w["src"]], keep

    @property
    def closed(self) -> NDArray[np.bool_]:
        """(n_edges, n_goals) which edges the walker does not walk on its way to each goal,
        whatever the robots (from ``walk``: see the class notes; all False without it)."""
        return self._closed

    @property
    def blocked(self) -> NDArray[np.bool_]:
        """(n_edges,) which edges robots currently cut (see the class notes for the rule)."""
        return self._blocked

    def blocked_by(self, robots: ArrayLike | None) -> NDArray[np.bool_]:
        """(n_edges,) which edges discs at these robot positions ((k, 2), metres) would cut."""
        from . import _jit

        pts = as_robots(robots)
        if pts.size == 0 or len(self._a) == 0:
            return np.zeros(self.graph.n_edges, dtype=bool)
        b = self._buckets
        return _jit.discs_cut(
            self._a, self._b, self._clear_a, self._clear_b, self._owner, self.graph.n_edges,
            b.start, b.order, b.origin, b.cell, b.shape, self.robot_radius + self._half, pts, self.robot_radius,
            np.inf if self.worker_width is None else self.worker_width,
        )  # fmt: skip

    def _bucket_segments(self) -> None:
        """Bucket the segments by midpoint in square cells about one robot reach wide, so a
        robot's cut is found among the few buckets around it."""
        from .._buckets import bucket_points

        mids = (self._a + self._b) / 2
        self._buckets = bucket_points(mids, self.robot_radius + self._half, max_cells=1 << 20)

    def update(self, robots: ArrayLike | None) -> bool:
        """Set the robots' positions ((k, 2) metres, or None for none).

        Returns whether the cut edges, and so possibly the distances, changed.
        """
        self._robots = pts = as_robots(robots)
        blocked = self.blocked_by(pts)
        changed = blocked != self._blocked
        if not changed.any():
            return False
        # (k, g): for each changed edge (newly cut or freed: the same test) and goal, whether
        # the old distances stay optimal
        ch = np.flatnonzero(changed)
        e = self.graph.edge_nodes[ch]
        m = self._matrix
        stale = ~_slack(m[e[:, 0]], m[e[:, 1]], self._w[ch, None]).all(axis=0)
        blocked.setflags(write=False)
        self._blocked = blocked
        if stale.any():
            self._matrix = self._solve(blocked, np.flatnonzero(stale))
            self.recomputations += 1
        return True

    def _contract(self) -> None:
        """Contract chains of degree-2 nodes (waypoints) into single edges between core nodes.

        Searches then run on the core graph (junctions, ends, links, goals), and every
        chain node gets ``min(d_a + s, d_b + L - s)`` from its chain's two ends, or only
        the side that a cut edge leaves it connected to.
        """
        g = self.graph
        n = g.n_nodes
        eu, ev = g.edge_nodes[:, 0], g.edge_nodes[:, 1]
        deg = np.bincount(np.concatenate([eu, ev]), minlength=n)
        core = (deg != 2) | (np.array(g.node_kind) == "goal")
        inc: list[list[int]] = [[] for _ in range(n)]
        for e, (u, v) in enumerate(g.edge_nodes):
            inc[u].append(e)
            inc[v].append(e)
        seen = np.zeros(g.n_edges, dtype=bool)
        chains: list[tuple[int, int, list[int], list[int]]] = []  # (a, b, edges, interior nodes)

        def walk(start: int, e: int) -> None:
            edges: list[int] = []
            nodes: list[int] = []
            cur = start
            while True:
                seen[e] = True
                edges.append(e)
                nxt = int(ev[e]) if eu[e] == cur else int(eu[e])
                if core[nxt]:
                    chains.append((start, nxt, edges, nodes))
                    return
                nodes.append(nxt)
                e = next(f for f in inc[nxt] if f != e)
                cur = nxt

        for node in np.flatnonzero(core):
            for e in inc[node]:
                if not seen[e]:
                    walk(int(node), e)
        for e in range(g.n_edges):  # rings of waypoints with no core node: promote one node
            if not seen[e]:
                core[eu[e]] = True
                for f in inc[eu[e]]:
                    if not seen[f]:
                        walk(int(eu[e]), f)
        self._core = np.flatnonzero(core)
        core_index = np.full(n, -1, dtype=np.intp)
        core_index[self._core] = np.arange(len(self._core))
        self._core_index = core_index
        k = len(chains)
        self._chain_a = np.array([core_index[c[0]] for c in chains], dtype=np.intp)
        self._chain_b = np.array([core_index[c[1]] for c in chains], dtype=np.intp)
        self._chain_len = np.array([self._w[c[2]].sum() for c in chains], dtype=float).reshape(k)
        self._edge_chain = np.empty(g.n_edges, dtype=np.intp)
        self._edge_pos = np.empty(g.n_edges, dtype=np.intp)
        inner_node, inner_chain, inner_pos, inner_s = [], [], [], []
        for c, (_, _, edges, nodes) in enumerate(chains):
            self._edge_chain[edges] = c
            self._edge_pos[edges] = np.arange(len(edges))
            offs = np.cumsum(self._w[edges])[:-1]
            inner_node += nodes
            inner_chain += [c] * len(nodes)
            inner_pos += list(range(1, len(nodes) + 1))
            inner_s += list(offs)
        self._inner_node = np.array(inner_node, dtype=np.intp)
        self._inner_chain = np.array(inner_chain, dtype=np.intp)
        self._inner_pos = np.array(inner_pos, dtype=np.intp)
        self._inner_s = np.array(inner_s, dtype=float)
        self._chain_edges_count = np.array([len(c[2]) for c in chains], dtype=np.intp)
        self._core_structure()

    def _core_structure(self) -> None:
        """The core graph's CSR pattern: one entry per ordered pair of core nodes that a
        chain joins; parallel chains share the entry (the shortest uncut one sets it)."""
        ok = self._chain_a != self._chain_b  # a chain from a node back to itself never shortens a path
        chain = np.flatnonzero(ok)
        chain = np.concatenate([chain, chain])
        rows = np.concatenate([self._chain_a[ok], self._chain_b[ok]])
        cols = np.concatenate([self._chain_b[ok], self._chain_a[ok]])
        order = np.lexsort((cols, rows))
        rows, cols, self._entry_chain = rows[order], cols[order], chain[order]
        new = np.ones(rows.size, dtype=bool)
        new[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        self._pair_start = np.flatnonzero(new)
        m = len(self._core)
        indptr = np.zeros(m + 1, dtype=np.int32)
        np.cumsum(np.bincount(rows[new], minlength=m), out=indptr[1:])
        self._core_csr = sparse.csr_matrix(
            (np.zeros(self._pair_start.size), cols[new].astype(np.int32), indptr), shape=(m, m)
        )

    def _core_adjacency(self, chain_cut: NDArray[np.bool_]) -> sparse.csr_matrix:
        """The core graph with robots' cuts: each pair's shortest uncut chain, ``inf`` if all are
        cut (csgraph's Dijkstra never relaxes an infinite edge, so it is as good as none)."""
        w = np.where(chain_cut[self._entry_chain], np.inf, self._chain_len[self._entry_chain])
        graph = self._core_csr  # reused: only its weights change (a copy costs more than the search)
        if w.size:
            graph.data[:] = np.minimum.reduceat(w, self._pair_start)
        return graph

    def _solve(self, blocked: NDArray[np.bool_], goals: NDArray[np.intp] | None = None) -> NDArray[np.float64]:
        """Distances to all goals, or a copy of the current matrix with only ``goals`` (columns)
        redone, the edges ``blocked`` cut; each goal's :attr:`closed` edges too (goals with the
        same closed edges share one search)."""
        g = self.graph
        if goals is None:
            m = np.empty((g.n_nodes, len(g.goal_nodes)))
            goals = np.arange(len(g.goal_nodes))
        else:
            m = self._matrix.copy()
        goals = np.asarray(goals, dtype=np.intp)
        if self._edge_groups is None:
            self._solve_into(m, blocked, goals)
        else:
            for shut, members in self._edge_groups:
                cols = np.intersect1d(goals, members)
                if len(cols):
                    self._solve_into(m, blocked | shut, cols)
        m.setflags(write=False)
        return m

    def _solve_into(self, m: NDArray[np.float64], blocked: NDArray[np.bool_], goals: NDArray[np.intp]) -> None:
        """Fill the columns ``goals`` of ``m`` with the distances along the graph, ``blocked`` cut."""
        from . import _jit

        g = self.graph
        if len(goals):
            k = len(self._chain_len)
            cut_edges = np.flatnonzero(blocked)
            chain_cut = np.zeros(k, dtype=bool)
            chain_cut[self._edge_chain[cut_edges]] = True
            first_cut = self._chain_edges_count.copy()  # no cut: every node reachable from a
            last_cut = np.full(k, -1, dtype=np.intp)
            np.minimum.at(first_cut, self._edge_chain[cut_edges], self._edge_pos[cut_edges])
            np.maximum.at(last_cut, self._edge_chain[cut_edges], self._edge_pos[cut_edges])
            sources = self._core_index[g.goal_nodes[goals]]
            # a directed search on the symmetric matrix is the undirected one without scipy
            # symmetrising it first
            d_core = np.atleast_2d(dijkstra(self._core_adjacency(chain_cut), directed=True, indices=sources)).T
            cols = np.asarray(goals)
            m[self._core[:, None], cols[None, :]] = d_core
            _jit.fill_chains(
                m, cols, d_core, self._inner_node, self._inner_chain, self._inner_pos, self._inner_s,
                self._chain_a, self._chain_b, self._chain_len, first_cut, last_cut,
            )  # fmt: skip


def _slack(du: NDArray[np.float64], dv: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether edges of length w (metres) between nodes at distances du, dv (metres) from a
    goal lie on no shortest path: strictly slack both ways, by more than rounding.

    A chain node's distance is its end's plus a running sum of edge lengths, so
    ``d_u + w`` and ``d_v`` of a tight edge can differ in the last bits; a margin of
    1e-9 of the distance (plus 1e-9 m) keeps such an edge tight. Too tight a verdict
    only costs a search.
    """
    with np.errstate(invalid="ignore"):
        tol = 1e-9 * (1.0 + np.minimum(du, dv))
        return ((du + w > dv + tol) & (dv + w > du + tol)) | (np.isinf(du) & np.isinf(dv))


def _not_walked(
    walk: NDArray[np.float64], ends: NDArray[np.intp], length: NDArray[np.float64], slack: float = 1.0
) -> NDArray[np.bool_]:
    """(k, n_goals): which of the ways between the nodes ``ends`` (k, 2), ``length`` (k,)
    metres long, the walker to each goal does not take: the walking distances ``walk``
    (n_nodes, n_goals) at its two ends differ by more than the way's length and ``slack``
    metres (a walker could otherwise walk it and be that much nearer), or only one end's is
    finite (a node inside a gap the walker does not pass: it is no way to that goal). In
    blocks of ways, so that the temporaries stay small on a graph of a million sight lines."""
    out = np.zeros((len(ends), walk.shape[1]), dtype=bool)
    if len(ends) == 0 or walk.shape[1] == 0:
        return out
    for s in range(0, len(ends), _CLOSE_BLOCK):
        e = ends[s : s + _CLOSE_BLOCK]
        a, b = walk[e[:, 0]], walk[e[:, 1]]
        fa, fb = np.isfinite(a), np.isfinite(b)
        with np.errstate(invalid="ignore"):
            out[s : s + _CLOSE_BLOCK] = (fa != fb) | (fa & fb & (np.abs(a - b) > length[s : s + _CLOSE_BLOCK, None] + slack))
    return out


def _clearance_at(graph: VoronoiGraph, xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Clearance (metres) at world points (k, 2): the grid's distance transform, which holds
    each cell centre's distance to the nearest obstacle, interpolated bilinearly."""
    from scipy.ndimage import map_coordinates

    grid = graph.grid
    if len(xy) == 0:
        return np.zeros(0)
    rc = grid.world_to_continuous(xy) - 0.5  # cell (r, c) holds the value at its centre
    return map_coordinates(grid.clearance, rc.T, order=1, mode="nearest")


def _node_walk(walk: ArrayLike, n_nodes: int, n_goals: int) -> NDArray[np.float64]:
    """``walk`` as the (nodes, goals) float array of walking distances, or a ParameterError
    (the same object when it is one already, so that results kept for it stay valid)."""
    given = np.asarray(walk, dtype=float)
    if given.shape != (n_nodes, n_goals):
        raise ParameterError(f"walk must be (nodes, goals) = ({n_nodes}, {n_goals}) metres (got shape {given.shape})")
    # np.asarray may wrap even a float64 array in a new object: keep the caller's
    return walk if isinstance(walk, np.ndarray) and walk.dtype == np.float64 else given
