"""Vector floorplans: outline, racks, walls, polygons and a robot network, rasterised."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from skimage.draw import polygon as draw_polygon
from skimage.measure import points_in_poly

from .._errors import MapError
from .._validation import Coordinate, check_map_size, read_yaml, validate
from .._warnings import AislemindWarning
from ._grid import OccupancyGrid

__all__ = ["Layout", "LayoutNode", "Rack", "Wall", "load_layout", "rasterize"]

Point = tuple[Coordinate, Coordinate]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Rack(_Model):
    """A rack: a rectangle centred on (x, y), ``width`` along x and ``depth`` along y before ``yaw``."""

    x: Coordinate
    y: Coordinate
    width: Coordinate = Field(gt=0)
    depth: Coordinate = Field(gt=0)
    yaw: Coordinate = 0.0
    id: str | None = None

    def corners(self) -> np.ndarray:
        """(4, 2) corners in world metres, counter-clockwise."""
        hw, hd = self.width / 2, self.depth / 2
        local = np.array([[-hw, -hd], [hw, -hd], [hw, hd], [-hw, hd]])
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + (self.x, self.y)


class Wall(_Model):
    """A wall: a polyline of ``points`` drawn ``thickness`` metres thick."""

    points: list[Point] = Field(min_length=2)
    thickness: Coordinate = Field(default=0.2, gt=0)


class LayoutNode(_Model):
    """A node of the robot network. Kinds: R walkable, S under a rack, P picking station."""

    id: str
    x: Coordinate
    y: Coordinate
    kind: Literal["R", "S", "P"] = "R"

    @field_validator("id", mode="before")
    @classmethod
    def _str_id(cls, v: object) -> object:
        return str(v) if isinstance(v, int) else v


class Network(_Model):
    """The robots' node network of a :class:`Layout` (the paper's R/S/P nodes).

    Parameters
    ----------
    nodes : list of LayoutNode
        The nodes; their ids are unique.
    edges : list of (str, str)
        Pairs of node ids the robots drive between.

    Raises
    ------
    pydantic.ValidationError
        A duplicate node id, or an edge naming an unknown node.
    """

    nodes: list[LayoutNode] = Field(default_factory=list)
    edges: list[tuple[str, str]] = Field(default_factory=list)

    @field_validator("edges", mode="before")
    @classmethod
    def _str_edges(cls, v: object) -> object:
        if isinstance(v, list):
            return [[str(a) for a in e] if isinstance(e, (list, tuple)) else e for e in v]
        return v

    @model_validator(mode="after")
    def _check(self) -> Network:
        ids = [n.id for n in self.nodes]
        dup = {i for i in ids if ids.count(i) > 1}
        if dup:
            raise ValueError(f"duplicate node id {sorted(dup)[0]!r}")
        known = set(ids)
        for a, b in self.edges:
            for end in (a, b):
                if end not in known:
                    raise ValueError(f"edge ({a}, {b}) names unknown node {end!r}")
        return self


class Layout(_Model):
    """A vector floorplan.

    The walkable floor is the inside of ``outline`` minus racks, walls and
    ``obstacles`` (polygons). Coordinates are metres. ``network`` is the robots'
    node network (the paper's R/S/P nodes); goals can name its nodes.
    """

    name: str = "layout"
    resolution: Coordinate = Field(default=0.05, gt=0)
    outline: list[Point] = Field(min_length=3)
    racks: list[Rack] = Field(default_factory=list)
    walls: list[Wall] = Field(default_factory=list)
    obstacles: list[list[Point]] = Field(default_factory=list)
    network: Network = Field(default_factory=Network)

    @field_validator("obstacles")
    @classmethod
    def _polygons(cls, v: list[list[Point]]) -> list[list[Point]]:
        for i, poly in enumerate(v):
            if len(poly) < 3:
                raise ValueError(f"obstacle {i} needs at least 3 points (got {len(poly)})")
        return v

    @field_validator("outline")
    @classmethod
    def _simple_outline(cls, v: list[Point]) -> list[Point]:
        given = np.asarray(v, float)
        kept = _ring(given)
        pts = given[kept]
        crossing = _crossing(pts) if len(pts) >= 3 else None
        if crossing is not None:
            i, j, (x, y) = crossing
            # edge k of the ring runs from its point k, the user's point kept[k]
            raise ValueError(
                f"the outline crosses itself near ({x:.6g}, {y:.6g}) (its edges {kept[i] + 1} and {kept[j] + 1}, "
                "counting edge 1 from the first point to the second); list its points in order round the floor"
            )
        if len(pts) < 3 or abs(_area(pts)) < 1e-12:
            raise ValueError("the outline encloses no floor (its points lie on one line or repeat)")
        return v

    def node(self, node_id: str) -> LayoutNode:
        """The network node with this id (KeyError if absent)."""
        for n in self.network.nodes:
            if n.id == node_id:
                return n
        raise KeyError(node_id)

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the outline, metres."""
        o = np.asarray(self.outline, float)
        return float(o[:, 0].min()), float(o[:, 1].min()), float(o[:, 0].max()), float(o[:, 1].max())


def _ring(pts: np.ndarray) -> np.ndarray:
    """Indices of a polygon's points without consecutive repeats (the last of each run is kept:
    the edge from it is the next one drawn) nor closing copies of the first."""
    keep = np.ones(len(pts), dtype=bool)
    keep[:-1] = np.any(pts[:-1] != pts[1:], axis=1)
    idx = np.flatnonzero(keep)
    while len(idx) > 1 and np.array_equal(pts[idx[0]], pts[idx[-1]]):
        idx = idx[:-1]
    return idx


def _area(pts: np.ndarray) -> float:
    """Signed area (shoelace), square metres."""
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


_PAIRS_AT_ONCE = 1_000_000  # candidate edge pairs tested in one go
_MAX_PAIRS = 50_000_000  # beyond this many candidates (a few seconds) the outline is not checked


def _crossing(pts: np.ndarray) -> tuple[int, int, tuple[float, float]] | None:
    """A pair of edges (i, j) of a closed polygon that cross each other, and where; None when
    none does. Edge i runs from point i to point i + 1. Only proper crossings count: edges that
    touch (a vertex on another edge, two rooms meeting at a corner, the two sides of a slit
    into a courtyard) leave the inside well defined, and are drawn as such.

    Only edges whose boxes overlap along the sweep's axis (x or y, whichever gives fewer pairs)
    are tested, ``_PAIRS_AT_ONCE`` at a time; an outline with more than ``_MAX_PAIRS`` such pairs
    (tens of thousands of points with long edges side by side) is not checked, with a warning."""
    a, b = pts, np.roll(pts, -1, axis=0)
    n = len(pts)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    plans = []
    for axis in (0, 1):
        order = np.argsort(lo[:, axis], kind="stable")
        last = np.searchsorted(lo[order, axis], hi[order, axis], side="right")  # sorted edges starting before each ends
        count = np.maximum(last - np.arange(n) - 1, 0)
        plans.append((int(count.sum()), order, count))
    total, order, count = min(plans, key=lambda plan: plan[0])
    if total > _MAX_PAIRS:
        warnings.warn(
            f"the outline's {n} points were not checked for edges that cross ({total} pairs of edges side by side)",
            AislemindWarning,
            stacklevel=2,
        )
        return None
    ends = np.cumsum(count)
    k0 = 0
    while k0 < n:
        k1 = max(int(np.searchsorted(ends, (ends[k0 - 1] if k0 else 0) + _PAIRS_AT_ONCE, side="right")), k0 + 1)
        first = np.repeat(np.arange(k0, k1), count[k0:k1])
        offset = np.arange(len(first)) - np.repeat(np.cumsum(count[k0:k1]) - count[k0:k1], count[k0:k1])
        i, j = order[first], order[first + 1 + offset]
        gap = np.abs(i - j)
        keep = (gap != 1) & (gap != n - 1) & np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
        i, j = i[keep], j[keep]
        hit = np.flatnonzero(_cross(a[i], b[i], a[j], b[j]))
        if len(hit):
            u, w = sorted((int(i[hit[0]]), int(j[hit[0]])))
            return u, w, _crossing_point(a[u], b[u], a[w], b[w])
        k0 = k1
    return None


def _orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))


def _within(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """r in the box of p–q (for r on the line through them: on the segment)."""
    return np.all((r >= np.minimum(p, q)) & (r <= np.maximum(p, q)), axis=-1)


def _cross(p: np.ndarray, q: np.ndarray, c: np.ndarray, d: np.ndarray, *, touch: bool = False) -> np.ndarray:
    """Whether segments p–q and c–d (rows) cross: each has its ends strictly on both sides of
    the other; with ``touch``, also where an end of one lies on the other."""
    o1, o2, o3, o4 = _orient(p, q, c), _orient(p, q, d), _orient(c, d, p), _orient(c, d, q)
    out = (o1 * o2 < 0) & (o3 * o4 < 0)
    if touch:
        out |= ((o1 == 0) & _within(p, q, c)) | ((o2 == 0) & _within(p, q, d))
        out |= ((o3 == 0) & _within(c, d, p)) | ((o4 == 0) & _within(c, d, q))
    return out


def _crossing_point(p: np.ndarray, q: np.ndarray, c: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """Where segments p–q and c–d that cross do (their lines are not parallel)."""
    den = (q[0] - p[0]) * (d[1] - c[1]) - (q[1] - p[1]) * (d[0] - c[0])
    t = ((c[0] - p[0]) * (d[1] - c[1]) - (c[1] - p[1]) * (d[0] - c[0])) / den
    at = p + t * (q - p)
    return float(at[0]), float(at[1])


def _segment_quad(a: np.ndarray, b: np.ndarray, half: float) -> np.ndarray:
    d = b - a
    # a degenerate segment becomes a square around the point
    n = np.hypot(*d)
    t = d / n if n > 0 else np.array([1.0, 0.0])
    nrm = np.array([-t[1], t[0]]) * half
    ext = t * half
    return np.array([a - ext + nrm, b + ext + nrm, b + ext - nrm, a - ext - nrm])


def rasterize(layout: Layout, resolution: float | None = None, *, max_cells: int | None = None) -> OccupancyGrid:
    """Rasterise a layout to an :class:`OccupancyGrid` (a cell is free when its centre is).

    The grid covers the outline's bounding box with a one-cell obstacle margin. A grid
    of more than ``max_cells`` cells (default: ``$AISLEMIND_MAX_CELLS`` or 40 million,
    about 4 GB to build the graph) is refused before anything is allocated.
    """
    res = resolution if resolution is not None else layout.resolution
    if isinstance(res, bool) or not isinstance(res, (int, float, np.floating)):
        raise MapError(f"{layout.name}: resolution must be a number of metres (got {type(res).__name__})")
    res = float(res)
    if not np.isfinite(res) or res <= 0:
        raise MapError(f"{layout.name}: resolution must be positive (got {res})")
    xmin, ymin, xmax, ymax = layout.bounds()
    if not all(np.isfinite([xmin, ymin, xmax, ymax])):
        raise MapError(f"{layout.name}: the outline must have finite coordinates")
    origin = (xmin - res, ymin - res, 0.0)
    with np.errstate(over="ignore"):
        cols_f = np.ceil((xmax - xmin) / res) + 2
        rows_f = np.ceil((ymax - ymin) / res) + 2
    check_map_size(layout.name, rows_f, cols_f, res, max_cells)
    cols, rows = int(cols_f), int(rows_f)

    def to_rc(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # skimage.draw.polygon tests integer pixel coordinates, i.e. cell centres
        c = (poly[:, 0] - origin[0]) / res - 0.5
        r = (poly[:, 1] - origin[1]) / res - 0.5
        return r, c

    free = np.zeros((rows, cols), dtype=bool)
    outline = np.asarray(layout.outline, float)
    rr, cc = draw_polygon(*to_rc(outline), shape=free.shape)
    free[rr, cc] = True
    inside = free.copy()
    # (what it is, its polygons): a wall is one quadrilateral per segment
    blocked: list[tuple[str, list[np.ndarray]]] = [
        (f"rack {r.id!r}" if r.id is not None else f"rack {i + 1}", [r.corners()]) for i, r in enumerate(layout.racks)
    ]
    blocked += [(f"obstacle {i + 1}", [np.asarray(p, float)]) for i, p in enumerate(layout.obstacles)]
    for w, wall in enumerate(layout.walls):
        pts = np.asarray(wall.points, float)
        blocked.append((f"wall {w + 1}", [_segment_quad(pts[i], pts[i + 1], wall.thickness / 2) for i in range(len(pts) - 1)]))
    for what, polys in blocked:
        drawn = False
        for poly in polys:
            rr, cc = draw_polygon(*to_rc(poly), shape=free.shape)
            drawn |= bool(inside[rr, cc].any())
            free[rr, cc] = False
        if not drawn and _outside(polys, outline):
            x, y = np.vstack(polys).mean(axis=0)
            raise MapError(
                f"{layout.name}: {what} (centred near ({x:.6g}, {y:.6g})) lies wholly outside the outline "
                f"(x {xmin:g}–{xmax:g}, y {ymin:g}–{ymax:g} m)"
            )
    if not free.any():
        raise MapError(f"{layout.name}: the layout has no free cell at {res} m resolution")
    return OccupancyGrid(free=free, resolution=res, origin=origin, source=layout.name)


def _outside(polys: list[np.ndarray], outline: np.ndarray) -> bool:
    """True when a shape (its polygons) lies outside the outline's polygon: no corner of either
    inside the other, and no edge of the shape meeting one of the outline's (a shape smaller
    than a cell, or thinner than one, draws no cell even where it crosses the floor)."""
    corners = np.vstack(polys)
    if points_in_poly(corners, outline).any():
        return False
    if any(points_in_poly(outline, poly).any() for poly in polys):
        return False
    oa, ob = outline, np.roll(outline, -1, axis=0)
    for poly in polys:
        pa, pb = poly, np.roll(poly, -1, axis=0)
        i, j = np.repeat(np.arange(len(pa)), len(oa)), np.tile(np.arange(len(oa)), len(pa))
        if _cross(pa[i], pb[i], oa[j], ob[j], touch=True).any():
            return False
    return True


def load_layout(path: str | Path, doc: object | None = None) -> Layout:
    """Read a vector layout YAML file (see :class:`Layout`)."""
    path = Path(path)
    data = read_yaml(path, MapError) if doc is None else doc
    if isinstance(data, dict) and "layout" in data and isinstance(data["layout"], dict):
        data = data["layout"]
    if isinstance(data, dict):
        data = {"name": path.stem, **data}
    layout = validate(Layout, data, str(path), MapError)
    turned = [(r.id if r.id is not None else str(i + 1), r.yaw) for i, r in enumerate(layout.racks) if abs(r.yaw) > 2 * math.pi]
    if turned:
        name, yaw = turned[0]
        more = f" and {len(turned) - 1} more" if len(turned) > 1 else ""
        warnings.warn(
            f"{path}: rack {name}'s yaw {yaw:g}{more} looks like degrees, but yaw is read in radians",
            AislemindWarning,
            stacklevel=2,
        )
    return layout


