"""Square buckets of 2-D points, for neighbour queries in the compiled kernels."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["Buckets", "bucket_points"]


class Buckets(NamedTuple):
    """Points sorted into square cells: bucket ``i = row * nx + col`` holds the points
    ``order[start[i]:start[i + 1]]``; cell (row, col) spans
    ``origin + (col, row) * cell`` to one cell further (metres)."""

    origin: NDArray[np.float64]  # (2,) x, y of the lower-left corner
    cell: float  # cell edge, metres
    shape: tuple[int, int]  # (ny, nx)
    start: NDArray[np.intp]  # (ny * nx + 1,)
    order: NDArray[np.intp]  # (n,) point indices, bucket by bucket


def bucket_points(xy: NDArray[np.float64], cell: float, max_cells: int = 1 << 20) -> Buckets:
    """Bucket points (n, 2) in cells of about ``cell`` metres (widened to keep at most
    ``max_cells`` cells)."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    lo = pts.min(axis=0) if len(pts) else np.zeros(2)
    hi = pts.max(axis=0) if len(pts) else np.zeros(2)
    span = hi - lo
    cell = max(float(cell), float(np.sqrt(span[0] * span[1] / max_cells)), float(np.max(span)) / max_cells, 1e-6)
    nx, ny = (np.floor(span / cell).astype(np.intp) + 1).tolist()
    ij = np.floor((pts - lo) / cell).astype(np.intp)
    key = np.minimum(ij[:, 1], ny - 1) * nx + np.minimum(ij[:, 0], nx - 1)
    start = np.zeros(nx * ny + 1, dtype=np.intp)
    np.cumsum(np.bincount(key, minlength=nx * ny), out=start[1:])
    return Buckets(lo, cell, (ny, nx), start, np.argsort(key, kind="stable").astype(np.intp))
