"""Robots cut the graph only where they leave less than a worker's width beside them.

Hand-built aisles and halls at 5 cm; the rule against a brute force on the raw
polylines, the incremental update against fresh searches, and the graph command.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.sparse.csgraph import dijkstra

import aislemind as am
from _cli import assert_one_line_error, run
from aislemind import ParameterError
from aislemind.cli import builtin_goals
from aislemind.graph import _jit
from aislemind.graph._distances import _clearance_at
from aislemind.maps import OccupancyGrid, rasterize
from aislemind.twin import generate_warehouse

RES = 0.05


def room(width: float, length: float = 20.0, block: tuple[float, float, float, float] | None = None) -> OccupancyGrid:
    """Free x in [0, length], y in [0, width] (metres), walled round; ``block`` (x0, x1, y0, y1) not free."""
    rows, cols = round(width / RES), round(length / RES)
    free = np.zeros((rows + 2, cols + 2), dtype=bool)
    free[1:-1, 1:-1] = True
    if block is not None:
        x0, x1, y0, y1 = (round(v / RES) + 1 for v in block)
        free[y0:y1, x0:x1] = False
    return OccupancyGrid(free=free, resolution=RES, origin=(-RES, -RES, 0.0), source="room")


def aisle_graph(width: float, length: float = 20.0):
    """A straight aisle along x with goals A (x = 2) and B (x = length - 2) on its centre line."""
    grid = room(width, length)
    goals = [am.Goal("A", 2.0, width / 2), am.Goal("B", length - 2.0, width / 2)]
    return am.build_graph(grid, goals, node_spacing=1.0)


def a_to_b(dist, g):
    return float(dist.matrix[g.goal_nodes[0], 1])


def with_robots(g, robots, **kw):
    d = am.PathDistances(g, **kw)
    free = a_to_b(d, g)
    d.update(robots)
    return d, free, a_to_b(d, g)


# -- the cases of the rule --------------------------------------------------------------
def test_robot_in_a_wide_aisle_leaves_the_way_open():
    g = aisle_graph(6.0)
    d, free, now = with_robots(g, [[10.0, 3.0]])  # centred: 2 m free on either side
    assert not d.blocked.any()
    assert np.isfinite(now) and now - free < 2.0
    assert now == free
    # the paper's rule cuts the aisle
    _, _, paper = with_robots(g, [[10.0, 3.0]], worker_width=None)
    assert np.isinf(paper)


def test_robots_in_an_open_area_cut_nothing():
    grid = room(20.0, 20.0)
    g = am.build_graph(grid, [am.Goal("A", 3.0, 3.0), am.Goal("B", 17.0, 17.0), am.Goal("C", 3.0, 17.0)], node_spacing=1.0)
    d = am.PathDistances(g)
    rng = np.random.default_rng(11)
    robots = rng.uniform(2.6, 17.4, size=(40, 2))  # each at least r + w = 1.6 m from every wall
    robots = robots[np.hypot(*(robots[:, None] - np.array([[3, 3], [17, 17], [3, 17]])).transpose(2, 0, 1)).min(axis=1) > 1.2]
    assert d.blocked_by(robots).sum() == 0
    assert not d.update(robots)
    paper = am.PathDistances(g, worker_width=None)
    assert paper.blocked_by(robots).any()  # the same robots do meet edges


def test_robot_centred_in_a_narrow_aisle_cuts_it():
    g = aisle_graph(2.0)
    d, free, now = with_robots(g, [[10.0, 1.0]])
    assert np.isfinite(free) and np.isinf(now)
    assert d.blocked.any()


def test_robot_in_a_narrow_ring_sends_the_worker_the_long_way_round():
    # a 12 m x 8 m hall round a 8 m x 4 m block: 2 m aisles all round
    grid = room(8.0, 12.0, block=(2.0, 10.0, 2.0, 6.0))
    g = am.build_graph(grid, [am.Goal("A", 4.0, 1.0), am.Goal("B", 8.0, 1.0)], node_spacing=1.0)
    d, free, now = with_robots(g, [[6.0, 1.0]])
    assert_allclose(free, 4.0, atol=3 * RES)
    # round the block on the centre lines (x 1 and 11, y 1 and 7): 3 + 6 + 10 + 6 + 3, corners rounded
    assert_allclose(now, 28.0, atol=0.3)


def test_robot_against_one_wall_of_a_3m_aisle_does_not_cut():
    g = aisle_graph(3.0)
    d, free, now = with_robots(g, [[10.0, 1.05]])  # 5 cm from the wall: 0.95 m free on the far side
    assert not d.blocked.any() and now == free
    d, free, now = with_robots(g, [[10.0, 1.5]])  # centred: 0.5 m either side, too narrow
    assert np.isinf(now)
    # a worker of zero width passes wherever the disc does not reach both walls
    d, free, now = with_robots(g, [[10.0, 1.5]], worker_width=0.0)
    assert now == free
    g = aisle_graph(1.8)
    d, free, now = with_robots(g, [[10.0, 0.9]], worker_width=0.0)  # the disc overlaps both walls
    assert np.isinf(now)


def test_the_cut_follows_the_gap_beside_the_disc():
    # 3 m aisle: the far side has c + o - r = 0.5 + o metres, cut below 0.6 m (o < 0.1)
    g = aisle_graph(3.0)
    d = am.PathDistances(g)
    for o, cut in [(0.0, True), (0.05, True), (0.2, False), (0.5, False), (0.9, False)]:
        assert d.blocked_by([[10.0, 1.5 + o]]).any() == cut, o
        assert d.blocked_by([[10.0, 1.5 - o]]).any() == cut, o
    wide = am.PathDistances(g, worker_width=1.0)  # 0.5 + o < 1: cut up to o = 0.5
    assert wide.blocked_by([[10.0, 1.9]]).any() and not wide.blocked_by([[10.0, 2.1]]).any()


def test_junction_gap_is_measured_to_the_corner():
    # a 3 m aisle (y 0..3, x 0..10) opening into a 6 m wide hall (x 10..16, y 0..6)
    rows, cols = round(6.0 / RES), round(16.0 / RES)
    free = np.zeros((rows + 2, cols + 2), dtype=bool)
    free[1 : round(3.0 / RES) + 1, 1 : cols + 1] = True
    free[1 : rows + 1, round(10.0 / RES) + 1 : cols + 1] = True
    grid = OccupancyGrid(free=free, resolution=RES, origin=(-RES, -RES, 0.0))
    g = am.build_graph(grid, [am.Goal("A", 2.0, 1.5), am.Goal("B", 14.0, 4.0)], node_spacing=1.0)
    d = am.PathDistances(g)
    # at the mouth the corner (10, 3) is 1.5 m from the robot: 0.5 m beside the disc
    assert d.blocked_by([[10.0, 1.5]]).any()
    assert d.update([[10.0, 1.5]]) and np.isinf(a_to_b(d, g))
    # well inside the hall the robot leaves room all round
    assert not d.blocked_by([[13.0, 3.0]]).any()


def test_bad_worker_width():
    g = aisle_graph(3.0, 6.0)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ParameterError, match=r"worker_width must be a non-negative number of metres"):
            am.PathDistances(g, worker_width=bad)
    assert am.PathDistances(g).worker_width == 0.6
    assert am.PathDistances(g, worker_width=None).worker_width is None


# -- the rule against brute force ------------------------------------------------------------
def test_narrowest_gap_kernel_against_dense_sampling():
    rng = np.random.default_rng(5)
    for _ in range(2000):
        a, b = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        if rng.random() < 0.05:
            b = a.copy()
        ca, cb = rng.uniform(0, 2, 2)
        p = rng.uniform(-1.5, 1.5, 2)
        r = rng.uniform(0.2, 1.5)
        got = _jit._narrowest_gap(a[0], a[1], b[0], b[1], ca, cb, p[0], p[1], r)
        t = np.linspace(0, 1, 20001)[:, None]
        x = a + (b - a) * t
        dist = np.hypot(*(x - p).T)
        f = np.where(dist <= r, ca + (cb - ca) * t[:, 0] + dist - r, np.inf)
        ref = f.min()
        if np.isinf(ref):
            assert np.isinf(got) or dist.min() > r - 1e-9
        else:
            assert got <= ref + 1e-9 and got >= ref - 2e-4 * max(np.hypot(*(b - a)), 1e-3) - 1e-9


@pytest.fixture(scope="module")
def warehouse():
    layout = generate_warehouse(2, 3)
    grid = rasterize(layout, 0.1)
    free_xy = grid.cell_to_world(np.argwhere(grid.free))
    rng = np.random.default_rng(0)
    goals = [am.Goal(f"G{i}", *free_xy[i]) for i in rng.choice(len(free_xy), 4, replace=False)]
    return am.build_graph(grid, goals, node_spacing=1.0)


def brute_force(g, robots, radius, width, shrink):
    """Per edge, the least ``c(x) + |x - p| - radius`` over points x of the raw polyline
    (sampled every quarter cell) within ``radius + shrink`` of a robot."""
    res = g.grid.resolution
    best = np.full(g.n_edges, np.inf)
    for e, poly in enumerate(g.edge_polylines):
        c = _clearance_at(g, poly)
        seg = np.hypot(*np.diff(poly, axis=0).T)
        n = np.maximum(np.ceil(seg / (res / 4)).astype(int), 1)
        t = np.concatenate([np.arange(k) / k for k in n] + [[0.0]])
        i = np.concatenate([np.full(k, j) for j, k in enumerate(n)] + [[len(poly) - 2]])
        t[-1] = 1.0
        x = poly[i] + (poly[i + 1] - poly[i]) * t[:, None]
        cx = c[i] + (c[i + 1] - c[i]) * t
        for p in robots:
            dist = np.hypot(*(x - p).T)
            inside = dist <= radius + shrink
            if inside.any():
                best[e] = min(best[e], float((cx + dist - radius)[inside].min()))
    return best


def test_blocked_by_matches_brute_force(warehouse):
    g = warehouse
    res = g.grid.resolution
    tol = 0.15  # the kernel's polylines are simplified to a quarter cell and its clearance linear over 0.5 m
    xmin, xmax, ymin, ymax = g.grid.extent
    rng = np.random.default_rng(1)
    sure_cut = sure_free = 0
    for width in (0.0, 0.6, 1.2):
        d = am.PathDistances(g, worker_width=width)
        for _ in range(4):
            robots = rng.uniform([xmin, ymin], [xmax, ymax], size=(15, 2))
            got = d.blocked_by(robots)
            must = brute_force(g, robots, 1.0, width, -res) < width - tol
            may = brute_force(g, robots, 1.0, width, res) < width + tol
            assert (got | ~must).all() and (may | ~got).all()
            sure_cut += int(must.sum())
            sure_free += int((~may).sum())
    assert sure_cut >= 5 and sure_free > 100


# -- incremental = fresh ---------------------------------------------------------------------
def test_incremental_update_equals_a_fresh_one(warehouse):
    g = warehouse
    d = am.PathDistances(g)
    rng = np.random.default_rng(4)
    walk = np.flatnonzero(np.array(g.node_kind) != "goal")
    changed = cut = 0
    for step in range(120):
        k = rng.integers(0, 10)
        robots = g.node_xy[rng.choice(walk, size=k, replace=False)] + rng.normal(0, 0.4, size=(k, 2))
        if step % 7 == 0:
            robots = robots[:0]
        changed += d.update(robots)
        fresh = am.PathDistances(g)
        fresh.update(robots)
        assert_array_equal(d.blocked, fresh.blocked)
        assert_array_equal(d.matrix, fresh.matrix)
        ref = dijkstra(g.adjacency(d.blocked), directed=False, indices=g.goal_nodes).T
        assert_allclose(d.matrix, ref, rtol=1e-12, atol=0)
        cut += int(d.blocked.any())
    assert changed > 50 and cut > 30
    assert d.recomputations < changed + 1


# -- the graph command -------------------------------------------------------------------------
def test_graph_command_blocked_flags_follow_the_rule(tmp_path):
    # the example warehouse: r1 centred in the 4 m middle aisle (1 m beside it), r2 centred in
    # the 3 m aisle x 9..12 between racks A1 and A2 (0.5 m beside it)
    robots = [{"id": "r1", "x": 15.0, "y": 9.0}, {"id": "r2", "x": 10.5, "y": 5.0}]
    (tmp_path / "robots.jsonl").write_text(json.dumps({"t": 0, "robots": robots}) + "\n")
    base = ("graph", "--map", "example", "--resolution", 0.1, "--robots", "robots.jsonl")
    docs = {}
    for name, extra in (("default", ()), ("wide", ("--worker-width", 1.5)), ("zero", ("--worker-width", 0))):
        proc = run(*base, *extra, "-o", f"{name}.json", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        docs[name] = [e["blocked"] for e in json.loads((tmp_path / f"{name}.json").read_text())["edges"]]
    fp = am.load_map("example", resolution=0.1)
    goals = am.load_goals(builtin_goals("example"), fp.layout)
    g = am.build_graph(fp.grid, goals, node_spacing=1.0)  # graph's default, estimate's graph
    xy = np.array([[r["x"], r["y"]] for r in robots])
    for name, width in (("default", 0.6), ("wide", 1.5), ("zero", 0.0)):
        assert_array_equal(docs[name], am.PathDistances(g, worker_width=width).blocked_by(xy))
    only = {name: am.PathDistances(g, worker_width=w) for name, w in (("default", 0.6), ("wide", 1.5))}
    assert not only["default"].blocked_by(xy[:1]).any() and only["default"].blocked_by(xy[1:]).any()
    assert only["wide"].blocked_by(xy[:1]).any()
    assert not any(docs["zero"])
    proc = run(*base, "--worker-width", -1, "-o", "bad.json", cwd=tmp_path)
    assert_one_line_error(proc, r"worker.width must be (a non-negative number of metres|>= 0)")


@pytest.mark.parametrize(
    "bad", [[{"x": 1.0, "y": 2.0}], [[1.0, 2.0], [3.0]], "r1", [1.0, 2.0, 3.0], [1.0, 2.0, 3.0, 4.0], np.zeros((2, 3))]
)
def test_robots_that_are_not_positions_are_named(bad):
    """PathDistances.update (and blocked_by) with robots that are not (k, 2) positions: an
    InputError naming them, as the estimator's update_robots gives, not numpy's TypeError;
    a flat list of four numbers or (k, 3) rows are not read two numbers at a time."""
    g = am.build_graph(am.rasterize(am.Layout(outline=[(0, 0), (6, 0), (6, 3), (0, 3)], resolution=0.1)))
    with pytest.raises(am.InputError, match=r"robots must be a \(k, 2\) array of x, y metres \(got "):
        am.PathDistances(g).update(bad)
