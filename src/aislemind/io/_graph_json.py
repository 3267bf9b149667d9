"""The graph as JSON: nodes, edges (with what robots cut) and path distances to goals."""

from __future__ import annotations

import math
from typing import Any

from ..graph import PathDistances, VoronoiGraph

__all__ = ["graph_to_json"]


def graph_to_json(graph: VoronoiGraph, distances: PathDistances) -> dict[str, Any]:
    """``{"nodes": [{id, x, y, kind}], "edges": [{u, v, length, clearance, blocked}], "goal_distances":
    {goal_id: {node_id: metres or null}}}`` (node ids as JSON keys are strings).

    ``blocked`` is :attr:`PathDistances.blocked`: the edges the robots of the last
    update cut, by that object's rule (its ``robot_radius`` and ``worker_width``).
    """
    m = distances.matrix
    return {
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
            }
            for (u, v), length, c, b in zip(graph.edge_nodes, graph.edge_length, graph.edge_clearance, distances.blocked)
        ],
        "goal_distances": {
            gid: {str(nid): (round(float(d), 4) if math.isfinite(d) else None) for nid, d in zip(graph.node_ids, m[:, j])}
            for j, gid in enumerate(graph.goal_ids)
        },
    }
