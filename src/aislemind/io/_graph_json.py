"""The graph as JSON: nodes, edges (with what robots cut) and path distances to goals; and
back, so that a map's graph is built once (``aislemind graph -o``) and reused (``estimate --graph``)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InputError
from ..graph import Goal, PathDistances, VoronoiGraph

__all__ = ["FORMAT", "graph_from_json", "graph_goals", "graph_to_json", "read_graph_doc", "read_graph_json"]

FORMAT = "aislemind-graph/1"


def grid_fingerprint(grid: Any) -> dict[str, Any]:
    """What identifies the floor a graph was built on: shape, resolution, origin and a hash
    of the walkable cells."""
    return {
        "shape": list(grid.shape),
        "resolution": float(grid.resolution),
        "origin": [float(v) for v in grid.origin],
        "free_sha256": hashlib.sha256(np.packbits(grid.free).tobytes()).hexdigest(),
    }


_UNSAID: Any = object()  # graph_to_json's node_spacing not given (None says: no extra nodes)


def graph_to_json(graph: VoronoiGraph, distances: PathDistances, *, node_spacing: float | None = _UNSAID) -> dict[str, Any]:
    """``{"nodes": [{id, x, y, kind}], "edges": [{u, v, length, clearance, blocked, polyline}],
    "goal_distances": {goal_id: {node_id: metres or null}}, ...}`` (node ids as JSON keys are
    strings).

    ``blocked`` is :attr:`PathDistances.blocked`: the edges the robots of the last
    update cut, by that object's rule (its ``robot_radius`` and ``worker_width``).
    ``format``, ``map`` (the floor's fingerprint), ``goals`` (as placed) and ``exact``
    (full-precision node positions, edge lengths and clearances) let
    :func:`graph_from_json` rebuild the very graph on the same map. ``node_spacing``, the
    metres the graph was built with (None: no extra nodes), is written when given, so that a
    reader can tell a graph built otherwise than it would build its own.
    """
    m = distances.matrix
    spacing = {} if node_spacing is _UNSAID else {"node_spacing": node_spacing}
    return {
        "format": FORMAT,
        "map": grid_fingerprint(graph.grid),
        **spacing,
        "nodes": [
            {"id": nid, "x": round(float(x), 4), "y": round(float(y), 4), "kind": kind}
            for nid, (x, y), kind in zip(graph.node_ids, graph.node_xy, graph.node_kind)
        ],
        "edges": [
            {
                "u": graph.node_ids[u],
                "v": graph.node_ids[v],
                "length": round(float(length), 4),
                "clearance": round(float(c), 4),
                "blocked": bool(b),
                "polyline": [[float(x), float(y)] for x, y in poly],
            }
            for (u, v), length, c, b, poly in zip(
                graph.edge_nodes, graph.edge_length, graph.edge_clearance, distances.blocked, graph.edge_polylines
            )
        ],
        "goals": [
            {"id": g.id, "x": g.x, "y": g.y, "added_at": g.added_at, "removed_at": g.removed_at, "node": int(n)}
            for g, n in zip(graph.goals, graph.goal_nodes)
        ],
        "exact": {
            "node_xy": [[float(x), float(y)] for x, y in graph.node_xy],
            "edge_length": [float(v) for v in graph.edge_length],
            "edge_clearance": [float(v) for v in graph.edge_clearance],
        },
        "goal_distances": {
            gid: {str(nid): (round(float(d), 4) if math.isfinite(d) else None) for nid, d in zip(graph.node_ids, m[:, j])}
            for j, gid in enumerate(graph.goal_ids)
        },
    }


def read_graph_json(path: str | Path, grid: Any) -> VoronoiGraph:
    """Read a graph written by ``aislemind graph -o`` for the map ``grid`` (see :func:`graph_from_json`)."""
    return graph_from_json(read_graph_doc(path), grid, str(path))


def read_graph_doc(path: str | Path) -> dict[str, Any]:
    """The JSON document of a graph file written by ``aislemind graph -o``.

    Read it once to take its goals (:func:`graph_goals`) before the floor the graph is
    rebuilt on (:func:`graph_from_json`); :func:`read_graph_json` does both in one step.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        The document, as :func:`graph_to_json` wrote it.

    Raises
    ------
    InputError
        The file cannot be read, is too large, is not JSON, or is not such a document.
    """
    from .._validation import MAX_YAML_BYTES, open_input

    path = Path(path)
    limit = 16 * MAX_YAML_BYTES
    with open_input(path, "graph file") as fh:
        try:
            raw = fh.read(limit + 1)
        except OSError as exc:
            raise InputError(f"{path}: cannot read graph file ({exc.strerror or exc})") from None
    if len(raw) > limit:
        raise InputError(f"{path}: graph file larger than {limit} bytes")
    try:
        doc = json.loads(raw.decode("utf-8-sig"))
    except (ValueError, RecursionError):
        raise InputError(f"{path}: not a graph JSON file (not JSON)") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{path}: not a graph written by 'aislemind graph -o' (format {FORMAT})")
    return doc


def graph_goals(doc: dict[str, Any], where: str = "graph") -> tuple[Goal, ...]:
    """The goals of a graph document, as they were placed when the graph was built.

    Parameters
    ----------
    doc : dict
        A :func:`read_graph_doc` document.
    where : str
        The document's name in error messages (its path).

    Returns
    -------
    tuple of Goal

    Raises
    ------
    InputError
        A damaged document (a goal without its fields).
    """
    try:
        goals = tuple(Goal(g["id"], g["x"], g["y"], g["added_at"], g["removed_at"]) for g in doc["goals"])
    except (KeyError, TypeError) as exc:
        raise InputError(f"{where}: damaged graph file ({type(exc).__name__}: {str(exc)[:80]})") from None
    seen: set[str] = set()
    for g in goals:
        if g.id in seen:  # two columns of one goal would split its probability
            raise InputError(f"{where}: damaged graph file (goal {g.id!r} twice)")
        seen.add(g.id)
    return goals


def graph_from_json(doc: Any, grid: Any, where: str = "graph") -> VoronoiGraph:
    """The :class:`VoronoiGraph` a :func:`graph_to_json` document describes, on ``grid``.

    Raises
    ------
    InputError
        Not such a document (an older one without ``format``, or damaged), or built for
        another floor (shape, resolution, origin or walkable cells differ: build the
        graph again, with the same map and floor options).
    """
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{where}: not a graph written by 'aislemind graph -o' (format {FORMAT})")
    if doc.get("map") != grid_fingerprint(grid):
        raise InputError(
            f"{where}: the graph was built on another floor than {grid.source} (shape, resolution, origin or "
            "walkable cells differ: build it again with the same map, --min-width, --min-area and --min-obstacle)"
        )
    try:
        nodes, edges, exact = doc["nodes"], doc["edges"], doc["exact"]
        ids = tuple(n["id"] for n in nodes)
        index = {nid: i for i, nid in enumerate(ids)}
        goals = graph_goals(doc, where)
        polys = []
        for e in edges:
            p = np.asarray(e["polyline"], float).reshape(-1, 2)
            p.setflags(write=False)
            polys.append(p)
        edge_nodes = np.array([(index[e["u"]], index[e["v"]]) for e in edges], dtype=np.intp).reshape(-1, 2)
        node_xy = np.asarray(exact["node_xy"], float).reshape(-1, 2)
        graph = VoronoiGraph(
            grid=grid,
            node_ids=ids,
            node_xy=node_xy,
            node_kind=tuple(str(n["kind"]) for n in nodes),
            edge_nodes=edge_nodes,
            edge_length=np.asarray(exact["edge_length"], float).reshape(-1),
            edge_clearance=np.asarray(exact["edge_clearance"], float).reshape(-1),
            edge_polylines=tuple(polys),
            goals=goals,
            goal_nodes=np.array([int(g["node"]) for g in doc["goals"]], dtype=np.intp),
            gvd=_gvd(grid, polys),
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(f"{where}: damaged graph file ({type(exc).__name__}: {str(exc)[:80]})") from None
    if len(node_xy) != len(ids) or len(graph.edge_length) != len(edges) or len(graph.goal_nodes) != len(goals):
        raise InputError(f"{where}: damaged graph file (array lengths disagree)")
    if len(set(ids)) != len(ids):
        raise InputError(f"{where}: damaged graph file (a node id twice)")
    bad = (graph.goal_nodes < 0) | (graph.goal_nodes >= len(ids))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"{where}: damaged graph file (goal {goals[k].id!r} names node {int(graph.goal_nodes[k])}, of {len(ids)})")
    return graph


def _gvd(grid: Any, polys: list[np.ndarray]) -> np.ndarray:
    gvd = np.zeros(grid.shape, dtype=bool)
    for p in polys:
        rc = grid.world_to_cell(p)
        ok = grid.contains(p)
        gvd[rc[ok, 0], rc[ok, 1]] = True
    return gvd
