"""Walking distance fields: the length of the shortest walk from every free cell to a goal.

A person crossing open floor walks a straight line; round an obstacle, the shortest way
that hugs its corners. Neither is a path along the Voronoi graph, which meanders through
open space. The walking distance to a goal is the viscosity solution of the eikonal
equation ``|∇D| = 1`` on the free cells with ``D = 0`` at the goal, which the fast
marching method (scikit-fmm, second order) solves once per goal in about 0.2 µs per cell.
Measured against exact shortest paths (a visibility graph over rectangle corners) it is
within 1 % beyond a metre in open space, and within 2 % (median 1 %) round corners
(``tests/test_field.py``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._errors import GoalError
from ..maps import OccupancyGrid

__all__ = ["walking_distance_field", "walking_distance_fields", "sample_field"]

_SEED_CELLS = 3.0  # radius of the exact (straight-line) seed disc round the goal, cells


def walking_distance_field(grid: OccupancyGrid, xy: ArrayLike) -> NDArray[np.float32]:
    """Walking distance from the centre of every cell to the point ``xy``, metres.

    Parameters
    ----------
    grid : OccupancyGrid
    xy : (2,) array_like
        The goal, world metres; it must lie on a free cell.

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
    import skfmm  # imported here: graphs that never need a field do not pay for it

    p = np.asarray(xy, dtype=float).reshape(2)
    rc = grid.world_to_continuous(p)
    rows, cols = grid.shape
    cell = np.floor(rc).astype(np.intp)
    if not (0 <= cell[0] < rows and 0 <= cell[1] < cols) or not grid.free[cell[0], cell[1]]:
        raise GoalError(f"the point ({p[0]:.3f}, {p[1]:.3f}) is not on a free cell: no walking distance to it")
    res = grid.resolution
    # the seed disc must not reach past a wall: keep it inside the goal's clearance
    clear = float(grid.clearance_cells[cell[0], cell[1]])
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
    free = grid.free
    seed = np.zeros(grid.shape, dtype=bool)
    seed[win] = (straight <= r0) & free[win]
    out = np.full(grid.shape, np.inf, dtype=np.float32)
    try:
        d = skfmm.distance(np.ma.MaskedArray(level, mask=~free), dx=1.0, order=2)
    except ValueError:  # no zero contour in the free space (the goal's pocket is its seed): only the seed
        out[win][seed[win]] = (straight[seed[win]] * res).astype(np.float32)
        out.setflags(write=False)
        return out
    data = np.ma.getdata(d)
    reached = ~np.ma.getmaskarray(d) & free & np.isfinite(data)
    np.multiply(data + r0, res, out=out, where=reached, casting="same_kind")
    out[win][seed[win]] = (straight[seed[win]] * res).astype(np.float32)
    out.setflags(write=False)
    return out


def walking_distance_fields(
    grid: OccupancyGrid, points: Sequence[tuple[float, float]], cache: dict | None = None
) -> NDArray[np.float32]:
    """The :func:`walking_distance_field` of each point, stacked, metres.

    Fast marching releases the GIL: the points are solved side by side, a thread per core.

    Parameters
    ----------
    grid : OccupancyGrid
    points : sequence of (x, y)
        The goals, world metres; each must lie on a free cell.
    cache : dict, optional
        Point -> field of fields already solved (they are not solved again). It is updated
        to hold views of the returned stack's rows, so each field is held once.

    Returns
    -------
    (len(points), rows, cols) ndarray of float32
        Read-only; ``inf`` where no walk reaches (see :func:`walking_distance_field`).
    """
    cache = {} if cache is None else cache
    todo = list(dict.fromkeys(p for p in points if p not in cache))
    if len(todo) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(min(len(todo), os.cpu_count() or 1)) as pool:
            cache.update(zip(todo, pool.map(lambda key: walking_distance_field(grid, key), todo)))
    else:
        cache.update((key, walking_distance_field(grid, key)) for key in todo)
    if not points:
        cache.clear()
        return np.zeros((0, *grid.shape), np.float32)
    stack = np.stack([cache[p] for p in points])
    stack.setflags(write=False)
    cache.clear()
    cache.update({p: stack[i] for i, p in enumerate(points)})
    return stack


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
