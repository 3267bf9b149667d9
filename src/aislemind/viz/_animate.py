"""Animations of a run: the map with its Voronoi graph, goals, robots, the worker and live probabilities.

Written as a GIF with matplotlib's PillowWriter. Left: the floorplan (metres),
the Voronoi graph, goals as stars in their colours, robots as discs of the
model's radius, the worker (a dot with an arrow for the head's direction) and
its trail. Right: the current probability of each goal, of *unknown* and of
*irrational*, the estimator's state and, when known, the truth.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError
from ._graph_plot import draw_map, goal_color
from ._timeline import IRRATIONAL_COLOR, UNKNOWN_COLOR, EstimateSeries

if TYPE_CHECKING:
    from ..graph import VoronoiGraph
    from ..io import RobotTrack

__all__ = ["load_simulation_dir", "save_animation"]


def save_animation(
    graph: VoronoiGraph,
    path: str | Path,
    *,
    t: NDArray[np.float64],
    xy: NDArray[np.float64],
    theta: NDArray[np.float64] | None = None,
    robots: RobotTrack | None = None,
    estimates: EstimateSeries | None = None,
    truth: Sequence[str] | None = None,
    robot_radius: float = 1.0,
    fps: float = 8.0,
    speedup: float = 2.0,
    trail: float = 15.0,
    title: str | None = None,
    dpi: int = 72,
    progress: Callable[[NDArray[np.float64]], Iterable[float]] | None = None,
) -> Path:
    """Write a GIF of a run.

    Parameters
    ----------
    graph : VoronoiGraph
        The map and goals to draw (goal colours follow ``graph.goals``).
    path : str or Path
    t : (n,) ndarray of float, seconds
    xy : (n, 2) ndarray of float, metres
    theta : (n,) ndarray of float, radians, optional
    robots : RobotTrack, optional
    estimates : EstimateSeries, optional
        Live probability bars; without them only the motion is shown.
    truth : sequence of str, optional
        The true intention per sample of ``t``.
    robot_radius : float
        Metres.
    fps : float
        Frames per second of the GIF.
    speedup : float
        Simulated seconds per second of GIF.
    trail : float
        Seconds of the worker's past shown as a trail.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.animation import PillowWriter
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    t = np.asarray(t, float)
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(t) == 0:
        raise InputError("nothing to animate: no poses")
    step = speedup / fps
    frame_times = np.arange(t[0], t[-1] + 1e-9, step)
    goal_ids = list(graph.goal_ids)
    colors = {g: goal_color(i) for i, g in enumerate(goal_ids)}

    xmin, xmax, ymin, ymax = graph.grid.view_extent()  # the mapped area, not a canvas of unknown space
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    map_w = 7.5
    fig = plt.figure(figsize=(map_w + 4.2, max(4.0, map_w * aspect + 1.2)), dpi=dpi)
    ax = fig.add_axes((0.06, 0.1, map_w / (map_w + 4.2) - 0.08, 0.8))
    bx = fig.add_axes((map_w / (map_w + 4.2) + 0.1, 0.25, 0.2, 0.6))

    draw_map(ax, graph.grid)
    is_link = np.array(
        [graph.node_kind[u] == "goal" or graph.node_kind[v] == "goal" for u, v in graph.edge_nodes], bool
    )
    polys = [p for p, k in zip(graph.edge_polylines, is_link, strict=True) if not k]
    ax.add_collection(LineCollection(polys, colors="#1f6fd1", linewidths=1.0, alpha=0.7, zorder=2))
    for i, (goal, node) in enumerate(zip(graph.goals, graph.goal_nodes, strict=True)):
        gx, gy = graph.node_xy[node]
        ax.scatter([gx], [gy], s=170, marker="*", color=goal_color(i), edgecolor="black", linewidth=0.6, zorder=6)
        ax.annotate(
            goal.id,
            (gx, gy),
            xytext=(6, 6),
            textcoords="offset points",
            fontsize=9,
            weight="bold",
            color=goal_color(i),
            zorder=7,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85},
        )
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    (trail_line,) = ax.plot([], [], color="#222222", lw=1.2, alpha=0.6, zorder=8)
    (worker_dot,) = ax.plot([], [], "o", color="#111111", ms=7, zorder=9)
    head = ax.quiver(
        [xy[0, 0]],
        [xy[0, 1]],
        [1.0],
        [0.0],
        color="#111111",
        scale=1.0,
        scale_units="xy",
        angles="xy",
        width=0.006,
        zorder=9,
    )
    n_rob = max((len(f) for f in robots.frames), default=0) if robots is not None else 0
    discs = [
        Circle((0, 0), robot_radius, facecolor="#ff7f0e", alpha=0.35, edgecolor="#c05000", zorder=5, visible=False)
        for _ in range(n_rob)
    ]
    for d in discs:
        ax.add_patch(d)
    handles = [
        Line2D([], [], color="#1f6fd1", lw=1.0, label="Voronoi graph"),
        Line2D([], [], ls="", marker="*", ms=11, color="#bbbbbb", markeredgecolor="black", label="goal"),
        Line2D([], [], ls="", marker="o", ms=7, color="#111111", label="worker (arrow: head)"),
    ]
    if n_rob:
        handles.append(
            Line2D(
                [], [], ls="", marker="o", ms=10, color="#ff7f0e", alpha=0.6, label=f"robot ({robot_radius:g} m disc)"
            )
        )
    ax.legend(
        handles=handles, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=len(handles), fontsize=8, frameon=False
    )
    clock = ax.text(
        0.99,
        0.98,
        "",
        transform=ax.transAxes,
        ha="right",
        va="top",
        fontsize=10,
        bbox={"boxstyle": "round", "fc": "white", "ec": "#888888", "alpha": 0.9},
        zorder=10,
    )
    if title:
        fig.suptitle(title, fontsize=11)

    # probability bars
    labels = [*goal_ids, "unknown", "irrational"]
    bar_colors = [colors[g] for g in goal_ids] + [UNKNOWN_COLOR, IRRATIONAL_COLOR]
    ypos = np.arange(len(labels))[::-1]
    bars = bx.barh(ypos, np.zeros(len(labels)), color=bar_colors, height=0.7)
    bx.set_yticks(ypos, labels, fontsize=9)
    bx.set_xlim(0, 1)
    bx.set_xlabel("probability")
    bx.set_title("estimate" if estimates is not None else "no estimates given", fontsize=10)
    bx.grid(True, axis="x", alpha=0.3)
    values = [bx.text(0.02, y, "", va="center", ha="left", fontsize=8, color="#333333") for y in ypos]
    status = bx.text(0.0, -0.2, "", transform=bx.transAxes, ha="left", va="top", fontsize=9)
    known = set(goal_ids)

    def sample(tf: float) -> int:
        return max(0, int(np.searchsorted(t, tf, side="right")) - 1)

    def draw(tf: float) -> None:
        i = sample(tf)
        lo = max(0, sample(tf - trail))
        trail_line.set_data(xy[lo : i + 1, 0], xy[lo : i + 1, 1])
        worker_dot.set_data([xy[i, 0]], [xy[i, 1]])
        th = float(theta[i]) if theta is not None else 0.0
        head.set_offsets([xy[i]])
        head.set_UVC([np.cos(th) * 1.2], [np.sin(th) * 1.2])
        pts = robots.at(tf) if robots is not None else np.zeros((0, 2))
        for k, d in enumerate(discs):
            if k < len(pts):
                d.center = tuple(pts[k])
                d.set_visible(True)
            else:
                d.set_visible(False)
        clock.set_text(f"t = {tf:5.1f} s")
        text = []
        if estimates is not None:
            j = estimates.at(tf)
            vals = np.zeros(len(labels))
            if j >= 0:
                pg = estimates.p_goals[j]
                col = {g: c for c, g in enumerate(estimates.goal_ids)}
                for m, g in enumerate(goal_ids):
                    v = pg[col[g]] if g in col else np.nan
                    vals[m] = 0.0 if not np.isfinite(v) else v
                vals[-2] = estimates.p_unknown[j]
                vals[-1] = estimates.p_irrational[j]
                text.append(f"estimate: {estimates.state[j]}")
            for b, v, label in zip(bars, vals, values, strict=True):
                b.set_width(v)
                label.set_text(f"{v:.2f}")
                # beside the bar, or inside it in white once the bar reaches the label's place
                inside = v + 0.02 > 0.86
                label.set_x(v - 0.12 if inside else v + 0.02)
                label.set_color("white" if inside else "#333333")
        if truth is not None:
            lab = truth[i]
            text.append(
                f"truth: {lab}"
                if lab in known or lab in ("standing", "wandering")
                else f"truth: to {lab} (no known goal)"
            )
        status.set_text("\n".join(text))

    path = Path(path)
    writer = PillowWriter(fps=fps)  # type: ignore[arg-type]  # matplotlib takes any positive number
    frames = frame_times if progress is None else progress(frame_times)
    with writer.saving(fig, str(path), dpi):
        for tf in frames:
            draw(float(tf))
            writer.grab_frame()
    plt.close(fig)
    return path


def load_simulation_dir(directory: str | Path, *, map_source: str | Path | None = None) -> dict:
    """Read what ``aislemind simulate`` wrote: the graph (map and goals), poses, robots, truth.

    Returns a dict with keys ``graph``, ``t``, ``xy``, ``theta``, ``robots``, ``truth``,
    ``robot_radius``, ``title``. The map comes from ``meta.yaml`` unless ``map_source``
    (a map file or built-in name) is given.

    Raises
    ------
    InputError
        A missing or unreadable file in the directory.
    """
    from .._errors import InputError
    from .._validation import read_yaml
    from ..graph import build_graph, load_goals
    from ..io import read_poses, read_robots
    from ..maps import load_map
    from ._timeline import read_truth_csv

    d = Path(directory)
    if not d.is_dir():
        raise InputError(f"{d}: not a directory (expected the output of 'aislemind simulate')")
    for name in ("poses.csv", "goals.yaml"):
        if not (d / name).is_file():
            raise InputError(f"{d}: no {name} here (expected the output of 'aislemind simulate')")
    meta: dict[str, Any] = {}
    if (d / "meta.yaml").is_file():
        meta = read_yaml(d / "meta.yaml", InputError) or {}
        if not isinstance(meta, dict):
            raise InputError(f"{d / 'meta.yaml'}: expected a mapping")
    src = map_source if map_source is not None else meta.get("warehouse")
    if src is None:
        raise InputError(f"{d}: no meta.yaml naming the warehouse; give the map explicitly")
    fp = load_map(src, resolution=meta.get("resolution") if map_source is None else None)
    graph = build_graph(fp.grid, load_goals(d / "goals.yaml", fp.layout))
    poses, _ = read_poses(d / "poses.csv")
    robots = read_robots(d / "robots.jsonl")[0] if (d / "robots.jsonl").is_file() else None
    truth = None
    if (d / "truth.csv").is_file():
        tt, labels = read_truth_csv(d / "truth.csv")
        if len(tt) == len(poses):
            truth = labels
    return {
        "graph": graph,
        "t": poses.t,
        "xy": np.column_stack([poses.x, poses.y]),
        "theta": poses.theta if poses.has_theta else None,
        "robots": robots,
        "truth": truth,
        "robot_radius": float(meta.get("robot_radius", 1.0)),
        "title": meta.get("scenario"),
    }
