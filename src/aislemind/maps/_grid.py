"""The occupancy grid and its world <-> cell conversions."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage as ndi

from .._errors import MapError
from .._validation import check_map_frame

__all__ = ["OccupancyGrid"]

_FAR = 2.0**53  # cells: any coordinate beyond lies far outside every grid


_ROWS_AT_ONCE = 256  # rows of a map worked on at once (image conversion, distances): bounded memory


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A walkable/not-walkable raster of the floor in world coordinates.

    Row 0 of the arrays is the *bottom* row of the map (the row that contains
    ``origin``), as in ROS ``nav_msgs/OccupancyGrid``; images are flipped when
    loaded. Cell ``(row, col)`` covers the square whose lower-left corner is
    ``origin + R(yaw) @ (col, row) * resolution``.

    Parameters
    ----------
    free : (rows, cols) ndarray of bool
        True where a person can walk. Unknown cells are not free.
    resolution : float
        Cell edge length, metres.
    origin : (x, y, yaw)
        World pose of the lower-left corner of cell (0, 0): metres, metres, radians.
    unknown : (rows, cols) ndarray of bool, optional
        Cells whose occupancy is unknown (only for drawing; they are not free).
    source : str
        Where the grid came from, used in messages.
    """

    free: NDArray[np.bool_]
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    unknown: NDArray[np.bool_] | None = None
    source: str = "<grid>"
    _cos: float = field(init=False, repr=False)
    _sin: float = field(init=False, repr=False)
    _origin_yx: NDArray[np.float64] = field(init=False, repr=False)  # (oy, ox), for the unrotated fast path

    def __post_init__(self) -> None:
        free = np.asarray(self.free, dtype=bool)
        if free.ndim != 2 or free.size == 0:
            raise MapError(f"{self.source}: the occupancy grid must be a non-empty 2-D array")
        if not np.isfinite(self.resolution) or self.resolution <= 0:
            raise MapError(f"{self.source}: resolution must be a positive number of metres (got {self.resolution})")
        if not free.any():
            raise MapError(f"{self.source}: the map has no free cell")
        free.setflags(write=False)
        object.__setattr__(self, "free", free)
        if self.unknown is not None:
            unk = np.asarray(self.unknown, dtype=bool)
            unk.setflags(write=False)
            object.__setattr__(self, "unknown", unk)
        ox, oy, yaw = (float(v) for v in self.origin)
        if not all(math.isfinite(v) for v in (ox, oy, yaw)):
            raise MapError(f"{self.source}: origin must be finite (got ({ox:g}, {oy:g}, {yaw:g}))")
        check_map_frame(self.source, float(self.resolution), (ox, oy), *free.shape)
        object.__setattr__(self, "origin", (ox, oy, yaw))
        object.__setattr__(self, "_cos", float(np.cos(yaw)))
        object.__setattr__(self, "_sin", float(np.sin(yaw)))
        origin_yx = np.array([oy, ox])
        origin_yx.setflags(write=False)
        object.__setattr__(self, "_origin_yx", origin_yx)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return self.free.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the grid in world metres (yaw = 0 only)."""
        rows, cols = self.shape
        ox, oy, _ = self.origin
        return (ox, ox + cols * self.resolution, oy, oy + rows * self.resolution)

    def view_extent(self, margin: float = 0.5) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) in world metres of the *mapped* area (free or obstacle,
        not unknown), with ``margin`` metres round it (within the map), for pictures: a small arena in a
        large canvas of unknown space is shown at the arena's size. Any yaw is taken into
        account (the box holds the rotated map's mapped cells)."""
        known = ~self.unknown if self.unknown is not None else np.ones(self.shape, bool)
        # a 2-D array reduced along one axis: an array (numpy's stubs also allow a scalar)
        rows_any, cols_any = cast(NDArray[np.bool_], known.any(axis=1)), cast(NDArray[np.bool_], known.any(axis=0))
        if not rows_any.any():
            r0, r1, c0, c1 = 0, self.shape[0], 0, self.shape[1]
        else:
            r0, r1 = int(np.argmax(rows_any)), len(rows_any) - int(np.argmax(rows_any[::-1]))
            c0, c1 = int(np.argmax(cols_any)), len(cols_any) - int(np.argmax(cols_any[::-1]))
        def box(r0: float, r1: float, c0: float, c1: float) -> tuple[np.ndarray, np.ndarray]:
            corners = self.cell_to_world(np.array([[r0, c0], [r0, c1], [r1, c0], [r1, c1]], float))
            return corners.min(axis=0), corners.max(axis=0)

        lo, hi = box(r0, r1, c0, c1)
        full_lo, full_hi = box(0, self.shape[0], 0, self.shape[1])  # no margin beyond the map itself
        lo, hi = np.maximum(lo - margin, full_lo), np.minimum(hi + margin, full_hi)
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))

    # -- conversions ---------------------------------------------------------
    def world_to_continuous(self, xy: ArrayLike) -> NDArray[np.float64]:
        """World points (..., 2) in metres to continuous (row, col) cell coordinates.

        Cell ``(r, c)`` spans ``[r, r + 1) x [c, c + 1)``; its centre is at ``r + 0.5``.
        """
        p = np.asarray(xy, dtype=float)
        if self.origin[2] == 0.0:  # the usual map (a hot path: a few calls per estimator update)
            with np.errstate(over="ignore", invalid="ignore"):  # points near 1e308: inf, far outside
                return (p[..., ::-1] - self._origin_yx) / self.resolution
        ox, oy, _ = self.origin
        dx = p[..., 0] - ox
        dy = p[..., 1] - oy
        out = np.empty(p.shape[:-1] + (2,))
        with np.errstate(over="ignore", invalid="ignore"):  # points near 1e308: inf, far outside
            out[..., 1] = (self._cos * dx + self._sin * dy) / self.resolution
            out[..., 0] = (-self._sin * dx + self._cos * dy) / self.resolution
        return out

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The (row, col) cell of one world point (metres); may lie outside the grid.

        Equal to :meth:`world_to_cell` on that point, without array overhead.
        """
        ox, oy, _ = self.origin
        dx, dy = x - ox, y - oy
        r = (-self._sin * dx + self._cos * dy) / self.resolution
        c = (self._cos * dx + self._sin * dy) / self.resolution
        # far off the map (1e308 overflows to inf) or NaN: a cell outside the grid, not OverflowError
        if not (-_FAR < r < _FAR and -_FAR < c < _FAR):
            return (-1, -1)
        return math.floor(r), math.floor(c)

    def world_to_cell(self, xy: ArrayLike) -> NDArray[np.int64]:
        """World points (..., 2) in metres to integer (row, col) cells (may be outside the grid)."""
        rc = self.world_to_continuous(xy)
        # far off the map, inf or NaN: a cell outside the grid (casting those to int is undefined)
        far = ~(np.abs(rc) < _FAR).all(axis=-1)
        if far.any():
            rc[far] = -1.0
        return np.floor(rc).astype(np.int64)

    def cell_to_world(self, rc: ArrayLike) -> NDArray[np.float64]:
        """Integer or continuous (row, col) (..., 2) to world metres; integers map to cell centres."""
        a = np.asarray(rc)
        q = a.astype(float) + (0.5 if np.issubdtype(a.dtype, np.integer) else 0.0)
        u = q[..., 1] * self.resolution
        v = q[..., 0] * self.resolution
        ox, oy, _ = self.origin
        x = ox + self._cos * u - self._sin * v
        y = oy + self._sin * u + self._cos * v
        return np.stack([x, y], axis=-1)

    def contains(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Whether world points (..., 2) lie inside the grid's area."""
        rc = self.world_to_cell(xy)
        rows, cols = self.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < rows) & (rc[..., 1] >= 0) & (rc[..., 1] < cols)

    def is_free(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Whether world points (..., 2) lie on a walkable cell (False outside the map)."""
        rc = self.world_to_cell(xy)
        rows, cols = self.shape
        inside = (rc[..., 0] >= 0) & (rc[..., 0] < rows) & (rc[..., 1] >= 0) & (rc[..., 1] < cols)
        out = np.zeros(inside.shape, dtype=bool)
        out[inside] = self.free[rc[..., 0][inside], rc[..., 1][inside]]
        return out

    def blocked_by(self, xy: ArrayLike) -> str:
        """What keeps a world point (x, y) that is not free off the floor, for messages:
        ``"in unknown space"`` (unmapped, grey in a ROS map), ``"outside the map"`` or
        ``"inside an obstacle"``."""
        r, c = self.cell_of(*(float(v) for v in np.asarray(xy, float).reshape(2)))
        rows, cols = self.shape
        if not (0 <= r < rows and 0 <= c < cols):
            return "outside the map"
        if self.unknown is not None and self.unknown[r, c]:
            return "in unknown space"
        return "inside an obstacle"

    # -- derived rasters (computed once, on first use) ------------------------
    @cached_property
    def clearance(self) -> NDArray[np.float64]:
        """Distance from each free cell centre to the nearest non-free cell centre, metres (0 off the floor)."""
        # Pad with obstacles so that the map border counts as a wall.
        padded = np.pad(self.free, 1, constant_values=False)
        # the nearest obstacle of every cell (scipy's feature transform), and from it the
        # distance a block of rows at a time: scipy's own distances hold the offsets as
        # float64 for the whole map at once (512 MB on 16 M cells); the same arithmetic
        # (integer offsets, squared, summed, square root) gives the same values
        ft = ndi.distance_transform_edt(padded, return_distances=False, return_indices=True)
        rows, cols = self.shape
        d = np.empty(self.shape)
        cc = np.arange(1, cols + 1)
        for r0 in range(0, rows, _ROWS_AT_ONCE):
            r1 = min(r0 + _ROWS_AT_ONCE, rows)
            dr = (ft[0, r0 + 1 : r1 + 1, 1:-1] - np.arange(r0 + 1, r1 + 1)[:, None]).astype(np.float64)
            dc = (ft[1, r0 + 1 : r1 + 1, 1:-1] - cc[None, :]).astype(np.float64)
            d[r0:r1] = np.sqrt(dr * dr + dc * dc) * self.resolution
        d.setflags(write=False)
        return d

    @cached_property
    def _nearest_free(self) -> NDArray[np.int32]:
        """(2, rows, cols): the row and column of each cell's nearest free cell."""
        return ndi.distance_transform_edt(~self.free, return_distances=False, return_indices=True)

    def nearest_free(self, xy: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Nearest free cell centre to each world point inside the grid.

        Returns
        -------
        points : (..., 2) ndarray, metres
        distance : (...) ndarray, metres (0 for a point on a free cell)
        """
        rc = self.world_to_cell(xy)
        idx = self._nearest_free
        r, c = rc[..., 0], rc[..., 1]
        nr, nc = idx[0][r, c], idx[1][r, c]
        pts = self.cell_to_world(np.stack([nr, nc], axis=-1))
        moved = np.where(self.free[r, c], 0.0, np.linalg.norm(pts - np.asarray(xy, float), axis=-1))
        return pts, moved

    def visible_from(self, xy: ArrayLike, n_rays: int = 4096) -> NDArray[np.bool_]:
        """Raster of the free cells in straight sight of a point.

        Casts ``n_rays`` rays, sampled every half cell, to the first non-free cell; a
        cell is visible when it is no farther than the shorter of the two rays that
        bracket its bearing (conservative at obstacle corners). Returns a
        (rows, cols) bool array.
        """
        from ._sight_jit import visible_from  # numba: imported on first use, not with the package

        o = self.world_to_continuous(np.asarray(xy, float))
        return visible_from(float(o[0]), float(o[1]), self.free, int(n_rays))

    def line_of_sight(self, a: ArrayLike, b: ArrayLike, step: float = 0.5, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether the straight segments a -> b (broadcast (..., 2), metres) cross only free cells.

        With ``margin > 0`` (metres), whether the segment keeps at least that clearance
        (conservatively, to within a cell): then every segment between points within
        ``margin`` of its ends is free too.

        The segments are marched by the clearance map: from a point whose cell has
        clearance c (cells), no non-free cell lies within ``c - 1.5`` cells, so the
        march jumps that far; near obstacles it advances ``step`` cells (half a cell
        by default) and tests every cell it lands in, both ends included. The cost
        follows the number of obstacles passed closely, not the segment's length in
        cells, so fine maps cost little more than coarse ones.
        """
        from ._sight_jit import march_segments  # numba: imported on first use, not with the package

        a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        shape = a.shape[:-1]
        ca = np.ascontiguousarray(self.world_to_continuous(a).reshape(-1, 2))
        cb = np.ascontiguousarray(self.world_to_continuous(b).reshape(-1, 2))
        visible = march_segments(ca, cb, self.free, self.clearance_cells, float(margin) / self.resolution, float(step))
        return visible.reshape(shape)

    @cached_property
    def clearance_cells(self) -> NDArray[np.float64]:
        """:attr:`clearance` in cells (what the compiled sight-line kernels read)."""
        return self.clearance / self.resolution
