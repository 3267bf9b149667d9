"""The ``aislemind`` command line: a thin layer over the library.

Input errors print one line ``aislemind: error: ...`` on stderr and exit 2;
warnings print ``aislemind: warning: ...`` and the command goes on.
"""

from __future__ import annotations

import json
import sys
import warnings
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Annotated, Iterator, Optional

import typer
from rich.console import Console

from ._errors import AislemindError, GoalError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Where is the warehouse worker going? Online intention estimation on a Voronoi graph.",
    pretty_exceptions_enable=False,
)
err = Console(stderr=True, highlight=False, soft_wrap=True)
out = Console(highlight=False, soft_wrap=True)


@contextmanager
def _user_errors() -> Iterator[None]:
    """One line for input errors and warnings; genuine bugs keep their traceback."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        except AislemindError as exc:
            _flush(caught)
            err.print(f"aislemind: error: {exc}", markup=False)
            raise typer.Exit(2) from None
        _flush(caught)


def _flush(caught: list[warnings.WarningMessage]) -> None:
    from ._warnings import AislemindWarning

    for w in caught:
        if issubclass(w.category, AislemindWarning):
            err.print(f"aislemind: warning: {w.message}", markup=False)
        elif not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning)):
            err.print(f"aislemind: warning: {w.category.__name__}: {w.message}", markup=False)
    caught.clear()


def builtin_goals(name: str) -> Path | None:
    """The goals file shipped with a built-in layout, if any."""
    p = resources.files("aislemind") / "data" / "goals" / f"{name}.yaml"
    return Path(str(p)) if p.is_file() else None


def resolve_goals(goals: str | None, map_source: str) -> Path | None:
    """Goals file from a path, a built-in name, or (when omitted) the built-in map's own goals."""
    if goals is None:
        return None if Path(map_source).exists() else builtin_goals(map_source)
    if Path(goals).exists():
        return Path(goals)
    b = builtin_goals(goals)
    if b is None:
        raise GoalError(f"{goals}: no such goals file, and not a built-in goal set")
    return b


MapOpt = Annotated[str, typer.Option("--map", "-m", help="ROS map YAML, layout YAML, or a built-in layout name.")]


@app.command()
def graph(
    map: MapOpt,
    output: Annotated[Path, typer.Option("-o", "--output", help="Graph JSON to write.")],
    goals: Annotated[Optional[str], typer.Option(help="Goals YAML (default: a built-in map's own goals).")] = None,
    robots: Annotated[Optional[Path], typer.Option(help="Robots JSON Lines file.")] = None,
    at: Annotated[float, typer.Option(help="Time in the robots file to take positions from, seconds.")] = 0.0,
    png: Annotated[Optional[Path], typer.Option(help="Also write a picture of the graph.")] = None,
    resolution: Annotated[Optional[float], typer.Option(help="Cell size for vector layouts, metres.")] = None,
    node_spacing: Annotated[Optional[float], typer.Option(help="Insert a node at least every this many metres.")] = None,
    prune: Annotated[str, typer.Option(help="Dead-end pruning: spurs, dead-ends or none.")] = "spurs",
    robot_radius: Annotated[float, typer.Option(help="Robot disc radius, metres.")] = 1.0,
    goal_tolerance: Annotated[float, typer.Option(help="How far a goal inside an obstacle may be moved, metres.")] = 0.5,
) -> None:
    """Build the Voronoi graph of a floorplan with path distances to the goals."""
    with _user_errors():
        from .graph import PathDistances, build_graph, load_goals
        from .io import graph_to_json, read_robots
        from .maps import load_map

        fp = load_map(map, resolution=resolution)
        goals_path = resolve_goals(goals, map)
        goal_list = load_goals(goals_path, fp.layout) if goals_path else ()
        g = build_graph(fp.grid, goal_list, prune_mode=prune, node_spacing=node_spacing, goal_tolerance=goal_tolerance)  # type: ignore[arg-type]
        dist = PathDistances(g, robot_radius=robot_radius)
        robot_xy = None
        if robots is not None:
            track, report = read_robots(robots)
            if report:
                err.print(f"aislemind: warning: {report.summary()}", markup=False)
            robot_xy = track.at(at)
            dist.update(robot_xy)
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(json.dumps(graph_to_json(g, dist)))
        n_blocked = int(dist.blocked.sum())
        out.print(
            f"graph: {g.n_nodes} nodes, {g.n_edges} edges, {g.cycle_rank()} independent cycles, "
            f"{len(g.goals)} goals, {n_blocked} edges cut by robots -> {output}",
            markup=False,
        )
        if png is not None:
            from .viz import save_graph_png

            png.parent.mkdir(parents=True, exist_ok=True)
            save_graph_png(g, png, robots=robot_xy, robot_radius=robot_radius, blocked=dist.blocked)
            out.print(f"picture -> {png}", markup=False)


@app.command()
def maps() -> None:
    """List the built-in layouts."""
    from .maps import builtin_maps

    for name, path in builtin_maps().items():
        has_goals = " (with goals)" if builtin_goals(name) else ""
        out.print(f"{name}{has_goals}  {path}", markup=False)


def main() -> None:  # pragma: no cover - console script entry
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
