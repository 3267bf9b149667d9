"""Compiled (numba) sight lines on the occupancy grid: marching a segment through the free
cells with a clearance guard, and the cells in sight of a point.

Plain loops, compiled on first use and cached on disk (``cache=True``);
``NUMBA_DISABLE_JIT=1`` runs them as plain Python. References: ``tests/test_jit.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "march_segments",
    "visible_from",
]


@njit(cache=True, nogil=True)
def _free_at(pr, pc, free, clear, guard):
    r = math.floor(pr)
    c = math.floor(pc)
    rows, cols = free.shape
    if r < 0 or r >= rows or c < 0 or c >= cols:
        return False, 0, 0
    ri, ci = int(r), int(c)
    ok = free[ri, ci]
    if ok and guard > 0.0:
        ok = clear[ri, ci] >= guard
    return ok, ri, ci


@njit(cache=True, nogil=True)
def _march(a0, a1, b0, b1, free, clear, keep_out, min_step):
    guard = keep_out + 1.5 if keep_out > 0.0 else 0.0
    ok, _, _ = _free_at(b0, b1, free, clear, guard)
    if not ok:
        return False
    d0 = b0 - a0
    d1 = b1 - a1
    length = math.hypot(d0, d1)
    scale = length if length > 0.0 else 1.0
    u0 = d0 / scale
    u1 = d1 / scale
    s = 0.0
    while True:
        ok, r, c = _free_at(a0 + u0 * s, a1 + u1 * s, free, clear, guard)
        if not ok:
            return False
        s += max(clear[r, c] - 1.5 - keep_out, min_step)
        if not s < length:
            return True


@njit(cache=True, nogil=True)
def march_segments(ca, cb, free, clear, keep_out, min_step):
    """Whether each segment ca[i] -> cb[i] ((n, 2) continuous (row, col) cells) crosses
    only free cells keeping ``keep_out`` cells of clearance.

    Sphere tracing on the clearance map ``clear`` (cells): from a point whose cell has
    clearance c, no non-free cell lies within ``c - 1.5`` cells, so the march jumps
    that far (at least ``min_step``), testing every cell it lands in, both ends included.
    """
    n = ca.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        out[i] = _march(ca[i, 0], ca[i, 1], cb[i, 0], cb[i, 1], free, clear, keep_out, min_step)
    return out


@njit(cache=True, nogil=True)
def visible_from(o0, o1, free, n_rays):
    """Raster of the free cells in straight sight of the continuous (row, col) point (o0, o1).

    ``n_rays`` rays are marched every half cell to the first cell that is not free (or
    off the grid); a free cell is visible when it is no farther than the shorter of
    the two rays that bracket its bearing, plus half a cell.
    """
    rows, cols = free.shape
    n_steps = int(math.ceil((math.hypot(rows, cols) + 1.0) / 0.5))
    last = (n_steps - 1) * 0.5
    reach = np.full(n_rays, last)
    for k in range(n_rays):
        ang = 2.0 * math.pi * k / n_rays
        dr, dc = math.sin(ang), math.cos(ang)
        for i in range(n_steps):
            s = i * 0.5
            r = math.floor(o0 + dr * s)
            c = math.floor(o1 + dc * s)
            if r < 0 or r >= rows or c < 0 or c >= cols or not free[int(r), int(c)]:
                reach[k] = max(s - 0.5, 0.0)
                break
    mask = np.zeros((rows, cols), dtype=np.bool_)
    per_ray = 2.0 * math.pi / n_rays
    for r in range(rows):
        for c in range(cols):
            if not free[r, c]:
                continue
            dr = r + 0.5 - o0
            dc = c + 0.5 - o1
            pos = (math.atan2(dr, dc) % (2.0 * math.pi)) / per_ray
            lo = int(math.floor(pos)) % n_rays
            limit = min(reach[lo], reach[(lo + 1) % n_rays])
            mask[r, c] = math.hypot(dr, dc) <= limit + 0.5
    return mask
