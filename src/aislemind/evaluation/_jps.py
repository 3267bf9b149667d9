"""Walks simulated by JuPedSim: ground truth that does not follow the Voronoi graph.

The twin's workers walk the estimator's own graph; these legs come from JuPedSim
(https://www.jupedsim.org, LGPL-3.0-or-later, an optional dependency: ``pip install
aislemind[jps]``), whose agents walk the shortest way on a navigation mesh of the
continuous floor -- they cut corners and keep to neither the aisle centres nor the
graph's edges. One agent per leg, :class:`jupedsim.CollisionFreeSpeedModel` (default
parameters), body radius 0.2 m, desired speed 1.2-1.4 m/s.

- walkable area: the free cells of the suite world's occupancy grid merged into
  polygons, simplified by one cell; the largest polygon with its holes (racks) is kept;
- start: a random free point (clearance >= 0.5 m) at 8-30 m walking distance from the
  goal, or another goal in that range half the time;
- ``'plain'``: straight to the goal; ``'change-of-mind'``: switched to another goal's
  journey (``switch_agent_journey``) after 30-60 % of the way, where the truth changes;
  ``'detour'``: a parked robot (a 1 m disc cut out of the walkable area) 35-65 % along
  the agent's shortest way, >= 2 m from every goal and 2.5 m from the start; its centre
  is every robot frame of the leg; ``'blocked'``: the same, parked where its disc closes
  the way (the way round it is at least 3 m longer), so the agent walks the long way round;
- poses at ``rate`` Hz: the agent's centre, heading = direction of motion (carried over
  while standing), plus the world's tracker noise (:func:`aislemind.twin.add_pose_noise`
  with the world's :class:`PoseNoise`); a noisy pose off the free floor is moved to the
  nearest free cell (the leg is redrawn if that is more than 0.3 m away);
- the leg ends when the agent is within 0.5 m of its goal (or the exit stage there, a
  0.35 m disc, removed it), at most 60 s; draws that do not arrive, or walk less than
  8 m (a change of mind straight back to the start), are redrawn.

Legs depend on (world, behaviour, seed) only: numpy draws from a generator seeded by
them, and the collision-free speed model itself has no randomness.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import zlib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._errors import GoalError, InputError, MapError, ParameterError
from ..twin import add_pose_noise
from ._leg import Leg

if TYPE_CHECKING:
    from ..maps import OccupancyGrid

__all__ = ["JPS_BEHAVIOURS", "jupedsim_leg", "jupedsim_legs", "walkable_area"]

#: Behaviours :func:`jupedsim_legs` can simulate.
JPS_BEHAVIOURS: tuple[str, ...] = ("plain", "change-of-mind", "detour", "blocked")

MAX_DURATION = 60.0  # seconds
ARRIVED = 0.5  # metres from the goal
START_RANGE = (8.0, 30.0)  # walking distance of the start from the (first) goal, metres
AGENT_RADIUS = 0.2  # metres
ROBOT_RADIUS = 1.0  # metres
EXIT_RADIUS = 0.35  # metres: the exit stage around a goal
SNAP_LIMIT = 0.3  # metres: a pose further off the free floor drops the draw
BLOCKED_EXTRA = 3.0  # metres: a 'blocked' robot's way round is at least this much longer
_ATTEMPTS = 30


def _jupedsim() -> Any:
    try:
        import jupedsim
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "JuPedSim legs need the optional dependency jupedsim: pip install 'aislemind[jps]' "
            "(or pip install --no-deps jupedsim shapely deprecated, without its viewer)"
        ) from exc
    return jupedsim


def _free_boxes(grid: OccupancyGrid) -> list[tuple[int, int, int, int]]:
    """Free cells as rectangles ``(row0, row1, col0, col1)`` (half-open): row runs merged upwards."""
    free = np.asarray(grid.free, bool)
    boxes: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}
    for r in range(free.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if r < free.shape[0]:
            row = np.concatenate([[False], free[r], [False]])
            edges = np.flatnonzero(np.diff(row.astype(np.int8)))
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])}
        for run in list(open_runs):
            if run not in runs:
                boxes.append((open_runs.pop(run), r, run[0], run[1]))
        for run in runs:
            open_runs.setdefault(run, r)
    return boxes


def walkable_area(grid: OccupancyGrid, *, tolerance: float | None = None) -> Any:
    """The largest connected walkable polygon of an occupancy grid, with its holes.

    Parameters
    ----------
    grid : OccupancyGrid
        ``free`` cells are walkable.
    tolerance : float, optional
        Simplification tolerance, metres (default: one cell).

    Returns
    -------
    shapely.Polygon
        World coordinates, metres; obstacles inside it are holes.

    Raises
    ------
    MapError
        When the grid has no walkable polygon.
    """
    import shapely
    from shapely.geometry import Polygon

    boxes = _free_boxes(grid)
    if not boxes:
        raise MapError(f"{grid.source}: no free cell to walk on")
    polys = []
    for r0, r1, c0, c1 in boxes:
        corners = np.array([[r0, c0], [r0, c1], [r1, c1], [r1, c0]], float)
        polys.append(Polygon(grid.cell_to_world(corners)))
    merged = shapely.union_all(polys)
    tol = grid.resolution if tolerance is None else float(tolerance)
    merged = merged.simplify(tol, preserve_topology=True).buffer(0)
    parts = list(getattr(merged, "geoms", [merged]))
    parts = [p for p in parts if isinstance(p, Polygon) and not p.is_empty]
    if not parts:
        raise MapError(f"{grid.source}: no walkable polygon")
    return max(parts, key=lambda p: p.area)


@functools.lru_cache(maxsize=8)
def _world_area(world: str, resolution: float) -> Any:
    from ._suite import suite_world

    return walkable_area(suite_world(world, resolution).grid)


def _rng(world: str, behaviour: str, seed: int) -> np.random.Generator:
    key = [int(seed), zlib.crc32(world.encode()), zlib.crc32(behaviour.encode()), zlib.crc32(b"jupedsim")]
    return np.random.default_rng(np.random.SeedSequence(key))


def _route(router: Any, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The navigation mesh's shortest way from a to b, (k, 2) metres."""
    return np.asarray(router.compute_waypoints((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))), float)


def _length(path: NDArray[np.float64]) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def _along(path: NDArray[np.float64], s: float) -> NDArray[np.float64]:
    """The point ``s`` metres along a polyline."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cum, s) - 1, 0, len(seg) - 1))
    f = 0.0 if seg[i] == 0 else (s - cum[i]) / seg[i]
    return path[i] + np.clip(f, 0.0, 1.0) * (path[i + 1] - path[i])


def _headings(xy: NDArray[np.float64], still: float = 0.01) -> NDArray[np.float64]:
    """Direction of motion at each pose, radians; carried over while a step is under ``still`` metres."""
    n = len(xy)
    th = np.zeros(n)
    step = np.diff(xy, axis=0)
    moving = np.hypot(*step.T) >= still
    first = np.flatnonzero(moving)
    cur = math.atan2(step[first[0], 1], step[first[0], 0]) if first.size else 0.0
    th[0] = cur
    for i in range(1, n):
        if moving[i - 1]:
            cur = math.atan2(step[i - 1, 1], step[i - 1, 0])
        th[i] = cur
    return th


def _pick_start(
    rng: np.random.Generator,
    router: Any,
    area: Any,
    grid: OccupancyGrid,
    goals_xy: NDArray[np.float64],
    goal: int,
    cells: NDArray[np.intp],
) -> tuple[NDArray[np.float64], int | None] | None:
    """A start at walking distance START_RANGE from the goal: another goal half the time, else a free point."""
    from shapely.geometry import Point

    lo, hi = START_RANGE
    if rng.random() < 0.5:
        others = [k for k in range(len(goals_xy)) if k != goal]
        fits = [k for k in others if lo <= _length(_route(router, goals_xy[k], goals_xy[goal])) <= hi]
        if fits:
            k = int(rng.choice(fits))
            return goals_xy[k].copy(), k
    for _ in range(20):
        rc = cells[int(rng.integers(len(cells)))]
        p = grid.cell_to_world(rc) + rng.uniform(-0.5, 0.5, 2) * grid.resolution
        if not area.contains(Point(p)):
            continue
        d = _length(_route(router, p, goals_xy[goal]))
        if lo <= d <= hi:
            return p, None
    return None


def _parked_robot(
    rng: np.random.Generator, way: NDArray[np.float64], start: NDArray[np.float64], goals_xy: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """A robot centre 35-65 % along the way, >= 2 m from every goal and 2.5 m from the start."""
    total = _length(way)
    for _ in range(10):
        p = _along(way, float(rng.uniform(0.35, 0.65)) * total)
        if np.hypot(*(goals_xy - p).T).min() >= 2.0 and math.dist(p, start) >= 2.5:
            return p
    return None


def _blocking_robot(
    rng: np.random.Generator,
    way: NDArray[np.float64],
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    goals_xy: NDArray[np.float64],
    area: Any,
    jps: Any,
    grid: OccupancyGrid,
) -> tuple[NDArray[np.float64], Any] | None:
    """A robot centre 35-65 % along the way, >= 2 m from every goal and 2.5 m from the start,
    whose disc closes the way: with the disc and the gaps beside it too narrow for the agent
    (within ``2 AGENT_RADIUS`` of it) taken out, the shortest way round is at least
    ``BLOCKED_EXTRA`` metres longer than the way. Returns the centre and the walkable part
    that holds the start, or None.

    The way round is measured twice: by JuPedSim's router (the way the agent will walk) and
    by fast marching on the grid with the same disc taken out (the true shortest walk). The
    router's navigation-mesh paths are not always shortest: in the training world ``lab`` it
    sent agents 3.5 m the long way round a robot at a rack corner that left 2.4 m free beside
    it, where the walk past the robot was 2 m shorter. Only robots both count as closing the
    way are kept."""
    from shapely.geometry import Point

    from ..graph import sample_field, walking_distance_field

    total = _length(way)
    free_walk = float(sample_field(walking_distance_field(grid, goal), grid, start))
    rows, cols = grid.shape
    centres = np.asarray(grid.cell_to_world(np.indices((rows, cols)).transpose(1, 2, 0)))  # (rows, cols, 2)
    for f in rng.uniform(0.35, 0.65, 40):
        p = _along(way, float(f) * total)
        if np.hypot(*(goals_xy - p).T).min() < 2.0 or math.dist(p, start) < 2.5:
            continue
        # the disc and any gap beside it narrower than the agent's body (the navigation mesh
        # would route through a sliver the agent cannot pass)
        reach = ROBOT_RADIUS + 2 * AGENT_RADIUS
        cut = area.difference(Point(p).buffer(reach, quad_segs=8))
        parts = [q for q in getattr(cut, "geoms", [cut]) if q.contains(Point(start))]
        if not parts or not parts[0].buffer(-AGENT_RADIUS).contains(Point(goal)):
            continue
        round_way = _route(jps.RoutingEngine(parts[0]), start, goal)
        if _length(round_way) < total + BLOCKED_EXTRA:
            continue
        closed = np.hypot(centres[..., 0] - p[0], centres[..., 1] - p[1]) <= reach
        without = dataclasses.replace(grid, free=grid.free & ~closed)
        try:
            round_walk = float(sample_field(walking_distance_field(without, goal), without, start))
        except GoalError:
            continue
        if round_walk >= free_walk + BLOCKED_EXTRA:
            return p, parts[0]
    return None


def jupedsim_leg(world: str, behaviour: str, seed: int, *, rate: float = 5.0, resolution: float = 0.05) -> Leg:
    """Simulate one JuPedSim leg in a suite world (deterministic in world, behaviour and seed).

    Parameters
    ----------
    world : str
        A suite or held-out world (:func:`~aislemind.evaluation._suite.suite_world`).
    behaviour : {'plain', 'change-of-mind', 'detour', 'blocked'}
    seed : int
    rate : float
        Pose samples per second, Hz.
    resolution : float
        Map cell size, metres (the world's grid and so the walkable area).

    Returns
    -------
    Leg
        ``label``: the goal reached; ``truth``: the goal the agent heads for (changes at
        ``meta['switch_at']``, seconds, for a change of mind); ``robots``: the parked
        robot's centre at every pose (``'detour'``, ``'blocked'``) or None; ``meta``: world, behaviour,
        seed, resolution, ``simulator='jupedsim'``, ``noise`` (the pose-noise preset
        applied), ``snapped`` (poses moved onto the free floor) and ``route`` (walking
        distance of the first goal's shortest way from the start, metres).

    Raises
    ------
    ParameterError
        Unknown behaviour, a rate that is not positive, or a world with fewer than two goals.
    RuntimeError
        When no draw of the leg arrives within 60 s after 30 draws.
    """
    jps = _jupedsim()
    from shapely.geometry import Point

    from ._suite import suite_world

    if behaviour not in JPS_BEHAVIOURS:
        raise ParameterError(f"unknown JuPedSim behaviour {behaviour!r} (known: {', '.join(JPS_BEHAVIOURS)})")
    if not (np.isfinite(rate) and rate > 0):
        raise ParameterError(f"rate must be a positive number of samples per second (got {rate})")
    w = suite_world(world, resolution)
    grid = w.grid
    if len(w.goals) < 2:
        raise ParameterError(f"world {world!r} needs at least two goals (has {len(w.goals)})")
    area = _world_area(world, resolution)
    goals_xy = np.array([[g.x, g.y] for g in w.goals], float)
    for g, p in zip(w.goals, goals_xy, strict=True):
        if not area.buffer(-AGENT_RADIUS).contains(Point(p)):
            raise InputError(f"world {world!r}: goal {g.id!r} lies off the walkable area or against a wall")
    router = jps.RoutingEngine(area)
    cells = np.argwhere(grid.clearance >= 0.5)
    substeps = max(1, round(1.0 / (rate * 0.01)))
    dt = 1.0 / (rate * substeps)
    rng = _rng(world, behaviour, seed)
    for _attempt in range(_ATTEMPTS):
        speed = float(rng.uniform(1.2, 1.4))
        first = int(rng.integers(len(w.goals)))
        picked = _pick_start(rng, router, area, grid, goals_xy, first, cells)
        if picked is None:
            continue
        start, start_goal = picked
        way = _route(router, start, goals_xy[first])
        meta: dict[str, Any] = {"route": round(_length(way), 3)}
        walk_area = area
        robot = None
        final = first
        switch_frac = None
        if behaviour == "change-of-mind":
            final = int(rng.choice([k for k in range(len(w.goals)) if k != first]))
            switch_frac = float(rng.uniform(0.3, 0.6))
        elif behaviour == "blocked":
            found = _blocking_robot(rng, way, start, goals_xy[first], goals_xy, area, jps, grid)
            if found is None:
                continue
            robot, walk_area = found
        elif behaviour == "detour":
            robot = _parked_robot(rng, way, start, goals_xy)
            if robot is None:
                continue
            cut = area.difference(Point(robot).buffer(ROBOT_RADIUS, quad_segs=8))
            parts = [p for p in getattr(cut, "geoms", [cut]) if p.contains(Point(start))]
            if not parts or not parts[0].buffer(-AGENT_RADIUS).contains(Point(goals_xy[first])):
                continue
            walk_area = parts[0]
        sim = jps.Simulation(model=jps.CollisionFreeSpeedModel(), geometry=walk_area, dt=dt)
        journeys = {}
        for k in {first, final}:
            exit_poly = Point(goals_xy[k]).buffer(EXIT_RADIUS, quad_segs=8).intersection(walk_area)
            stage = sim.add_exit_stage(exit_poly)
            journeys[k] = (sim.add_journey(jps.JourneyDescription([stage])), stage)
        try:
            agent = sim.add_agent(
                jps.CollisionFreeSpeedModelAgentParameters(
                    position=(float(start[0]), float(start[1])),
                    desired_speed=speed,
                    radius=AGENT_RADIUS,
                    journey_id=journeys[first][0],
                    stage_id=journeys[first][1],
                )
            )
        except RuntimeError:
            continue
        xy = [start.copy()]
        heading_to = first
        truth: list[tuple[float, str]] = [(0.0, w.goals[first].id)]
        walked = 0.0
        arrived = False
        n_max = int(round(MAX_DURATION * rate))
        for i in range(1, n_max + 1):
            sim.iterate(substeps)
            if sim.agent_count() == 0:
                arrived = heading_to == final
                break
            p = np.asarray(sim.agent(agent).position, float)
            walked += float(np.hypot(*(p - xy[-1])))
            xy.append(p)
            if math.dist(p, goals_xy[heading_to]) <= ARRIVED:
                arrived = heading_to == final
                break
            if switch_frac is not None and heading_to != final and walked >= switch_frac * meta["route"]:
                sim.switch_agent_journey(agent, *journeys[final])
                heading_to = final
                t_switch = round(i / rate, 6)
                truth.append((t_switch, w.goals[final].id))
                meta["switch_at"] = t_switch
        if not arrived or walked < START_RANGE[0] or (switch_frac is not None and len(truth) < 2):
            continue
        pos = np.array(xy)
        t = np.arange(len(pos)) / rate
        theta = _headings(pos)
        pos, theta = add_pose_noise(t, pos, theta, w.noise, rng)
        off = ~grid.is_free(pos)
        if off.any():
            inside = grid.contains(pos)
            if not inside[off].all():
                continue
            snapped, moved = grid.nearest_free(pos[off])
            if float(np.max(moved)) > SNAP_LIMIT:
                continue
            pos[off] = snapped
        robots = None
        if robot is not None:
            frame = np.asarray(robot, float).reshape(1, 2)
            frame.setflags(write=False)
            robots = tuple(frame for _ in range(len(pos)))
            meta["robots"] = "parked" if behaviour == "detour" else "blocking"
        meta.update(
            world=world,
            behaviour=behaviour,
            seed=int(seed),
            resolution=resolution,
            simulator="jupedsim",
            noise=_noise_name(w.noise),
            snapped=int(off.sum()),
        )
        return Leg(
            poses=np.column_stack([t, pos, theta]),
            start=None if start_goal is None else w.goals[start_goal].id,
            label=w.goals[final].id,
            truth=tuple(truth),
            robots=robots,
            source=f"jupedsim/{world}/{behaviour}/{seed}",
            meta=meta,
        )
    raise InputError(f"no JuPedSim {behaviour} leg in {world} for seed {seed} arrived after {_ATTEMPTS} draws")


def _noise_name(noise: Any) -> str:
    from ..twin import PoseNoise

    for name in ("none", "vr", "hololens"):
        if noise == PoseNoise.preset(name):
            return name
    return "custom"


def jupedsim_legs(
    world: str,
    seeds: Sequence[int],
    *,
    behaviours: Sequence[str] = JPS_BEHAVIOURS,
    rate: float = 5.0,
    resolution: float = 0.05,
) -> list[Leg]:
    """JuPedSim legs in one world: every behaviour x seed (see :func:`jupedsim_leg`).

    Parameters
    ----------
    world : str
        A suite or held-out world; evaluate on ``suite_graph(world, ..., resolution)``.
    seeds : sequence of int
        Seeds per behaviour (e.g. ``range(6)``).
    behaviours : sequence of str
        A subset of :data:`JPS_BEHAVIOURS`.
    rate : float
        Pose samples per second, Hz.
    resolution : float
        Map cell size, metres.

    Returns
    -------
    list of Leg
        Ordered by behaviour, then seed. A ``'blocked'`` seed none of whose draws finds a way
        the robot can close (a world whose aisles are all wider than the disc and an agent's
        body, such as ``wide-staging``) is left out.

    Raises
    ------
    ImportError
        When jupedsim is not installed (``pip install 'aislemind[jps]'``).
    """
    _jupedsim()
    for b in behaviours:
        if b not in JPS_BEHAVIOURS:
            raise ParameterError(f"unknown JuPedSim behaviour {b!r} (known: {', '.join(JPS_BEHAVIOURS)})")
    legs = []
    for b in behaviours:
        for s in seeds:
            try:
                legs.append(jupedsim_leg(world, b, int(s), rate=rate, resolution=resolution))
            except InputError:
                if b != "blocked":
                    raise
                # no draw closes a way here: every aisle is wider than the disc and a body
    return legs
