"""The predicted walking path: steepest descent on a goal's walking distance field.

The estimator's default model keeps one walking distance field per goal (metres to the
goal from every free cell, fast marching). Walking downhill on it from the worker's cell
is the shortest walk to the goal round the floorplan's obstacles; the cell chain is
thinned to a polyline (Ramer-Douglas-Peucker) for the intention message. Robots are not
in the fields: the path is the way on free floor (robots that block a way change the
probabilities, not this polyline).
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["PathMemo", "goal_field", "predicted_path"]

_SQRT2 = math.sqrt(2.0)


# the 8 neighbours in the order the steepest-descent rule scans them (row-major over
# dr, dc in -1..1 without the centre): index k of a step is its place here
_DR = (-1, -1, -1, 0, 0, 1, 1, 1)
_DC = (-1, 0, 1, -1, 1, -1, 0, 1)


@njit(cache=True, nogil=True)
def _steepest(field: NDArray[np.float32], r: int, c: int) -> int:  # pragma: no cover - jit
    """The neighbour (0..7, see ``_DR``/``_DC``) of cell (r, c) with the steepest drop of the
    field per metre (the first of equals), or -1 where no neighbour is lower."""
    rows, cols = field.shape
    f = field[r, c]
    best, bk = 0.0, -1
    for k in range(8):
        rr, cc = r + _DR[k], c + _DC[k]
        if rr < 0 or rr >= rows or cc < 0 or cc >= cols:
            continue
        v = field[rr, cc]
        if not (v < f):
            continue
        slope = (f - v) / (_SQRT2 if _DR[k] != 0 and _DC[k] != 0 else 1.0)
        if slope > best:
            best, bk = slope, k
    return bk


@njit(cache=True, nogil=True)
def _descend(field: NDArray[np.float32], r: int, c: int, max_steps: int) -> NDArray[np.int64]:  # pragma: no cover - jit
    """Cells (n, 2) of the 8-neighbour steepest descent from (r, c) until no neighbour is lower."""
    out = np.empty((max_steps + 1, 2), np.int64)
    out[0, 0], out[0, 1] = r, c
    n = 1
    while n <= max_steps:
        k = _steepest(field, r, c)
        if k < 0:
            break
        r, c = r + _DR[k], c + _DC[k]
        out[n, 0], out[n, 1] = r, c
        n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def _polyline(cells: NDArray[np.int64], sx: float, sy: float, gx: float, gy: float, ox: float, oy: float,
              res: float, cos: float, sin: float, tol: float, free: NDArray[np.bool_]) -> NDArray[np.float64]:  # pragma: no cover - jit
    """The cell chain as world points (cell centres, as ``OccupancyGrid.cell_to_world``) with the
    first replaced by the start (sx, sy) and the goal (gx, gy) appended, thinned by :func:`_simplify`
    (no thinned segment crosses a cell that is not ``free``)."""
    n = len(cells)
    pts = np.empty((n + 1, 2))
    for i in range(n):
        u = (cells[i, 1] + 0.5) * res
        v = (cells[i, 0] + 0.5) * res
        pts[i, 0] = ox + cos * u - sin * v
        pts[i, 1] = oy + sin * u + cos * v
    pts[0, 0], pts[0, 1] = sx, sy
    pts[n, 0], pts[n, 1] = gx, gy
    keep = _simplify(pts, tol, free, ox, oy, res, cos, sin)
    return pts[keep]


@njit(cache=True, nogil=True)
def _segment_free(ax: float, ay: float, bx: float, by: float, free: NDArray[np.bool_], ox: float, oy: float,
                  res: float, cos: float, sin: float) -> bool:  # pragma: no cover - jit
    """Whether the segment (ax, ay)-(bx, by) (world, metres) crosses only free cells: every
    cell it passes through between its ends' cells (a goal a few cm inside a wall, or a pose
    moved out of one, is still reached), in order (Amanatides & Woo's grid traversal;
    through a cell corner it steps diagonally). A cell outside the grid is not free."""
    rows, cols = free.shape
    u0, v0 = (cos * (ax - ox) + sin * (ay - oy)) / res, (-sin * (ax - ox) + cos * (ay - oy)) / res
    u1, v1 = (cos * (bx - ox) + sin * (by - oy)) / res, (-sin * (bx - ox) + cos * (by - oy)) / res
    c, r = int(math.floor(u0)), int(math.floor(v0))
    c1, r1 = int(math.floor(u1)), int(math.floor(v1))
    du, dv = u1 - u0, v1 - v0
    sc = 1 if du > 0 else -1
    sr = 1 if dv > 0 else -1
    tx = ((c + (1 if du > 0 else 0)) - u0) / du if du != 0 else np.inf
    ty = ((r + (1 if dv > 0 else 0)) - v0) / dv if dv != 0 else np.inf
    dtx = abs(1.0 / du) if du != 0 else np.inf
    dty = abs(1.0 / dv) if dv != 0 else np.inf
    for i in range(abs(c1 - c) + abs(r1 - r) + 2):
        if c == c1 and r == r1:
            return True
        if i > 0 and (r < 0 or r >= rows or c < 0 or c >= cols or not free[r, c]):
            return False
        if tx < ty:
            c += sc
            tx += dtx
        elif ty < tx:
            r += sr
            ty += dty
        else:
            c += sc
            r += sr
            tx += dtx
            ty += dty
    return True


@njit(cache=True, nogil=True)
def _simplify(pts: NDArray[np.float64], tol: float, free: NDArray[np.bool_], ox: float, oy: float, res: float,
              cos: float, sin: float) -> NDArray[np.bool_]:  # pragma: no cover - jit
    """Ramer-Douglas-Peucker: which points of the polyline (n, 2) to keep at tolerance ``tol``,
    also splitting a segment that would cut across a cell that is not free (a rack's corner)."""
    n = len(pts)
    keep = np.zeros(n, np.bool_)
    if n == 0:
        return keep
    keep[0] = True
    keep[n - 1] = True
    stack = np.empty((n, 2), np.int64)
    top = 0
    stack[0, 0], stack[0, 1] = 0, n - 1
    top = 1
    while top > 0:
        top -= 1
        a, b = stack[top, 0], stack[top, 1]
        if b - a < 2:
            continue
        ax, ay = pts[a, 0], pts[a, 1]
        dx, dy = pts[b, 0] - ax, pts[b, 1] - ay
        ln = math.hypot(dx, dy)
        worst, wi = -1.0, -1
        for i in range(a + 1, b):
            px, py = pts[i, 0] - ax, pts[i, 1] - ay
            d = abs(dx * py - dy * px) / ln if ln > 0 else math.hypot(px, py)
            if d > worst:
                worst, wi = d, i
        if worst > tol or not _segment_free(ax, ay, pts[b, 0], pts[b, 1], free, ox, oy, res, cos, sin):
            keep[wi] = True
            stack[top, 0], stack[top, 1] = a, wi
            stack[top + 1, 0], stack[top + 1, 1] = wi, b
            top += 2
    return keep


def thin(grid, pts: NDArray[np.float64], tol: float) -> NDArray[np.bool_]:
    """Which points of a polyline (n, 2) on ``grid`` (world metres) to keep: Ramer-Douglas-Peucker
    at ``tol`` metres, with no kept piece crossing a cell that is not free (:func:`_simplify`)."""
    ox, oy, _ = grid.origin
    return _simplify(np.ascontiguousarray(pts, dtype=np.float64), float(tol), grid.free, float(ox), float(oy),
                     float(grid.resolution), float(grid._cos), float(grid._sin))  # fmt: skip


def goal_field(estimator, goal_id: str) -> NDArray[np.float32] | None:
    """The walking distance field (rows, cols; metres) of ``goal_id`` in an estimator with
    the 'field' distance (:meth:`~aislemind.estimation.Estimator.goal_field`: read-only, the
    same array while the graph stays); None when the estimator keeps no fields or has no such goal."""
    if estimator.params.distance != "field" or goal_id not in estimator.graph.goal_ids:
        return None
    return estimator.goal_field(goal_id)


def predicted_path(grid, field: NDArray[np.float32], start_xy, goal_xy, tolerance: float | None = None) -> list[tuple[float, float]]:
    """The walking path from ``start_xy`` to ``goal_xy`` down ``field``, as world points (metres).

    Parameters
    ----------
    grid : OccupancyGrid
    field : (rows, cols) ndarray of float32
        Walking distance to the goal, metres (``inf`` off the free floor).
    start_xy, goal_xy : (2,) array_like
        The worker and the goal, metres.
    tolerance : float, optional
        How far the thinned polyline may leave the cell chain, metres (default: two cells).

    Returns
    -------
    list of (x, y)
        From the worker to the goal, both included; empty when the worker's cell does not
        reach the goal (off the map, or the field is infinite there).
    """
    cells = _chain_from(grid, field, start_xy)
    if cells is None:
        return []
    return _thin(grid, cells, start_xy, goal_xy, tolerance)


def _start_cell(grid, start_xy) -> tuple[int, int]:
    rc = grid.world_to_continuous(np.asarray(start_xy, float))
    return int(math.floor(rc[0])), int(math.floor(rc[1]))


def _chain_from(grid, field, start_xy, r: int | None = None, c: int | None = None) -> NDArray[np.int64] | None:
    if r is None or c is None:
        r, c = _start_cell(grid, start_xy)
    rows, cols = field.shape
    if not (0 <= r < rows and 0 <= c < cols) or not math.isfinite(float(field[r, c])):
        return None
    return _descend(field, r, c, rows * cols)


def _thin(grid, cells, start_xy, goal_xy, tolerance: float | None) -> list[tuple[float, float]]:
    tol = 2.0 * grid.resolution if tolerance is None else float(tolerance)
    ox, oy, _ = grid.origin
    pts = _polyline(cells, float(start_xy[0]), float(start_xy[1]), float(goal_xy[0]), float(goal_xy[1]),
                    float(ox), float(oy), float(grid.resolution), float(grid._cos), float(grid._sin), tol, grid.free)
    return list(map(tuple, pts.tolist()))


class PathMemo:
    """One worker's last cell chain, so that the next predicted path usually costs no descent.

    The steepest descent from a cell is fixed by the field, so from a cell on the last chain
    (a worker walking towards the goal steps along it) the new chain is that chain's tail: the
    result equals :func:`predicted_path` exactly, and only the thinning is redone.
    """

    __slots__ = ("owner", "col", "cells", "pos")
    LOOKAHEAD = 32  # cells of the last chain searched for the worker's new cell

    def __init__(self) -> None:
        self.owner: weakref.ref | None = None
        self.col = -1
        self.cells: NDArray[np.int64] | None = None
        self.pos = 0

    def path(self, grid, field, start_xy, goal_xy, owner, col: int, tolerance: float | None = None) -> list[tuple[float, float]]:
        """:func:`predicted_path` (the same points), reusing the last chain when ``(owner, col)``
        names the same field as last time (``owner`` an array that lives as long as the field:
        the field itself with ``col`` 0, as the engine passes, or the stack it is row ``col`` of)."""
        r, c = _start_cell(grid, start_xy)
        cells = None
        if self.cells is not None and self.col == col and self.owner is not None and self.owner() is owner:
            k = _find(self.cells, self.pos, r, c, self.LOOKAHEAD)
            if k >= 0:
                self.pos = k
                cells = self.cells[k:]
        if cells is None:
            rows, cols = field.shape
            if not (0 <= r < rows and 0 <= c < cols) or not math.isfinite(float(field[r, c])):
                cells = None
            else:  # the descent read off the field's directions, computed once for all workers
                cells = _follow(descent_directions(owner, col, field), r, c, rows * cols)
            self.owner, self.col, self.cells, self.pos = weakref.ref(owner), col, cells, 0
            if cells is None:
                return []
        return _thin(grid, cells, start_xy, goal_xy, tolerance)


@njit(cache=True, nogil=True)
def _directions(field: NDArray[np.float32]) -> NDArray[np.int8]:  # pragma: no cover - jit
    """For every cell, the neighbour :func:`_descend` steps to from it (0..7, row-major over
    dr, dc in -1..1 without the centre) or -1 where it stops: the same rule, once for all cells."""
    rows, cols = field.shape
    out = np.full((rows, cols), -1, np.int8)
    for r in range(rows):
        for c in range(cols):
            out[r, c] = _steepest(field, r, c)
    return out


@njit(cache=True, nogil=True)
def _follow(dirs: NDArray[np.int8], r: int, c: int, max_steps: int) -> NDArray[np.int64]:  # pragma: no cover - jit
    """:func:`_descend`'s cells from (r, c), read off :func:`_directions`."""
    n = 1
    k = dirs[r, c]
    rr, cc = r, c
    while k >= 0 and n <= max_steps:  # count first: one allocation
        rr, cc = rr + _DR[k], cc + _DC[k]
        k = dirs[rr, cc]
        n += 1
    out = np.empty((n, 2), np.int64)
    out[0, 0], out[0, 1] = r, c
    for i in range(1, n):
        k = dirs[r, c]
        r, c = r + _DR[k], c + _DC[k]
        out[i, 0], out[i, 1] = r, c
    return out


_DIRECTIONS: dict[tuple[int, int], tuple[weakref.ref, NDArray[np.int8]]] = {}


def descent_directions(owner, col: int, field) -> NDArray[np.int8]:
    """:func:`_directions` of ``field`` (row ``col`` of the array ``owner``), computed once per
    field and kept while ``owner`` lives (1 byte a cell: 2.4 MB for the 100 m x 60 m hall at 5 cm)."""
    key = (id(owner), col)
    hit = _DIRECTIONS.get(key)
    if hit is not None and hit[0]() is owner:
        return hit[1]
    for k in [k for k, (ref, _) in list(_DIRECTIONS.items()) if ref() is None]:
        _DIRECTIONS.pop(k, None)  # (a template built in a worker thread may be here too)
    d = _directions(field)
    _DIRECTIONS[key] = (weakref.ref(owner), d)
    return d


@njit(cache=True, nogil=True)
def _find(cells: NDArray[np.int64], start: int, r: int, c: int, lookahead: int) -> int:  # pragma: no cover - jit
    """Index of cell (r, c) in ``cells[start:start + lookahead]``, or -1."""
    for i in range(start, min(len(cells), start + lookahead)):
        if cells[i, 0] == r and cells[i, 1] == c:
            return i
    return -1


def warm(estimator) -> None:
    """Make the first predicted paths as cheap as the next ones: the step directions of every
    goal field of ``estimator`` computed, the compiled functions loaded (a service calls this
    when it builds a template, not in the first intention)."""
    grid = estimator.graph.grid
    for g in estimator.graph.goals:
        field = goal_field(estimator, g.id)
        if field is None:
            continue
        descent_directions(field, 0, field)  # keyed as the engine's memo keys it: (the field, 0)
        PathMemo().path(grid, field, (g.x, g.y), (g.x, g.y), field, 0)
