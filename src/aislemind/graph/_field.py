"""Walking distance fields: the length of the shortest walk from every free cell to a goal.

A person crossing open floor walks a straight line; round an obstacle, the shortest way
that hugs its corners. Neither is a path along the Voronoi graph, which meanders through
open space. The walking distance to a goal is the viscosity solution of the eikonal
equation ``|∇D| = 1`` on the free cells with ``D = 0`` at the goal, which the fast
marching method (scikit-fmm, second order) solves once per goal in about 0.2 µs per cell.
Measured against exact shortest paths (a visibility graph over rectangle corners) it is
within 1 % beyond a metre in open space, and within 2 % (median 1 %) round corners
(``tests/test_field.py``).

A person is not a point: with ``body_radius`` r > 0 (the estimator's ``Params.body_radius``)
the walk is solved for the person's centre, which keeps r from every wall. The march runs
on the roomy cells only (clearance at least r), so a gap narrower than 2 r between
obstacles, or a hole a cell wide in a drawn wall, is not a way through, and the way round
a corner keeps r from it; a pocket of roomy cells smaller than the body's disc (a
clearance peak between two obstacles) counts as cramped. A goal within r of a wall is
walked to by way of the nearest roomy cell (where the person stands to reach it) plus the
step from there. The cramped free cells near walls, where a tracked person can still
stand (within about 2 r of room), read the shortest way to them from a roomy cell that
only steps away from room (so none crosses a gap narrower than a person), or, near a
cramped goal, from the goal; a passage narrower than a person is not reached. A goal
with no roomy cell that near is solved as a point (r = 0).
"""

from __future__ import annotations

import math
import os
import sys
import warnings
import weakref
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._errors import GoalError, ParameterError
from .._warnings import NarrowGapWarning
from ..maps import OccupancyGrid

__all__ = ["walking_distance_field", "walking_distance_fields", "sample_field"]

_SEED_CELLS = 3.0  # radius of the exact (straight-line) seed disc round the goal, cells


def walking_distance_field(
    grid: OccupancyGrid, xy: ArrayLike, *, body_radius: float = 0.0, _exits: _Exits | None = None
) -> NDArray[np.float32]:
    """Walking distance from the centre of every cell to the point ``xy``, metres.

    Parameters
    ----------
    grid : OccupancyGrid
    xy : (2,) array_like
        The goal, world metres; it must lie on a free cell.
    body_radius : float
        Metres the walker's centre keeps from walls (see the module notes); 0: a point.

    Returns
    -------
    (rows, cols) ndarray of float32
        Metres; ``inf`` on obstacle cells and on free cells that no walk reaches.

    Notes
    -----
    Cells within a few cells of the goal (and in sight of it) take the straight-line
    distance exactly; fast marching (second order) fills the rest of the free space
    from that seed. Obstacle cells are masked: no walk passes through them.
    """
    r = _radius(body_radius)
    exits = (_exits if _exits is not None else _band_exits(grid, r)) if r > 0 else None
    job, finish = _plan(grid, xy, exits)
    return _finish(grid, _run_march(job, _mask(grid, exits, job)), exits, finish)


class _March(NamedTuple):
    """One fast march, as a few numbers: what a worker process is sent."""

    roomy: bool  # it runs on the body's roomy cells (``_Exits.roomy``), else the grid's free cells
    rc: NDArray[np.float64]  # the seed, continuous cells
    cell: NDArray[np.intp]  # the seed's cell
    clear: float  # cells of clearance at the seed, less the margin its cells must keep
    resolution: float  # metres a cell


class _Finish(NamedTuple):
    """What is left to do after the march (see :func:`_finish`)."""

    band: bool  # fill the cramped cells near walls (a body walks it: ``_Exits``)
    offset: float  # metres added everywhere: the step from the roomy spot to a goal at a wall
    goal_cell: tuple[int, int]  # the goal's own cell when it is cramped, else (-1, -1)


def _plan(grid: OccupancyGrid, xy: ArrayLike, exits: _Exits | None) -> tuple[_March, _Finish]:
    """The march for the goal ``xy`` and what follows it; ``exits``: the body's (None: a point)."""
    p = np.asarray(xy, dtype=float).reshape(2)
    rc = grid.world_to_continuous(p)
    rows, cols = grid.shape
    cell = np.floor(rc).astype(np.intp)
    if not (0 <= cell[0] < rows and 0 <= cell[1] < cols) or not grid.free[cell[0], cell[1]]:
        raise GoalError(f"the point ({p[0]:.3f}, {p[1]:.3f}) is not on a free cell: no walking distance to it")
    point = _Finish(False, 0.0, (-1, -1))
    if exits is None:
        return _march_job(grid, False, rc, cell), point
    k = int(exits.src[cell[0], cell[1]])
    if k < 0:  # no room for a person near the goal: walked to as a point
        return _march_job(grid, False, rc, cell), point
    if exits.roomy[cell[0], cell[1]]:
        return _march_job(grid, True, rc, cell, exits.margin), _Finish(True, 0.0, (-1, -1))
    # the goal is too near a wall to stand on: walked to by way of the nearest roomy cell
    spot = np.array([k // cols, k % cols])
    step = float(np.hypot(*(rc - spot - 0.5)) * grid.resolution)
    return _march_job(grid, True, spot + 0.5, spot, exits.margin), _Finish(True, step, (int(cell[0]), int(cell[1])))


def _march_job(grid: OccupancyGrid, roomy: bool, rc: NDArray[np.float64], cell: NDArray[np.intp], margin: float = 0.0) -> _March:
    # the seed disc must not reach past a wall: it keeps inside the seed's clearance, less the
    # ``margin`` (cells) that the roomy cells keep from walls
    return _March(roomy, rc, cell, float(grid.clearance_cells[cell[0], cell[1]]) - margin, grid.resolution)


def _finish(grid: OccupancyGrid, out: NDArray[np.float32], exits: _Exits | None, finish: _Finish) -> NDArray[np.float32]:
    """The march's field ``out`` (metres, writable) made the walk's: the step to a goal at a
    wall added, the cramped cells near walls filled (a body's walk); frozen."""
    if finish.band:
        from ._jit import band_fill

        assert exits is not None
        if finish.offset:
            out += np.float32(finish.offset)
        # the cramped cells: the shortest step through them from a roomy cell (or the goal)
        band_fill(out, grid.free, exits.roomy, exits.band, exits.dist, exits.depth, grid.resolution, *finish.goal_cell)
    out.setflags(write=False)
    return out


def _radius(body_radius: float) -> float:
    r = float(body_radius)
    if not (math.isfinite(r) and r >= 0):
        raise ParameterError(f"body_radius must be a non-negative number of metres (got {body_radius!r})")
    return r


class _Exits(NamedTuple):
    """The roomy cells of a grid for one body radius, and the cramped cells near them."""

    roomy: NDArray[np.bool_]  # free, at least the radius from every wall, in a room as big as a body
    src: NDArray[np.int64]  # flat index of the nearest roomy cell along the floor (-1: none near)
    band: NDArray[np.bool_]  # free, not roomy, with a roomy cell near
    dist: NDArray[np.float64]  # floor steps to that roomy cell, cells (0 on roomy cells)
    margin: float  # cells of clearance a free cell needs to be roomy
    depth: float  # cells a way may step through cramped cells


def _band_exits(grid: OccupancyGrid, body_radius: float) -> _Exits:
    from scipy import ndimage as ndi

    from ._jit import band_exits

    res = grid.resolution
    # clearance is centre to centre: the wall's face is half a cell nearer
    margin = body_radius / res + 0.5
    roomy = grid.free & (grid.clearance_cells >= margin)
    # a roomy pocket smaller than a body's disc (a clearance peak between two obstacles) is
    # no room to walk in: its cells count as cramped
    labels, n = ndi.label(roomy)
    if n:
        sizes = np.bincount(labels.reshape(-1), minlength=n + 1)
        small = sizes < max(1.0, math.pi * (body_radius / res) ** 2)
        small[0] = False
        roomy &= ~small[labels]
    depth = 2.0 * body_radius / res + 1.5
    src, dist = band_exits(roomy, grid.free, depth)
    band = grid.free & ~roomy & (src >= 0)
    return _Exits(roomy, src, band, dist, margin, depth)


def _run_march(job: _March, free: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Fast marching from the seed over the cells of ``free`` (the mask ``job.roomy`` names):
    metres, writable, ``inf`` where the march does not reach. A pure function of its arguments."""
    import skfmm  # imported here: graphs that never need a field do not pay for it

    rc, cell, res = job.rc, job.cell, job.resolution
    rows, cols = free.shape
    r0 = float(np.clip(job.clear - 1.0, 0.75, _SEED_CELLS))
    # the straight distance is needed only in a window round the seed disc: fast marching
    # reads the level set's values next to its zero contour, and only the sign elsewhere
    h = int(np.ceil(r0)) + 3
    r_lo, r_hi = max(cell[0] - h, 0), min(cell[0] + h + 1, rows)
    c_lo, c_hi = max(cell[1] - h, 0), min(cell[1] + h + 1, cols)
    win = (slice(r_lo, r_hi), slice(c_lo, c_hi))
    rr = np.arange(r_lo, r_hi, dtype=float)[:, None] + 0.5 - rc[0]
    cc = np.arange(c_lo, c_hi, dtype=float)[None, :] + 0.5 - rc[1]
    straight = np.hypot(rr, cc)  # cells, in the window
    level = np.full(free.shape, float(h), dtype=float)
    level[win] = straight - r0
    seed = np.zeros(free.shape, dtype=bool)
    seed[win] = (straight <= r0) & free[win]
    out = np.full(free.shape, np.inf, dtype=np.float32)
    try:
        d = skfmm.distance(np.ma.MaskedArray(level, mask=~free), dx=1.0, order=2)
    except ValueError:  # no zero contour in the free space (the goal's pocket is its seed): only the seed
        out[win][seed[win]] = (straight[seed[win]] * res).astype(np.float32)
        return out
    data = np.ma.getdata(d)
    reached = ~np.ma.getmaskarray(d) & free & np.isfinite(data)
    np.multiply(data + r0, res, out=out, where=reached, casting="same_kind")
    out[win][seed[win]] = (straight[seed[win]] * res).astype(np.float32)
    return out


def _mask(grid: OccupancyGrid, exits: _Exits | None, job: _March) -> NDArray[np.bool_]:
    if job.roomy:
        assert exits is not None
        return exits.roomy
    return grid.free


# Fast marching (scikit-fmm) holds the GIL: threads do not run two marches at once, worker
# processes do. They are forked (no re-import of the caller's script, whose main guard a
# library cannot count on), so only on Linux, from a process that runs no other thread (a
# fork copies one thread: a lock another holds would stay held) and is not itself a worker
# of a process pool (an evaluation's: its cores are taken). Below this many cells, marched
# in all, the fork costs more than it saves.
_PROCESS_CELLS = 2_000_000
# bytes a march holds per cell (the level set, skfmm's own arrays, the field: about 50
# measured on 2.4 M cells), for as many workers as the available memory takes
_MARCH_BYTES_PER_CELL = 64


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _available_memory() -> int | None:
    """Bytes of memory available for new work (Linux's MemAvailable), None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _workers(marches: int, cells: int) -> int:
    """How many forked worker processes march ``marches`` marches over ``cells`` cells each:
    0 (march them here) unless that is safe and pays (see the notes above)."""
    import multiprocessing
    import threading

    if not (
        marches > 1
        and marches * cells >= _PROCESS_CELLS
        and sys.platform.startswith("linux")  # a fork is unsafe on macOS, unavailable on Windows
        and threading.active_count() == 1
        and multiprocessing.parent_process() is None
        and not multiprocessing.current_process().daemon
    ):
        return 0
    n = min(marches, _cores())
    free = _available_memory()
    if free is not None:  # each worker holds one march's arrays (and the parent its results)
        n = min(n, int(free // (_MARCH_BYTES_PER_CELL * cells)))
    return n if n > 1 else 0


def _run_marches(grid: OccupancyGrid, exits: _Exits | None, plans: Sequence[tuple[_March, _Finish]]) -> list[NDArray[np.float32]]:
    """The finished field of each plan (:func:`_run_march`, :func:`_finish`), side by side in
    worker processes where that is safe and pays (:func:`_workers`), else one after another;
    the same fields either way."""
    n = _workers(len(plans), grid.free.size) if plans else 0
    if n:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        from concurrent.futures.process import BrokenProcessPool

        try:
            # the grid and the body's cells reach the workers by the fork (not pickled); the
            # plans are a few numbers each
            with ProcessPoolExecutor(
                n, mp_context=multiprocessing.get_context("fork"), initializer=_adopt, initargs=(grid, exits, os.getpid())
            ) as pool:
                return list(pool.map(_run_forked, plans))
        except (OSError, BrokenProcessPool):  # no fork to be had (memory, process limits): here instead
            pass
    return [_finish(grid, _run_march(job, _mask(grid, exits, job)), exits, finish) for job, finish in plans]


_ADOPTED: tuple[OccupancyGrid, _Exits | None] | None = None  # a worker process's grid and body cells


def _adopt(grid: OccupancyGrid, exits: _Exits | None, parent: int) -> None:
    """A worker's start: keep the grid, and die with the parent (killed alone, it would leave
    the workers blocked on a pipe nobody reads)."""
    global _ADOPTED
    _ADOPTED = (grid, exits)
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG: killed when the parent thread exits
    except (OSError, AttributeError):  # no prctl: the executor's own checks remain
        pass
    if os.getppid() != parent:  # the parent died before the request was made
        os._exit(1)


def _run_forked(plan: tuple[_March, _Finish]) -> NDArray[np.float32]:
    assert _ADOPTED is not None
    grid, exits = _ADOPTED
    return _finish(grid, _run_march(plan[0], _mask(grid, exits, plan[0])), exits, plan[1])


def walking_distance_fields(
    grid: OccupancyGrid, points: Sequence[tuple[float, float]], cache: dict | None = None, *, body_radius: float = 0.0
) -> NDArray[np.float32]:
    """The :func:`walking_distance_field` of each point, stacked, metres.

    On a large grid the points are marched side by side, a worker process per core (fast
    marching holds the GIL; see ``_workers`` for when), else one after another.

    Parameters
    ----------
    grid : OccupancyGrid
    points : sequence of (x, y)
        The goals, world metres; each must lie on a free cell.
    cache : dict, optional
        ``(x, y, body_radius)`` -> field of fields already solved (they are not solved
        again). It is updated to hold views of the returned stack's rows, so each field is
        held once.
    body_radius : float
        Metres the walker's centre keeps from walls (see :func:`walking_distance_field`).

    Returns
    -------
    (len(points), rows, cols) ndarray of float32
        Read-only; ``inf`` where no walk reaches (see :func:`walking_distance_field`).
    """
    cache = {} if cache is None else cache
    r = _radius(body_radius)
    keys = [(float(x), float(y), r) for x, y in points]
    todo = list(dict.fromkeys(k for k in keys if k not in cache))
    exits = _band_exits(grid, r) if todo and r > 0 else None

    plans = [_plan(grid, key[:2], exits) for key in todo]
    cache.update(zip(todo, _run_marches(grid, exits, plans)))
    if exits is not None:
        _warn_cut_off(grid, {k: cache[k] for k in todo}, exits, r)
    if not keys:
        cache.clear()
        return np.zeros((0, *grid.shape), np.float32)
    stack = np.stack([cache[k] for k in keys])
    stack.setflags(write=False)
    cache.clear()
    cache.update({k: stack[i] for i, k in enumerate(keys)})
    return stack


# the grids (and body radii) already warned about: once per floor, not at every goal added live
_WARNED: weakref.WeakKeyDictionary[OccupancyGrid, set[float]] = weakref.WeakKeyDictionary()


def _warn_cut_off(grid: OccupancyGrid, fields: dict[tuple[float, float, float], NDArray[np.float32]], exits: _Exits, r: float) -> None:
    """Warn (:class:`~aislemind.NarrowGapWarning`, once per grid and body radius) where the body closes a
    way a point walker has: a pocket of room for a person (at least 1 m² of roomy cells, side
    by side) on a goal's own floor region (its cells joined side by side, as both walks step)
    that no walk of the body reaches, because every way there passes a gap narrower than 2 r.
    A worker tracked there cannot be heading for that goal."""
    if r in _WARNED.get(grid, ()):
        return
    from scipy import ndimage as ndi

    labels, _ = ndi.label(grid.free)  # side by side: a point's walk does not cut corners either
    cells = 1.0 / grid.resolution**2  # cells per square metre
    cut = []
    for (x, y, _), f in fields.items():
        rc = np.floor(grid.world_to_continuous(np.array([x, y]))).astype(np.intp)
        pockets, n = ndi.label((labels == labels[rc[0], rc[1]]) & exits.roomy & ~np.isfinite(f))
        if n:
            sizes = np.bincount(pockets.reshape(-1), minlength=n + 1)[1:]
            area = float(sizes[sizes >= cells].sum()) / cells
            if area > 0:
                cut.append((x, y, area))
    if cut:
        _WARNED.setdefault(grid, set()).add(r)
        where = "; ".join(f"{a:.0f} m² from the goal at ({x:.2f}, {y:.2f})" for x, y, a in cut[:3]) + ("; ..." if len(cut) > 3 else "")
        warnings.warn(
            f"{grid.source}: a gap narrower than {2 * r:.2f} m (twice body_radius {r:g} m) cuts floor off that a point walks "
            f"to ({where}): a worker tracked there cannot be heading for the goal named; set body_radius 0 if people pass there",
            NarrowGapWarning,
            stacklevel=3,
        )


def sample_field(field: NDArray[np.float32], grid: OccupancyGrid, points: ArrayLike) -> NDArray[np.float64]:
    """Walking distance at world points (..., 2), metres: bilinear between cell centres.

    Only the free (finite) neighbours take part, their weights renormalised, so a point
    next to a wall reads the floor beside it, not the wall. ``inf`` where the point's
    four neighbouring cell centres are all unreachable or off the map.
    """
    from ._jit import field_sample

    pts = np.asarray(points, dtype=float)
    rc = grid.world_to_continuous(pts.reshape(-1, 2))
    return field_sample(np.asarray(field, np.float32)[None], np.zeros(1, np.intp), rc)[:, 0].reshape(pts.shape[:-1])
