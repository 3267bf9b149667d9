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
    p = np.asarray(xy, dtype=float).reshape(2)
    rc = grid.world_to_continuous(p)
    rows, cols = grid.shape
    cell = np.floor(rc).astype(np.intp)
    if not (0 <= cell[0] < rows and 0 <= cell[1] < cols) or not grid.free[cell[0], cell[1]]:
        raise GoalError(f"the point ({p[0]:.3f}, {p[1]:.3f}) is not on a free cell: no walking distance to it")
    r = _radius(body_radius)
    if r == 0:
        return _march(grid, grid.free, rc, cell)
    from ._jit import band_fill

    exits = _exits if _exits is not None else _band_exits(grid, r)
    k = int(exits.src[cell[0], cell[1]])
    if k < 0:  # no room for a person near the goal: walked to as a point
        return _march(grid, grid.free, rc, cell)
    if exits.roomy[cell[0], cell[1]]:
        out = _march(grid, exits.roomy, rc, cell, keep=True, margin=exits.margin)
        goal_cell = (-1, -1)
    else:  # the goal is too near a wall to stand on: walked to by way of the nearest roomy cell
        spot = np.array([k // cols, k % cols])
        out = _march(grid, exits.roomy, spot + 0.5, spot, keep=True, margin=exits.margin)
        out += np.float32(np.hypot(*(rc - spot - 0.5)) * grid.resolution)
        goal_cell = (int(cell[0]), int(cell[1]))
    # the cramped cells: the shortest step through them from a roomy cell (or the goal)
    band_fill(out, grid.free, exits.roomy, exits.band, exits.dist, exits.depth, grid.resolution, *goal_cell)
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


def _march(
    grid: OccupancyGrid,
    free: NDArray[np.bool_],
    rc: NDArray[np.float64],
    cell: NDArray[np.intp],
    keep: bool = False,
    margin: float = 0.0,
) -> NDArray[np.float32]:
    """Fast marching from the continuous cell ``rc`` (in cell ``cell``) over the cells of
    ``free`` (the grid's, or its roomy cells: then ``margin``, the cells of clearance they
    lack, keeps the seed disc inside them). ``keep``: return the array writable (the
    caller fills more cells and freezes it)."""
    import skfmm  # imported here: graphs that never need a field do not pay for it

    rows, cols = grid.shape
    res = grid.resolution
    # the seed disc must not reach past a wall: keep it inside the goal's clearance
    clear = float(grid.clearance_cells[cell[0], cell[1]]) - margin
    r0 = float(np.clip(clear - 1.0, 0.75, _SEED_CELLS))
    # the straight distance is needed only in a window round the seed disc: fast marching
    # reads the level set's values next to its zero contour, and only the sign elsewhere
    h = int(np.ceil(r0)) + 3
    r_lo, r_hi = max(cell[0] - h, 0), min(cell[0] + h + 1, rows)
    c_lo, c_hi = max(cell[1] - h, 0), min(cell[1] + h + 1, cols)
    win = (slice(r_lo, r_hi), slice(c_lo, c_hi))
    rr = np.arange(r_lo, r_hi, dtype=float)[:, None] + 0.5 - rc[0]
    cc = np.arange(c_lo, c_hi, dtype=float)[None, :] + 0.5 - rc[1]
    straight = np.hypot(rr, cc)  # cells, in the window
    level = np.full(grid.shape, float(h), dtype=float)
    level[win] = straight - r0
    seed = np.zeros(grid.shape, dtype=bool)
    seed[win] = (straight <= r0) & free[win]
    out = np.full(grid.shape, np.inf, dtype=np.float32)
    try:
        d = skfmm.distance(np.ma.MaskedArray(level, mask=~free), dx=1.0, order=2)
    except ValueError:  # no zero contour in the free space (the goal's pocket is its seed): only the seed
        out[win][seed[win]] = (straight[seed[win]] * res).astype(np.float32)
        out.setflags(write=keep)
        return out
    data = np.ma.getdata(d)
    reached = ~np.ma.getmaskarray(d) & free & np.isfinite(data)
    np.multiply(data + r0, res, out=out, where=reached, casting="same_kind")
    out[win][seed[win]] = (straight[seed[win]] * res).astype(np.float32)
    out.setflags(write=keep)
    return out


def walking_distance_fields(
    grid: OccupancyGrid, points: Sequence[tuple[float, float]], cache: dict | None = None, *, body_radius: float = 0.0
) -> NDArray[np.float32]:
    """The :func:`walking_distance_field` of each point, stacked, metres.

    Fast marching releases the GIL: the points are solved side by side, a thread per core.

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

    def solve(key: tuple[float, float, float]) -> NDArray[np.float32]:
        return walking_distance_field(grid, key[:2], body_radius=r, _exits=exits)

    if len(todo) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(len(todo), os.cpu_count() or 1)) as pool:
            cache.update(zip(todo, pool.map(solve, todo)))
    else:
        cache.update((key, solve(key)) for key in todo)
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
