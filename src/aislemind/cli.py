"""The ``aislemind`` command line: a thin layer over the library.

Input errors print one line ``aislemind: error: ...`` on stderr and exit 2;
warnings print ``aislemind: warning: ...`` and the command goes on.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import re
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer
from rich.console import Console

from ._errors import AislemindError, GoalError, ParameterError

if TYPE_CHECKING:
    from .io import RobotStream, RobotTrack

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
        # not kept at all: nothing a user can act on, and a long serve would hold every one
        # (the embedded broker's unclosed sockets: 5 535 lines at a Ctrl-C after 3 000 connections)
        for quiet in (ResourceWarning, DeprecationWarning, PendingDeprecationWarning):
            warnings.filterwarnings("ignore", category=quiet)
        try:
            yield
        except AislemindError as exc:
            _flush(caught)
            err.print(f"aislemind: error: {_line(exc)}", markup=False)
            raise typer.Exit(2) from None
        _flush(caught)


def _line(message: object) -> str:
    """A message as one line of at most 1000 characters (a bad value can be huge)."""
    from ._validation import one_line

    return one_line(str(message), 1000)


def _flush(caught: list[warnings.WarningMessage]) -> None:
    from ._warnings import AislemindWarning

    for w in caught:
        if issubclass(w.category, AislemindWarning):
            err.print(f"aislemind: warning: {_line(w.message)}", markup=False)
        elif not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning)):
            err.print(f"aislemind: warning: {w.category.__name__}: {_line(w.message)}", markup=False)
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


@contextlib.contextmanager
def _goals_named(goals: str | None) -> Iterator[None]:
    """A goal refused while linking it (outside the map, deep in an obstacle) names the goals
    file it came from, as the file's own errors do."""
    try:
        yield
    except GoalError as exc:
        if goals is None or str(exc).startswith(str(goals)):
            raise
        raise GoalError(f"{goals}: {exc}") from None


MapOpt = Annotated[str, typer.Option("--map", "-m", help="ROS map YAML, layout YAML, or a built-in layout name.")]
MaxCellsOpt = Annotated[
    int | None,
    typer.Option(help="Refuse maps of more cells, before allocating (default: $AISLEMIND_MAX_CELLS or 40000000, about 4 GB).", min=1),
]
MinWidthOpt = Annotated[float, typer.Option(help="Drop free regions narrower than this everywhere, metres (0: keep all).")]
MinAreaOpt = Annotated[float, typer.Option(help="Drop free regions smaller than this, square metres (0: keep all); a goal's region is kept.")]
MinObstacleOpt = Annotated[
    float, typer.Option(help="Clear obstacle (and unknown) specks smaller than this from the floor, square metres (0: keep all).")
]
PruneOpt = Annotated[str, typer.Option(help="Dead-end pruning: spurs, dead-ends or none.")]
_PRUNE_MODES = ("spurs", "dead-ends", "none")


def _input_files(map_source: str | None, *others: object) -> list[Path]:
    """Every file a command reads that exists: the map, the image a ROS map YAML names, and
    ``others`` (goals, parameters, poses, robots, ...), for :func:`prepare_output` to refuse an
    output that would overwrite one of them."""
    out: list[Path] = []
    if map_source is not None and Path(map_source).is_file():
        m = Path(map_source)
        out.append(m)
        if m.suffix.lower() in (".yaml", ".yml"):
            from ._validation import read_yaml

            try:  # with read_yaml's limits: a hostile file is refused by load_map, not expanded here
                doc = read_yaml(m, AislemindError)
            except AislemindError:  # a map YAML that does not parse: load_map names what is wrong
                doc = None
            image = doc.get("image") if isinstance(doc, dict) else None
            if isinstance(image, str) and image:
                out.append(m.parent / image)
    out += [Path(str(o)) for o in others if o is not None and Path(str(o)).is_file()]
    return out


def _check_prune(prune: str) -> None:
    from ._errors import ParameterError

    if prune not in _PRUNE_MODES:
        raise ParameterError(f"--prune must be {', '.join(_PRUNE_MODES[:-1])} or {_PRUNE_MODES[-1]} (got {prune!r})")
GoalTolOpt = Annotated[float, typer.Option(help="How far a goal inside an obstacle may be moved, metres.")]


def _walkable(grid: Any, goal_list: Any, min_width: float, min_area: float, min_obstacle: float) -> Any:
    """The map's walkable floor (specks and slivers dropped, obstacle specks cleared), said on
    stdout when something was."""
    from ._validation import check_number
    from .maps import walkable_floor

    check_number("--min-width", min_width, lo=0, error=ParameterError)
    check_number("--min-area", min_area, lo=0, error=ParameterError)
    check_number("--min-obstacle", min_obstacle, lo=0, error=ParameterError)
    floor_grid, floor = walkable_floor(grid, min_width=min_width, min_area=min_area, goals=goal_list, min_obstacle=min_obstacle)
    if floor.dropped or floor.specks:
        out.print(floor.summary(), markup=False)
    return floor_grid


@app.command()
def graph(
    map: MapOpt,
    output: Annotated[Path, typer.Option("-o", "--output", help="Graph JSON to write.")],
    goals: Annotated[str | None, typer.Option(help="Goals YAML (default: a built-in map's own goals).")] = None,
    robots: Annotated[Path | None, typer.Option(help="Robots JSON Lines file.")] = None,
    at: Annotated[float, typer.Option(help="Time in the robots file to take positions from, seconds.")] = 0.0,
    png: Annotated[Path | None, typer.Option(help="Also write a picture of the graph.")] = None,
    resolution: Annotated[float | None, typer.Option(help="Cell size for vector layouts, metres.")] = None,
    node_spacing: Annotated[
        float | None,
        typer.Option(help="Insert a node at least every this many metres (default: 1 m, the default parameters', as estimate builds it; 0: none, the paper's)."),
    ] = None,
    prune: PruneOpt = "spurs",
    robot_radius: Annotated[float, typer.Option(help="Robot disc radius, metres.")] = 1.0,
    worker_width: Annotated[float, typer.Option(help="Robots cut only where they leave less free width beside them, metres.")] = 0.6,
    goal_tolerance: GoalTolOpt = 0.5,
    max_cells: MaxCellsOpt = None,
    min_width: MinWidthOpt = 0.4,
    min_area: MinAreaOpt = 1.0,
    min_obstacle: MinObstacleOpt = 0.01,
) -> None:
    """Build the Voronoi graph of a floorplan with path distances to the goals."""
    with _user_errors():
        from ._validation import check_number, prepare_output, write_text
        from .estimation import PRESETS
        from .graph import PathDistances, build_graph, load_goals
        from .io import RobotStream, graph_to_json
        from .maps import load_map

        check_number("--at", at, error=ParameterError)
        _check_prune(prune)
        v: float | None
        for name, v in (("--goal-tolerance", goal_tolerance), ("--robot-radius", robot_radius), ("--worker-width", worker_width)):
            check_number(name, v, lo=0, error=ParameterError)
        check_number("--node-spacing", node_spacing, lo=0, error=ParameterError)
        check_number("--resolution", resolution, lo=0, lo_open=True, error=ParameterError)
        reads = _input_files(map, resolve_goals(goals, map), robots)
        prepare_output(output, *reads, what="graph")
        if png is not None:
            from ._validation import prepare_picture

            prepare_picture(png, *reads, what="picture")
        fp = load_map(map, resolution=resolution, max_cells=max_cells)
        goals_path = resolve_goals(goals, map)
        goal_list = load_goals(goals_path, fp.layout) if goals_path else ()
        with _goals_named(goals):
            grid = _walkable(fp.grid, goal_list, min_width, min_area, min_obstacle)
            # the default parameters' spacing unless told: a graph reused by estimate --graph then
            # gives the estimates estimate builds its own graph for (it held no extra nodes until
            # 25 Dec, and its estimates with robots differed in 146 of 238 rows of lab-1)
            spacing = PRESETS["default"].node_spacing if node_spacing is None else (node_spacing or None)
            g = build_graph(grid, goal_list, prune_mode=prune, node_spacing=spacing, goal_tolerance=goal_tolerance)  # type: ignore[arg-type]
        dist = PathDistances(g, robot_radius=robot_radius, worker_width=worker_width)
        robot_xy = None
        if robots is None and at != 0.0:
            err.print(f"aislemind: warning: --at {at:g} is not used: it picks a time in --robots, and none was given", markup=False)
        if robots is not None:
            with RobotStream(robots) as track:  # read up to --at only
                robot_xy = track.at(at)
                if track.frame_index(at) < 0:
                    first = track.next_time
                    why = f"before its first frame (t = {first:g} s)" if first is not None else "a file without a frame"
                    err.print(f"aislemind: warning: {robots.name}: --at {at:g} s is {why}: no robots", markup=False)
                elif track.next_time is None and track.frame_time is not None and at > track.frame_time + 60.0:
                    err.print(
                        f"aislemind: warning: {robots.name}: --at {at:g} s is long after its last frame "
                        f"(t = {track.frame_time:g} s): the robots of that frame are taken",
                        markup=False,
                    )
            if track.report:
                err.print(f"aislemind: warning: {track.report.summary()}", markup=False)
            dist.update(robot_xy)
        write_text(output, json.dumps(graph_to_json(g, dist, node_spacing=spacing)), "graph")
        n_blocked = int(dist.blocked.sum())
        out.print(
            f"graph: {g.n_nodes} nodes, {g.n_edges} edges, {g.cycle_rank()} independent cycles, "
            f"{len(g.goals)} goals, {n_blocked} edges cut by robots -> {output}",
            markup=False,
        )
        if png is not None:
            from ._validation import saving
            from .viz import save_graph_png

            with saving(png):
                save_graph_png(g, png, robots=robot_xy, robot_radius=robot_radius, blocked=dist.blocked)
            out.print(f"picture -> {png}", markup=False)


@app.command()
def estimate(
    output: Annotated[Path, typer.Option("-o", "--output", help="Estimates to write: .csv or .jsonl (one per person for people_msgs: OUT-NAME.csv).")],
    map: Annotated[str | None, typer.Option("--map", "-m", help="ROS map YAML, layout YAML, or a built-in layout name (or --map-topic).")] = None,
    poses: Annotated[Path | None, typer.Option(help="Poses CSV with header t,x,y[,theta] (s, m, rad).")] = None,
    goals: Annotated[str | None, typer.Option(help="Goals YAML (default: a built-in map's own goals).")] = None,
    robots: Annotated[Path | None, typer.Option(help="Robots JSON Lines file.")] = None,
    params: Annotated[Path | None, typer.Option(help="Parameters YAML (preset: NAME, and overrides).")] = None,
    preset: Annotated[str, typer.Option(help="Parameter preset: default, paper, paper-euclidean or geodesic (aislemind 0.1).")] = "default",
    resolution: Annotated[float | None, typer.Option(help="Cell size for vector layouts, metres.")] = None,
    bag: Annotated[Path | None, typer.Option(help="ROS bag instead of --poses / --robots: rosbag2 directory or file (sqlite3, MCAP) or ROS 1 .bag.")] = None,
    pose_topic: Annotated[str | None, typer.Option(help="Bag topic of the worker poses (PoseStamped, PoseWithCovarianceStamped, Odometry or people_msgs/People).")] = None,
    robots_topic: Annotated[list[str] | None, typer.Option(help="Bag topic of robot positions (Odometry / PoseStamped per robot, or PoseArray); repeatable.")] = None,
    map_topic: Annotated[str | None, typer.Option(help="Bag topic of a nav_msgs/OccupancyGrid floorplan (when no --map).")] = None,
    graph_file: Annotated[Path | None, typer.Option("--graph", help="Graph JSON from 'aislemind graph -o' on the same map: built once, reused (its goals too).")] = None,
    max_cells: MaxCellsOpt = None,
    prune: PruneOpt = "spurs",
    goal_tolerance: GoalTolOpt = 0.5,
    min_width: MinWidthOpt = 0.4,
    min_area: MinAreaOpt = 1.0,
    min_obstacle: MinObstacleOpt = 0.01,
    node_spacing: Annotated[
        float | None,
        typer.Option(help="Insert a graph node at least every this many metres (default: the parameters' node_spacing, 1 m; the paper's none)."),
    ] = None,
) -> None:
    """Estimate the worker's intention at every update of a pose file or a ROS bag."""
    with _user_errors():
        from ._errors import MapError, ParameterError
        from .estimation import Estimator, Params
        from .graph import build_graph, load_goals
        from .io import EstimateWriter, RobotStream, read_poses
        from .maps import load_map

        base = Params.preset(preset)
        prm = Params.from_yaml(params, base) if params is not None else base
        if preset != "default" and prm.name != base.name:
            raise ParameterError(f"{params}: preset: {prm.name} there and --preset {preset} here: give one")
        from ._validation import check_number, prepare_output

        check_number("--resolution", resolution, lo=0, lo_open=True, error=ParameterError)
        check_number("--goal-tolerance", goal_tolerance, lo=0, error=ParameterError)
        check_number("--node-spacing", node_spacing, lo=0, lo_open=True, error=ParameterError)
        if graph_file is not None and (prune != "spurs" or goal_tolerance != 0.5):
            raise ParameterError("--graph holds its nodes and goals as built: give --prune / --goal-tolerance or --graph, not both")
        if node_spacing is not None:
            if graph_file is not None:
                raise ParameterError("--graph holds its nodes: give --node-spacing or --graph, not both")
            prm = prm.replace(node_spacing=node_spacing)
        _check_prune(prune)
        prepare_output(output, *_input_files(map, resolve_goals(goals, map or ""), params, poses, robots, bag, graph_file), what="estimates")
        track: RobotTrack | RobotStream | None
        sets, reports, track, grid = {}, [], None, None
        if bag is not None:
            from .io import read_bag

            if poses is not None or robots is not None:
                raise ParameterError("--bag replaces --poses and --robots (use --pose-topic, --robots-topic)")
            if map is not None and map_topic is not None:
                raise ParameterError("give --map or --map-topic, not both")
            data = read_bag(bag, pose_topic or "", robots_topic or (), map_topic, max_cells=max_cells)
            sets, track, grid = data.workers, data.robots, data.grid
            reports.append(data.report)
        elif poses is None:
            raise ParameterError("give --poses POSES.csv or --bag BAG --pose-topic TOPIC")
        if map is None and grid is None:
            raise MapError("no floorplan: give --map (or --map-topic with --bag)")
        if poses is not None:  # read before the graph is built: a bad file is refused at once
            pose_data, pose_report = read_poses(poses)
            if len(pose_data) == 0:
                err.print(f"aislemind: warning: {poses}: no poses (the file has a header and no rows that could be read)", markup=False)
            sets, reports = {poses.name: pose_data}, [pose_report]
            if robots is not None:
                track = RobotStream(robots)  # read in step with the poses: bounded memory
                reports.append(track.report)  # complete once the poses are done: printed after them
        fp = load_map(map, resolution=resolution, max_cells=max_cells) if map is not None else None
        if graph_file is not None:
            from .io import graph_from_json, graph_goals, read_graph_doc

            if goals is not None:
                raise ParameterError("--graph holds its goals: give --goals or --graph, not both")
            graph_doc = read_graph_doc(graph_file)
            built = graph_doc.get("node_spacing", prm.node_spacing)  # (a file that does not say: not compared)
            if built != prm.node_spacing:
                def _m(v: object) -> str:
                    return "none" if v is None else f"{v:g} m" if isinstance(v, (int, float)) else repr(v)

                err.print(
                    f"aislemind: warning: {graph_file.name} was built with node spacing {_m(built)}, the parameters "
                    f"({prm.name}) have {_m(prm.node_spacing)}: its nodes are used as built, so the estimates differ from "
                    "a graph built here (aislemind graph --node-spacing)",
                    markup=False,
                )
            goal_list = graph_goals(graph_doc, str(graph_file))
            floor = _walkable(fp.grid if fp is not None else grid, goal_list, min_width, min_area, min_obstacle)  # as graph built it
            g = graph_from_json(graph_doc, floor, str(graph_file))
        else:
            goals_path = resolve_goals(goals, map if map is not None else "")
            if goals_path is None:
                raise GoalError(f"{map or map_topic}: no goals given (use --goals GOALS.yaml)")
            goal_list = load_goals(goals_path, fp.layout if fp is not None else None)
            with _goals_named(goals):
                floor = _walkable(fp.grid if fp is not None else grid, goal_list, min_width, min_area, min_obstacle)  # as graph builds it
                g = build_graph(floor, goal_list, node_spacing=prm.node_spacing, prune_mode=prune, goal_tolerance=goal_tolerance)  # type: ignore[arg-type]
        per_person = bag is not None and data.people
        # the robots' first frame (a file that starts later than the poses, another clock: warned)
        robots_from = None
        if isinstance(track, RobotStream):
            robots_from = track.next_time
        elif track is not None and len(track):
            robots_from = float(track.times[0])
        for name, pose_data in sets.items():
            dest = output.with_name(f"{output.stem}-{_file_safe(name)}{output.suffix}") if per_person else output
            est = Estimator(g, prm)
            frame = -2
            quiet = 0  # poses taken that did not trigger an update
            early = 0  # poses before the robots' first frame (estimated without robots)
            with EstimateWriter(dest, [gl.id for gl in g.goals]) as writer:
                for t, x, y, th in _progress(pose_data.rows(), len(pose_data), "estimating"):
                    rob = None
                    if track is not None:
                        k = track.frame_index(t) if np.isfinite(t) else frame
                        early += k < 0
                        if k != frame:
                            frame, rob = k, track.at(t)
                    if rob is not None:
                        est.update_robots(rob)  # (what it counts is no pose skipped)
                    before = est.report.total
                    e = est.update(t, x, y, th)
                    if e is not None:
                        writer.write(e)
                    elif est.report.total == before:
                        quiet += 1
            est.report.source = name
            # a robots file that starts a moment after the poses is normal; one that starts more
            # than a second after them (or has no frame) leaves those poses without robots
            late = robots_from is None or (len(pose_data) and robots_from > float(np.nanmin(pose_data.t)) + 1.0)
            if early and track is not None and late:
                when = f"its first frame (t = {robots_from:g} s)" if robots_from is not None else "any frame (it has none)"
                source = robots.name if robots is not None else "the robots topic"
                clock = " (do the two files share a clock?)" if robots is not None else ""
                err.print(
                    f"aislemind: warning: {source}: {early} of {len(pose_data)} poses come before {when}: "
                    f"estimated without robots{clock}",
                    markup=False,
                )
            span = float(np.nanmax(pose_data.t) - np.nanmin(pose_data.t)) if len(pose_data) else 0.0
            second = track.next_time if isinstance(track, RobotStream) and frame == 0 else None
            if second is not None and span >= 5.0 and second - float(np.nanmin(pose_data.t)) > 10.0 * span:
                # every pose in the first frame, the next one far beyond: robots that never moved
                # while the worker walked, as robot times in milliseconds make them
                err.print(
                    f"aislemind: warning: {robots.name if robots is not None else 'the robots topic'}: the robots' "
                    f"second frame (t = {second:g} s) comes long after the last pose (t = {float(np.nanmax(pose_data.t)):g} s): "
                    "the robots stood at their first positions throughout (are its times in seconds?)",
                    markup=False,
                )
            for rep in (*reports, est.report):
                if rep:
                    err.print(f"aislemind: warning: {rep.summary()}", markup=False)
            reports = []
            who = f"{name}: " if per_person else ""
            skipped = len(pose_data) - writer.count - quiet
            ms = est.params.min_step
            trigger = "same cell, no turn" if ms is None else f"moved under {ms:g} m, no turn"
            unread = pose_report.total if poses is not None else 0  # rows the reader already dropped
            not_read = f", {unread} row{'s' if unread != 1 else ''} of the file not read" if unread else ""
            out.print(
                f"estimate: {who}{len(pose_data)} poses: {writer.count} updates, {quiet} below the trigger "
                f"({trigger}), {skipped} skipped or re-referenced{not_read}{' (see the warnings)' if skipped or unread else ''} -> {dest}",
                markup=False,
            )


def _file_safe(name: str) -> str:
    """A person's name as part of a file name."""
    import re

    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "person"


def _progress(items, total: int, label: str, *, min_total: int = 2000, every: int = 200):
    """Iterate with a progress bar on a terminal (stderr), silently otherwise (piped, or
    fewer than ``min_total`` items); the bar moves every ``every`` items."""
    if not err.is_terminal or total < min_total:
        yield from items
        return
    from rich.progress import Progress

    with Progress(console=err, transient=True) as bar:
        task = bar.add_task(label, total=total)
        for i, item in enumerate(items):
            yield item
            if i % every == 0:
                bar.update(task, completed=i)


@app.command()
def simulate(
    scenario: Annotated[str, typer.Argument(help="Scenario YAML, or a built-in scenario name (lab-1, lab-2, large-known, ...).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Directory for poses.csv, robots.jsonl, goals.yaml, truth.csv.")],
    seed: Annotated[int | None, typer.Option(help="Random seed (default: the scenario's own).")] = None,
) -> None:
    """Run a digital-twin scenario: simulated worker poses with ground truth, robots and goals."""
    with _user_errors():
        from .twin import load_scenario, write_simulation
        from .twin import simulate as run

        sc = load_scenario(scenario)
        result = run(sc, rng=None if seed is None else np.random.default_rng(seed))
        paths = write_simulation(result, output)
        n_robots = len(result.robots.ids[0]) if len(result.robots) else 0
        out.print(
            f"simulate {sc.name}: {len(result)} poses over {result.t[-1]:.1f} s, {n_robots} robots, "
            f"{len(result.goals)} goals -> {output}/ ({', '.join(p.name for p in paths.values())})",
            markup=False,
        )


@app.command()
def plot(
    estimates: Annotated[Path, typer.Argument(help="Estimates CSV (t,state,p_<goal>...,p_unknown,p_irrational).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="PNG to write.")],
    truth: Annotated[Path | None, typer.Option(help="Truth CSV (t,truth) from 'aislemind simulate', shaded behind.")] = None,
    title: Annotated[str | None, typer.Option(help="Plot title.")] = None,
) -> None:
    """Plot estimated probabilities over time, one line per goal (paper style)."""
    with _user_errors():
        from ._validation import prepare_picture, saving
        from .viz import read_estimates_csv, read_truth_csv, save_timeline_png

        prepare_picture(output, estimates, truth, what="plot")
        series = read_estimates_csv(estimates)
        tr = read_truth_csv(truth) if truth is not None else None
        with saving(output, "plot"):
            save_timeline_png(series, output, truth=tr, title=title)
        out.print(f"plot: {len(series)} estimates, {len(series.goal_ids)} goals -> {output}", markup=False)


@app.command()
def render(
    simdir: Annotated[Path, typer.Argument(help="Directory written by 'aislemind simulate'.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="GIF to write.")],
    estimates: Annotated[Path | None, typer.Option(help="Estimates CSV for live probability bars.")] = None,
    map: Annotated[str | None, typer.Option("--map", "-m", help="Map to draw (default: the one named in SIMDIR/meta.yaml).")] = None,
    fps: Annotated[float, typer.Option(help="Frames per second of the GIF.")] = 8.0,
    speedup: Annotated[float, typer.Option(help="Simulated seconds per second of GIF.")] = 2.0,
) -> None:
    """Animate a simulated run: map, Voronoi graph, goals, robots, the worker's trail, live probabilities."""
    with _user_errors():
        from ._validation import prepare_picture, saving
        from .viz import load_simulation_dir, read_estimates_csv, save_animation

        prepare_picture(output, estimates, what="animation", animated=True)
        run = load_simulation_dir(simdir, map_source=map)
        series = read_estimates_csv(estimates) if estimates is not None else None
        graph_ = run.pop("graph")
        title_ = run.pop("title")
        with saving(output, "animation"):
            save_animation(
                graph_, output, estimates=series, title=title_, fps=fps, speedup=speedup,
                progress=lambda frames: _progress(frames, len(frames), "rendering", min_total=1, every=1), **run,
            )
        out.print(f"render: {len(run['t'])} poses -> {output}", markup=False)


@app.command()
def demo(
    output: Annotated[Path, typer.Option("-o", "--output", help="Directory for the demo's files.")] = Path("aislemind-demo"),
    scenario: Annotated[str, typer.Option(help="Scenario to run (built-in name or file).")] = "lab-1",
) -> None:
    """Simulate the paper's lab experiment, estimate the worker's intention, plot and animate it."""
    with _user_errors():
        from .io import EstimateWriter
        from .twin import estimator_graph, load_scenario, replay_estimator, write_simulation
        from .twin import simulate as run_sim
        from .viz import read_truth_csv, save_animation, save_timeline_png, series_from_estimates

        sc = load_scenario(scenario)
        result = run_sim(sc)
        paths = write_simulation(result, output)
        g = estimator_graph(result)
        ests = replay_estimator(result, graph=g)
        est_path = output / "estimates.csv"
        with EstimateWriter(est_path, list(g.goal_ids)) as writer:
            for e in ests:
                writer.write(e)
        series = series_from_estimates(ests, g.goal_ids)
        plot_path = save_timeline_png(
            series, output / "probabilities.png", truth=read_truth_csv(paths["truth"]),
            title=f"{sc.name}: estimated intention (lines) and the truth (shaded)",
        )
        gif_path = output / "animation.gif"
        save_animation(g, gif_path, t=result.t, xy=result.xy, theta=result.theta, robots=result.robots,
                       estimates=series, truth=result.truth, robot_radius=sc.robot_radius, title=sc.name)
        out.print(f"demo {sc.name}: {len(result)} poses, {len(ests)} estimator updates", markup=False)
        for label, p in (
            ("simulated poses", paths["poses"]), ("robots", paths["robots"]), ("goals", paths["goals"]),
            ("truth", paths["truth"]), ("estimates", est_path), ("probability plot", plot_path), ("animation", gif_path),
        ):
            out.print(f"  {label:17s} {p}", markup=False)


@app.command()
def evaluate(
    output: Annotated[Path, typer.Option("-o", "--output", help="Directory for the table (.md), the CSVs and the plot.")],
    thor: Annotated[Path | None, typer.Option(help="THÖR folder (default: ../shared/data/thor next to the repository, if there).")] = None,
    no_thor: Annotated[bool, typer.Option("--no-thor", help="Skip the THÖR walks.")] = False,
    split: Annotated[str, typer.Option(help="Simulated legs: train, test (held out) or all.")] = "test",
    quick: Annotated[bool, typer.Option(help="A tiny suite (one seed per world and behaviour) for smoke tests.")] = False,
    workers: Annotated[int | None, typer.Option(help="Local processes (default: all cores).")] = None,
    cluster: Annotated[str | None, typer.Option(help="Dask scheduler address, e.g. tcp://host:8786 (needs the 'eval' extra).")] = None,
    resolution: Annotated[float, typer.Option(help="Map cell size of the simulated warehouses, metres.")] = 0.05,
    no_heldout: Annotated[bool, typer.Option("--no-heldout", help="Skip the held-out worlds (twin workers and JuPedSim walks).")] = False,
    no_jupedsim: Annotated[bool, typer.Option("--no-jupedsim", help="Skip the JuPedSim walks.")] = False,
) -> None:
    """Benchmark the estimator, the paper's model and the baselines.

    Data sets: held-out worlds that no selection step saw, walked by the twin's workers
    and by JuPedSim pedestrians (needs the 'jps' extra); the training worlds' held-out
    seeds (``--split``); THÖR real walks.
    """
    with _user_errors():
        from ._errors import InputError, ParameterError
        from .evaluation import (
            evaluate_methods,
            standard_methods,
            suite_legs,
            suite_world,
            summary_markdown,
            thor_setup,
            write_evaluation_report,
        )

        if split not in ("train", "test", "all"):
            raise ParameterError(f"--split must be train, test or all (got {split!r})")
        if workers is not None and workers < 1:
            raise ParameterError(f"--workers must be at least 1 (got {workers})")
        if not (np.isfinite(resolution) and 0.01 <= resolution <= 0.2):
            raise ParameterError(f"--resolution must be between 0.01 and 0.2 m (got {resolution})")
        if thor is not None and no_thor:
            raise ParameterError("give either --thor DIR or --no-thor, not both")
        if cluster is not None:
            try:
                import distributed  # noqa: F401
            except ImportError:
                raise ParameterError("--cluster needs dask.distributed: pip install 'aislemind[eval]'") from None
        notes: list[str] = []
        thor_dir = None
        if thor is not None:
            if not (thor / "map.yaml").is_file():
                raise InputError(f"{thor}: not a THÖR folder (no map.yaml)")
            thor_dir = thor
        elif not no_thor:
            here = Path(os.environ.get("AISLEMIND_THOR", Path(__file__).resolve().parents[2].parent / "shared" / "data" / "thor"))
            if (here / "map.yaml").is_file():
                thor_dir = here
            else:
                notes.append(f"THÖR skipped: no data at {here} (give --thor DIR)")
        for n in notes:
            err.print(f"aislemind: note: {n}", markup=False)

        def log(msg: str) -> None:
            err.print(f"  {msg}", markup=False)

        run: dict[str, Any] = {"workers": workers, "cluster": cluster}
        methods = standard_methods()
        sections = []
        chance: dict[str, float] = {}

        def simulated(name: str, legs: list) -> None:
            if not legs:
                return
            sections.append((name, legs, evaluate_methods(methods, legs, log=log, **run)))
            chance[name] = float(np.mean([1 / len(suite_world(leg.meta["world"], resolution).goals) for leg in legs]))

        if not no_heldout:
            from .evaluation import HELDOUT_WORLDS, heldout_legs

            err.print(f"simulating the held-out worlds ({', '.join(HELDOUT_WORLDS)}) ...", markup=False)
            simulated("held-out worlds, twin workers", heldout_legs(quick=quick, resolution=resolution))
            if not no_jupedsim:
                try:
                    import jupedsim  # noqa: F401
                except ImportError:
                    notes.append("JuPedSim walks skipped: jupedsim is not installed (pip install 'aislemind[jps]')")
                else:
                    from .evaluation import jupedsim_legs

                    err.print("JuPedSim walks in the held-out worlds ...", markup=False)
                    seeds = range(1) if quick else range(6)
                    simulated(
                        "held-out worlds, JuPedSim walks",
                        [leg for w in HELDOUT_WORLDS for leg in jupedsim_legs(w, seeds, resolution=resolution)],
                    )
        err.print(f"simulating the {'quick ' if quick else ''}suite ({split} split) ...", markup=False)
        sim_name = f"training worlds ({split} seeds)"
        simulated(sim_name, suite_legs(split, quick, resolution=resolution, workers=workers or os.cpu_count() or 1))
        if thor_dir is not None:
            err.print(f"THÖR walks from {thor_dir} ...", markup=False)
            t_legs, graph_for, t_notes, n_goals = thor_setup(thor_dir)
            sections.append(("THÖR real walks", t_legs, evaluate_methods(methods, t_legs, graph_for, log=log, **run)))
            chance["THÖR real walks"] = 1 / n_goals
            notes += t_notes

        cmd = "aislemind evaluate " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "aislemind evaluate"
        summary, files = write_evaluation_report(sections, chance, notes, output, cmd)
        out.print(summary_markdown([r for r in summary if r["dataset"] == sections[0][0]]), markup=False)
        out.print(
            f"evaluate: {sum(len(lg) for _, lg, _ in sections)} legs x {len(methods)} methods -> "
            f"{output}/ ({', '.join(f.name for f in files)})",
            markup=False,
        )


@app.command()
def maps() -> None:
    """List the built-in layouts."""
    from .maps import builtin_maps

    for name, path in builtin_maps().items():
        has_goals = " (with goals)" if builtin_goals(name) else ""
        out.print(f"{name}{has_goals}  {path}", markup=False)


@app.command()
def params(
    show: Annotated[str | None, typer.Option(help="Print this preset (default, paper, ...) as a --params YAML file to start from.")] = None,
) -> None:
    """List every key of --params with its default and meaning (units included), or print a preset as YAML."""
    with _user_errors():
        from .estimation import PRESETS, Params

        docs = _parameter_docs(Params.__doc__ or "")
        if show is not None:
            prm = Params.preset(show)
            out.print(f"# aislemind parameters: preset {show!r}; edit, then pass --params FILE", markup=False)
            out.print(f"preset: {show}", markup=False)
            for f in dataclasses.fields(Params):
                if f.name == "name":
                    continue
                first = docs.get(f.name, "").split(". ")[0].rstrip(".")
                out.print(f"{f.name}: {_yaml_value(getattr(prm, f.name))}  # {first}", markup=False)
            return
        out.print(f"Keys of a --params YAML file (presets: {', '.join(PRESETS)}; 'preset: NAME' picks the base):", markup=False)
        default = Params.preset("default")
        for f in dataclasses.fields(Params):
            if f.name == "name":
                continue
            out.print(f"\n{f.name} (default {_yaml_value(getattr(default, f.name))})", markup=False)
            out.print(f"    {docs.get(f.name, '(undocumented)')}", markup=False)


def _parameter_docs(doc: str) -> dict[str, str]:
    """Each entry of a numpydoc 'Parameters' section: name -> its text on one line."""
    import inspect
    import re

    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, str] = {}
    name = None
    inside = False
    for i, line in enumerate(lines):
        if line.strip() == "Parameters" and i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}:
            inside = True
            continue
        if not inside or set(line.strip()) == {"-"}:
            continue
        if line and not line.startswith(" "):
            if i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}:
                break  # the next section
            m = re.match(r"([A-Za-z_][A-Za-z0-9_]*(?:, *[A-Za-z_][A-Za-z0-9_]*)*) *:", line)
            name = m.group(1) if m else None
            if name:
                for n in name.split(","):
                    out[n.strip()] = ""
        elif name and line.strip():
            for n in name.split(","):
                out[n.strip()] = (out[n.strip()] + " " + line.strip()).strip()
    return out


def _yaml_value(v: object) -> str:
    import yaml

    return yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...").strip()


def _click_class(name: str) -> type[Exception]:
    """A click exception class as typer uses it (typer >= 0.2x vendors click)."""
    return next(c for c in typer.BadParameter.__mro__ if c.__name__ == name)


def _optional_values(argv: list[str], defaults: dict[str, str]) -> list[str]:
    """Options whose value may be left out (``--foxglove`` alone): the default is put in
    when the option is last or followed by another option."""
    out = []
    for i, a in enumerate(argv):
        out.append(a)
        if a in defaults and (i + 1 == len(argv) or argv[i + 1].startswith("-")):
            out.append(defaults[a])
    return out


def main(argv: list[str] | None = None) -> int:
    """The console script: click's own usage errors (an unknown option, a missing value)
    become one ``aislemind: error:`` line too, exit 2; no arguments print the help."""
    usage_error, click_exception = _click_class("UsageError"), _click_class("ClickException")
    argv = _optional_values(list(sys.argv[1:] if argv is None else argv), {"--foxglove": "127.0.0.1:8765"})
    try:
        rc = app(args=argv, prog_name="aislemind", standalone_mode=False)
    except usage_error as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":
            exc.show()  # type: ignore[attr-defined]
        else:
            hint = f" (see '{exc.ctx.command_path} --help')" if getattr(exc, "ctx", None) is not None else ""  # type: ignore[attr-defined]
            err.print(f"aislemind: error: {exc.format_message()}{hint}", markup=False)  # type: ignore[attr-defined]
        return exc.exit_code  # type: ignore[attr-defined]
    except click_exception as exc:
        err.print(f"aislemind: error: {exc.format_message()}", markup=False)  # type: ignore[attr-defined]
        return exc.exit_code  # type: ignore[attr-defined]
    except typer.Abort:
        err.print("aislemind: aborted", markup=False)
        return 130
    return rc if isinstance(rc, int) else 0


# ======================================================================================
# Live service (issue 9): serve, publish. MQTT libraries are imported inside the commands.
# ======================================================================================

BrokerOpt = Annotated[
    str | None,
    typer.Option(help="MQTT broker mqtt://HOST:PORT or mqtts://HOST:PORT (default: an embedded broker on 127.0.0.1)."),
]
SiteOpt = Annotated[str, typer.Option(help="Site name: our topics live under aislemind/v1/SITE/.")]
UserOpt = Annotated[str | None, typer.Option(help="MQTT username (the password is read from AISLEMIND_MQTT_PASSWORD).")]
ClientIdOpt = Annotated[str | None, typer.Option(help="MQTT client id (default: aislemind-<random>).")]
KeepaliveOpt = Annotated[int, typer.Option(help="MQTT keepalive, seconds.")]
CaOpt = Annotated[Path | None, typer.Option(help="CA bundle for mqtts:// (default: the system's).")]
InsecureOpt = Annotated[bool, typer.Option("--tls-insecure", help="mqtts:// without certificate checks (testing only).")]
HttpOpt = Annotated[str | None, typer.Option(help="Serve the dashboard and its API at HOST:PORT (loopback unless a token is given).")]
HttpTokenOpt = Annotated[str | None, typer.Option(help="Bearer token for the dashboard's API and WebSocket (default: AISLEMIND_HTTP_TOKEN).")]
HttpFpsOpt = Annotated[float, typer.Option(help="Dashboard live frames per second.")]


def _http_settings(http: str | None, token: str | None, fps: float, *, optional: bool = False) -> Any:
    """``--http`` as the dashboard's settings (None: no dashboard), its socket bound before anything
    starts; ``optional`` (live-demo): no dashboard without the web extra, any free port if this one is taken."""
    if http is None or http.lower() in ("off", "none", ""):
        return None
    from .service import listen, parse_http, web_available

    if not web_available():
        if optional:
            err.print("aislemind: warning: no dashboard: the web extra is not installed (pip install 'aislemind[web]')", markup=False)
            return None
        from ._errors import ParameterError

        raise ParameterError("--http needs the web extra: pip install 'aislemind[web]'")
    return listen(parse_http(http, token, fps), any_port=optional)


class _OneLine(logging.Formatter):
    """The service's log lines: ``aislemind: MESSAGE`` on one line each, whoever logs (a line
    break in a message, e.g. from a client's bytes, cannot forge a line of its own; a
    traceback is its last line and where it was raised), at most 1000 characters."""

    def __init__(self) -> None:
        super().__init__("aislemind: %(message)s")

    def formatException(self, ei) -> str:  # noqa: N802 - logging's name
        import traceback

        exc = ei[1]
        tb = traceback.extract_tb(ei[2])
        where = f" at {tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno}" if tb else ""
        return f"{type(exc).__name__}: {exc}{where}"

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record).replace("\r", "\\r").replace("\n", " | ")
        return _line(text)


_DIGITS = re.compile(r"\d+")


class _NoFlood(logging.Filter):
    """At most ``burst`` lines per ``window`` seconds of one kind (logger and message template),
    then one line saying how many more were left out: a client repeating a bad request, or a
    loop failing on every turn, cannot fill the disk."""

    def __init__(self, burst: int = 5, window: float = 10.0, kinds: int = 1000) -> None:
        super().__init__()
        self.burst, self.window, self.kinds = burst, window, kinds
        self._seen: dict[tuple[str, object], list[float]] = {}  # kind -> [window start, lines in it, left out]

    def filter(self, record: logging.LogRecord) -> bool:
        now = time.monotonic()
        msg = record.msg if isinstance(record.msg, str) else type(record.msg).__name__
        if not record.args:  # a line formatted before logging (amqtt's name the client's port): its numbers vary
            msg = _DIGITS.sub("#", msg)
        key = (record.name, msg)
        st = self._seen.get(key)
        if st is None or now - st[0] >= self.window:
            left_out = 0 if st is None else int(st[2])
            if len(self._seen) >= self.kinds:
                self._seen.clear()  # bounded: the oldest kinds forgotten together
            self._seen[key] = [now, 1, 0]
            if left_out:
                record.msg = f"{record.getMessage()} (and {left_out} more like it left out in {self.window:g} s)"
                record.args = ()
            return True
        st[1] += 1
        if st[1] <= self.burst:
            return True
        st[2] += 1
        return False


def _log_to_stderr(level: int) -> None:
    """Log lines as :class:`_OneLine` to stderr, rate-limited by :class:`_NoFlood`, once (serve, live-demo)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLine())
    handler.addFilter(_NoFlood())
    root = logging.getLogger()  # uvicorn's and the Foxglove bridge's loggers propagate here
    root.handlers[:] = [handler]
    root.setLevel(level)


async def _run_service(svc: Any, http_settings: Any, stop: Any) -> None:
    """``svc.run(stop)``, with the dashboard beside it on the same loop when ``http_settings`` is given."""
    if http_settings is None:
        await svc.run(stop)
        return
    from .service import serve_with_dashboard

    await serve_with_dashboard(svc, http_settings, stop, lambda url: err.print(f"aislemind: dashboard on {url}", markup=False))


async def _broker_or_embedded(stack: Any, settings: Any, client_id: str | None, keepalive: int) -> Any:
    """The broker to use: ``settings``, or (None) an embedded broker entered on ``stack``."""
    if settings is not None:
        return settings
    from .service import BrokerSettings, embedded_broker

    port = await stack.enter_async_context(embedded_broker())
    err.print(f"aislemind: embedded MQTT broker on mqtt://127.0.0.1:{port}", markup=False)
    return BrokerSettings(port=port, client_id=client_id, keepalive=keepalive)


def _broker_settings(url: str | None, username, client_id, keepalive, ca_file, insecure):
    """The broker to connect to, or None for the embedded one (its settings checked all the same)."""
    from .service import BrokerSettings

    if url is None:
        BrokerSettings(keepalive=keepalive)  # refuses a keepalive MQTT cannot carry
        return None
    return BrokerSettings.from_url(
        url, username=username, client_id=client_id, keepalive=keepalive,
        ca_file=None if ca_file is None else str(ca_file), insecure=insecure,
    )


@contextlib.contextmanager
def _broker_reached(b: Any) -> Iterator[None]:
    """A broker that cannot be reached (refused, unknown host, TLS, bad credentials) as one
    line naming it, not aiomqtt's traceback."""
    import aiomqtt

    from ._errors import ParameterError

    try:
        yield
    except aiomqtt.MqttError as exc:
        raise ParameterError(f"--broker {b.url}: cannot reach the broker ({_line(exc)})") from None


def _run_async(main_coro_factory) -> None:
    """Run ``main_coro_factory(stop)`` on a fresh loop; SIGINT / SIGTERM set ``stop``."""
    import asyncio
    import signal

    async def runner() -> None:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, stop.set)
            except (NotImplementedError, RuntimeError):  # pragma: no cover - not on the main thread / Windows
                pass
        await main_coro_factory(stop)

    asyncio.run(runner())


@app.command()
def serve(
    map: MapOpt,
    goals: Annotated[str | None, typer.Option(help="Starting goals YAML (default: a built-in map's own goals).")] = None,
    broker: BrokerOpt = None,
    site: SiteOpt = "default",
    map_id: Annotated[str | None, typer.Option(help="Refuse positions and poses whose mapId differs.")] = None,
    params: Annotated[Path | None, typer.Option(help="Parameters YAML (preset: NAME, and overrides).")] = None,
    preset: Annotated[str, typer.Option(help="Parameter preset: default, paper, paper-euclidean or geodesic (aislemind 0.1).")] = "default",
    vda_prefix: Annotated[list[str] | None, typer.Option(help="VDA 5050 topic prefix to read robots from (repeatable; default uagv/v2 and vda5050/v3).")] = None,
    manufacturer: Annotated[list[str] | None, typer.Option(help="Read only this VDA 5050 manufacturer's robots (repeatable; default: every robot on the broker).")] = None,
    robot_stale: Annotated[float, typer.Option(help="Seconds an OFFLINE / CONNECTIONBROKEN robot stays an obstacle.")] = 10.0,
    worker_timeout: Annotated[float, typer.Option(help="Seconds without a pose before a worker is dropped.")] = 30.0,
    max_workers: Annotated[int, typer.Option(help="Workers estimated at once; a new worker beyond is refused (counted).")] = 1000,
    max_robots: Annotated[int, typer.Option(help="Robots kept at once; a new robot beyond is refused (counted).")] = 1000,
    shard: Annotated[str, typer.Option(help="I/N: estimate only the workers whose id hashes into share I of N.")] = "1/1",
    corridor_width: Annotated[float, typer.Option(help="Corridor width round the predicted path, metres.")] = 1.2,
    stats_interval: Annotated[float, typer.Option(help="Seconds between service/stats messages.")] = 5.0,
    http: HttpOpt = None,
    http_token: HttpTokenOpt = None,
    http_fps: HttpFpsOpt = 5.0,
    username: UserOpt = None,
    client_id: ClientIdOpt = None,
    keepalive: KeepaliveOpt = 30,
    ca_file: CaOpt = None,
    tls_insecure: InsecureOpt = False,
    duration: Annotated[float | None, typer.Option(help="Stop cleanly after this many seconds (default: run until SIGINT/SIGTERM).")] = None,
    resolution: Annotated[float | None, typer.Option(help="Cell size for vector layouts, metres.")] = None,
    min_width: MinWidthOpt = 0.4,
    min_area: MinAreaOpt = 1.0,
    min_obstacle: MinObstacleOpt = 0.01,
    quiet: Annotated[bool, typer.Option(help="No log lines on stderr: only warnings, errors and the addresses served on (dashboard, Foxglove, embedded broker).")] = False,
    record: Annotated[str | None, typer.Option(help="Record every input message and intention to MCAP: FILE-0001.mcap, FILE-0002.mcap, ...")] = None,
    record_max_bytes: Annotated[int, typer.Option(help="Start the next recording file before one passes this size, bytes.")] = 256 * 1024 * 1024,
    record_keep: Annotated[int | None, typer.Option(help="Keep only the newest N recording files (default: all).")] = None,
    foxglove: Annotated[str | None, typer.Option(help="Serve a live Foxglove WebSocket on HOST:PORT (alone: 127.0.0.1:8765): map, graph, robots, workers, intentions.")] = None,
) -> None:
    """Estimate every worker's intention live: VDA 5050 robots and worker poses in over MQTT, intentions out."""
    with _user_errors():
        import logging

        from ._errors import ParameterError
        from .estimation import Params
        from .graph import load_goals
        from .maps import load_map
        from .service import DEFAULT_VDA_PREFIXES, Engine, EngineConfig, parse_shard

        _log_to_stderr(logging.WARNING if quiet else logging.INFO)
        if duration is not None and not duration > 0:
            raise ParameterError(f"--duration must be positive (got {duration})")
        cfg = EngineConfig(
            site=site, map_id=map_id, robot_stale=robot_stale, worker_timeout=worker_timeout, shard=parse_shard(shard),
            max_workers=max_workers, max_robots=max_robots,
            corridor_width=corridor_width, vda_prefixes=tuple(vda_prefix) if vda_prefix else DEFAULT_VDA_PREFIXES,
            manufacturers=tuple(manufacturer or ()),
        )
        base = Params.preset(preset)
        prm = Params.from_yaml(params, base) if params is not None else base
        # the connection settings and the recording's name before the floor and its graph are built
        settings = _broker_settings(broker, username, client_id, keepalive, ca_file, tls_insecure)
        http_settings = _http_settings(http, http_token, http_fps)
        if record is not None:
            from .service import Recorder

            Recorder.check_path(record)
        fp = load_map(map, resolution=resolution)
        goals_path = resolve_goals(goals, map)
        goal_list = load_goals(goals_path, fp.layout) if goals_path else ()
        # the floor as graph and estimate take it (specks and slivers dropped, obstacle specks cleared)
        floor = _walkable(fp.grid, goal_list, min_width, min_area, min_obstacle)
        engine = Engine(floor, goal_list, prm, cfg)

        async def main_(stop) -> None:
            import asyncio
            import contextlib

            from .service import Service

            async with contextlib.AsyncExitStack() as stack:
                if record is not None:
                    from .service import Recorder

                    rec = stack.enter_context(Recorder(record, engine, max_bytes=record_max_bytes, keep=record_keep))
                    if not quiet:
                        err.print(f"aislemind: recording to {rec.files[0]} (next files every {record_max_bytes} bytes)", markup=False)
                if foxglove is not None:
                    from .service import FoxgloveBridge, parse_host_port

                    fx = stack.enter_context(FoxgloveBridge(engine, *parse_host_port(foxglove)))
                    err.print(f"aislemind: Foxglove on {fx.url}" + ("" if fx.host in ("127.0.0.1", "localhost", "::1")
                              else " (no authentication: anyone who reaches this address sees the floor)"), markup=False)
                b = await _broker_or_embedded(stack, settings, client_id, keepalive)
                svc = Service(engine, b, stats_interval=stats_interval)
                if not quiet:
                    err.print(
                        f"aislemind: serving site {site!r} (shard {shard}) on {b.url}: {len(engine.goals)} goals, "
                        f"topics under aislemind/v1/{site}/", markup=False,
                    )
                if duration is not None:
                    asyncio.get_running_loop().call_later(duration, stop.set)
                await _run_service(svc, http_settings, stop)
                if svc.connections == 0:  # retried all along: say so, and not with success
                    from ._errors import ParameterError

                    n = svc.attempts
                    raise ParameterError(f"--broker {b.url}: never reached the broker ({n} attempt{'s' if n != 1 else ''})")
                st = engine.stats
                out.print(
                    f"serve: {sum(st.messages_in.values())} messages in, {st.intentions} intentions out, "
                    f"{sum(st.rejected.values())} rejected, {svc.reconnects} reconnects", markup=False,
                )

        _run_async(main_)


@app.command()
def publish(
    scenario: Annotated[str, typer.Argument(help="Scenario YAML, or a built-in scenario name (lab-1, lab-2, large-known, ...).")],
    broker: BrokerOpt = None,
    site: SiteOpt = "default",
    speed: Annotated[float, typer.Option(help="Times real time (0: as fast as possible).")] = 1.0,
    worker_id: Annotated[str, typer.Option(help="Worker id in the pose topics.")] = "w1",
    manufacturer: Annotated[str, typer.Option(help="VDA 5050 manufacturer of the twin's robots.")] = "twin",
    map_id: Annotated[str | None, typer.Option(help="mapId of every position (default: the scenario's warehouse).")] = None,
    start: Annotated[str | None, typer.Option(help="Wall-clock time of the run's t = 0, ISO 8601 UTC (default: now).")] = None,
    seed: Annotated[int | None, typer.Option(help="Random seed (default: the scenario's own).")] = None,
    username: UserOpt = None,
    client_id: ClientIdOpt = None,
    keepalive: KeepaliveOpt = 30,
    ca_file: CaOpt = None,
    tls_insecure: InsecureOpt = False,
) -> None:
    """Play a digital-twin scenario onto MQTT: robots as VDA 5050 2.1.0, the worker's poses and the truth."""
    with _user_errors():
        from ._errors import ParameterError
        from .service import plan_messages, start_time
        from .twin import load_scenario
        from .twin import simulate as run_sim

        if not (np.isfinite(speed) and speed >= 0):
            raise ParameterError(f"--speed must be a number >= 0 (got {speed})")
        from .service import MAX_ID, check_topic_level, good_id

        check_topic_level("--site", site)
        for option, value in (("--worker-id", worker_id), ("--manufacturer", manufacturer)):
            check_topic_level(option, value)
            if not good_id(value):  # the service refuses such an id as bad_id: every message lost
                raise ParameterError(f"{option} must be 1 to {MAX_ID} printable characters, not blank (got {_line(repr(value))})")
        settings = _broker_settings(broker, username, client_id, keepalive, ca_file, tls_insecure)
        sc = load_scenario(scenario)
        result = run_sim(sc, rng=None if seed is None else np.random.default_rng(seed))
        plan = plan_messages(result, site=site, worker_id=worker_id, manufacturer=manufacturer, map_id=map_id,
                             start_us=start_time(start))

        async def main_(stop) -> None:
            import asyncio
            import contextlib

            from .service import publish_run

            async with contextlib.AsyncExitStack() as stack:
                b = await _broker_or_embedded(stack, settings, client_id, keepalive)
                task = asyncio.create_task(publish_run(plan, b, speed=speed))
                stopper = asyncio.create_task(stop.wait())
                await asyncio.wait({task, stopper}, return_when=asyncio.FIRST_COMPLETED)
                stopper.cancel()
                if not task.done():
                    task.cancel()
                    out.print("publish: stopped", markup=False)
                    return
                with _broker_reached(b):
                    n = task.result()
                out.print(
                    f"publish {sc.name}: {n} messages ({len(result)} poses, {len(plan.robots)} robots) to {b.url}, "
                    f"site {site!r}", markup=False,
                )

        _run_async(main_)


@app.command("live-demo")
def live_demo(
    scenario: Annotated[str, typer.Argument(help="Scenario YAML, or a built-in scenario name.")] = "lab-1",
    broker: BrokerOpt = None,
    site: SiteOpt = "demo",
    speed: Annotated[float, typer.Option(help="Times real time (0: as fast as possible).")] = 1.0,
    http: Annotated[str, typer.Option(help="Dashboard at HOST:PORT ('off': none; a free port when 8080 is taken).")] = "127.0.0.1:8080",
    keep_open: Annotated[bool, typer.Option(help="After the run, keep the service and dashboard up until Ctrl-C.")] = False,
) -> None:
    """The whole live pipeline in one process: a broker (embedded by default), serve, the dashboard, and a twin run published onto it."""
    with _user_errors():
        import json as json_

        from ._errors import ParameterError
        from .service import Engine, EngineConfig, plan_messages
        from .twin import load_scenario
        from .twin import simulate as run_sim

        if not (np.isfinite(speed) and speed >= 0):
            raise ParameterError(f"--speed must be a number >= 0 (got {speed})")
        from .service import check_topic_level

        _log_to_stderr(logging.WARNING)
        check_topic_level("--site", site)
        sc = load_scenario(scenario)
        result = run_sim(sc)
        plan = plan_messages(result, site=site, manufacturer=f"{site}-twin")
        engine = Engine(sc.floorplan.grid, result.goals, config=EngineConfig(site=site))
        settings = None if broker is None else _broker_settings(broker, None, None, 30, None, False)
        http_settings = _http_settings(http, None, 5.0, optional=True)

        async def main_(stop) -> None:
            import asyncio
            import contextlib

            from .service import Service, make_client, parse_timestamp, publish_run

            async with contextlib.AsyncExitStack() as stack:
                b = await _broker_or_embedded(stack, settings, None, 30)
                svc = Service(engine, b, stats_interval=2.0)
                serve_task = asyncio.create_task(_run_service(svc, http_settings, stop))
                try:
                    with _broker_reached(b):
                        watch = await stack.enter_async_context(make_client(b))
                    await watch.subscribe(f"aislemind/v1/{site}/#")
                    truth = "-"
                    shown = -1.0
                    pub_task = None
                    async for m in watch.messages:
                        topic = m.topic.value
                        doc = json_.loads(m.payload) if m.payload else {}
                        if topic.endswith("/service") and doc.get("state") == "ONLINE" and pub_task is None:
                            pub_task = asyncio.create_task(publish_run(plan, b, speed=speed))
                        elif topic.endswith("/truth"):
                            truth = doc["truth"]
                        elif topic.endswith("/intention"):
                            pt = doc["poseTimestamp"]
                            sec = parse_timestamp(pt) / 1e6
                            if shown < 0 or abs(sec - shown) >= 1.0:
                                shown = sec
                                p = max([*doc["goals"].values(), doc["unknown"], doc["irrational"]])
                                out.print(f"{pt}  truth {truth:10s} estimate {doc['state']:10s} p={p:.2f}  "
                                          f"path {len(doc['predictedPath'])} points", markup=False)
                        if stop.is_set() or (pub_task is not None and pub_task.done()):
                            break
                    await asyncio.sleep(0.5)
                    if pub_task is not None and pub_task.done():
                        with _broker_reached(b):
                            pub_task.result()
                    if keep_open and http_settings is not None and not stop.is_set():
                        out.print("live-demo: run finished; the dashboard stays up (Ctrl-C to stop)", markup=False)
                        await stop.wait()
                finally:  # the service stops with the run, also when the run failed (a cancelled
                    stop.set()  # service would only reconnect: it takes a failed connect for a broken one)
                    await serve_task
                st = engine.stats
                out.print(f"live-demo {sc.name}: {st.messages_in.get('pose', 0)} poses in, {st.intentions} intentions out", markup=False)

        _run_async(main_)


# ======================================================================================
# Recordings (issue 10): replay. The mcap package is imported inside the command.
# ======================================================================================


@app.command()
def replay(
    recording: Annotated[Path, typer.Argument(help="Recording of 'serve --record': FILE.mcap (its FILE-0001.mcap, ... in order) or one file.")],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Intentions to write, JSON Lines.")] = None,
    params: Annotated[Path | None, typer.Option(help="Parameters YAML (preset: NAME, and overrides) instead of the recorded ones.")] = None,
    foxglove: Annotated[str | None, typer.Option(help="Show the replay live in Foxglove on HOST:PORT (alone: 127.0.0.1:8765), paced by --speed.")] = None,
    speed: Annotated[float, typer.Option(help="With --foxglove: times the recorded rate (0: as fast as possible).")] = 1.0,
) -> None:
    """Re-estimate a recording offline: the same intentions the service published (or new ones with --params)."""
    with _user_errors():
        from ._validation import prepare_output, write_text
        from .estimation import Params
        from .service import compare_intentions, open_recording, recording_size
        from .service import replay as run_replay

        if output is not None and not output.is_dir() and output.suffix.lower() not in (".jsonl", ".json", ".ndjson"):
            raise ParameterError(f"{output}: replay writes JSON Lines: name the file .jsonl (or .json, .ndjson)")
        rec = open_recording(recording)
        if output is not None:
            prepare_output(output, *rec.paths, what="intentions")
        prm = Params.from_yaml(params, rec.params()) if params is not None else None
        total = recording_size(rec.paths)
        bridges = []
        if foxglove is not None:
            from .service import FoxgloveBridge, parse_host_port

            if not (np.isfinite(speed) and speed >= 0):
                raise ParameterError(f"--speed must be a number >= 0 (got {speed})")
            fx_host, fx_port = parse_host_port(foxglove)

            def on_engine(engine) -> None:
                bridges.append(FoxgloveBridge(engine, fx_host, fx_port).attach())
                err.print(f"aislemind: Foxglove on {bridges[0].url}, replaying at {speed:g} x", markup=False)
        try:
            res = run_replay(recording, prm, progress=lambda it: _progress(it, total, "replaying"),
                             on_engine=on_engine if foxglove is not None else None,
                             speed=speed if foxglove is not None else None)
        finally:
            for b in bridges:
                b.publish_now()
                import time

                time.sleep(0.3)  # let the last messages leave before the server stops
                b.close()
        if output is not None:
            write_text(output, "".join(json.dumps(p, separators=(",", ":")) + "\n" for p in res.intentions), "intentions")
        mine, extra = res.intentions, 0
        if res.truncated and len(mine) > len(res.recorded):
            # a file cut short (a killed service) can end between a pose and its intention:
            # the poses after the last recorded intention give intentions nobody recorded
            extra = len(mine) - len(res.recorded)
            mine = mine[: len(res.recorded)]
        diff = compare_intentions(mine, res.recorded)
        same = "equal to the recorded ones" if diff <= 1e-9 else (
            f"largest probability difference {diff:.3g} from the recorded ones" if np.isfinite(diff) else "differing from the recorded ones")
        if extra:
            same += f"; the last {extra} not recorded: the file ends early"
        out.print(
            f"replay: {len(rec.paths)} file(s), {res.messages} messages, {len(res.intentions)} intentions "
            f"({len(res.recorded)} recorded; {same})" + (f" -> {output}" if output is not None else ""), markup=False,
        )


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
