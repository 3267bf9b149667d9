"""The walkable floor of a real map: free specks and slivers that no person can use dropped, and
obstacle specks in the floor (a SLAM map's noise) cleared."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi

from .._validation import check_number
from .._warnings import AislemindWarning
from ._grid import OccupancyGrid

__all__ = ["FloorReport", "walkable_floor"]

MIN_WIDTH = 0.4
"""Metres: a free region narrower than this everywhere holds no person (shoulder width)."""
MIN_AREA = 1.0
"""Square metres: a free region smaller than this is a speck of a map, not floor to walk to."""
MIN_OBSTACLE = 0.01
"""Square metres: an obstacle (or unknown) speck smaller than this (a 10 cm square) inside the
floor, with no other obstacle within a person's width, is a SLAM map's noise or a thin pole,
which nobody walks round as round an obstacle that splits a way: it is cleared, so that it
makes no loop of Voronoi graph."""


@dataclass(frozen=True)
class FloorReport:
    """What :func:`walkable_floor` dropped.

    Attributes
    ----------
    regions : int
        Free regions (8-connected) of the map as loaded.
    kept : int
        Regions kept (large and wide enough, or holding a goal).
    dropped_area : float
        Square metres of free floor dropped.
    min_width, min_area : float
        The thresholds used, metres and square metres.
    goal_regions : tuple of tuple of str
        The goals grouped by the region they lie in, when they lie in more than one
        (then some goal cannot be walked to from another); empty otherwise.
    specks : int
        Obstacle (or unknown) specks smaller than ``min_obstacle`` cleared from the floor
        (specks less than a person's width apart count as one).
    speck_area : float
        Their square metres.
    min_obstacle : float
        The threshold used, square metres.
    """

    regions: int
    kept: int
    dropped_area: float
    min_width: float
    min_area: float
    goal_regions: tuple[tuple[str, ...], ...] = ()
    specks: int = 0
    speck_area: float = 0.0
    min_obstacle: float = 0.0

    @property
    def dropped(self) -> int:
        return self.regions - self.kept

    def summary(self) -> str:
        """One line for the command line's output."""
        parts = []
        if self.dropped:
            parts.append(
                f"kept {self.kept} of {self.regions} free regions ({self.dropped} narrower than "
                f"{self.min_width:g} m or under {self.min_area:g} m² dropped, {self.dropped_area:.2f} m²)"
            )
        if self.specks:
            parts.append(
                f"cleared {self.specks} obstacle speck{'s' if self.specks > 1 else ''} under {self.min_obstacle:g} m² "
                f"({self.speck_area:.3g} m²)"
            )
        return "floor: " + ("; ".join(parts) if parts else f"kept all {self.regions} free regions")


def walkable_floor(
    grid: OccupancyGrid,
    *,
    min_width: float = MIN_WIDTH,
    min_area: float = MIN_AREA,
    goals: Sequence[object] = (),
    min_obstacle: float = MIN_OBSTACLE,
) -> tuple[OccupancyGrid, FloorReport]:
    """Drop the free regions of a map that no person can walk in, and clear obstacle specks.

    Real maps (a SLAM scan, a hand-cleaned PGM) hold free specks and slivers inside
    racks and walls; each would become an isolated bit of Voronoi graph. A connected
    free region is dropped when it is smaller than ``min_area`` square metres or
    narrower than ``min_width`` metres everywhere (no cell with ``min_width / 2`` of
    clearance), unless a goal lies in it. The regions kept are left exactly as they
    are (no smoothing of walls or corners), so a clean map is returned unchanged (the
    same object). At least the largest region is always kept.

    They also hold obstacle specks in the floor (noise, a person walking by while the
    map was made): each would split the Voronoi graph into a loop round it, and with a
    speck in 500 cells a 60 x 40 m hall's graph grew from 30 nodes to 5 000. Non-free
    cells (obstacle and unknown alike) are grouped with every other within ``MIN_WIDTH``
    (0.4 m, a person's width) of them, so that a wall drawn as a broken line, a fence or a
    row of posts is one barrier; a group of less than ``min_obstacle`` square metres of
    such cells that reaches neither the map's edge nor a larger group is made free.

    Parameters
    ----------
    grid : OccupancyGrid
    min_width, min_area : float
        Metres and square metres; 0 keeps every region on that count.
    min_obstacle : float
        Square metres (0.01 by default, a 10 cm square: a pixel or four at 5 cm); 0
        clears nothing.
    goals : sequence of Goal
        Objects with ``id``, ``x``, ``y`` (metres): the regions they lie in are kept,
        and :attr:`FloorReport.goal_regions` says when they lie in different ones (with
        an :class:`AislemindWarning`: no walk leads from one group to the other).

    Returns
    -------
    (OccupancyGrid, FloorReport)
    """
    min_width = float(check_number("min_width", min_width, lo=0))  # type: ignore[arg-type]
    min_area = float(check_number("min_area", min_area, lo=0))  # type: ignore[arg-type]
    min_obstacle = float(check_number("min_obstacle", min_obstacle, lo=0))  # type: ignore[arg-type]
    grid, specks, speck_area = _clear_specks(grid, min_obstacle)
    labels, n = ndi.label(grid.free, structure=np.ones((3, 3), bool))
    rows, cols = grid.shape
    goal_label: dict[str, int] = {}
    for g in goals:
        xy = (float(g.x), float(g.y))  # type: ignore[attr-defined]
        r, c = grid.cell_of(*xy)
        if not (0 <= r < rows and 0 <= c < cols):
            continue
        if labels[r, c] == 0:  # a goal just inside a wall: the region it will be moved to
            q, _ = grid.nearest_free(np.array(xy))
            r, c = grid.cell_of(float(q[0]), float(q[1]))
        if labels[r, c] > 0:
            goal_label[str(g.id)] = int(labels[r, c])  # type: ignore[attr-defined]
    by_region: dict[int, list[str]] = {}
    for gid, lab in goal_label.items():
        by_region.setdefault(lab, []).append(gid)
    split = tuple(tuple(v) for v in by_region.values()) if len(by_region) > 1 else ()
    if split:
        groups = "; ".join(", ".join(repr(g) for g in grp[:5]) + (", ..." if len(grp) > 5 else "") for grp in split[:4])
        warnings.warn(
            f"{grid.source}: the goals lie on {len(split)} floor regions not connected to each other ({groups}): "
            "no walk leads from one group to another",
            AislemindWarning,
            stacklevel=2,
        )
    if n == 0 or (min_width == 0 and min_area == 0):
        return grid, FloorReport(n, n, 0.0, min_width, min_area, split, specks, speck_area, min_obstacle)
    index = np.arange(1, n + 1)
    cell_area = grid.resolution**2
    area = np.bincount(labels.ravel(), minlength=n + 1)[1:] * cell_area
    widest = np.asarray(ndi.maximum(grid.clearance, labels, index), float)  # metres of clearance, per region
    # clearance runs centre to centre: a region w metres wide has up to about w / 2 at its middle cell
    keep = (area >= min_area) & (widest >= min_width / 2)
    small = {gid: lab for gid, lab in goal_label.items() if not keep[lab - 1]}
    if small:  # kept for its goal, but no person fits there: a map or a goal placed wrong?
        gid, lab = next(iter(small.items()))
        more = f" (and {len(small) - 1} more goal{'s' if len(small) > 2 else ''})" if len(small) > 1 else ""
        warnings.warn(
            f"{grid.source}: goal {gid!r}{more} lies on a free region of {area[lab - 1]:.2g} m², about "
            f"{2 * widest[lab - 1]:.2g} m wide at most: under min_area {min_area:g} m² or narrower than min_width "
            f"{min_width:g} m, room for nobody (is the map's resolution or the goal right?)",
            AislemindWarning,
            stacklevel=2,
        )
    if n == 1:
        return grid, FloorReport(n, n, 0.0, min_width, min_area, split, specks, speck_area, min_obstacle)
    for lab in goal_label.values():
        keep[lab - 1] = True
    if not keep.any():
        keep[int(np.argmax(area))] = True
    if keep.all():
        return grid, FloorReport(n, n, 0.0, min_width, min_area, split, specks, speck_area, min_obstacle)
    lut = np.concatenate([[False], keep])
    free = lut[labels]
    dropped_area = float(area[~keep].sum())
    out = OccupancyGrid(free=free, resolution=grid.resolution, origin=grid.origin, unknown=grid.unknown, source=grid.source)
    return out, FloorReport(n, int(keep.sum()), dropped_area, min_width, min_area, split, specks, speck_area, min_obstacle)


def _clear_specks(grid: OccupancyGrid, min_obstacle: float) -> tuple[OccupancyGrid, int, float]:
    """``grid`` with its non-free specks under ``min_obstacle`` m² made free (see
    :func:`walkable_floor`), how many and their area; the same object when there are none."""
    if min_obstacle <= 0:
        return grid, 0, 0.0
    solid = ~grid.free
    # obstacles less than a person's width apart (MIN_WIDTH) are one group: a wall drawn as a
    # broken line, a fence, rack uprights are a barrier together, not specks one by one
    near = grid.clearance <= MIN_WIDTH / 2 + 0.5 * grid.resolution
    labels, n = ndi.label(near | solid, structure=np.ones((3, 3), bool))
    if n == 0:
        return grid, 0, 0.0
    size = np.bincount(labels[solid], minlength=n + 1)  # obstacle cells per group
    small = (size > 0) & (size * grid.resolution**2 < min_obstacle)
    small[0] = False
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    small[edge] = False  # the outside, or what reaches it
    if not small.any():
        return grid, 0, 0.0
    speck = small[labels] & solid
    unknown = None if grid.unknown is None else grid.unknown & ~speck
    out = dataclasses.replace(grid, free=grid.free | speck, unknown=unknown)
    return out, int(small.sum()), float(speck.sum() * grid.resolution**2)
