"""Walking distance fields against exact shortest paths (a visibility graph over rectangle corners)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from aislemind import GoalError
from aislemind.graph._field import sample_field, walking_distance_field, walking_distance_fields
from aislemind.maps import OccupancyGrid

RES = 0.05


def _segment_hits_box(a, b, box, eps=1e-9):
    """Whether segment a-b passes through the open interior of box (x0, y0, x1, y1) (Liang-Barsky)."""
    x0, y0, x1, y1 = box[0] + eps, box[1] + eps, box[2] - eps, box[3] - eps
    d = b - a
    t0, t1 = 0.0, 1.0
    for p, q in ((-d[0], a[0] - x0), (d[0], x1 - a[0]), (-d[1], a[1] - y0), (d[1], y1 - a[1])):
        if abs(p) < 1e-15:
            if q < 0:
                return False
        else:
            t = q / p
            if p < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
    return t0 < t1


def _exact(boxes, source, targets, hall=(12.0, 8.0)):
    """Euclidean shortest path lengths from source to each target round axis-aligned boxes
    inside the hall (0, 0)-``hall``: Dijkstra on the visibility graph of the source, the
    box corners and the target."""
    w_, h_ = hall
    outside = [(-9.0, -9.0, w_ + 9, 0.0), (-9.0, h_, w_ + 9, h_ + 9), (-9.0, -9.0, 0.0, h_ + 9), (w_, -9.0, w_ + 9, h_ + 9)]
    boxes = [*boxes, *outside]
    corners = [np.array(c, float) for x0, y0, x1, y1 in boxes for c in ((x0, y0), (x0, y1), (x1, y0), (x1, y1))]
    out = []
    for tgt in targets:
        pts = [np.asarray(source, float), *corners, np.asarray(tgt, float)]
        n = len(pts)
        w = np.zeros((n, n))
        for i in range(n):
            for j in range(i + 1, n):
                if not any(_segment_hits_box(pts[i], pts[j], bx) for bx in boxes):
                    w[i, j] = w[j, i] = max(np.hypot(*(pts[i] - pts[j])), 1e-12)
        out.append(dijkstra(w, directed=False, indices=0)[-1])
    return np.array(out)


def _grid(width, height, boxes):
    cols, rows = round(width / RES), round(height / RES)
    yc = (np.arange(rows) + 0.5) * RES
    xc = (np.arange(cols) + 0.5) * RES
    free = np.ones((rows, cols), bool)
    for x0, y0, x1, y1 in boxes:
        free[np.ix_((yc > y0) & (yc < y1), (xc > x0) & (xc < x1))] = False
    return OccupancyGrid(free, RES)


def test_open_floor_is_the_straight_line():
    grid = _grid(12.0, 8.0, [])
    goal = np.array([3.02, 4.11])
    field = walking_distance_field(grid, goal)
    rng = np.random.default_rng(1)
    pts = rng.uniform([0.2, 0.2], [11.8, 7.8], size=(400, 2))
    d = sample_field(field, grid, pts)
    exact = np.hypot(*(pts - goal).T)
    far = exact > 1.0
    assert np.max(np.abs(d[far] - exact[far]) / exact[far]) < 0.01
    assert np.max(np.abs(d - exact)) < 0.02  # metres (under half a cell), near the goal too


def test_round_obstacles_within_one_percent_of_exact_paths():
    boxes = [(3.0, 1.0, 4.0, 7.0), (6.0, -1.0, 6.5, 5.0), (8.0, 3.0, 11.0, 3.5), (1.0, 5.5, 2.5, 6.0)]
    grid = _grid(12.0, 8.0, boxes)
    goal = np.array([1.52, 2.03])
    field = walking_distance_field(grid, goal)
    rng = np.random.default_rng(2)
    pts = rng.uniform([0.1, 0.1], [11.9, 7.9], size=(300, 2))
    rc = np.floor(grid.world_to_continuous(pts)).astype(int)
    pts = pts[grid.free[rc[:, 0], rc[:, 1]]][:120]
    exact = _exact(boxes, goal, pts)
    d = sample_field(field, grid, pts)
    hidden = exact > np.hypot(*(pts - goal).T) + 0.3  # the ones that must walk round something
    assert hidden.sum() > 40
    rel = np.abs(d - exact) / exact
    assert np.max(rel[exact > 1.0]) < 0.02
    assert np.median(rel[hidden]) < 0.012
    assert np.all(d > exact - 0.03)  # never shorter than the true shortest walk (but for rounding)


def test_walls_are_not_walked_through_and_closed_rooms_are_unreachable():
    boxes = [(5.0, 0.0, 5.5, 8.0)]  # a wall across the hall
    grid = _grid(10.0, 8.0, boxes)
    field = walking_distance_field(grid, [2.0, 4.0])
    d = sample_field(field, grid, [[8.0, 4.0], [4.0, 4.0]])
    assert np.isinf(d[0]) and d[1] == pytest.approx(2.0, abs=0.02)
    assert np.isinf(field[~grid.free]).all()


def test_a_goal_off_the_floor_is_refused():
    grid = _grid(10.0, 8.0, [(5.0, 0.0, 5.5, 8.0)])
    with pytest.raises(GoalError, match="not on a free cell"):
        walking_distance_field(grid, [5.2, 4.0])
    with pytest.raises(GoalError, match="not on a free cell"):
        walking_distance_field(grid, [50.0, 4.0])


def test_a_goal_beside_a_wall_does_not_leak_through_it():
    boxes = [(5.0, -1.0, 5.05, 6.0)]  # a one-cell wall (from beyond the border) with the goal against it
    grid = _grid(10.0, 8.0, boxes)
    field = walking_distance_field(grid, [4.97, 3.0])
    d = float(sample_field(field, grid, [[5.1, 3.0]])[0])
    exact = float(_exact(boxes, [4.97, 3.0], [[5.1, 3.0]], hall=(10.0, 8.0))[0])
    assert d == pytest.approx(exact, rel=0.02)
    assert exact > 5.0


def test_the_way_round_a_robot_disc_equals_the_walk_round_it_on_the_grid():
    from aislemind.estimation._jit import round_discs

    # a 1 m disc as an obstacle on open floor: the field's walk round it is the reference
    grid0 = _grid(12.0, 8.0, [])
    yc, xc = np.mgrid[0:grid0.shape[0], 0:grid0.shape[1]]
    centre = np.array([6.0, 4.0])
    free = np.hypot((xc + 0.5) * RES - centre[0], (yc + 0.5) * RES - centre[1]) > 1.0
    grid = OccupancyGrid(free, RES)
    goal = np.array([10.5, 4.3])
    field = walking_distance_field(grid, goal)
    starts = np.array([[1.5, 3.7], [2.0, 4.0], [2.5, 4.6], [1.0, 3.2]])
    walk = sample_field(field, grid, starts)
    straight = np.hypot(*(starts - goal).T)
    d = np.repeat(straight[:, None, None], 2, axis=1)  # (P, H, 1): the straight distance
    round_discs(d, starts, goal[None, :], centre[None, :], 1.0, straight[:, None])
    assert np.all(walk > straight + 0.05)  # the disc is in the way of every start
    np.testing.assert_allclose(d[:, 0, 0], walk, rtol=0.02)
    np.testing.assert_allclose(d[:, 1, 0], d[:, 0, 0])


def test_fields_of_several_goals_side_by_side_equal_one_by_one_and_reuse_the_cache(monkeypatch):
    grid = _grid(12.0, 8.0, [(4.0, 2.0, 6.0, 6.0)])
    points = [(1.0, 1.0), (10.5, 7.0), (11.0, 1.0)]
    cache: dict = {}
    stack = walking_distance_fields(grid, points, cache)
    assert stack.shape == (3, *grid.shape) and not stack.flags.writeable
    for i, p in enumerate(points):
        assert np.array_equal(stack[i], walking_distance_field(grid, p))
        assert np.shares_memory(cache[p], stack)  # each field held once
    # a point already in the cache is not solved again
    from aislemind.graph import _field

    solved = []
    monkeypatch.setattr(_field, "walking_distance_field", lambda g, p: solved.append(p) or np.zeros(g.shape, np.float32))
    again = walking_distance_fields(grid, [points[1], (2.0, 7.0)], cache)
    assert solved == [(2.0, 7.0)]
    assert np.array_equal(again[0], stack[1])
    assert walking_distance_fields(grid, []).shape == (0, *grid.shape)
