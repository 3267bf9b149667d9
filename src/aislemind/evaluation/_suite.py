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

    from aislemind.evaluation import suite_legs, suite_graph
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
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._errors import ParameterError
from ..graph import Goal, PathDistances, VoronoiGraph, build_graph, load_goals
from ..maps import Floorplan, OccupancyGrid, load_map, rasterize
from ..twin import (
    STANDING,
    WANDERING,
    GoStep,
    PoseNoise,
    WaitStep,
    WanderStep,
    WorkerParams,
    add_pose_noise,
    generate_warehouse,
    random_walk,
    simulate_worker,
)
from ..twin._fleet import corridor_groups
from ._run import EvaluationTable, Factory, LegResult, evaluate_legs
from ._thor import Leg

__all__ = [
    "BEHAVIOURS",
    "SUITE_WORLDS",
    "SuiteWorld",
    "evaluate_suite",
    "make_leg",
    "suite_graph",
    "suite_legs",
    "suite_seeds",
    "suite_world",
]

BEHAVIOURS: tuple[str, ...] = ("plain", "change-of-mind", "hesitation", "detour", "wandering")
SUITE_WORLDS: tuple[str, ...] = ("lab", "large", "gen-4x5")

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
    """One of :data:`SUITE_WORLDS` rasterised at ``resolution`` metres (cached)."""
    if name == "gen-4x5":
        # 6 m x 2.4 m blocks: a 52 m x 24.6 m hall; picking places mid-aisle and on the border lanes
        layout = generate_warehouse(4, 5, block_width=6.0, resolution=resolution, name="gen-4x5")
        fp = Floorplan(rasterize(layout, resolution), layout)
        goals = (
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
    raise ParameterError(f"unknown suite world {name!r} (known: {', '.join(SUITE_WORLDS)})")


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
def _timeline(t: NDArray[np.float64], truth: Sequence[str]) -> tuple[tuple[float, str], ...]:
    out: list[tuple[float, str]] = []
    for ti, lab in zip(t, truth, strict=True):
        state = "unknown" if lab == STANDING else "irrational" if lab == WANDERING else lab
        if not out or out[-1][1] != state:
            out.append((float(ti), state))
    return tuple(out)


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
        params = WorkerParams(speed=speed)
        lo, hi = MIN_DURATION * speed * 1.1, MAX_DURATION * speed * 0.8
        meta: dict[str, Any] = {}
        robots_fn: Callable[[float], NDArray[np.float64]] | None = None
        first = int(rng.integers(len(gids)))
        if behaviour in ("change-of-mind", "wandering"):
            picked = _pick_start(rng, graph, dist, first, 0.5 * lo, 0.6 * hi)
        else:
            picked = _pick_start(rng, graph, dist, first, lo, hi)
        if picked is None:
            continue
        start, start_goal = picked
        way = float(dist[np.argmin(np.hypot(*(graph.node_xy - start).T)), first]) / speed  # seconds, roughly
        script: list[GoStep | WaitStep | WanderStep]
        if behaviour == "plain":
            script = [GoStep(go=gids[first])]
        elif behaviour == "change-of-mind":
            other = [g for g in range(len(gids)) if g != first]
            final = int(rng.choice(other))
            switch = round(float(rng.uniform(0.3, 0.6)) * way, 1)
            script = [GoStep(go=gids[first], until_time=switch), GoStep(go=gids[final])]
            meta["switch_at"] = switch
        elif behaviour == "hesitation":
            params = WorkerParams(speed=speed, hesitation=0.8, hesitation_time=(1.0, 2.5))
            t_wait = round(float(rng.uniform(0.3, 0.6)) * way, 1)
            stand = round(float(rng.uniform(1.5, 3.0)), 1)
            script = [GoStep(go=gids[first], until_time=t_wait), WaitStep(wait=stand), GoStep(go=gids[first])]
            meta["wait"] = (t_wait, round(t_wait + stand, 1))
        elif behaviour == "detour":
            script = [GoStep(go=gids[first])]
            if seed % 2 == 0:
                spot = _parked_on_way(w, graph, start, gids[first], rng)
                if spot is None:
                    continue
                fixed = np.asarray(spot, float).reshape(1, 2)
                fixed.setflags(write=False)
                robots_fn = lambda t, fixed=fixed: fixed  # noqa: E731
                meta["robots"] = "parked"
            else:
                layout = w.floorplan.layout
                assert layout is not None
                groups = corridor_groups(layout, kinds=["R", "P"])
                walk = random_walk(layout, w.fleet, duration=MAX_DURATION * 2, groups=groups, kinds=("R", "P"), rng=rng)
                period = 1.0 / RATE

                def robots_fn(t: float, walk: Any = walk, period: float = period) -> NDArray[np.float64]:
                    tt = math.floor(t / period + 1e-9) * period
                    return np.asarray(walk.positions(tt), float).reshape(-1, 2)

                meta["robots"] = "random walk"
        else:  # wandering
            t_go = round(float(rng.uniform(0.25, 0.45)) * way, 1)
            span = round(float(rng.uniform(5.0, 9.0)), 1)
            final = int(rng.integers(len(gids)))
            script = [GoStep(go=gids[first], until_time=t_go), WanderStep(wander=span), GoStep(go=gids[final])]
            meta["wander"] = (t_go, round(t_go + span, 1))
        traj = simulate_worker(
            graph,
            script,
            start=start,
            robots=robots_fn,
            params=params,
            rate=RATE,
            duration=MAX_DURATION + 5.0,
            rng=rng,
        )
        label = script[-1].go  # type: ignore[union-attr]
        arrived = [t for t, what in traj.events if what == f"arrived at {label}"]
        if not arrived or np.flatnonzero(traj.step >= 0).size == 0:
            continue
        end = int(np.flatnonzero(traj.step >= 0)[-1]) + 1
        t = traj.t[:end]
        if not (MIN_DURATION <= t[-1] - t[0] <= MAX_DURATION):
            continue
        if behaviour == "change-of-mind" and not np.any(np.asarray(traj.truth[:end]) == gids[first]):
            continue
        xy, theta = add_pose_noise(t, traj.xy[:end], traj.theta[:end], w.noise, rng)
        robots = None
        if robots_fn is not None:
            robots = tuple(np.asarray(robots_fn(float(ti)), float).reshape(-1, 2) for ti in t)
        split = "test" if seed % 3 == 2 else "train"
        meta.update(world=world, behaviour=behaviour, seed=int(seed), split=split, resolution=resolution)
        return Leg(
            poses=np.column_stack([t, xy, theta]),
            start=start_goal,
            label=label,
            truth=_timeline(t, traj.truth[:end]),
            robots=robots,
            source=f"{world}/{behaviour}/{seed}",
            meta=meta,
        )
    raise RuntimeError(f"no valid {behaviour} leg in {world} for seed {seed} after {_ATTEMPTS} draws")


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
