"""Walking distance fields against exact shortest paths (a visibility graph over rectangle corners)."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

import aislemind as am_errors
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
    for r in (0.0, 0.25):
        cache: dict = {}
        stack = walking_distance_fields(grid, points, cache, body_radius=r)
        assert stack.shape == (3, *grid.shape) and not stack.flags.writeable
        for i, p in enumerate(points):
            assert np.array_equal(stack[i], walking_distance_field(grid, p, body_radius=r))
            assert np.shares_memory(cache[(*p, r)], stack)  # each field held once
    # a point already in the cache (at the same body radius) is not solved again
    from aislemind.graph import _field

    solved = []  # the seeds marched from (continuous cells)

    def march(job, free):
        solved.append((*job.rc, job.roomy))
        return np.zeros(free.shape, np.float32)

    monkeypatch.setattr(_field, "_run_march", march)
    again = walking_distance_fields(grid, [points[1], (2.0, 7.0)], cache, body_radius=0.25)
    assert solved == [(*grid.world_to_continuous(np.array([2.0, 7.0])), True)]  # the new point only, on the roomy cells
    assert np.array_equal(again[0], stack[1]) and not again[1].any()
    walking_distance_fields(grid, [points[1]], cache, body_radius=0.5)
    assert solved[-1][:2] == tuple(grid.world_to_continuous(np.array(points[1])))  # another radius is another field
    assert walking_distance_fields(grid, []).shape == (0, *grid.shape)


# run in a fresh interpreter: fields are marched in forked processes only from a process that
# runs no other thread, and a test session may hold some (dask's offload thread, for one)
_IN_PROCESSES = """
import concurrent.futures, multiprocessing, os, sys, threading
import numpy as np
from aislemind.graph import _field
from aislemind.graph._field import walking_distance_fields
from aislemind.maps import OccupancyGrid

def grid(width, height, boxes, res=0.05):
    cols, rows = round(width / res), round(height / res)
    yc, xc = (np.arange(rows) + 0.5) * res, (np.arange(cols) + 0.5) * res
    free = np.ones((rows, cols), bool)
    for x0, y0, x1, y1 in boxes:
        free[np.ix_((yc > y0) & (yc < y1), (xc > x0) & (xc < x1))] = False
    return OccupancyGrid(free, res)

# when: more than one march, enough cells, more than one core, no other thread, not a daemon
_field._cores = lambda: 4
big = _field._PROCESS_CELLS
assert _field._workers(2, big // 2) == 2
assert not _field._workers(1, big)  # one march: nothing to run beside it
assert not _field._workers(3, big // 4)  # too few cells to pay for the fork
_field._cores = lambda: 1
assert not _field._workers(2, big)  # one core
_field._cores = lambda: 4
stop = threading.Event()
other = threading.Thread(target=stop.wait)
other.start()  # another thread alive (a service's network loop): a fork would copy a lock it may hold
assert not _field._workers(2, big)
stop.set()
other.join()
assert _field._workers(2, big) == 2
with multiprocessing.get_context("fork").Pool(1) as pool:  # a daemonic worker (an evaluation's pool)
    assert pool.apply(_field._workers, (2, big)) == 0
with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:  # not daemonic
    assert pool.submit(_field._workers, 2, big).result() == 0
_field._available_memory = lambda: 3 * _field._MARCH_BYTES_PER_CELL * big  # room for three marches' arrays
assert _field._workers(8, big) == 3
_field._available_memory = lambda: _field._MARCH_BYTES_PER_CELL * big  # room for one: march here
assert _field._workers(8, big) == 0
_field._available_memory = lambda: None  # unknown: as many as there are cores
assert _field._workers(8, big) == 4

# the fields marched in worker processes are those marched here, bit for bit
g = grid(12.0, 8.0, [(4.0, 2.0, 6.0, 6.0)])
points = [(1.0, 1.0), (10.5, 7.0), (11.0, 1.0), (4.1, 1.9)]  # the last at the box's corner: cramped for a body
here = {r: walking_distance_fields(g, points, body_radius=r) for r in (0.0, 0.25)}
pools = []

class Counted(concurrent.futures.ProcessPoolExecutor):
    def __init__(self, *args, **kwargs):
        pools.append(kwargs["mp_context"].get_start_method())
        super().__init__(*args, **kwargs)

concurrent.futures.ProcessPoolExecutor = Counted
_field._PROCESS_CELLS = 0  # this small grid too
_field._cores = lambda: 2
marched_in = os.path.join(sys.argv[1], "pids")  # where each march ran (a pool that broke would march here)
march = _field._run_march

def recorded(job, free):
    with open(marched_in, "a") as fh:
        print(os.getpid(), file=fh)
    return march(job, free)

_field._run_march = recorded  # the forked workers inherit it
for r in (0.0, 0.25):
    assert np.array_equal(walking_distance_fields(g, points, body_radius=r), here[r])
assert pools == ["fork", "fork"], pools
pids = open(marched_in).read().split()
assert len(pids) == 2 * len(points) and str(os.getpid()) not in pids and 1 < len(set(pids)) <= 4, pids
print("ok")
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fields are marched in forked processes only on Linux")
def test_fields_are_marched_in_worker_processes_where_safe_and_equal_those_marched_in_process(tmp_path):
    """Fast marching holds the GIL: on a large grid the goals are marched in forked worker
    processes (only where a fork is safe and pays), and the fields are those marched one
    after another in the process, bit for bit."""
    import subprocess

    done = subprocess.run([sys.executable, "-c", _IN_PROCESSES, str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]


# -- a walker with a body: the centre keeps body_radius from every wall --------------------
R_BODY = 0.25


def test_with_a_body_the_way_round_obstacles_keeps_the_radius_from_them():
    """Between the shortest ways round the box inflated to a square by r / sqrt(2) (inside the
    rounded box the centre must stay out of) and by r (outside it)."""
    boxes = [(4.0, 2.0, 6.0, 6.0), (8.0, 5.0, 9.0, 8.0)]
    grid = _grid(12.0, 8.0, boxes)
    src, targets = (2.0, 4.0), [(9.5, 3.0), (7.0, 1.0), (10.5, 6.5), (7.0, 7.0)]
    got = sample_field(walking_distance_field(grid, src, body_radius=R_BODY), grid, np.array(targets))

    def grown(a):
        return [(x0 - a, y0 - a, x1 + a, y1 + a) for x0, y0, x1, y1 in boxes]

    hall = (12.0 - 2 * R_BODY, 8.0 - 2 * R_BODY)  # the hall's walls keep the centre off too
    shift = np.array([R_BODY, R_BODY])

    def exact(a):
        moved = [(x0 - R_BODY, y0 - R_BODY, x1 - R_BODY, y1 - R_BODY) for x0, y0, x1, y1 in grown(a)]
        return _exact(moved, np.array(src) - shift, [np.array(t) - shift for t in targets], hall=hall)

    lo, hi = exact(R_BODY / np.sqrt(2.0)), exact(R_BODY)
    point = sample_field(walking_distance_field(grid, src), grid, np.array(targets))
    assert np.all(hi > point + 0.05)  # the body makes a difference on every one of these ways
    assert np.all(got >= 0.99 * lo) and np.all(got <= 1.02 * hi)


def test_with_a_body_a_gap_narrower_than_the_walker_is_no_way_through():
    # two boxes across the hall, 0.4 m apart; a 0.8 m door in another wall
    narrow = _grid(12.0, 8.0, [(5.0, 0.0, 5.5, 3.8), (5.0, 4.2, 5.5, 8.0)])
    door = _grid(12.0, 8.0, [(5.0, 0.0, 5.5, 3.6), (5.0, 4.4, 5.5, 8.0)])
    far = np.array([9.0, 4.0])
    assert sample_field(walking_distance_field(narrow, (2.0, 4.0)), narrow, far) == pytest.approx(7.0, rel=0.01)
    assert sample_field(walking_distance_field(narrow, (2.0, 4.0), body_radius=R_BODY), narrow, far) == np.inf
    assert sample_field(walking_distance_field(door, (2.0, 4.0), body_radius=R_BODY), door, far) == pytest.approx(7.0, rel=0.01)


def test_the_default_body_closes_a_gap_under_0_4_m_and_keeps_a_0_45_m_door_open():
    """The default's 0.2 m at 5 cm: a gap of 0.40 m (the floor filter's min width) is no way
    through, a door a scanned map draws 0.45 m wide is; a body of 0.25 m would close that too."""
    from aislemind.estimation import PRESETS

    r = PRESETS["default"].body_radius
    far = np.array([9.0, 4.0])
    for width, open_at_r, open_at_025 in ((0.40, False, False), (0.45, True, False)):
        free = np.ones((160, 240), bool)
        free[:, 100:110] = False  # a wall 0.5 m thick at x = 5 m
        cells = round(width / RES)
        free[80 - cells // 2 : 80 - cells // 2 + cells, 100:110] = True  # the gap
        grid = OccupancyGrid(free, RES)
        for radius, want in ((r, open_at_r), (0.25, open_at_025)):
            d = sample_field(walking_distance_field(grid, (2.0, 4.0), body_radius=radius), grid, far)
            assert (d < np.inf) == want, (width, radius, d)
            if want:
                assert d == pytest.approx(7.0, rel=0.02)


def test_with_a_body_a_hole_a_cell_wide_in_a_drawn_wall_does_not_leak():
    free = np.ones((160, 240), bool)
    free[:, 120] = False  # a wall one cell thick across the map at x = 6 m
    free[80, 120] = True  # with a hole of one cell at y = 4 m (a ROS map's speckle)
    grid = OccupancyGrid(free, RES)
    there = np.array([9.0, 4.0])
    assert sample_field(walking_distance_field(grid, (3.0, 4.0)), grid, there) == pytest.approx(6.0, rel=0.01)
    f = walking_distance_field(grid, (3.0, 4.0), body_radius=R_BODY)
    assert sample_field(f, grid, there) == np.inf
    assert np.isfinite(sample_field(f, grid, np.array([5.0, 1.0])))  # this side is all reached


def test_with_a_body_a_goal_at_a_wall_is_walked_to_by_way_of_where_one_stands():
    grid = _grid(12.0, 8.0, [])
    goal = np.array([3.0, 0.05])  # touches the wall at y = 0
    f = walking_distance_field(grid, goal, body_radius=R_BODY)
    spot = np.array([3.025, 0.325])  # the nearest cell centre a body's centre can take (clearance 0.3 > r + half a cell)
    far = np.array([[3.0, 4.0], [7.0, 5.0], [0.5, 6.0]])
    want = np.hypot(*(far - spot).T) + np.hypot(*(spot - goal))
    np.testing.assert_allclose(sample_field(f, grid, far), want, rtol=0.01, atol=0.03)
    # the last steps onto the goal, through the cells too near the wall, still approach it
    onto = sample_field(f, grid, np.column_stack([np.full(12, 3.0), np.linspace(1.0, 0.05, 12)]))
    assert np.all(np.diff(onto) < 0) and onto[-1] < 0.06
    assert np.isfinite(f[grid.free]).all()  # every free cell of an open hall is reached
    # open floor well away from walls: the straight line, as for a point
    p = walking_distance_field(grid, (6.0, 4.0))
    b = walking_distance_field(grid, (6.0, 4.0), body_radius=R_BODY)
    roomy = grid.clearance >= R_BODY + RES
    np.testing.assert_allclose(b[roomy], p[roomy], atol=0.02)


def test_with_a_body_a_pocket_of_room_smaller_than_the_body_does_not_strand_a_goal():
    """Two boxes 0.6 m apart leave a clearance peak between them, a few cells with room for
    the body's centre that no way of roomy cells joins to the rest: a goal beside it is
    still reached from the whole hall (by way of the open floor), as for a point walker."""
    grid = _grid(12.0, 8.0, [(4.0, 3.0, 6.0, 3.7), (4.0, 4.3, 6.0, 5.0)])
    goal = (5.0, 4.0)  # in the 0.6 m slot between the boxes
    f = walking_distance_field(grid, goal, body_radius=R_BODY)
    p = walking_distance_field(grid, goal)
    assert np.isfinite(f[np.isfinite(p)]).mean() > 0.99
    far = np.array([[1.0, 4.0], [10.0, 1.0]])
    assert np.all(sample_field(f, grid, far) >= sample_field(p, grid, far) - 1e-3)


def test_a_negative_or_not_finite_body_radius_is_refused():
    grid = _grid(4.0, 4.0, [])
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(am_errors.ParameterError, match="body_radius"):
            walking_distance_field(grid, (2.0, 2.0), body_radius=bad)
        with pytest.raises(am_errors.ParameterError, match="body_radius"):
            walking_distance_fields(grid, [(2.0, 2.0)], body_radius=bad)


def test_the_estimator_and_the_walking_distance_baselines_take_the_body_radius():
    """``Params.body_radius`` reaches the estimator's fields (a wall with a hole a cell wide is a
    wall for it), the baselines take the same keyword, and a negative radius is refused."""
    import aislemind as am
    from aislemind.estimation import PRESETS, Estimator
    from aislemind.evaluation._baselines import CostDifference, ProgressRule

    free = np.ones((160, 240), bool)
    free[:, 120] = False
    free[80, 120] = True  # the hole, at (6.0, 4.0)
    grid = OccupancyGrid(free, RES)
    g = am.build_graph(grid, [am.Goal("E", 9.0, 4.0), am.Goal("W", 1.0, 4.0)], node_spacing=1.0)
    here = np.array([3.0, 4.0])
    point = Estimator(g, PRESETS["default"].replace(body_radius=0.0))  # a point walker, through the hole
    assert point.walking_distance("E", here) == pytest.approx(6.0, rel=0.01)
    with pytest.warns(am.AislemindWarning, match="a gap narrower than 0.40 m"):  # the hole is the only way through
        body = Estimator(g)  # the default has a body (0.2 m)
    assert PRESETS["default"].body_radius == 0.2
    assert body.walking_distance("E", here) == np.inf and body.walking_distance("W", here) == pytest.approx(2.0, rel=0.02)
    # (the map was warned about once, when the estimator solved its fields: not again)
    recs = (CostDifference(g, distance="field", body_radius=0.2), ProgressRule(g, body_radius=0.2))
    for rec in recs:
        assert np.array_equal(rec._fields[0], body.goal_field("E"))
    with pytest.raises(am.ParameterError, match="body_radius"):
        PRESETS["default"].replace(body_radius=-0.1)
    with pytest.raises(am.ParameterError, match="body_radius"):
        ProgressRule(g, body_radius=-0.1)


def test_the_default_walks_to_a_door_not_through_a_hole_in_the_wall():
    """A real map's wall with a one-cell hole (a SLAM speckle): two rooms joined by a 1.2 m door
    at the top, goal E in the east room, W in the west. A worker walks from beside W up to
    the door. The default walker has a body, so the hole is a wall and every step towards
    the door is progress towards E: E is the state from 2 m on, never irrational. A point
    walker (body_radius 0, the default until 18 Dec) takes the hole for the way to E, 3 m
    away, so walking up to the door reads as walking away from both goals: irrational."""
    import aislemind as am
    from aislemind.estimation import PRESETS, Estimator

    free = np.ones((160, 240), bool)  # 12 m x 8 m
    free[:, 120] = False  # a wall a cell thick at x = 6 m
    free[130:154, 120] = True  # the door, y 6.5 .. 7.7 m
    free[20, 120] = True  # the hole, at (6.0, 1.0)
    grid = OccupancyGrid(free, RES)
    g = am.build_graph(grid, [am.Goal("E", 9.0, 1.0), am.Goal("W", 1.0, 1.0)], node_spacing=1.0)
    way = np.array([(3.0, 1.0), (3.0, 4.0), (5.5, 7.1)])
    poses, t = [], 0.0
    for a, b in zip(way[:-1], way[1:]):
        n = int(np.hypot(*(b - a)) / 0.12)
        th = float(np.arctan2(*(b - a)[::-1]))
        for s in np.arange(n) / n:
            poses.append((t, *(a + (b - a) * s), th))
            t += 0.1
    default = Estimator(g).run(poses)
    assert PRESETS["default"].body_radius > 0
    assert len(default) > 20 and all(e.state != "irrational" for e in default)
    assert all(e.state == "E" and e.probabilities["E"] > 0.5 for e in default if e.t >= 2.0 / 1.2)
    point = Estimator(g, PRESETS["default"].replace(body_radius=0.0)).run(poses)
    assert sum(e.state == "irrational" for e in point) > len(point) // 2


def _rooms(slit_rows=(76, 83), door_rows=None, pocket=None):
    """Two rooms 5 m x 8 m and a wall 2 m thick between them (5 cm cells): joined by a slit
    (rows, 0.35 m by default), or a door (rows), or by nothing (both None); ``pocket``: a box
    (r0, r1, c0, c1) of floor cut into the wall, joined to the west room by the slit."""
    free = np.zeros((160, 240), bool)
    free[:, :100] = True
    free[:, 140:] = True
    if slit_rows is not None:
        free[slit_rows[0] : slit_rows[1], 100:140] = True
    if door_rows is not None:
        free[door_rows[0] : door_rows[1], 100:140] = True
    if pocket is not None:
        r0, r1, c0, c1 = pocket
        free[r0:r1, c0:c1] = True
    return free


def test_a_gap_the_body_cannot_pass_is_warned_about_where_a_point_could():
    """Two rooms joined only by a slit 0.35 m wide: a walker with the default body (0.2 m)
    cannot pass, a point can. Building the estimator says so in one warning naming the gap's
    width and the floor cut off, once per map: not again for a goal added live, a goal set
    changed or a spawned estimator. A door 1 m wide (and a hole a cell wide beside it) warns
    of nothing."""
    import warnings

    import aislemind as am
    from aislemind.estimation import Estimator

    goals = [am.Goal("E", 10.0, 4.0), am.Goal("W", 1.0, 7.0)]
    slit = am.build_graph(OccupancyGrid(_rooms(), RES, source="slit.yaml"), goals, node_spacing=1.0)
    with pytest.warns(am.NarrowGapWarning, match=r"slit.yaml: a gap narrower than 0.40 m \(twice body_radius 0.2 m\).*\d+ m² from the goal at \(10.00, 4.00\)") as caught:
        est = Estimator(slit)
    assert len([w for w in caught if issubclass(w.category, am.AislemindWarning)]) == 1
    assert est.walking_distance("E", np.array([3.0, 4.0])) == np.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error", am.AislemindWarning)
        est.update(0.0, 3.0, 4.0, 0.0)
        est.add_goal(am.Goal("N", 3.0, 7.5))  # a new goal in the west room: its field is solved, no second warning
        est.with_goals([am.Goal("E", 10.5, 4.0), goals[1]])  # E moved: solved again, no second warning
        est.spawn()
        door = _rooms(door_rows=(70, 90))  # the way through 1 m wide
        door[20, 100:140] = True  # and a hole a cell wide
        est = Estimator(am.build_graph(OccupancyGrid(door, RES), goals, node_spacing=1.0))
    assert est.walking_distance("E", np.array([3.0, 4.0])) == pytest.approx(7.0, rel=0.02)


def test_no_warning_where_a_point_is_cut_off_too_or_the_floor_cut_off_is_no_room():
    """The warning is for floor a point walks to and a body cannot: two rooms with no way
    between them, or a room cut in two by a diagonal wall a cell thick (a point cannot cross
    either: it steps side by side), and closets 1.0 m x 0.9 m behind 0.35 m slits (each
    pocket of room under 1 m²; six of them hold more, and are not added up), warn of nothing."""
    import warnings

    import aislemind as am
    from aislemind.estimation import Estimator

    sealed = _rooms(slit_rows=None)
    closets = _rooms(slit_rows=None)
    for k in range(6):  # six closets in the wall, each behind its own slit from the west room
        r0 = 5 + 26 * k
        closets[r0 : r0 + 20, 104:122] = True  # 1.0 m x 0.9 m of floor, 80 cells (0.2 m²) of room for the body
        closets[r0 + 6 : r0 + 13, 100:104] = True  # the slit, 7 cells (0.35 m)
    diagonal = np.ones((160, 240), bool)
    for i in range(160):  # a wall one cell thick along the diagonal: its sides touch only at corners
        diagonal[i, 40 + i] = False
    goals = [am.Goal("E", 10.0, 4.0), am.Goal("W", 1.0, 7.0)]
    with warnings.catch_warnings():
        warnings.simplefilter("error", am.AislemindWarning)
        for free in (sealed, closets, diagonal):
            est = Estimator(am.build_graph(OccupancyGrid(free, RES), goals, node_spacing=1.0))
            assert est.walking_distance("E", np.array([3.0, 4.0])) == np.inf  # the rooms are apart


def test_band_exits_against_dijkstra_over_the_cramped_cells():
    """The compiled search from the roomy cells into the cramped ones (8 neighbours, no corner
    cutting, depth-limited) against scipy's Dijkstra on the same cell graph."""
    from scipy.sparse import coo_matrix

    from aislemind.graph._jit import band_exits

    rng = np.random.default_rng(3)
    free = rng.random((30, 40)) > 0.25
    roomy = free & (rng.random(free.shape) > 0.7)
    depth = 4.5
    src, dist = band_exits(roomy, free, depth)
    rows, cols = free.shape
    n = rows * cols
    a, b, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if not free[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (dr, dc) == (0, 0) or not (0 <= rr < rows and 0 <= cc < cols) or not free[rr, cc] or roomy[rr, cc]:
                        continue
                    if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                        continue
                    a.append(r * cols + c)
                    b.append(rr * cols + cc)
                    w.append(np.hypot(dr, dc))
    for k in np.flatnonzero(roomy.reshape(-1)):  # one source joined to every roomy cell
        a.append(n)
        b.append(int(k))
        w.append(1e-12)  # (a weight of 0 would be no edge)
    m = coo_matrix((w, (a, b)), shape=(n + 1, n + 1)).tocsr()
    ref = dijkstra(m, directed=True, indices=n)[:n].reshape(rows, cols)
    ref[roomy] = 0.0
    ref[ref > depth + 1e-9] = np.inf
    ref[~free] = np.inf
    np.testing.assert_allclose(np.where(np.isinf(ref), -1, dist), np.where(np.isinf(ref), -1, ref), atol=1e-9)
    assert np.array_equal(src >= 0, np.isfinite(ref))
    assert roomy.reshape(-1)[src[src >= 0]].all()  # every exit is a roomy cell
    # and it is an exit at that distance: the floor way from it (through cramped cells) is as long
    for k in np.unique(src[(src >= 0) & ~roomy]):
        mine = (src == k) & ~roomy
        from_k = dijkstra(m, directed=True, indices=int(k))[:n].reshape(rows, cols)
        np.testing.assert_allclose(from_k[mine], dist[mine], atol=1e-9)


def _random_boxes(seed, n=25):
    rng = np.random.default_rng(seed)
    boxes = []
    for _ in range(n):
        x, y = rng.uniform(0.5, 11.0), rng.uniform(0.5, 7.0)
        boxes.append((x, y, x + rng.uniform(0.2, 1.2), y + rng.uniform(0.2, 1.2)))
    return _grid(12.0, 8.0, boxes)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_a_body_every_cramped_cell_whose_way_to_room_is_reached_reads_at_most_that_way(seed):
    """Among clutter: a cell too near a wall reads at most its nearest roomy cell's walking
    distance plus the floor steps to it (finite wherever that cell is reached), and never
    less than the point walker's distance (a body's way is no shorter)."""
    from aislemind.graph._field import _band_exits

    grid = _random_boxes(seed)
    exits = _band_exits(grid, R_BODY)
    rows, cols = grid.shape
    goal = next((x, y) for x, y in [(6.0, 4.0), (1.0, 1.0), (11.0, 7.0), (3.0, 6.0)] if exits.roomy[grid.cell_of(x, y)])
    f = walking_distance_field(grid, goal, body_radius=R_BODY)
    p = walking_distance_field(grid, goal)
    br, bc = np.nonzero(exits.band)
    src = exits.src[br, bc]
    via = f.reshape(-1)[src].astype(float) + exits.dist[br, bc] * RES
    reached = np.isfinite(via)
    assert reached.sum() > 1000
    assert np.all(np.isfinite(f[br, bc][reached]))
    assert np.all(f[br, bc][reached] <= via[reached] + 1e-4)
    ok = np.isfinite(f) & grid.free
    assert np.all(f[ok] >= p[ok] - 0.03)


def test_with_a_body_no_short_cut_through_a_hole_reaches_the_cells_beside_it():
    """A wall a cell thick with a one-cell hole, open at the top end: walking along the far
    side 0.2 m from the wall (cells too near it), the distance shows no dip at the hole."""
    free = np.ones((160, 240), bool)
    free[:140, 120] = False  # a wall at x = 6 m from the bottom to y = 7 m
    free[80, 120] = True  # a hole at y = 4 m
    grid = OccupancyGrid(free, RES)
    f = walking_distance_field(grid, (3.0, 4.0), body_radius=R_BODY)
    along = sample_field(f, grid, np.column_stack([np.full(41, 6.2), np.linspace(3.0, 5.0, 41)]))
    assert np.all(np.isfinite(along))
    assert np.all(np.diff(along) < 0.01)  # nearer the top end, where the way round comes down: only falling
    assert along[20] > 6.0  # at the hole: the way round (over 7 m), not 0.4 m through it
