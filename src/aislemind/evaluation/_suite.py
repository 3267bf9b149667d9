"""A simulated benchmark suite: many short walks with ground truth from the digital twin.

Warehouses (:data:`SUITE_WORLDS`): the reconstructed ``'lab'`` (the built-in layout
``'lab-block'``, the earlier reconstruction of the paper's laboratory; 3 goals, HoloLens pose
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
    corridor_groups,
    generate_warehouse,
    random_walk,
    simulate_worker,
    truth_changes,
)
from ._leg import Leg
from ._run import EvaluationTable, Factory, LegResult, evaluate_legs
from ._worlds import HELDOUT_WORLDS, heldout_parts

__all__ = [
    "BEHAVIOURS",
    "HELDOUT_WORLDS",
    "SUITE_WORLDS",
    "Method",
    "SuiteWorld",
    "evaluate_methods",
    "evaluate_suite",
    "make_leg",
    "standard_methods",
    "thor_setup",
    "suite_graph",
    "suite_legs",
    "suite_seeds",
    "suite_world",
]

BEHAVIOURS: tuple[str, ...] = ("plain", "change-of-mind", "hesitation", "detour", "wandering")
SUITE_WORLDS: tuple[str, ...] = ("lab", "large", "gen-4x5")
#: Built-in layout (and goal set) of a suite world where the two names differ. The
#: suite's training world 'lab' keeps the geometry the model selection was made on,
#: the built-in 'lab-block'; the built-in 'lab' layout was redrawn afterwards (twelve
#: racks with aisles) for the scenarios and the demo. The world keeps its name 'lab'
#: because the legs' random draws are keyed on it.
_LAYOUT_OF: dict[str, str] = {"lab": "lab-block"}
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
    """One of the evaluation's warehouses, rasterised (cached per name and resolution).

    Parameters
    ----------
    name : str
        One of :data:`SUITE_WORLDS` (training) or :data:`HELDOUT_WORLDS`.
    resolution : float
        Map cell size, metres.

    Returns
    -------
    SuiteWorld
        The floorplan, its goals, the pose noise of its workers and its fleet size.

    Raises
    ------
    ParameterError
        For an unknown name.
    """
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
        # the suite's 'lab' is the built-in 'lab-block' (the earlier reconstruction, on
        # which the defaults were selected), not today's 'lab' layout: see _LAYOUT_OF
        layout_name = _LAYOUT_OF.get(name, name)
        fp = load_map(layout_name, resolution=resolution)
        noise = PoseNoise.preset("hololens" if name == "lab" else "vr")
        return SuiteWorld(name, fp, _builtin_goals(layout_name, fp), noise, fleet=2 if name == "lab" else 6)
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
    ``benchmarks/eval/selection-baselines.md`` and ``selection-rules.md``). The ones on
    the walking distance walk the default's: a walker with its ``body_radius``. The two
    one-line rules (:class:`~aislemind.evaluation.ProgressRule`) are the floor a model
    must clear.
    """
    from ..estimation import PRESETS, Estimator
    from ._baselines import CostDifference, GridValueIteration, ProgressRule

    def est(preset: str) -> Factory:
        return functools.partial(Estimator, params=PRESETS[preset])

    b = TUNED_BASELINES
    body = PRESETS["default"].body_radius  # the same walking distance as the default's
    return [
        Method("aislemind (default)", est("default"), PRESETS["default"].node_spacing),
        Method("aislemind 0.1 default (geodesic)", est("geodesic"), PRESETS["geodesic"].node_spacing),
        Method("paper HMM (literal)", est("paper"), PRESETS["paper"].node_spacing),
        Method("paper HMM, straight-line distances", est("paper-euclidean"), PRESETS["paper-euclidean"].node_spacing),
        Method(
            f"cost difference, walking distance (β={b['field']:g}/m)",
            functools.partial(CostDifference, distance="field", beta=b["field"], body_radius=body),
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
            functools.partial(ProgressRule, rule="recent", window=b["recent_window"], body_radius=body),
            1.0,
        ),
        Method("rule: largest share of the walking distance covered", functools.partial(ProgressRule, rule="covered", body_radius=body), 1.0),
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


