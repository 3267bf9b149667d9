"""Pictures of the floorplan and its Voronoi graph."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..graph import VoronoiGraph

__all__ = ["draw_map", "draw_graph", "save_graph_png", "GOAL_COLORS"]

# goal colours: the paper's purple, brown, cyan, yellow first, then the tab10 cycle
GOAL_COLORS = ["#8e44ad", "#8b5a2b", "#17becf", "#e6b800", "#2ca02c", "#1f77b4", "#ff7f0e", "#e377c2", "#7f7f7f"]


def goal_color(i: int) -> str:
    return GOAL_COLORS[i % len(GOAL_COLORS)]


def draw_map(ax: Axes, grid: Any) -> None:
    """Obstacles dark grey, unknown light grey, floor white; axes in metres (the world
    frame: a map whose origin has a yaw is drawn rotated, under the graph's world
    coordinates). The axes are limited to the mapped area (:meth:`OccupancyGrid.view_extent`)."""
    from matplotlib.transforms import Affine2D

    img = np.ones(grid.shape + (3,))
    img[~grid.free] = (0.25, 0.25, 0.27)
    if grid.unknown is not None:
        img[grid.unknown] = (0.75, 0.75, 0.75)
    ox, oy, yaw = grid.origin
    rows, cols = grid.shape
    im = ax.imshow(img, origin="lower", extent=(ox, ox + cols * grid.resolution, oy, oy + rows * grid.resolution),
                   interpolation="nearest", zorder=0)
    if yaw:
        im.set_transform(Affine2D().rotate_around(ox, oy, yaw) + ax.transData)
    xmin, xmax, ymin, ymax = grid.view_extent()
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")


def draw_graph(
    ax: Axes,
    graph: VoronoiGraph,
    *,
    robots: ArrayLike | None = None,
    robot_radius: float = 1.0,
    blocked: ArrayLike | None = None,
    show_nodes: bool = True,
) -> None:
    """Draw the map, the Voronoi edges (cut ones dashed red), nodes, goals and robots."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    draw_map(ax, graph.grid)
    blocked_arr = np.zeros(graph.n_edges, bool) if blocked is None else np.asarray(blocked, bool)
    is_link = np.array([graph.node_kind[u] == "goal" or graph.node_kind[v] == "goal" for u, v in graph.edge_nodes], bool)
    polys = list(graph.edge_polylines)
    ok = ~blocked_arr & ~is_link
    ax.add_collection(LineCollection([p for p, k in zip(polys, ok) if k], colors="#1f6fd1", linewidths=1.6, zorder=2))
    ax.add_collection(LineCollection([p for p, k in zip(polys, is_link & ~blocked_arr) if k], colors="#1f6fd1", linewidths=1.0, linestyles=":", zorder=2))
    if blocked_arr.any():
        ax.add_collection(LineCollection([p for p, k in zip(polys, blocked_arr) if k], colors="#d62728", linewidths=2.0, linestyles="--", zorder=3))
    handles = [Line2D([], [], color="#1f6fd1", lw=1.6, label="Voronoi graph (GVD)"),
               Line2D([], [], color="#1f6fd1", lw=1.0, ls=":", label="goal link")]
    if show_nodes:
        kinds = np.array(graph.node_kind)
        for kind, marker, color, size, label in (
            ("junction", "o", "#0b3d91", 18, "junction"),
            ("end", "s", "#0b3d91", 14, "dead end"),
            ("waypoint", ".", "#5b8fd6", 10, "waypoint"),
            ("link", "D", "#0b3d91", 12, "goal link point"),
            ("loop", "o", "#0b3d91", 18, None),
        ):
            sel = kinds == kind
            if sel.any():
                ax.scatter(graph.node_xy[sel, 0], graph.node_xy[sel, 1], s=size, marker=marker, color=color, zorder=4, label=None)
                if label:
                    handles.append(Line2D([], [], ls="", marker=marker, color=color, label=label))
    for i, (goal, node) in enumerate(zip(graph.goals, graph.goal_nodes)):
        x, y = graph.node_xy[node]
        ax.scatter([x], [y], s=160, marker="*", color=goal_color(i), edgecolor="black", linewidth=0.6, zorder=6)
        ax.annotate(goal.id, (x, y), xytext=(6, 6), textcoords="offset points", fontsize=9, weight="bold",
                    color=goal_color(i), zorder=7,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    if graph.goals:
        handles.append(Line2D([], [], ls="", marker="*", markersize=11, color="#8e44ad", markeredgecolor="black", label="goal"))
    pts = np.zeros((0, 2)) if robots is None else np.asarray(robots, float).reshape(-1, 2)
    for p in pts:
        ax.add_patch(Circle((float(p[0]), float(p[1])), robot_radius, facecolor="#ff7f0e", alpha=0.35, edgecolor="#c05000", zorder=5))
        ax.scatter([p[0]], [p[1]], s=12, color="#c05000", zorder=5)
    if len(pts):
        handles.append(Line2D([], [], ls="", marker="o", markersize=9, color="#ff7f0e", alpha=0.6, label=f"robot ({robot_radius:g} m)"))
    if blocked_arr.any():
        handles.append(Line2D([], [], color="#d62728", lw=2, ls="--", label="cut by robot"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def save_graph_png(graph: VoronoiGraph, path: str | Path, *, title: str | None = None, **kwargs: Any) -> Path:
    """Write a picture of the graph (see :func:`draw_graph`) to ``path``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    xmin, xmax, ymin, ymax = graph.grid.view_extent()  # the mapped area, not a canvas of unknown space
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    width = 11.0
    fig, ax = plt.subplots(figsize=(width, max(3.5, min(12.0, width * 0.78 * aspect + 0.8))), dpi=110)
    draw_graph(ax, graph, **kwargs)
    ax.set_title(title or f"Voronoi graph: {graph.n_nodes} nodes, {graph.n_edges} edges, {len(graph.goals)} goals")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
