"""Scenarios: a warehouse, goals, robots and a worker in one YAML file, and their simulation.

A scenario file (paths are relative to the file)::

    name: lab-1
    description: the robot blocks the way to R117 ...
    warehouse: lab                 # built-in layout name, or a layout / ROS map YAML
    resolution: 0.05               # map cell size, metres (optional)
    goals: lab                     # built-in goal set, a goals YAML, or a list:
    # goals: [{id: R117, node: R117}, {id: brown, x: 26.2, y: 6.9, added_at: 9}]
    robots:
      radius: 1.0                  # robot disc radius, metres
      rate: 10                     # robot frames per second (default: rate)
      parked: [{id: parked, node: R15}]          # or {x, y}
      planned: lab-1-robots.json                 # planned paths (see aislemind.twin.load_planned_paths)
      random_walk: {count: 24, speed: 1.0}       # the paper's random walk
    worker:
      start: R32                   # layout node or [x, y]
      heading: 0                   # degrees (optional)
      params: {speed: 1.2, hesitation: 0.2}      # aislemind.twin.WorkerParams
      script:                      # or  trajectory: walk.csv  (t,x,y[,theta][,truth])
        - {go: R117, until_node: R108}
        - {wander: 6}
        - {go: P}
    rate: 10                       # pose samples per second, Hz
    noise: hololens                # none | vr | hololens | {position: m, heading: deg, drift: m, drift_tau: s}
    seed: 1
    duration: 60                   # seconds (default: until the script ends)

``go`` may name a goal, a layout node or ``[x, y]``; going to a place that is not
one of the goals records that place's id as the truth (an evaluator should count
it, like ``'wandering'``, as irrational: the worker heads for no known goal).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, field_validator

from .._errors import GoalError, InputError
from .._validation import read_yaml, validate
from ..graph import Goal, build_graph, goals_from_data
from ..io import RobotTrack, write_robots
from ..maps import Floorplan, builtin_maps, load_map
from ._fleet import (
    PlannedPath,
    RandomWalk,
    _frame_times,
    corridor_groups,
    load_planned_paths,
    planned_paths_from_data,
    random_walk,
)
from ._worker import (
    GoStep,
    PoseNoise,
    Step,
    WaitStep,
    WanderStep,
    WorkerParams,
    WorkerTrajectory,
    add_pose_noise,
    read_trajectory_csv,
    simulate_worker,
)

__all__ = ["Scenario", "SimulationResult", "builtin_scenarios", "load_scenario", "simulate", "write_simulation"]

Point = tuple[float, float]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _str_id(v: object) -> object:
    return str(v) if isinstance(v, int) else v


class _NoiseIn(_Model):
    position: float = Field(default=0.0, ge=0, allow_inf_nan=False)
    heading: float = Field(default=0.0, ge=0, allow_inf_nan=False, description="degrees")
    drift: float = Field(default=0.0, ge=0, allow_inf_nan=False)
    drift_tau: float = Field(default=10.0, gt=0, allow_inf_nan=False)


class _ParkedIn(_Model):
    id: str | None = None
    node: str | None = None
    x: float | None = Field(default=None, allow_inf_nan=False)
    y: float | None = Field(default=None, allow_inf_nan=False)

    _ids = field_validator("id", "node", mode="before")(_str_id)


_ALL_KINDS: tuple[Literal["R", "S", "P"], ...] = ("R", "S", "P")


class _RandomWalkIn(_Model):
    count: int = Field(ge=0)
    speed: float = Field(default=1.0, gt=0, allow_inf_nan=False)
    groups: list[list[str]] | None = None
    kinds: list[Literal["R", "S", "P"]] = Field(default_factory=lambda: list(_ALL_KINDS), min_length=1)


class _RobotsIn(_Model):
    radius: float = Field(default=1.0, ge=0, allow_inf_nan=False)
    rate: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    parked: list[_ParkedIn] = Field(default_factory=list)
    planned: str | list[dict] | dict | None = None
    random_walk: _RandomWalkIn | None = None


class _WorkerIn(_Model):
    start: str | Point | None = None
    heading: float | None = Field(default=None, allow_inf_nan=False, description="degrees")
    params: WorkerParams = Field(default_factory=WorkerParams)
    script: list[dict] | None = None
    trajectory: str | None = None

    _start = field_validator("start", mode="before")(_str_id)


class _ScenarioIn(_Model):
    name: str | None = None
    description: str = ""
    warehouse: str
    resolution: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    goals: str | list[dict] | None = None
    robots: _RobotsIn = Field(default_factory=_RobotsIn)
    worker: _WorkerIn
    rate: float = Field(default=10.0, gt=0, le=1000, allow_inf_nan=False)
    noise: Literal["none", "vr", "hololens"] | _NoiseIn = "none"
    seed: int | None = None
    duration: float | None = Field(default=None, ge=0, allow_inf_nan=False)


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario with every reference resolved (see the module docstring).

    Attributes
    ----------
    name, description : str
    source : Path or None
        The scenario file.
    warehouse : str
        The built-in layout's name, or the map file's absolute path.
    floorplan : Floorplan
    goals : tuple of Goal
        The hypotheses an estimator is given (with their add/remove times).
    targets : tuple of Goal
        Places the worker walks to that are not goals (layout nodes, points).
    places : dict of str to (x, y)
        Named places (goals, layout nodes) for ``until_node``, metres.
    start : (x, y) or None
        The worker's start, metres (None with a recorded trajectory).
    heading : float or None
        Initial heading, radians.
    script : tuple of steps, or None
    trajectory : WorkerTrajectory or None
        A recorded walk used instead of a script.
    params : WorkerParams
    parked : tuple of (id, (x, y))
    planned : tuple of PlannedPath
    random_walk : dict or None
        Keyword arguments of :func:`aislemind.twin.random_walk` (count, speed, groups, kinds).
    robot_radius : float, metres
    robot_rate, rate : float, Hz
    noise : PoseNoise
    seed : int or None
    duration : float or None, seconds
    """

    name: str
    description: str
    source: Path | None
    warehouse: str
    floorplan: Floorplan
    goals: tuple[Goal, ...]
    targets: tuple[Goal, ...]
    places: dict[str, Point]
    start: Point | None
    heading: float | None
    script: tuple[GoStep | WaitStep | WanderStep, ...] | None
    trajectory: WorkerTrajectory | None
    params: WorkerParams
    parked: tuple[tuple[str, Point], ...]
    planned: tuple[PlannedPath, ...]
    random_walk: dict | None
    robot_radius: float
    robot_rate: float
    rate: float
    noise: PoseNoise
    seed: int | None
    duration: float | None


def builtin_scenarios() -> dict[str, Path]:
    """Names of the scenarios shipped with aislemind, and their files."""
    root = resources.files("aislemind") / "data" / "scenarios"
    out: dict[str, Path] = {}
    if root.is_dir():
        for entry in root.iterdir():
            if entry.name.endswith(".yaml"):
                out[entry.name[: -len(".yaml")]] = Path(str(entry))
    return dict(sorted(out.items()))


def _builtin_goals(name: str) -> Path | None:
    p = resources.files("aislemind") / "data" / "goals" / f"{name}.yaml"
    return Path(str(p)) if p.is_file() else None


def load_scenario(source: str | Path) -> Scenario:
    """Read and check a scenario file, or a built-in scenario by name.

    Raises
    ------
    InputError
        One line naming the file and the field at fault.
    MapError, GoalError
        For a bad warehouse or goals file the scenario refers to (goals written
        in the scenario itself raise InputError).
    """
    path = Path(source)
    if not path.exists():
        names = builtin_scenarios()
        if str(source) in names:
            path = names[str(source)]
        else:
            raise InputError(
                f"{source}: no such scenario file, and not a built-in scenario (built-in: {', '.join(names) or 'none'})"
            )
    where = str(path)
    doc = read_yaml(path, InputError)
    spec = validate(_ScenarioIn, doc, where, InputError)
    base = path.parent

    def rel(p: str) -> Path:
        q = Path(p)
        return q if q.is_absolute() else base / q

    def fail(field: str, msg: str) -> InputError:
        return InputError(f"{where}: field '{field}': {msg}")

    # warehouse
    wh = spec.warehouse
    wh_src: str | Path = rel(wh) if rel(wh).exists() else wh
    if not Path(wh_src).exists() and wh not in builtin_maps():
        raise fail(
            "warehouse", f"no such map file {wh!r}, and not a built-in layout (built-in: {', '.join(builtin_maps())})"
        )
    fp = load_map(wh_src, resolution=spec.resolution)
    layout = fp.layout
    nodes = {n.id: (n.x, n.y) for n in layout.network.nodes} if layout is not None else {}

    # goals
    if spec.goals is None or isinstance(spec.goals, str):
        gname = spec.goals if spec.goals is not None else (wh if not Path(wh_src).exists() else None)
        gpath = None
        if gname is not None:
            gpath = rel(gname) if rel(gname).exists() else _builtin_goals(gname)
            if gpath is None and spec.goals is not None:
                raise fail("goals", f"no such goals file {gname!r}, and not a built-in goal set")
        if gpath is None:
            raise fail(
                "goals",
                "missing: give a goals file, a built-in goal set or a list (the warehouse has no built-in goals)",
            )
        goals = goals_from_data(read_yaml(gpath, InputError), str(gpath), layout)
    else:
        try:
            goals = goals_from_data(spec.goals, f"{where}: field 'goals'", layout)
        except GoalError as exc:
            raise InputError(str(exc)) from None
    places: dict[str, Point] = dict(nodes)
    places.update({g.id: (g.x, g.y) for g in goals})

    def place(value: object, field: str) -> tuple[str, Point]:
        if isinstance(value, str):
            if value in places:
                return value, places[value]
            raise fail(field, f"no goal or layout node named {value!r}")
        if isinstance(value, (list, tuple)) and len(value) == 2:
            x, y = (float(v) for v in value)
            if not (math.isfinite(x) and math.isfinite(y)):
                raise fail(field, "coordinates must be finite")
            return f"({x:g}, {y:g})", (x, y)
        raise fail(field, f"expected a goal or node name, or [x, y] (got {value!r})")

    def check_floor(p: Point, field: str) -> None:
        if not fp.grid.is_free(np.asarray(p)):
            raise fail(field, f"({p[0]:.2f}, {p[1]:.2f}) is not on the walkable floor of {wh!r}")

    # worker
    w = spec.worker
    if (w.script is None) == (w.trajectory is None):
        raise fail("worker", "give either a script or a trajectory")
    script: tuple[GoStep | WaitStep | WanderStep, ...] | None = None
    trajectory = None
    targets: list[Goal] = []
    start = None
    if w.script is not None:
        if not w.script:
            raise fail("worker.script", "the script has no steps")
        if w.start is None:
            raise fail("worker.start", "missing: a layout node or [x, y]")
        _, start = place(w.start, "worker.start")
        check_floor(start, "worker.start")
        adapter = TypeAdapter(Step)
        steps = []
        goal_ids = {g.id for g in goals}
        for i, raw in enumerate(w.script):
            field = f"worker.script.{i}"
            go = raw.get("go") if isinstance(raw, dict) else None
            if isinstance(go, (list, tuple, str, int)):
                name, xy = place(_str_id(go), f"{field}.go")
                if name not in goal_ids and all(t.id != name for t in targets):
                    check_floor(xy, f"{field}.go")
                    targets.append(Goal(name, xy[0], xy[1]))
                raw = {**raw, "go": name}
            try:
                step = adapter.validate_python(raw)
            except ValidationError as exc:
                first = exc.errors()[0]
                parts = list(first["loc"])
                if parts and parts[0] in ("go", "wait", "wander"):
                    parts = parts[1:]  # the union's tag, not a field
                loc = ".".join(str(p) for p in parts)
                raise fail(f"{field}{'.' + loc if loc else ''}", first["msg"]) from None
            if isinstance(step, GoStep):
                if step.until_node is not None and step.until_node not in places:
                    raise fail(f"{field}.until_node", f"no goal or layout node named {step.until_node!r}")
                for name in step.hesitate_at:
                    if name not in places:
                        raise fail(f"{field}.hesitate_at", f"no goal or layout node named {name!r}")
            steps.append(step)
        script = tuple(steps)
    else:
        assert w.trajectory is not None
        tpath = rel(w.trajectory)
        try:
            trajectory = read_trajectory_csv(tpath)
        except InputError as exc:
            raise fail("worker.trajectory", str(exc)) from None

    # robots
    r = spec.robots
    parked = []
    for i, pk in enumerate(r.parked):
        field = f"robots.parked.{i}"
        if (pk.node is None) == (pk.x is None or pk.y is None):
            raise fail(field, "give either node, or x and y")
        if pk.node is not None:
            if pk.node not in nodes:
                raise fail(f"{field}.node", f"the layout has no node {pk.node!r}")
            xy = nodes[pk.node]
        else:
            assert pk.x is not None and pk.y is not None
            xy = (pk.x, pk.y)
        parked.append((pk.id or f"parked{i + 1}", xy))
    planned: tuple[PlannedPath, ...] = ()
    if isinstance(r.planned, str):
        ppath = rel(r.planned)
        if not ppath.exists():
            raise fail("robots.planned", f"no such planned-path file {r.planned!r}")
        planned = load_planned_paths(ppath, layout)
    elif r.planned is not None:
        planned = planned_paths_from_data(r.planned, f"{where}: field 'robots.planned'", layout)
    rw: dict[str, Any] | None = None
    if r.random_walk is not None:
        if layout is None or not layout.network.nodes:
            raise fail("robots.random_walk", "the warehouse has no robot network")
        rw = {"count": r.random_walk.count, "speed": r.random_walk.speed, "kinds": tuple(r.random_walk.kinds)}
        if r.random_walk.groups is not None:
            for gi, grp in enumerate(r.random_walk.groups):
                for nid in grp:
                    if nid not in nodes:
                        raise fail(f"robots.random_walk.groups.{gi}", f"the layout has no node {nid!r}")
            rw["groups"] = tuple(tuple(g) for g in r.random_walk.groups)
        else:
            groups = corridor_groups(layout, kinds=[k for k in rw["kinds"] if k != "S"] or rw["kinds"])
            free_nodes = sum(len(g) for g in groups)
            if rw["count"] > free_nodes:
                raise fail(
                    "robots.random_walk.count", f"{rw['count']} robots do not fit on the {free_nodes} corridor nodes"
                )
    ids = [p[0] for p in parked] + [p.id for p in planned]
    dup = {i for i in ids if ids.count(i) > 1}
    if dup:
        raise fail("robots", f"robot id {sorted(dup)[0]!r} is used twice")

    noise = (
        PoseNoise.preset(spec.noise)
        if isinstance(spec.noise, str)
        else PoseNoise(spec.noise.position, math.radians(spec.noise.heading), spec.noise.drift, spec.noise.drift_tau)
    )
    return Scenario(
        name=spec.name or path.stem,
        description=spec.description,
        source=path,
        warehouse=str(Path(wh_src).resolve()) if Path(wh_src).exists() else wh,
        floorplan=fp,
        goals=tuple(goals),
        targets=tuple(targets),
        places=places,
        start=start,
        heading=None if w.heading is None else math.radians(w.heading),
        script=script,
        trajectory=trajectory,
        params=w.params,
        parked=tuple(parked),
        planned=planned,
        random_walk=rw,
        robot_radius=r.radius,
        robot_rate=r.rate or spec.rate,
        rate=spec.rate,
        noise=noise,
        seed=spec.seed,
        duration=spec.duration,
    )


# -- simulation -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A simulated run: what the estimator sees, and the truth.

    Attributes
    ----------
    scenario : Scenario
    t : (n,) ndarray of float, seconds
    xy : (n, 2) ndarray of float, metres
        Tracked positions (with the scenario's noise).
    theta : (n,) ndarray of float, radians
        Tracked head orientation (with noise).
    truth : tuple of str
        Per sample: the target id the worker walks to, ``'wandering'`` or ``'standing'``.
    true_xy : (n, 2) ndarray of float, metres
    true_theta : (n,) ndarray of float, radians
    robots : RobotTrack
    goals : tuple of Goal
    step : (n,) ndarray of int
        The worker's script step per sample (-1 after the script, or for a recording).
    events : tuple of (float, str)
    random_walk : RandomWalk or None
        The discrete record of a random-walk fleet.
    """

    scenario: Scenario
    t: NDArray[np.float64]
    xy: NDArray[np.float64]
    theta: NDArray[np.float64]
    truth: tuple[str, ...]
    true_xy: NDArray[np.float64]
    true_theta: NDArray[np.float64]
    robots: RobotTrack
    goals: tuple[Goal, ...]
    step: NDArray[np.intp]
    events: tuple[tuple[float, str], ...] = ()
    random_walk: RandomWalk | None = None

    @property
    def poses(self) -> NDArray[np.float64]:
        """(n, 4) columns t [s], x [m], y [m], theta [rad]."""
        return np.column_stack([self.t, self.xy, self.theta])

    def __len__(self) -> int:
        return len(self.t)


_MAX_DURATION = 1800.0


def simulate(scenario: Scenario | str | Path, rng: np.random.Generator | None = None) -> SimulationResult:
    """Run a scenario: the fleet, the worker, the tracker noise.

    Parameters
    ----------
    scenario : Scenario, or a scenario file / built-in name
    rng : numpy.random.Generator, optional
        Default: ``numpy.random.default_rng(scenario.seed)``. Fleet, worker and
        noise draw from independent child generators.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    rng = np.random.default_rng(sc.seed) if rng is None else rng
    fleet_rng, worker_rng, noise_rng = rng.spawn(3)
    horizon = (
        sc.duration
        if sc.duration is not None
        else (float(sc.trajectory.t[-1]) if sc.trajectory is not None else _MAX_DURATION)
    )
    walk = None
    if sc.random_walk is not None:
        layout = sc.floorplan.layout
        assert layout is not None
        kw = dict(sc.random_walk)
        walk = random_walk(layout, kw.pop("count"), duration=horizon, rng=fleet_rng, **kw)
    period = 1.0 / sc.robot_rate

    def fleet_at(t: float | NDArray[np.float64]) -> NDArray[np.float64]:
        """(len(t), k, 2) positions; the worker sees the same piecewise-constant frames as the estimator."""
        tt = np.floor(np.atleast_1d(np.asarray(t, float)) / period + 1e-9) * period
        parts = [
            np.broadcast_to(np.array([p for _, p in sc.parked], float).reshape(1, -1, 2), (len(tt), len(sc.parked), 2))
        ]
        parts += [p.at(tt)[:, None, :] for p in sc.planned]
        if walk is not None:
            parts.append(walk.positions(tt).reshape(len(tt), -1, 2))
        return np.concatenate(parts, axis=1)

    if sc.trajectory is None:
        assert sc.script is not None and sc.start is not None
        grid = sc.floorplan.grid
        worker_graph = build_graph(grid, tuple(sc.goals) + sc.targets)
        traj = simulate_worker(
            worker_graph,
            sc.script,
            start=sc.start,
            heading=sc.heading,
            robots=lambda t: fleet_at(t)[0],
            params=sc.params,
            places=sc.places,
            avoid=[g.id for g in sc.goals],
            rate=sc.rate,
            duration=sc.duration,
            rng=worker_rng,
        )
    else:
        traj = sc.trajectory
    end = float(traj.t[-1]) if len(traj) else 0.0
    times = _frame_times(end, sc.robot_rate)
    ids = [i for i, _ in sc.parked] + [p.id for p in sc.planned] + (list(walk.robot_ids) if walk is not None else [])
    pos = fleet_at(times)
    frames = []
    for f in range(len(times)):
        a = np.ascontiguousarray(pos[f], float)
        a.setflags(write=False)
        frames.append(a)
    tt = times.copy()
    tt.setflags(write=False)
    robots = RobotTrack(tt, tuple(frames), tuple(tuple(ids) for _ in times))
    xy, theta = add_pose_noise(traj.t, traj.xy, traj.theta, sc.noise, noise_rng)
    for a in (xy, theta):
        a.setflags(write=False)
    return SimulationResult(
        scenario=sc,
        t=traj.t,
        xy=xy,
        theta=theta,
        truth=traj.truth,
        true_xy=traj.xy,
        true_theta=traj.theta,
        robots=robots,
        goals=sc.goals,
        step=traj.step,
        events=traj.events,
        random_walk=walk,
    )


def write_simulation(result: SimulationResult, directory: str | Path) -> dict[str, Path]:
    """Write ``poses.csv`` (t,x,y,theta), ``robots.jsonl``, ``goals.yaml`` and ``truth.csv`` (t,truth),
    and ``meta.yaml`` (scenario name, warehouse, resolution, robot radius: what a
    viewer needs to redraw the run).

    Returns the paths by kind ('poses', 'robots', 'goals', 'truth', 'meta').
    """
    d = Path(directory)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{d}: cannot create the output directory ({exc.strerror or exc})") from None
    paths = {
        "poses": d / "poses.csv",
        "robots": d / "robots.jsonl",
        "goals": d / "goals.yaml",
        "truth": d / "truth.csv",
    }
    with paths["poses"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "x", "y", "theta"])
        for t, (x, y), th in zip(result.t, result.xy, result.theta, strict=False):
            w.writerow([f"{t:.3f}", f"{x:.4f}", f"{y:.4f}", f"{th:.4f}"])
    write_robots(paths["robots"], result.robots)
    goals = []
    for g in result.goals:
        entry: dict[str, object] = {"id": g.id, "x": round(float(g.x), 4), "y": round(float(g.y), 4)}
        if g.added_at is not None:
            entry["added_at"] = float(g.added_at)
        if g.removed_at is not None:
            entry["removed_at"] = float(g.removed_at)
        goals.append(entry)
    header = f"# goals of scenario {result.scenario.name!r} (warehouse {result.scenario.floorplan.grid.source})\n"
    paths["goals"].write_text(header + yaml.safe_dump({"goals": goals}, sort_keys=False, default_flow_style=None))
    with paths["truth"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "truth"])
        for t, label in zip(result.t, result.truth, strict=False):
            w.writerow([f"{t:.3f}", label])
    sc = result.scenario
    meta = {
        "scenario": sc.name,
        "description": sc.description,
        "warehouse": sc.warehouse,
        "resolution": float(sc.floorplan.grid.resolution),
        "robot_radius": float(sc.robot_radius),
        "rate": float(sc.rate),
    }
    paths["meta"] = d / "meta.yaml"
    paths["meta"].write_text(yaml.safe_dump(meta, sort_keys=False))
    return paths
