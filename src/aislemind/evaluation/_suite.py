"""A simulated benchmark suite: many short walks with ground truth from the digital twin.

Warehouses (:data:`SUITE_WORLDS`): the reconstructed ``'lab'`` (3 goals, HoloLens pose
noise) and ``'large'`` (4 goals, VR noise) and a generated 4 x 5 block hall ``'gen-4x5'``
(4 picking places, VR noise). Behaviours (:data:`BEHAVIOURS`):

- ``plain``: a goal-directed walk to a random goal, from another goal or a graph node;
- ``change-of-mind``: heads for one goal, switches to another after 30-60 % of the way;
- ``hesitation``: hesitates at most crossings and stands 1.5-3 s half-way;
- ``detour``: a robot parked on the shortest way (even seeds) or a fleet on the paper's
  random walk (odd seeds) makes the worker walk round;
- ``wandering``: heads for a goal, wanders 5-9 s keeping away from every goal, then
  walks to a goal.

Every leg ends when the worker arrives at its last goal (the leg's label) and lasts
10-40 s; draws that do not (a blocked way, too short or too long) are redrawn from the
same generator, so a leg depends on (world, behaviour, seed) only. Seeds split
deterministically: seed % 3 == 2 is held out (``split='test'``), the rest is
``'train'``. Usage::

    from aislemind.evaluation import suite_legs
    from aislemind.evaluation._suite import suite_graph
    legs = suite_legs(split="train")                     # list[Leg]
    g = suite_graph(legs[0].meta["world"], node_spacing=1.0)

Legs of different worlds need their own graph; :func:`evaluate_suite` groups them.
"""

from __future__ import annotations

import functools
import math
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError, ParameterError
from ..graph import Goal, PathDistances, VoronoiGraph, build_graph, load_goals
from ..maps import Floorplan, OccupancyGrid, load_map, rasterize
from ..twin import (
    GoStep,
    PoseNoise,
    WaitStep,
    WanderStep,
    WorkerParams,
    add_pose_noise,
    generate_warehouse,
    random_walk,
    simulate_worker,
    truth_changes,
)
from ..twin._fleet import corridor_groups
from ._leg import Leg
from ._run import EvaluationTable, Factory, LegResult, evaluate_legs
from ._worlds import HELDOUT_WORLDS, heldout_parts

__all__ = [
    "BEHAVIOURS",
    "HELDOUT_WORLDS",
    "SUITE_WORLDS",
    "Method",
    "SuiteWorld",
    "COMPARE_AT",
    "breakdown_markdown",
    "change_kinds",
    "commitment_markdown",
    "comparison_markdown",
    "comparison_rows",
    "delays_by_kind",
    "evaluate_methods",
    "evaluate_suite",
    "leg_rows",
    "make_leg",
    "save_accuracy_plot",
    "standard_methods",
    "summary_markdown",
    "summary_row",
    "thor_setup",
    "write_evaluation_report",
    "suite_graph",
    "suite_legs",
    "suite_seeds",
    "suite_world",
]

BEHAVIOURS: tuple[str, ...] = ("plain", "change-of-mind", "hesitation", "detour", "wandering")
SUITE_WORLDS: tuple[str, ...] = ("lab", "large", "gen-4x5")
# Held-out worlds (evaluation only, never tuned on): defined in _worlds.py; HELDOUT_WORLDS
# is re-exported here so that both lists sit side by side.

#: Seeds per (world, behaviour): full suite and ``quick`` (one train and one test seed).
FULL_SEEDS = 12
QUICK_SEEDS = (0, 2)

RATE = 5.0  # pose samples (and robot frames) per second, Hz
MIN_DURATION, MAX_DURATION = 10.0, 40.0  # seconds
_ATTEMPTS = 40


@dataclass(frozen=True, eq=False)
class SuiteWorld:
    """A warehouse of the suite.

    Attributes
    ----------
    name : str
    floorplan : Floorplan
    goals : tuple of Goal
    noise : PoseNoise
        Tracker noise added to the worker's poses.
    fleet : int
        Robots on the random walk in ``detour`` legs with odd seeds.
    """

    name: str
    floorplan: Floorplan
    goals: tuple[Goal, ...]
    noise: PoseNoise
    fleet: int

    @property
    def grid(self) -> OccupancyGrid:
        return self.floorplan.grid


def _builtin_goals(name: str, fp: Floorplan) -> tuple[Goal, ...]:
    path = resources.files("aislemind") / "data" / "goals" / f"{name}.yaml"
    return tuple(load_goals(str(path), fp.layout))


@functools.lru_cache(maxsize=16)
def suite_world(name: str, resolution: float = 0.05) -> SuiteWorld:
    """One of :data:`SUITE_WORLDS` or :data:`HELDOUT_WORLDS` rasterised at ``resolution`` metres (cached)."""
    if name == "gen-4x5":
        # 6 m x 2.4 m blocks: a 52 m x 24.6 m hall; picking places mid-aisle and on the border lanes
        layout = generate_warehouse(4, 5, block_width=6.0, resolution=resolution, name="gen-4x5")
        fp = Floorplan(rasterize(layout, resolution), layout)
        goals: tuple[Goal, ...] = (
            Goal("pick-a", 6.0, 6.9),
            Goal("pick-b", 36.0, 17.7),
            Goal("pick-c", 46.0, 1.5),
            Goal("pick-d", 16.0, 23.1),
        )
        return SuiteWorld(name, fp, goals, PoseNoise.preset("vr"), fleet=8)
    if name in ("lab", "large"):
        fp = load_map(name, resolution=resolution)
        noise = PoseNoise.preset("hololens" if name == "lab" else "vr")
        return SuiteWorld(name, fp, _builtin_goals(name, fp), noise, fleet=2 if name == "lab" else 6)
    # -- held-out worlds (_worlds.py) --
    if name in HELDOUT_WORLDS:
        fp, goals, noise, fleet = heldout_parts(name, resolution)
        return SuiteWorld(name, fp, goals, noise, fleet=fleet)
    # -- end held-out worlds --
    known = ", ".join(SUITE_WORLDS + HELDOUT_WORLDS)
    raise ParameterError(f"unknown suite world {name!r} (known: {known})")


@functools.lru_cache(maxsize=32)
def suite_graph(world: str, node_spacing: float | None = 1.0, resolution: float = 0.05) -> VoronoiGraph:
    """The graph a recogniser gets for a suite world: its map and goals, ``node_spacing`` metres (cached)."""
    w = suite_world(world, resolution)
    return build_graph(w.grid, w.goals, node_spacing=node_spacing)


@functools.lru_cache(maxsize=16)
def _worker_graph(world: str, resolution: float) -> tuple[VoronoiGraph, NDArray[np.float64]]:
    """The simulated worker's graph and its (nodes, goals) path distances without robots."""
    w = suite_world(world, resolution)
    g = build_graph(w.grid, w.goals)
    return g, PathDistances(g).matrix.copy()


def suite_seeds(split: str = "all", quick: bool = False) -> list[int]:
    """Seeds of a split: held out ('test') when seed % 3 == 2, else 'train'; 'all' is both."""
    if split not in ("train", "test", "all"):
        raise ParameterError(f"split must be 'train', 'test' or 'all' (got {split!r})")
    seeds = list(QUICK_SEEDS) if quick else list(range(FULL_SEEDS))
    if split == "all":
        return seeds
    return [s for s in seeds if (s % 3 == 2) == (split == "test")]


def _rng(world: str, behaviour: str, seed: int) -> np.random.Generator:
    key = [int(seed), zlib.crc32(world.encode()), zlib.crc32(behaviour.encode())]
    return np.random.default_rng(np.random.SeedSequence(key))


# -- one leg -------------------------------------------------------------------------------
def _pick_start(
    rng: np.random.Generator, graph: VoronoiGraph, dist: NDArray[np.float64], goal: int, lo: float, hi: float
) -> tuple[NDArray[np.float64], str | None] | None:
    """A start node at path distance lo..hi from the goal: another goal when one fits (half the time)."""
    d = dist[:, goal]
    ok = np.flatnonzero((d >= lo) & (d <= hi) & np.isfinite(d))
    if ok.size == 0:
        return None
    goal_nodes = {int(n): k for k, n in enumerate(graph.goal_nodes)}
    at_goal = [i for i in ok if int(i) in goal_nodes]
    if at_goal and rng.random() < 0.5:
        i = int(rng.choice(at_goal))
        return graph.node_xy[i].copy(), graph.goal_ids[goal_nodes[i]]
    i = int(rng.choice(ok))
    return graph.node_xy[i].copy(), None


def _parked_on_way(
    world: SuiteWorld, graph: VoronoiGraph, start: NDArray[np.float64], goal: str, rng: np.random.Generator
) -> NDArray[np.float64] | None:
    """A point 35-65 % along the worker's shortest way, at least 2 m from every goal and 2.5 m from the start."""
    probe = simulate_worker(
        graph,
        [GoStep(go=goal)],
        start=start,
        params=WorkerParams(swerve=0, hesitation=0, speed_jitter=0),
        rate=2.0,
        rng=np.random.default_rng(0),
    )
    way = probe.xy
    if len(way) < 6:
        return None
    goals_xy = np.array([[g.x, g.y] for g in world.goals])
    for _ in range(8):
        p = way[int(len(way) * rng.uniform(0.35, 0.65))]
        if np.hypot(*(goals_xy - p).T).min() > 2.0 and math.dist(p, start) > 2.5:
            return p.copy()
    return None


@dataclass
class _Plan:
    """What a worker of one behaviour is told to do, and the robots it meets."""

    script: list[GoStep | WaitStep | WanderStep]
    params: WorkerParams
    robots_fn: Callable[[float], NDArray[np.float64]] | None = None
    meta: dict[str, Any] = field(default_factory=dict)


def _plain(ctx: _LegContext) -> _Plan | None:
    return _Plan([GoStep(go=ctx.gids[ctx.first])], ctx.params)


def _change_of_mind(ctx: _LegContext) -> _Plan | None:
    other = [g for g in range(len(ctx.gids)) if g != ctx.first]
    final = int(ctx.rng.choice(other))
    switch = round(float(ctx.rng.uniform(0.3, 0.6)) * ctx.way, 1)
    script: list[GoStep | WaitStep | WanderStep] = [GoStep(go=ctx.gids[ctx.first], until_time=switch), GoStep(go=ctx.gids[final])]
    return _Plan(script, ctx.params, meta={"switch_at": switch})


def _hesitation(ctx: _LegContext) -> _Plan | None:
    params = WorkerParams(speed=ctx.speed, hesitation=0.8, hesitation_time=(1.0, 2.5))
    t_wait = round(float(ctx.rng.uniform(0.3, 0.6)) * ctx.way, 1)
    stand = round(float(ctx.rng.uniform(1.5, 3.0)), 1)
    goal = ctx.gids[ctx.first]
    script: list[GoStep | WaitStep | WanderStep] = [GoStep(go=goal, until_time=t_wait), WaitStep(wait=stand), GoStep(go=goal)]
    return _Plan(script, params, meta={"wait": (t_wait, round(t_wait + stand, 1))})


def _detour(ctx: _LegContext) -> _Plan | None:
    """A robot parked on the way (even seeds) or the world's fleet on a random walk (odd)."""
    script: list[GoStep | WaitStep | WanderStep] = [GoStep(go=ctx.gids[ctx.first])]
    w = ctx.world
    if ctx.seed % 2 == 0:
        spot = _parked_on_way(w, ctx.graph, ctx.start, ctx.gids[ctx.first], ctx.rng)
        if spot is None:
            return None
        fixed = np.asarray(spot, float).reshape(1, 2)
        fixed.setflags(write=False)

        def parked(t: float, fixed: NDArray[np.float64] = fixed) -> NDArray[np.float64]:
            return fixed

        return _Plan(script, ctx.params, parked, {"robots": "parked"})
    layout = w.floorplan.layout
    assert layout is not None  # invariant: suite worlds are vector layouts
    groups = corridor_groups(layout, kinds=["R", "P"])
    walk = random_walk(layout, w.fleet, duration=MAX_DURATION * 2, groups=groups, kinds=("R", "P"), rng=ctx.rng)
    period = 1.0 / RATE

    def robots_fn(t: float, walk: Any = walk, period: float = period) -> NDArray[np.float64]:
        tt = math.floor(t / period + 1e-9) * period
        return np.asarray(walk.positions(tt), float).reshape(-1, 2)

    return _Plan(script, ctx.params, robots_fn, {"robots": "random walk"})


def _wandering(ctx: _LegContext) -> _Plan | None:
    t_go = round(float(ctx.rng.uniform(0.25, 0.45)) * ctx.way, 1)
    span = round(float(ctx.rng.uniform(5.0, 9.0)), 1)
    final = int(ctx.rng.integers(len(ctx.gids)))
    script: list[GoStep | WaitStep | WanderStep] = [
        GoStep(go=ctx.gids[ctx.first], until_time=t_go),
        WanderStep(wander=span),
        GoStep(go=ctx.gids[final]),
    ]
    return _Plan(script, ctx.params, meta={"wander": (t_go, round(t_go + span, 1))})


@dataclass
class _LegContext:
    """One draw of a leg: the world, the worker's first goal, start and speed."""

    world: SuiteWorld
    graph: VoronoiGraph
    gids: list[str]
    first: int
    start: NDArray[np.float64]
    way: float  # seconds to the first goal, roughly
    speed: float
    params: WorkerParams
    seed: int
    rng: np.random.Generator


_PLANS: dict[str, Callable[[_LegContext], _Plan | None]] = {
    "plain": _plain,
    "change-of-mind": _change_of_mind,
    "hesitation": _hesitation,
    "detour": _detour,
    "wandering": _wandering,
}


def _leg_end(traj: Any, plan: _Plan, behaviour: str, first_goal: str) -> int | None:
    """Samples to keep (up to the end of the script), or None when the draw is no valid leg:
    the worker never arrived, the leg is too short or too long, or it changed its mind
    before heading for the first goal at all."""
    label = plan.script[-1].go  # type: ignore[union-attr]
    arrived = [t for t, what in traj.events if what == f"arrived at {label}"]
    if not arrived or np.flatnonzero(traj.step >= 0).size == 0:
        return None
    end = int(np.flatnonzero(traj.step >= 0)[-1]) + 1
    t = traj.t[:end]
    if not (MIN_DURATION <= t[-1] - t[0] <= MAX_DURATION):
        return None
    if behaviour == "change-of-mind" and not np.any(np.asarray(traj.truth[:end]) == first_goal):
        return None
    return end


def make_leg(world: str, behaviour: str, seed: int, *, resolution: float = 0.05) -> Leg:
    """Simulate one suite leg (deterministic in world, behaviour, seed and resolution).

    Returns
    -------
    Leg
        ``label``: the goal the worker arrives at; ``truth``: the timeline in the
        estimator's states; ``robots``: frames at every pose, or None; ``meta``: world,
        behaviour, seed, split, and the scripted moments (``switch_at``: the change of
        mind, ``wander``: (start, end) of wandering, ``wait``: (start, end) of standing),
        seconds.
    """
    if behaviour not in BEHAVIOURS:
        raise ParameterError(f"unknown behaviour {behaviour!r} (known: {', '.join(BEHAVIOURS)})")
    w = suite_world(world, resolution)
    graph, dist = _worker_graph(world, resolution)
    rng = _rng(world, behaviour, seed)
    gids = list(graph.goal_ids)
    for _attempt in range(_ATTEMPTS):
        speed = float(rng.uniform(1.0, 1.4))
        lo, hi = MIN_DURATION * speed * 1.1, MAX_DURATION * speed * 0.8
        first = int(rng.integers(len(gids)))
        if behaviour in ("change-of-mind", "wandering"):
            picked = _pick_start(rng, graph, dist, first, 0.5 * lo, 0.6 * hi)
        else:
            picked = _pick_start(rng, graph, dist, first, lo, hi)
        if picked is None:
            continue
        start, start_goal = picked
        way = float(dist[np.argmin(np.hypot(*(graph.node_xy - start).T)), first]) / speed
        ctx = _LegContext(w, graph, gids, first, start, way, speed, WorkerParams(speed=speed), seed, rng)
        plan = _PLANS[behaviour](ctx)
        if plan is None:
            continue
        traj = simulate_worker(
            graph, plan.script, start=start, robots=plan.robots_fn, params=plan.params,
            rate=RATE, duration=MAX_DURATION + 5.0, rng=rng,
        )
        end = _leg_end(traj, plan, behaviour, gids[first])
        if end is None:
            continue
        t = traj.t[:end]
        xy, theta = add_pose_noise(t, traj.xy[:end], traj.theta[:end], w.noise, rng)
        robots = None
        if plan.robots_fn is not None:
            robots = tuple(np.asarray(plan.robots_fn(float(ti)), float).reshape(-1, 2) for ti in t)
        meta = dict(plan.meta)
        meta.update(world=world, behaviour=behaviour, seed=int(seed), split="test" if seed % 3 == 2 else "train", resolution=resolution)
        return Leg(
            poses=np.column_stack([t, xy, theta]),
            start=start_goal,
            label=plan.script[-1].go,  # type: ignore[union-attr]
            truth=tuple(truth_changes(t, traj.truth[:end], w.goals)),
            robots=robots,
            source=f"{world}/{behaviour}/{seed}",
            meta=meta,
        )
    raise InputError(f"no valid {behaviour} leg in {world} for seed {seed} after {_ATTEMPTS} draws")


def _make_leg_args(args: tuple[str, str, int, float]) -> Leg:
    world, behaviour, seed, resolution = args
    return make_leg(world, behaviour, seed, resolution=resolution)


def suite_legs(
    split: str = "all",
    quick: bool = False,
    *,
    worlds: Sequence[str] = SUITE_WORLDS,
    behaviours: Sequence[str] = BEHAVIOURS,
    resolution: float = 0.05,
    workers: int = 1,
) -> list[Leg]:
    """All legs of a split: every world x behaviour x seed of :func:`suite_seeds`.

    Parameters
    ----------
    split : {'all', 'train', 'test'}
    quick : bool
        Two seeds per world and behaviour (one train, one test) instead of twelve.
    worlds, behaviours : sequence of str
        Subsets of :data:`SUITE_WORLDS` and :data:`BEHAVIOURS`.
    resolution : float
        Map cell size, metres (coarser is faster; the graph of each leg must use the same).
    workers : int
        Processes that simulate the legs (the result does not depend on it).

    Returns
    -------
    list of Leg
        Ordered by world, behaviour, seed. Evaluate with :func:`evaluate_suite`, or with
        :func:`evaluate_legs` per world on ``suite_graph(leg.meta['world'], ...)``.
    """
    for name in worlds:
        suite_world(name, resolution)  # validates the name
    for b in behaviours:
        if b not in BEHAVIOURS:
            raise ParameterError(f"unknown behaviour {b!r} (known: {', '.join(BEHAVIOURS)})")
    jobs = [(w, b, s, resolution) for w in worlds for b in behaviours for s in suite_seeds(split, quick)]
    if workers <= 1 or len(jobs) < 2:
        return [_make_leg_args(j) for j in jobs]
    with ProcessPoolExecutor(min(workers, len(jobs))) as ex:
        return list(ex.map(_make_leg_args, jobs, chunksize=2))


def evaluate_suite(
    factory: Factory,
    legs: Sequence[Leg],
    *,
    node_spacing: float | None = 1.0,
    name: str | None = None,
    **kwargs: Any,
) -> EvaluationTable:
    """:func:`evaluate_legs` on suite legs of several worlds: each world's legs on its own graph.

    ``node_spacing`` sets the graph (use the recogniser's, e.g. ``Params.node_spacing``);
    other keywords go to :func:`evaluate_legs`. Results keep the order of ``legs``.
    """
    groups: dict[tuple[str, float], list[int]] = {}
    for i, leg in enumerate(legs):
        key = (str(leg.meta["world"]), float(leg.meta.get("resolution", 0.05)))  # type: ignore[arg-type]
        groups.setdefault(key, []).append(i)
    results: list[LegResult | None] = [None] * len(legs)
    fractions = None
    for (world, res), idx in groups.items():
        tab = evaluate_legs(factory, [legs[i] for i in idx], suite_graph(world, node_spacing, res), name=name, **kwargs)
        fractions = tab.fractions
        name = tab.name
        for i, r in zip(idx, tab.legs, strict=True):
            results[i] = r
    if fractions is None:
        from ._metrics import FRACTIONS

        fractions = tuple(kwargs.get("fractions", FRACTIONS))
    return EvaluationTable(name=name or "", fractions=fractions, legs=tuple(r for r in results if r is not None))


# -- the benchmark: methods, scores by kind, report -----------------------------------------
@dataclass(frozen=True)
class Method:
    """A recogniser to benchmark: ``factory(graph)`` on a graph with ``node_spacing`` metres."""

    name: str
    factory: Factory
    node_spacing: float | None


def standard_methods() -> list[Method]:
    """The estimator's presets and every baseline, each baseline with its tuned parameters.

    Presets are read when this is called, so a retuned 'default' is what gets measured.
    The baselines' parameters were chosen by ``benchmarks/select_default.py --what
    baselines`` on the same training data and objective as the default's (see
    ``benchmarks/eval/selection-baselines.md`` and ``selection-rules.md``). The two
    one-line rules (:class:`~aislemind.evaluation.ProgressRule`) are the floor a model
    must clear.
    """
    from ..estimation import PRESETS, Estimator
    from ._baselines import CostDifference, GridValueIteration, ProgressRule

    def est(preset: str) -> Factory:
        return functools.partial(Estimator, params=PRESETS[preset])

    b = TUNED_BASELINES
    return [
        Method("aislemind (default)", est("default"), PRESETS["default"].node_spacing),
        Method("aislemind 0.1 default (geodesic)", est("geodesic"), PRESETS["geodesic"].node_spacing),
        Method("paper HMM (literal)", est("paper"), PRESETS["paper"].node_spacing),
        Method("paper HMM, straight-line distances", est("paper-euclidean"), PRESETS["paper-euclidean"].node_spacing),
        Method(
            f"cost difference, walking distance (β={b['field']:g}/m)",
            functools.partial(CostDifference, distance="field", beta=b["field"]),
            1.0,
        ),
        Method(f"cost difference, graph (β={b['graph']:g}/m)", functools.partial(CostDifference, distance="graph", beta=b["graph"]), 1.0),
        Method(
            f"cost difference, straight line (β={b['euclidean']:g}/m)",
            functools.partial(CostDifference, distance="euclidean", beta=b["euclidean"]),
            1.0,
        ),
        Method(
            f"value iteration, {b['vi_cell']:g} m grid (β={b['vi_beta']:g}/m)",
            functools.partial(GridValueIteration, cell=b["vi_cell"], beta=b["vi_beta"]),
            1.0,
        ),
        Method(
            f"rule: most walking progress over the last {b['recent_window']:g} s",
            functools.partial(ProgressRule, rule="recent", window=b["recent_window"]),
            1.0,
        ),
        Method("rule: largest share of the walking distance covered", functools.partial(ProgressRule, rule="covered"), 1.0),
    ]


#: The baselines' parameters, chosen on training data (``benchmarks/eval/selection-baselines.md``).
TUNED_BASELINES: dict[str, float] = {
    "field": 0.125,
    "graph": 0.25,
    "euclidean": 0.0625,
    "vi_cell": 0.4,
    "vi_beta": 0.25,
    "recent_window": 1.5,  # benchmarks/eval/selection-rules.md
}


def change_kinds(truth: Sequence[tuple[float, str]]) -> list[str]:
    """The kind of every truth change, aligned with :func:`detection_delays`.

    ``'mind'``: from one goal to another (a change of mind); ``'wandering'``: into
    'irrational'; ``'other'``: standing still, resuming after a pause or wandering.
    """
    special = ("unknown", "irrational")
    out = []
    for (_, a), (_, b) in zip(truth[:-1], truth[1:], strict=False):
        if a == b:
            continue
        if b == "irrational":
            out.append("wandering")
        elif a not in special and b not in special:
            out.append("mind")
        else:
            out.append("other")
    return out


def delays_by_kind(table: EvaluationTable, legs: Sequence[Leg]) -> dict[str, list[float]]:
    """Detection delays of a table's legs (in the order of ``legs``) split by :func:`change_kinds`; NaN: missed."""
    out: dict[str, list[float]] = {"mind": [], "wandering": [], "other": []}
    for leg, r in zip(legs, table.legs, strict=True):
        for kind, d in zip(change_kinds(leg.truth), r.delays, strict=True):
            out[kind].append(float(d))
    return out


def summary_row(dataset: str, table: EvaluationTable, legs: Sequence[Leg]) -> dict[str, Any]:
    """One flat row of scores: accuracy at each fraction, convergence, detection, alarms, unknown, speed.

    Then ``irrational_state`` (whether the method has one; without it the alarm rate and
    the irrational shares are NaN), top-1 against the goal of the moment (``now@10`` ...)
    and the commitment aggregates of :meth:`EvaluationTable.summary` (``commit_*``,
    ``late_commit_*``, ``committed``, ``commit_s``, ``commit_at``).
    """
    row: dict[str, Any] = {"dataset": dataset, "method": table.name, "legs": len(table.legs)}
    s = table.summary()
    row.update({k: v for k, v in s.items() if k.startswith("acc@")})
    row.update(converged=table.converged, conv_at=table.median_convergence)
    for kind, d in delays_by_kind(table, legs).items():
        if kind == "other":
            continue
        a = np.asarray(d, float)
        row[f"{kind}_changes"] = int(a.size)
        row[f"{kind}_noticed"] = float(np.isfinite(a).mean()) if a.size else float("nan")
        row[f"{kind}_delay_s"] = float(np.median(a[np.isfinite(a)])) if np.isfinite(a).any() else float("nan")
    row.update(
        false_alarms_per_h=table.false_alarms_per_hour,
        unknown_share=table.unknown_share,
        ms_per_update=table.ms_per_update,
        failed=table.failed,
    )
    row["irrational_state"] = table.has_irrational
    row.update({k: v for k, v in s.items() if k.startswith("now@")})
    row.update({k: v for k, v in s.items() if "commit" in k})
    return row


def leg_rows(dataset: str, table: EvaluationTable, legs: Sequence[Leg]) -> list[dict[str, Any]]:
    """One row per leg: where it came from and its scores."""
    rows = []
    for leg, r in zip(legs, table.legs, strict=True):
        row: dict[str, Any] = {
            "dataset": dataset,
            "method": table.name,
            "source": r.source,
            "world": leg.meta.get("world", ""),
            "behaviour": leg.meta.get("behaviour", ""),
            "label": r.label,
            "duration_s": round(leg.duration, 2),
        }
        row.update({f"acc@{round(100 * f)}": float(c) for f, c in zip(table.fractions, r.correct, strict=True)})
        row.update(
            convergence=r.convergence,
            unknown_share=r.unknown_share,
            alarms=r.alarms,
            delays_s=" ".join(f"{d:.2f}" for d in r.delays),
            error=r.error or "",
        )
        if len(r.correct_now) == len(table.fractions):
            row.update({f"now@{round(100 * f)}": float(c) for f, c in zip(table.fractions, r.correct_now, strict=True)})
        for prefix, c in (("commit_", r.commitment), ("late_commit_", r.commitment_late)):
            row.update(
                {prefix + k: v for k, v in zip(("true", "wrong", "unknown", "irrational"), c.as_tuple(), strict=True)}
            )
        row.update(commit_s=r.time_to_commit, commit_at=r.commit_fraction)
        rows.append(row)
    return rows


def _fmt(v: Any, digits: int = 2) -> str:
    if isinstance(v, float):
        return "–" if not np.isfinite(v) else f"{v:.{digits}f}"
    return str(v)


def summary_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """A markdown table of :func:`summary_row` rows (one dataset); false alarms/h "n/a" without an irrational state."""
    if not rows:
        return ""
    acc = [k for k in rows[0] if k.startswith("acc@")]
    head = ["method", "legs", *(k[4:] + " %" for k in acc), "converged", "conv. at"]
    head += ["mind noticed", "mind delay s", "wander noticed", "wander delay s", "false alarms/h", "unknown"]
    head += ["ms/update", "failed"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for r in rows:
        cells = [r["method"], str(r["legs"]), *(_fmt(r[k]) for k in acc), _fmt(r["converged"]), _fmt(r["conv_at"])]
        for kind in ("mind", "wandering"):
            if r.get(f"{kind}_changes", 0):
                cells += [_fmt(r[f"{kind}_noticed"]), _fmt(r[f"{kind}_delay_s"], 1)]
            else:
                cells += ["n/a", "n/a"]
        cells += [
            _fmt(r["false_alarms_per_h"], 1) if r.get("irrational_state", True) else "n/a",
            _fmt(r["unknown_share"]),
            _fmt(r["ms_per_update"]),
            str(r["failed"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def breakdown_markdown(tables: Sequence[EvaluationTable], legs: Sequence[Leg], key: str, fraction: float = 0.5) -> str:
    """Top-1 accuracy at one fraction observed per ``leg.meta[key]`` value (columns) and method (rows)."""
    if not tables:
        return ""
    k = int(np.argmin(np.abs(np.asarray(tables[0].fractions) - fraction)))
    values = list(dict.fromkeys(str(leg.meta.get(key, "")) for leg in legs))
    head = ["method", *(f"{v} ({sum(str(leg.meta.get(key, '')) == v for leg in legs)})" for v in values)]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * len(values)) + "|"]
    for tab in tables:
        cells = [tab.name]
        for v in values:
            c = [r.correct[k] for leg, r in zip(legs, tab.legs, strict=True) if str(leg.meta.get(key, "")) == v]
            cells.append(_fmt(float(np.mean(c))) if c else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Fractions observed at which the report compares methods.
COMPARE_AT: tuple[float, ...] = (0.25, 0.5, 0.75, 0.9)


def _fraction_index(fractions: Sequence[float], f: float) -> int | None:
    k = int(np.argmin(np.abs(np.asarray(fractions, float) - f))) if len(fractions) else -1
    return k if k >= 0 and abs(fractions[k] - f) < 1e-9 else None


def comparison_rows(
    dataset: str,
    tables: Sequence[EvaluationTable],
    fractions: Sequence[float] = COMPARE_AT,
    *,
    n: int = 2000,
    seed: int = 0,
    ci: float = 0.95,
) -> list[dict[str, Any]]:
    """The first table's method against every other: paired bootstrap of top-1 per fraction.

    For each other method and each fraction observed (one of the tables' fractions; others
    are skipped) the per-leg top-1 credits against the final label are paired leg by leg:
    ``diff`` is the mean of (first - other), ``lo`` / ``hi`` its percentile bootstrap
    interval (:func:`~aislemind.evaluation._stats.paired_bootstrap`, legs resampled) and
    ``verdict`` says whether the first method is ``'ahead'``, ``'behind'`` or ``'not
    distinguishable'`` (the interval includes 0).

    Raises
    ------
    ValueError
        When the tables were not made on the same legs in the same order.
    """
    from ._stats import paired_bootstrap, verdict

    if len(tables) < 2:
        return []
    ref = tables[0]
    rows = []
    for tab in tables[1:]:
        if [r.source for r in tab.legs] != [r.source for r in ref.legs]:
            raise InputError(f"{tab.name!r} and {ref.name!r} were not run on the same legs; they cannot be paired")
        for f in fractions:
            i, j = _fraction_index(ref.fractions, f), _fraction_index(tab.fractions, f)
            if i is None or j is None:
                continue
            a = np.array([r.correct[i] for r in ref.legs], float)
            b = np.array([r.correct[j] for r in tab.legs], float)
            diff, lo, hi = paired_bootstrap(a, b, n=n, seed=seed, ci=ci)
            rows.append(
                {
                    "dataset": dataset,
                    "reference": ref.name,
                    "method": tab.name,
                    "fraction": float(f),
                    "legs": int(np.sum(np.isfinite(a) & np.isfinite(b))),
                    "reference_acc": float(np.nanmean(a)) if a.size else float("nan"),
                    "method_acc": float(np.nanmean(b)) if b.size else float("nan"),
                    "diff": diff,
                    "lo": lo,
                    "hi": hi,
                    "verdict": verdict(lo, hi),
                }
            )
    return rows


def comparison_markdown(rows: Sequence[dict[str, Any]], *, digits: int = 2) -> str:
    """A markdown table of :func:`comparison_rows` rows: one row per method, one column per fraction.

    Each cell: the reference's top-1 minus the method's, the interval, and the verdict
    for the reference.
    """
    if not rows:
        return ""
    fr = list(dict.fromkeys(r["fraction"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cell = {(r["method"], r["fraction"]): r for r in rows}
    head = [f"{rows[0]['reference']} minus", *(f"{round(100 * f)} %" for f in fr)]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * len(fr)) + "|"]
    for m in methods:
        cells = [m]
        for f in fr:
            r = cell.get((m, f))
            if r is None or not np.isfinite(r["diff"]):
                cells.append("n/a")
            else:
                cells.append(f"{r['diff']:+.{digits}f} [{r['lo']:+.{digits}f}, {r['hi']:+.{digits}f}] {r['verdict']}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt_share(v: float, digits: int = 2) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.{digits}f}"


def _fmt_late(v: float, digits: int) -> str:
    if np.isnan(v):
        return "–"
    return "never" if np.isinf(v) else f"{v:.{digits}f}"


def commitment_markdown(tables: Sequence[EvaluationTable], *, digits: int = 2) -> str:
    """Shares of time by the most likely state, whole legs and second halves, and the time to commit.

    One row per method: the mean over legs of the share of time whose state is the true
    goal of the moment, a wrong goal, unknown, irrational (n/a: the method has no such
    state), the same over each leg's second half, the share of legs that commit to the
    final goal for good, and the median time to commit in seconds and as a fraction of
    the leg ("never" when at least half of the legs never commit).
    """
    if not tables:
        return ""
    head = ["method", "true goal", "wrong goal", "unknown", "irrational"]
    head += ["2nd half: true", "wrong", "unknown", "irrational", "committed", "commit s", "commit at"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for tab in tables:
        cells = [tab.name]
        cells += [_fmt_share(v, digits) for v in tab.commitment.as_tuple()]
        cells += [_fmt_share(v, digits) for v in tab.commitment_late.as_tuple()]
        cells += [
            _fmt(tab.committed, digits),
            _fmt_late(tab.median_time_to_commit, 1),
            _fmt_late(tab.median_commit_fraction, digits),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def save_accuracy_plot(
    panels: Sequence[tuple[str, Sequence[EvaluationTable], float | None]],
    path: str | Any,
    *,
    band: float | None = 0.95,
    n_boot: int = 1000,
    seed: int = 0,
) -> Any:
    """Top-1 accuracy against the fraction of the walk observed, one line per method.

    ``panels``: (title, tables, chance level or None) per subplot, any number of them.
    Around each line a shaded bootstrap band: the ``band`` percentile interval of the
    mean over ``n_boot`` resamples of the legs (:func:`~aislemind.evaluation._stats.bootstrap_band`);
    None draws no bands. Returns the path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._stats import bootstrap_band

    n_panels = max(len(panels), 1)
    cols = min(n_panels, 3)
    grid_rows = -(-n_panels // cols)
    fig, axes = plt.subplots(grid_rows, cols, figsize=(6.4 * cols, 5.0 * grid_rows + 0.6), squeeze=False, sharey=True)
    flat = list(axes.ravel())
    markers = "osD^vP*X"
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (title, tables, chance) in zip(flat, panels, strict=False):
        for i, tab in enumerate(tables):
            x = 100 * np.asarray(tab.fractions)
            colour = colours[i % len(colours)]
            ax.plot(
                x,
                tab.accuracy,
                marker=markers[i % len(markers)],
                ms=4,
                lw=2 if i == 0 else 1.3,
                color=colour,
                label=tab.name,
            )
            if band is not None and tab.legs:
                scores = np.array([r.correct for r in tab.legs], float)
                _, lo, hi = bootstrap_band(scores, n=n_boot, seed=seed, ci=band)
                ax.fill_between(x, lo, hi, color=colour, alpha=0.12, lw=0)
        if chance is not None:
            ax.axhline(chance, color="0.5", ls="--", lw=1, label="chance (1 / goals)")
        ax.set_title(title)
        ax.set_xlabel("fraction of the walk observed (%)")
        ax.set_xlim(5, 95)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    for ax in flat[len(panels) :]:
        ax.set_visible(False)
    for row in axes:
        row[0].set_ylabel("top-1 accuracy (share of legs, ties share credit)")
    handles, labels = flat[0].get_legend_handles_labels()
    ncol = 2 if cols == 1 else 3
    leg_rows_ = -(-len(labels) // ncol)
    if band is not None:
        fig.text(0.99, 0.005, f"bands: {round(100 * band)} % bootstrap interval over legs", ha="right", fontsize=8)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False, fontsize=9)
    fig.tight_layout(rect=(0, (0.045 * leg_rows_ + 0.02) / grid_rows, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def evaluate_methods(
    methods: Sequence[Method],
    legs: Sequence[Leg],
    graph_for: Callable[[float | None], VoronoiGraph] | None = None,
    *,
    on_error: str = "record",
    log: Callable[[str], None] | None = None,
    **kwargs: Any,
) -> list[EvaluationTable]:
    """Every method on the same legs: suite legs (``graph_for=None``) or legs of one map
    (``graph_for(node_spacing)`` gives its graph, e.g. THÖR). Keywords go to :func:`evaluate_legs`."""
    import time

    tables = []
    for m in methods:
        t0 = time.perf_counter()
        if graph_for is None:
            tab = evaluate_suite(m.factory, legs, node_spacing=m.node_spacing, name=m.name, on_error=on_error, **kwargs)
        else:
            tab = evaluate_legs(m.factory, legs, graph_for(m.node_spacing), name=m.name, on_error=on_error, **kwargs)
        if log is not None:
            log(f"{m.name}: {len(legs)} legs in {time.perf_counter() - t0:.1f} s")
        tables.append(tab)
    return tables


def thor_setup(
    directory: Any, *, radius: float = 1.5, cell: float = 0.05
) -> tuple[list[Leg], Callable[[float | None], VoronoiGraph], list[str], int]:
    """THÖR legs and a graph builder for them (the THÖR section of ``aislemind evaluate``).

    Returns
    -------
    legs : list of Leg
    graph_for : callable
        ``graph_for(node_spacing)`` -> the (cached) graph on the map coarsened to ``cell`` metres.
    notes : list of str
        Repairs made while loading (moved goals).
    n_goals : int
    """
    import warnings

    from .._warnings import AislemindWarning
    from ._baselines import coarse_grid
    from ._thor import load_thor, thor_legs

    data = load_thor(directory)
    legs = thor_legs(data, radius)
    grid = coarse_grid(data.grid, cell)
    notes = list(data.notes)
    graphs: dict[float | None, VoronoiGraph] = {}

    def graph_for(spacing: float | None) -> VoronoiGraph:
        if spacing not in graphs:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", AislemindWarning)
                graphs[spacing] = build_graph(grid, data.goals, node_spacing=spacing)
            if not notes or len(graphs) == 1:
                notes.extend(f"coarse map: {w.message}" for w in caught)
        return graphs[spacing]

    return legs, graph_for, notes, len(data.goals)


def write_evaluation_report(
    sections: Sequence[tuple[str, Sequence[Leg], Sequence[EvaluationTable]]],
    chance: dict[str, float],
    notes: Sequence[str],
    output: Path,
    command: str,
) -> tuple[list[dict[str, Any]], list[Path]]:
    """Write ``evaluation.md``, ``evaluation.csv``, ``legs.csv``, ``comparison.csv`` and the accuracy plot to ``output``.

    Per section the markdown has the summary table (:func:`summary_markdown`), the first
    method against every other at 25/50/75/90 % observed with paired bootstrap intervals
    (:func:`comparison_markdown`), the commitment table (:func:`commitment_markdown`)
    and, for suite legs, accuracy by behaviour and warehouse.

    Parameters
    ----------
    sections : sequence of (name, legs, tables)
        One data set each (e.g. the simulated split, THÖR), any number of them, with one
        table per method, all on the legs in the order given; the first table is the
        reference of the comparison.
    chance : dict
        Chance-level top-1 accuracy of each section, drawn in the plot.
    notes : sequence of str
        Listed at the end of the markdown report.
    command : str
        The command that produced the report, quoted at its top.

    Returns
    -------
    summary : list of dict
        One row per (section, method), as in ``evaluation.csv``.
    files : list of Path
        The files written.
    """
    import csv

    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    summary = [summary_row(name, tab, lg) for name, lg, tabs in sections for tab in tabs]
    per_leg = [row for name, lg, tabs in sections for tab in tabs for row in leg_rows(name, tab, lg)]
    compared = {name: comparison_rows(name, tabs) for name, lg, tabs in sections}
    comparisons = [row for rows in compared.values() for row in rows]
    csvs = [(output / "evaluation.csv", summary), (output / "legs.csv", per_leg)]
    if comparisons:
        csvs.append((output / "comparison.csv", comparisons))
    for path, rows in csvs:
        if not rows:
            continue
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    plot_path = save_accuracy_plot(
        [(f"{name}, {len(lg)} legs", tabs, chance[name]) for name, lg, tabs in sections], output / "accuracy.png"
    )
    md = [
        "# Goal recognition: aislemind against the paper's model and the baselines",
        "",
        f"Produced by `{command}`. Plot: `accuracy.png`; every number: `evaluation.csv`, per leg: `legs.csv`.",
        "",
        "Columns 10 % ... 90 %: mean top-1 credit when that fraction of each leg's duration has been",
        "observed (1 when the true final goal alone has the largest goal probability, 1/k when tied",
        "with k-1 others, 0 before any estimate). *converged*: share of legs right at the end and from",
        "some point on; *conv. at*: median fraction after which the answer stays right. *mind*: changes",
        "of mind (truth goes from one goal to another), *wander*: starts of wandering (truth becomes",
        "irrational); *noticed*: share whose new state the recogniser's state reached before the",
        "next change, *delay*: median seconds until then (noticed ones only). *false alarms/h*:",
        "entries into 'irrational' while the truth is a goal, per hour of such time (n/a: the method",
        "has no irrational state and cannot raise one). *unknown*: mean share of time in the unknown",
        "state (baselines: top two goals within 0.05). *ms/update*: mean wall time of one warm update",
        "(the first update of every leg, which carries one-off work such as compilation, is not timed).",
        "*failed*: legs where an update raised (scored on the estimates before). Baselines have no",
        "irrational state: they never notice wandering.",
        "",
        "*Comparison*: the first method's top-1 minus each other method's at 25/50/75/90 % observed,",
        "mean over the legs with a 95 % paired bootstrap interval (2000 resamples of the legs, seed 0):",
        "*ahead* / *behind* when the interval excludes 0, else *not distinguishable*.",
        "",
        "*Commitment*: share of time (each estimate holds until the next, from the first estimate to",
        "the end of the leg) in which the most likely state is the goal the worker heads to at that",
        "moment (*true goal*), another goal (*wrong goal*, also any goal while the worker stands or",
        "wanders), *unknown* or *irrational* (n/a without that state); the same over the second half",
        "of each leg; *committed*: share of legs whose state is the final goal from some estimate to",
        "the end; *commit s* / *commit at*: median seconds / fraction of the leg until then (legs",
        "that never commit count as infinitely late: *never* when that is half of them or more).",
        "The accuracy plot shades a 95 % bootstrap interval over legs around each line.",
        "",
    ]
    for name, lg, tabs in sections:
        rows = [r for r in summary if r["dataset"] == name]
        md += [f"## {name}", "", _legs_line(lg), "", summary_markdown(rows), ""]
        if compared[name]:
            md += [
                f"Top-1 of {tabs[0].name} minus each method's, 95 % paired bootstrap interval over legs:",
                "",
                comparison_markdown(compared[name]),
                "",
            ]
        if tabs:
            md += [
                "Commitment (shares of time by most likely state; time to commit):",
                "",
                commitment_markdown(tabs),
                "",
            ]
        if lg and "behaviour" in lg[0].meta:
            md += [
                "Top-1 accuracy at 50 % observed, by behaviour (legs):",
                "",
                breakdown_markdown(tabs, lg, "behaviour"),
                "",
            ]
            md += [
                "Top-1 accuracy at 50 % observed, by warehouse (legs):",
                "",
                breakdown_markdown(tabs, lg, "world"),
                "",
            ]
        failures = [(t.name, r.source, r.error) for t in tabs for r in t.legs if r.error]
        if failures:
            md += ["Updates that raised (the leg stops there and keeps its last estimate):", ""]
            md += [f"- {m}, {src}: {e}" for m, src, e in failures[:30]]
            if len(failures) > 30:
                md.append(f"- ... and {len(failures) - 30} more (see legs.csv)")
            md.append("")
    if notes:
        md += ["Notes:", "", *[f"- {n}" for n in notes], ""]
    (output / "evaluation.md").write_text("\n".join(md))
    files = [output / "evaluation.md", *(path for path, rows in csvs if rows), Path(plot_path)]
    return summary, files


def _legs_line(legs: Sequence[Leg]) -> str:
    if not legs:
        return "No legs."
    n = sum(len(leg.poses) for leg in legs)
    dur = sum(leg.duration for leg in legs) / len(legs)
    rate = n / max(sum(leg.duration for leg in legs), 1e-9)
    return f"**Legs:** {len(legs)}, {n} poses (about {rate:.1f} Hz), mean {dur:.1f} s and {sum(leg.length for leg in legs) / len(legs):.1f} m."
