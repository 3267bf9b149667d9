"""The Voronoi graph in world coordinates: junction nodes, polyline edges, goals."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from .._errors import GoalError, ParameterError
from .._validation import cut
from .._warnings import AislemindWarning
from ..maps import OccupancyGrid
from ._goals import Goal
from ._gvd import gvd_mask, prune, trace_skeleton

__all__ = ["VoronoiGraph", "build_graph"]

NodeId = int | str


@dataclass(frozen=True, eq=False)
class VoronoiGraph:
    """The generalized Voronoi graph of a floorplan, with goal nodes.

    Nodes are integer indices ``0 .. n_nodes - 1``; ``node_ids[i]`` is the stable
    public id of node ``i`` (an int for Voronoi nodes, the goal's id for goals).
    Goal nodes come last, in the order of ``goals``. The graph is simple (no
    self-loops or parallel edges) and immutable; per-query state lives elsewhere
    (see :class:`~aislemind.graph.PathDistances`).

    Attributes
    ----------
    grid : OccupancyGrid
    node_ids : tuple of int or str
    node_xy : (n, 2) ndarray of float, metres
    node_kind : tuple of str
        'junction', 'end', 'loop' (a point on a ring with no junction), 'link'
        (where a goal joins the GVD), 'waypoint' (inserted along an edge), 'goal'.
    edge_nodes : (m, 2) ndarray of int
    edge_length : (m,) ndarray of float, metres
    edge_clearance : (m,) ndarray of float, metres
        Smallest distance from the edge to an obstacle.
    edge_polylines : tuple of (k, 2) ndarrays, metres
        From ``node_xy[edge_nodes[e, 0]]`` to ``node_xy[edge_nodes[e, 1]]``.
    goals : tuple of Goal
        As placed (a goal moved off an obstacle has its moved position).
    goal_nodes : (g,) ndarray of int
    gvd : (rows, cols) ndarray of bool
        The Voronoi cells (after pruning), for drawing.
    """

    grid: OccupancyGrid
    node_ids: tuple[NodeId, ...]
    node_xy: NDArray[np.float64]
    node_kind: tuple[str, ...]
    edge_nodes: NDArray[np.intp]
    edge_length: NDArray[np.float64]
    edge_clearance: NDArray[np.float64]
    edge_polylines: tuple[NDArray[np.float64], ...]
    goals: tuple[Goal, ...]
    goal_nodes: NDArray[np.intp]
    gvd: NDArray[np.bool_]

    def __post_init__(self) -> None:
        for name in ("node_xy", "edge_nodes", "edge_length", "edge_clearance", "goal_nodes", "gvd"):
            getattr(self, name).setflags(write=False)

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_edges(self) -> int:
        return len(self.edge_nodes)

    @property
    def goal_ids(self) -> tuple[str, ...]:
        return tuple(g.id for g in self.goals)

    @cached_property
    def _index(self) -> dict[NodeId, int]:
        return {nid: i for i, nid in enumerate(self.node_ids)}

    @cached_property
    def goal_sight(self) -> NDArray[np.bool_]:
        """(g, rows, cols) which free cells see each goal in a straight line (computed on first use)."""
        masks = [self.grid.visible_from((goal.x, goal.y)) for goal in self.goals]
        out = np.stack(masks) if masks else np.zeros((0, *self.grid.shape), bool)
        out.setflags(write=False)
        return out

    @cached_property
    def goal_geodesic(self) -> NDArray[np.float64]:
        """(n, g) walking distance from each node to each goal, metres, ignoring robots.

        Shortest paths along the graph's edges or straight between any two nodes in
        sight of each other (up to 20 m apart): the taut path a person takes across
        open floor, where the Voronoi edges meander. Computed on first use.
        """
        xy = self.node_xy
        pairs = cKDTree(xy).query_pairs(r=20.0, output_type="ndarray") if self.n_nodes > 1 else np.zeros((0, 2), int)
        if len(pairs):
            pairs = pairs[self.grid.line_of_sight(xy[pairs[:, 0]], xy[pairs[:, 1]])]
        u = np.concatenate([self.edge_nodes[:, 0], pairs[:, 0]])
        v = np.concatenate([self.edge_nodes[:, 1], pairs[:, 1]])
        w = np.concatenate([self.edge_length, np.hypot(*(xy[pairs[:, 0]] - xy[pairs[:, 1]]).T)])
        w = np.maximum(w, 1e-9)
        rows, cols, vals = np.concatenate([u, v]), np.concatenate([v, u]), np.concatenate([w, w])
        order = np.lexsort((vals, cols, rows))  # a pair given twice keeps its shorter weight
        rows, cols, vals = rows[order], cols[order], vals[order]
        first = np.ones(rows.size, dtype=bool)
        first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        adj = sparse.csr_matrix((vals[first], (rows[first], cols[first])), shape=(self.n_nodes, self.n_nodes))
        if len(self.goal_nodes) == 0:
            out = np.zeros((self.n_nodes, 0))
        else:
            out = np.ascontiguousarray(csgraph.dijkstra(adj, directed=True, indices=self.goal_nodes).T)
        out.setflags(write=False)
        return out

    def index(self, node_id: NodeId) -> int:
        """Node index of a public node id (KeyError if absent)."""
        return self._index[node_id]

    def adjacency(self, blocked: NDArray[np.bool_] | None = None) -> sparse.csr_matrix:
        """Symmetric (n, n) sparse matrix of edge lengths, leaving out ``blocked`` edges."""
        keep = slice(None) if blocked is None else ~np.asarray(blocked, bool)
        u, v = self.edge_nodes[keep, 0], self.edge_nodes[keep, 1]
        w = self.edge_length[keep]
        # a zero-length edge would vanish from a sparse matrix: give it a tiny positive weight
        w = np.maximum(w, 1e-9)
        n = self.n_nodes
        return sparse.csr_matrix((np.concatenate([w, w]), (np.concatenate([u, v]), np.concatenate([v, u]))), shape=(n, n))

    def components(self) -> tuple[int, NDArray[np.intp]]:
        """Number of connected components and each node's component label."""
        return csgraph.connected_components(self.adjacency(), directed=False)

    def cycle_rank(self) -> int:
        """Independent cycles of the graph: edges - nodes + components."""
        return self.n_edges - self.n_nodes + self.components()[0]

    def with_goals(self, goals: Sequence[Goal], *, tolerance: float = 0.5) -> VoronoiGraph:
        """A new graph with these goals (replacing the current ones) linked to the GVD."""
        return _Builder.from_graph(self).finish(goals, tolerance=tolerance, spacing=None)


def build_graph(
    grid: OccupancyGrid,
    goals: Sequence[Goal] = (),
    *,
    prune_mode: Literal["spurs", "dead-ends", "none"] = "spurs",
    node_spacing: float | None = None,
    goal_tolerance: float = 0.5,
) -> VoronoiGraph:
    """Build the Voronoi graph of a floorplan and link goals to it.

    Parameters
    ----------
    grid : OccupancyGrid
    goals : sequence of Goal
    prune_mode : {'spurs', 'dead-ends', 'none'}
        'spurs' (default) removes short branches that run into corners; 'dead-ends'
        removes every dead-end branch as the paper does; 'none' keeps the raw GVD.
    node_spacing : float, optional
        Insert waypoint nodes along edges so that no edge is longer than this, metres; a
        value below the map's cell size counts as the cell size (the Voronoi edges are
        traced cell by cell).
    goal_tolerance : float
        A goal inside an obstacle is moved to the nearest free cell when that is at
        most this far, metres (with a warning); farther is an error.

    Raises
    ------
    GoalError
        A goal outside the map, deep inside an obstacle, or seeing no Voronoi point.
    """
    if node_spacing is not None and not (np.isfinite(node_spacing) and node_spacing > 0):
        raise ParameterError(f"node_spacing must be a positive number of metres (got {node_spacing})")
    if node_spacing is not None:
        # the edges are traced cell by cell: a finer spacing has nothing to space (and 1e-9 m
        # asked for 63 GB of waypoints); the default's 1 m on a map coarser than that is one a cell
        node_spacing = max(float(node_spacing), grid.resolution)
    if prune_mode not in ("spurs", "dead-ends", "none"):
        raise ParameterError(f"prune_mode must be 'spurs', 'dead-ends' or 'none' (got {prune_mode!r})")
    skel = gvd_mask(grid.free)
    clearance_cells = grid.clearance_cells  # cached on the grid: the estimator reads it too
    pg = prune(trace_skeleton(skel, clearance_cells), clearance_cells, prune_mode)
    b = _Builder(grid)
    for px, kind in zip(pg.node_pixel, pg.node_kind):
        b.add_node(grid.cell_to_world(pg.rc[px]), kind)
    for u, v, chain in pg.edges:
        b.edges.append((u, v, grid.cell_to_world(pg.rc[chain])))
    return b.finish(goals, tolerance=goal_tolerance, spacing=node_spacing)


class _Builder:
    """Mutable staging area: nodes and world polylines, split and linked in place."""

    def __init__(self, grid: OccupancyGrid) -> None:
        self.grid = grid
        self.xy: list[NDArray[np.float64]] = []
        self.kind: list[str] = []
        self.goal_of: dict[int, Goal] = {}
        self.edges: list[tuple[int, int, NDArray[np.float64]]] = []

    @classmethod
    def from_graph(cls, g: VoronoiGraph) -> _Builder:
        """Staging copy of a graph without its goals (goal nodes and their links dropped)."""
        b = cls(g.grid)
        keep = [i for i, k in enumerate(g.node_kind) if k != "goal"]
        remap = {old: new for new, old in enumerate(keep)}
        for i in keep:
            b.add_node(g.node_xy[i], g.node_kind[i])
        for (u, v), poly in zip(g.edge_nodes, g.edge_polylines):
            if u in remap and v in remap:
                b.edges.append((remap[u], remap[v], poly))
        return b

    def add_node(self, xy: NDArray[np.float64], kind: str) -> int:
        self.xy.append(np.asarray(xy, float))
        self.kind.append(kind)
        return len(self.xy) - 1

    def split(self, k: int, at: int, kind: str) -> int:
        """Split edge k at polyline vertex ``at`` (0 < at < len - 1); return the new node."""
        u, v, poly = self.edges[k]
        node = self.add_node(poly[at], kind)
        self.edges[k] = (u, node, poly[: at + 1])
        self.edges.append((node, v, poly[at:]))
        return node

    # -- goals ---------------------------------------------------------------
    def link_goals(self, goals: Sequence[Goal], tolerance: float) -> None:
        ids = [g.id for g in goals]
        for gid in ids:
            if ids.count(gid) > 1:
                raise GoalError(f"duplicate goal id {gid!r}")
            if gid.lstrip("-").isdigit():
                raise GoalError(f"goal id {gid!r} could be confused with Voronoi node {gid}; use a name such as 'G{gid}'")
        for goal in goals:
            self._link(goal, tolerance)

    def _link(self, goal: Goal, tolerance: float) -> None:
        grid = self.grid
        p = np.array([goal.x, goal.y])
        where = f"goal {goal.id!r} at ({goal.x:.3f}, {goal.y:.3f})"
        if not grid.contains(p):
            ox, oy, yaw = grid.origin
            if yaw:  # the box of x and y would not say where the map is
                rows, cols = grid.shape
                raise GoalError(
                    f"{where} lies outside the map ({cols * grid.resolution:.2f} m x {rows * grid.resolution:.2f} m from its "
                    f"origin ({ox:.2f}, {oy:.2f}), turned {yaw:.4g} rad)"
                )
            xmin, xmax, ymin, ymax = grid.extent
            raise GoalError(f"{where} lies outside the map (x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f} m)")
        if not grid.is_free(p):
            q, dist = grid.nearest_free(p)
            if dist > tolerance:
                raise GoalError(
                    f"{where} lies {grid.blocked_by(p)} (nearest free cell {float(dist):.2f} m away, tolerance {tolerance} m)"
                )
            warnings.warn(
                f"{where} lies {grid.blocked_by(p)}; moved {float(dist):.2f} m to the nearest free cell "
                f"({q[0]:.3f}, {q[1]:.3f})",
                AislemindWarning,
                stacklevel=4,
            )
            p = np.asarray(q, float)
            goal = Goal(goal.id, float(p[0]), float(p[1]), goal.added_at, goal.removed_at)
        # candidate attachment points: polyline vertices of Voronoi edges (not other goals' links)
        owners: list[NDArray[np.intp]] = []
        pos: list[NDArray[np.intp]] = []
        pts: list[NDArray[np.float64]] = []
        for k, (u, v, poly) in enumerate(self.edges):
            if self.kind[u] == "goal" or self.kind[v] == "goal":
                continue
            pts.append(poly)
            owners.append(np.full(len(poly), k))
            pos.append(np.arange(len(poly)))
        lone = [i for i, kd in enumerate(self.kind) if kd != "goal" and not any(i in (u, v) for u, v, _ in self.edges)]
        if not pts and not lone:
            raise GoalError(f"{where} cannot be linked: the map has no Voronoi graph")
        all_pts = np.concatenate(pts + [np.array([self.xy[i] for i in lone]).reshape(-1, 2)])
        all_owner = np.concatenate(owners + [np.full(len(lone), -1)])
        all_pos = np.concatenate(pos + [np.array(lone, dtype=np.intp)])
        tree = cKDTree(all_pts)
        found = None
        k = min(64, len(all_pts))
        while found is None:
            _, idx = tree.query(p, k=k)
            idx = np.atleast_1d(idx)
            idx = idx[idx < len(all_pts)]
            vis = grid.line_of_sight(p, all_pts[idx])
            if vis.any():
                found = int(idx[np.argmax(vis)])
            elif k >= len(all_pts):
                raise GoalError(f"{where} sees no point of the Voronoi graph along a straight, obstacle-free line")
            else:
                k = min(4 * k, len(all_pts))
        owner, at = int(all_owner[found]), int(all_pos[found])
        if owner < 0:
            attach = at
        else:
            u, v, poly = self.edges[owner]
            if at == 0:
                attach = u
            elif at == len(poly) - 1:
                attach = v
            else:
                attach = self.split(owner, at, "link")
        node = self.add_node(p, "goal")
        self.goal_of[node] = goal
        a = self.xy[attach]
        n = max(2, int(np.ceil(np.hypot(*(a - p)) / self.grid.resolution)) + 1)
        self.edges.append((node, attach, np.linspace(p, a, n)))

    # -- finishing -----------------------------------------------------------
    def insert_waypoints(self, spacing: float) -> None:
        for k in range(len(self.edges)):
            _, _, poly = self.edges[k]
            seg = np.hypot(*np.diff(poly, axis=0).T)
            total = seg.sum()
            pieces = int(np.ceil(total / spacing - 1e-9))
            if pieces < 2:
                continue
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            # cuts snap to polyline vertices, which can stretch a piece past ``spacing`` by up
            # to one vertex step: add pieces until none is longer (simplified lengths are shorter)
            while True:
                cuts = np.searchsorted(cum, total * np.arange(1, pieces) / pieces)
                cuts = np.unique(np.clip(cuts, 1, len(poly) - 2))
                longest = np.diff(cum[np.concatenate([[0], cuts, [len(poly) - 1]])]).max()
                if longest <= spacing + 1e-9 or pieces >= len(poly) - 1:
                    break
                pieces += 1
            # split from the far end so that earlier vertex indices stay valid
            for at in cuts[::-1]:
                self.split(k, int(at), "waypoint")

    def make_simple(self) -> None:
        """Split self-loops and parallel edges so the graph is simple."""
        k = 0
        while k < len(self.edges):
            u, v, poly = self.edges[k]
            if u == v:
                if len(poly) < 4:
                    self.edges.pop(k)
                    continue
                third = len(poly) // 3
                self.split(k, 2 * third, "waypoint")
                self.split(k, third, "waypoint")
            k += 1
        best: dict[tuple[int, int], int] = {}
        order = sorted(range(len(self.edges)), key=lambda i: len(self.edges[i][2]))
        drop = []
        for i in order:
            u, v, poly = self.edges[i]
            key = (min(u, v), max(u, v))
            if key not in best:
                best[key] = i
            elif len(poly) >= 3:
                self.split(i, len(poly) // 2, "waypoint")
            else:
                drop.append(i)
        self.edges = [e for i, e in enumerate(self.edges) if i not in set(drop)]

    def finish(self, goals: Sequence[Goal], *, tolerance: float, spacing: float | None) -> VoronoiGraph:
        if isinstance(goals, (str, bytes, Goal)) or not hasattr(goals, "__iter__"):
            raise GoalError(f"goals must be a sequence of Goal, not {type(goals).__name__}")
        goals = list(goals)
        for i, g in enumerate(goals):
            if not isinstance(g, Goal):
                raise GoalError(f"goal {i + 1} is a {type(g).__name__} ({cut(g)}), not a Goal: make it with Goal(id, x, y)")
        self.link_goals(goals, tolerance)
        if spacing is not None:
            self.insert_waypoints(spacing)
        self.make_simple()
        grid, res = self.grid, self.grid.resolution
        n = len(self.xy)
        goal_idx = [i for i in range(n) if self.kind[i] == "goal"]
        others = [i for i in range(n) if self.kind[i] != "goal"]
        xy = np.array(self.xy).reshape(-1, 2)
        others.sort(key=lambda i: (round(xy[i, 1] / res), round(xy[i, 0] / res)))
        order = others + goal_idx
        new = np.empty(n, dtype=np.intp)
        new[order] = np.arange(n)
        ids: list[NodeId] = list(range(len(others))) + [self.goal_of[i].id for i in goal_idx]
        edges = sorted(((int(new[u]), int(new[v]), p) for u, v, p in self.edges), key=lambda e: (min(e[0], e[1]), max(e[0], e[1])))
        edges = [(u, v, p) if u <= v else (v, u, p[::-1]) for u, v, p in edges]
        lengths = np.array([_length(p, res) for _, _, p in edges])
        clear = grid.clearance
        mins = []
        for _, _, p in edges:
            rc = grid.world_to_cell(p)
            rc = np.clip(rc, 0, np.array(grid.shape) - 1)
            mins.append(float(clear[rc[:, 0], rc[:, 1]].min()))
        gvd = np.zeros(grid.shape, dtype=bool)
        for _, _, p in edges:
            rc = grid.world_to_cell(p)
            ok = grid.contains(p)
            gvd[rc[ok, 0], rc[ok, 1]] = True
        polys = tuple(np.ascontiguousarray(p) for _, _, p in edges)
        for p in polys:
            p.setflags(write=False)
        return VoronoiGraph(
            grid=grid,
            node_ids=tuple(ids),
            node_xy=xy[order],
            node_kind=tuple(self.kind[i] for i in order),
            edge_nodes=np.array([(u, v) for u, v, _ in edges], dtype=np.intp).reshape(-1, 2),
            edge_length=lengths.reshape(-1),
            edge_clearance=np.array(mins).reshape(-1),
            edge_polylines=polys,
            goals=tuple(self.goal_of[i] for i in goal_idx),
            goal_nodes=np.array([new[i] for i in goal_idx], dtype=np.intp),
            gvd=gvd,
        )


def _length(poly: NDArray[np.float64], res: float) -> float:
    """Polyline length, measured on the polyline simplified to within 0.75 cell.

    A raw 8-connected pixel chain overestimates an oblique line by up to 8 %;
    simplifying first removes the staircase.
    """
    if len(poly) < 2:
        return 0.0
    from skimage.measure import approximate_polygon  # lazily: it imports scipy.signal (~1 s)

    simple = approximate_polygon(poly, tolerance=0.75 * res) if len(poly) > 2 else poly
    return float(np.hypot(*np.diff(simple, axis=0).T).sum())
