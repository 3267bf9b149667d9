"""The walk a robot forces round itself, against fast marching with the robot in the map.

A ring of two 2 m aisles round a rack block: a robot centred in the bottom aisle closes it,
so every node whose way to the goal ran along the bottom aisle must walk round by the top.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import aislemind as am
from _worlds import aisle_ring
from aislemind.graph import field_sample, walking_distance_fields
from aislemind.maps import OccupancyGrid

RES = 0.05
ROBOT = np.array([10.0, 1.0])


def ring() -> OccupancyGrid:
    """Free 20 m x 8 m, walled round, a block at x 3..17, y 2..6: aisles 2 m wide top and bottom."""
    return aisle_ring(8.0, (2.0, 6.0), RES)


def ring_setup():
    grid = ring()
    g = am.build_graph(grid, [am.Goal("B", 18.5, 1.0), am.Goal("T", 10.0, 7.0)], node_spacing=1.0)
    fields = walking_distance_fields(grid, [(q.x, q.y) for q in g.goals], {})
    walk = field_sample(fields, np.arange(len(fields)), grid.world_to_continuous(g.node_xy))
    d = am.PathDistances(g, robot_radius=1.0, worker_width=0.6)
    return grid, g, walk, d


@pytest.fixture(scope="module")
def setup():
    return ring_setup()


def true_with_robot(grid: OccupancyGrid, g, goal: int) -> np.ndarray:
    """Fast marching with the robot's disc and the gaps beside it (narrower than a worker) taken out."""
    rows, cols = grid.shape
    xy = grid.cell_to_world(np.stack(np.mgrid[0:rows, 0:cols], -1).reshape(-1, 2))  # cell centres
    closed = (np.hypot(*(xy - ROBOT).T) <= 1.0 + 0.6).reshape(rows, cols)
    cut = dataclasses.replace(grid, free=grid.free & ~closed)
    q = g.goals[goal]
    f = walking_distance_fields(cut, [(q.x, q.y)], {})
    return field_sample(f, np.zeros(1, np.intp), cut.world_to_continuous(g.node_xy))[:, 0]


def test_the_way_round_a_closed_aisle_is_walked_not_meandered(setup):
    grid, g, walk, d = setup
    d.update([ROBOT])
    assert d.blocked.any()  # a robot centred in a 2 m aisle closes it
    det = d.walking_detour(walk)
    truth = true_with_robot(grid, g, 0)
    far = np.hypot(*(g.node_xy - ROBOT).T) > 2.5  # nodes the closed disc does not swallow
    ok = far & np.isfinite(truth)
    got = walk[ok, 0] + det[ok, 0]
    # never shorter than the true walk, and within 8 % of it (plus 0.3 m) for every node, also
    # those that must walk all the way round: the way from the aisles' middles, where the nodes
    # are, is a little longer than fast marching's, which grazes the block's corners
    assert np.all(got >= truth[ok] - 0.3)
    assert np.all(got <= 1.08 * truth[ok] + 0.3), np.max(got - truth[ok])
    # along the Voronoi graph the same way round is far longer
    assert np.max(walk[ok, 0] + d.detour[ok, 0] - truth[ok]) > 2 * np.max(got - truth[ok])
    behind = ok & (g.node_xy[:, 0] < 8.0) & (g.node_xy[:, 1] < 2.0)  # west of the robot, bottom aisle
    assert behind.any() and np.all(det[behind, 0] > 6.0)  # they must walk round the block (4 m up, 4 m down)
    # the top goal is reached by the top aisle from everywhere but the bottom aisle's middle
    far_east = g.node_xy[:, 0] > 12.0
    assert np.all(det[far_east, 1] == 0.0)


def test_no_detour_where_robots_lengthen_no_path_and_inf_where_they_cut_the_goal_off(setup):
    grid, g, walk, d = setup
    d.update([ROBOT])
    det = d.walking_detour(walk)
    assert np.all(det >= 0.0)
    assert np.all(det[d.detour == 0.0] == 0.0)
    assert np.all(np.isinf(det[np.isinf(d.detour)]))
    d.update([ROBOT, [10.0, 7.0]])  # both aisles closed: the goal beyond is cut off from the west
    det2 = d.walking_detour(walk)
    west = g.node_xy[:, 0] < 8.0
    assert np.isinf(det2[west, 0]).all()
    d.update(None)
    assert np.all(d.walking_detour(walk)[np.isfinite(walk)] == 0.0)


def test_kept_while_nothing_it_reads_changes_and_always_what_a_fresh_search_gives(setup):
    grid, g, walk, d = setup

    def fresh():
        f = am.PathDistances(g, robot_radius=1.0, worker_width=0.6)
        f.update(d._robots)
        return f.walking_detour(walk)

    d.update([ROBOT])
    first = d.walking_detour(walk)
    assert d.walking_detour(walk) is first  # shared by every estimator reading these distances
    assert not first.flags.writeable
    d.update([ROBOT])  # the same robots again
    assert d.walking_detour(walk) is first
    # a second robot in the west aisle leaves every edge as it was (the aisle is 3 m wide) but
    # stands on sight lines the way round takes: searched again, as a fresh search gives
    second = [ROBOT, [1.82, 4.64]]
    assert not d.update(second)
    again = d.walking_detour(walk)
    assert again is not first and np.array_equal(again, fresh())
    assert np.any(again[np.isfinite(again)] != first[np.isfinite(first)])
    d.update([ROBOT])  # it leaves: back to the first answer
    assert np.array_equal(d.walking_detour(walk), first)
    d.update([[10.0, 7.0]])
    assert np.array_equal(d.walking_detour(walk), fresh())


def test_a_worker_walking_the_long_way_round_is_heading_for_the_goal_beyond():
    """The estimator on the ring: the robot closes the bottom aisle, the worker starts west of
    it and walks the long way round (up the west aisle, along the top, down the east one) to
    the goal beyond the robot. Every step of that way brings the goal nearer by the walking
    distance with the robot, so it is never called irrational, the goal beyond gains already
    on the first stretch, and once past the top goal it is the most likely state to the end."""
    from aislemind.estimation import PRESETS, Estimator

    grid, g, walk, _ = ring_setup()
    est = Estimator(g, PRESETS["default"].replace(body_radius=0.0))  # a point walker: the way hugs the block's corners
    est.update_robots([ROBOT])
    way = np.array([(5.0, 1.0), (1.2, 1.0), (1.2, 7.0), (18.8, 7.0), (18.8, 1.0), (18.5, 1.0)])
    poses, t = [], 0.0
    for a, b in zip(way[:-1], way[1:]):
        n = max(1, int(np.hypot(*(b - a)) / 0.12))
        th = float(np.arctan2(*(b - a)[::-1]))
        for s in np.arange(n) / n:
            poses.append((t, *(a + (b - a) * s), th))
            t += 0.1
    out = [(pose, e) for pose in poses if (e := est.update(*pose)) is not None]  # robots: the known one
    assert len(out) > 50 and all(e.state != "irrational" for _, e in out)
    # up the west aisle, walking away from the goal's way without the robot: the way round
    # counts as progress (mean P(B) 0.20, T 0.03: a walk straight up an aisle is partly the
    # walker keeping its direction, ``persistence``; without it 0.44; with the detour
    # measured along the Voronoi graph, 17 Dec, 0.21 and never the most likely state there)
    west = [e.probabilities for (_, x, y, _), e in out if x < 2.0 and 2.0 <= y < 6.5]
    assert west and np.mean([p["B"] for p in west]) > 0.15
    assert all(p["B"] > 3 * p["T"] for p in west[len(west) // 4 :])
    past_top = [e for (_, x, y, _), e in out if (x > 14.0 and y > 6.0) or x > 18.0]
    assert past_top and all(e.state == "B" for e in past_top[len(past_top) // 3 :])
    # with a body (the default's 0.2 m), T's way keeps 0.2 m off the block's corner, so walking
    # west along the bottom aisle is progress towards T as well (the way round to B passes T):
    # B no longer stands out there, but it stays ahead of T, nothing is irrational, and past
    # the top goal B is the state
    est = Estimator(g)
    est.update_robots([ROBOT])
    out = [(pose, e) for pose in poses if (e := est.update(*pose)) is not None]
    assert all(e.state != "irrational" for _, e in out)
    west = [e.probabilities for (_, x, y, _), e in out if x < 2.0 and 2.0 <= y < 6.5]
    assert west and all(p["B"] > p["T"] for p in west)
    assert np.mean([p["B"] for p in west]) < 0.3  # B no longer stands out: T's way is the same
    past_top = [e for (_, x, y, _), e in out if (x > 14.0 and y > 6.0) or x > 18.0]
    assert past_top and all(e.state == "B" for e in past_top[len(past_top) // 3 :])


def _closed_ring(fused: bool = True):
    """The ring with robots in both aisles east of the middle: the bottom goal B is cut off
    from the whole west half for now (robots move on). ``fused``: the compiled path of the
    motion (else the step-by-step one)."""
    from aislemind.estimation import Estimator

    _, g, _, _ = ring_setup()
    est = Estimator(g)
    est._fused = fused
    est.update_robots([[14.0, 1.0], [14.0, 7.0]])
    assert not np.isfinite(est._field_distances(np.array([[5.0, 1.0]]), np.zeros(1), np.arange(2))[0][0, 0, 0])
    return g, est


@pytest.mark.parametrize("fused", [True, False])
def test_a_worker_heading_for_a_goal_robots_close_every_way_to_is_not_called_irrational(fused):
    """A worker walking east along the bottom aisle, up to the robots that close every way to
    B, walks away from the top goal T and towards B the usual way. Such a move is no evidence
    for B (it cannot be reached that way now) and none against it: the walk is not irrational,
    and B, the one goal it does not speak against, is the state by the end. (A cut-off goal
    counted as the worst move at every step until 18 Dec: irrational from 1.4 m on, 0.91 from
    2.5 m.)"""
    from _worlds import walk

    _, est = _closed_ring(fused)
    out = [e for pose in walk([(2.0, 1.0), (10.0, 1.0)]) if (e := est.update(*pose)) is not None]
    assert len(out) > 20 and all(e.state != "irrational" for e in out)
    assert out[-1].state == "B" and out[-1].probabilities["T"] < 0.01


@pytest.mark.parametrize("fused", [True, False])
def test_a_goal_robots_close_every_way_to_does_not_explain_a_random_walk(fused):
    """A random walk in the west half (a new direction every 0.6 m) while B is closed: walking
    away from B on its usual way speaks against it as on open floor, and no move speaks for
    it, so B is never the state and the walk reads irrational at least as often as with no
    robots at all. (A ratio of 1 for every move made B the state in 141 of 239 updates.)"""
    from aislemind.estimation import Estimator

    g, est = _closed_ring(fused)
    rng = np.random.default_rng(5)
    pos, t, poses = np.array([2.0, 1.0]), 0.0, []
    for _ in range(120):
        for _ in range(20):
            a = rng.uniform(-np.pi, np.pi)
            step = 0.6 * np.array([np.cos(a), np.sin(a)])
            if 0.3 < pos[0] + step[0] < 12.0 and bool(g.grid.is_free(pos + step)):
                break
        for s in (0.25, 0.5, 0.75, 1.0):
            t += 0.1
            poses.append((t, *(pos + s * step), a))
        pos = pos + step
    closed = [e.state for pose in poses if (e := est.update(*pose)) is not None]
    free_est = Estimator(g)
    free = [e.state for pose in poses if (e := free_est.update(*pose)) is not None]
    assert len(closed) > 100 and "B" not in closed
    assert closed.count("irrational") >= free.count("irrational") > 10


def _hole_corridors():
    """Two 2 m corridors, 20 m long, side by side, joined only at the west end (x < 2 m): the
    wall between them (y 2.0-2.1 m) has a hole one cell wide at x = 12 m, a SLAM speckle that
    a point passes and the default walker's body (0.2 m) does not. N is at the north
    corridor's east end, S at the south one's."""
    free = np.ones((82, 400), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    free[40:42, 40:] = False
    free[40:42, 240] = True  # the hole
    grid = OccupancyGrid(free=free, resolution=RES, origin=(0.0, 0.0, 0.0))
    return am.build_graph(grid, [am.Goal("N", 18.5, 3.1), am.Goal("S", 18.5, 1.0)])


@pytest.mark.parametrize("fused", [True, False])
def test_a_hole_the_body_does_not_pass_is_no_way_round_a_robot(fused):
    """A robot centred in the north corridor (x = 6 m) cuts the only way from the south
    corridor to N. The Voronoi graph has an edge through the hole, and the way round the
    robot took it: N read 30 m from (15, 1), its distance without the robot, and a worker
    there could be walking to it. The walker's own distances close that edge (and the sight
    lines through the hole) for both goals, so N is cut off from the whole south corridor,
    next to the hole included, while the north corridor east of the robot still reaches N and
    every node still reaches both goals without robots (the node in the hole is not stranded)."""
    from aislemind.estimation import Estimator

    g = _hole_corridors()
    through = [e for e, p in enumerate(g.edge_polylines) if np.any((np.abs(p[:, 1] - 2.05) < 0.06) & (p[:, 0] > 3.0))]
    assert through  # the graph does run through the hole
    est = Estimator(g)  # (no warning: the hole cuts no floor off, both sides meet at the west end)
    est._fused = fused
    d = est.distances
    assert d.closed[through].all() and d.closed.sum() == 2 * len(through)  # that edge, for both goals, nothing else
    assert np.isfinite(d.free_matrix).all()
    # without the walker's distances the graph's path from the south corridor to N is through the hole
    point = am.PathDistances(g, robot_radius=1.0)
    south = g.node_xy[:, 1] < 2.0
    assert not point.closed.any() and np.all(point.free_matrix[south & (g.node_xy[:, 0] > 10.0), 0] < 17.0)
    assert np.all(d.free_matrix[south & (g.node_xy[:, 0] > 10.0), 0] > 25.0)  # round by the west end
    est.update_robots([[6.0, 3.1]])
    assert d.blocked.any()

    def dist(xy):
        xy = np.asarray(xy, float)
        if fused:
            return est._field_motion(xy, 0.0, xy - [0.2, 0.0], 0.2, np.arange(2))[0][0, 0]
        return est._field_distances(xy[None, :], np.zeros(1), np.arange(2))[0][0, 0]

    for xy in ([15.0, 1.0], [12.0, 1.8], [12.0, 1.0], [3.0, 1.0]):
        got = dist(xy)
        assert np.isinf(got[0]) and np.isfinite(got[1]), (xy, got)
    got = dist([12.0, 2.4])  # just north of the hole, east of the robot: N is near, S cut off
    assert got[0] < 8.0 and np.isinf(got[1])


def test_a_goal_in_a_niche_the_body_does_not_enter_keeps_its_ways():
    """A goal in a niche 0.3 m wide in a wall (narrower than the body: walked to as by a
    point) where the other goal's walker cannot go (its distance reads inf in the niche). A
    robot closing an aisle elsewhere must not cut the niche goal off: closing the niche's
    ways for every goal (a first version, 18 Dec) made it read cut off everywhere once any
    robot cut any edge (P 0.88 -> 0.14 on a reviewer's map)."""
    from aislemind.estimation import Estimator

    grid = ring()
    free = grid.free.copy()
    free[:, -40:] = False  # a wall 2 m thick in the east (x > 18.05 m)...
    free[95:101, -40:-10] = True  # ...with a niche 0.3 m wide and 1.5 m deep at y = 4.85 m
    grid = dataclasses.replace(grid, free=free)
    g = am.build_graph(grid, [am.Goal("K", 19.4, 4.85), am.Goal("T", 10.0, 7.0)], node_spacing=1.0)
    est = Estimator(g)
    d = est.distances
    k_node = g.goal_nodes[0]
    assert np.isinf(est._node_field[k_node, 1])  # T's walker does not reach the niche
    assert np.isfinite(est._node_field[:, 0]).all() and np.isfinite(d.free_matrix[:, 0]).all()
    est.update_robots([[10.0, 1.0]])  # closes the bottom aisle: K is still reached by the top one
    assert d.blocked.any()
    for xy in ([17.5, 7.0], [17.5, 4.0], [2.0, 7.0]):
        got = est._field_motion(np.array(xy), 0.0, np.array(xy) - [0.2, 0.0], 0.2, np.arange(2))[0][0, 0]
        assert np.isfinite(got[0]), (xy, got)
    free_est = Estimator(g)
    top = np.array([17.5, 7.0])
    assert est._field_motion(top, 0.0, top - [0.2, 0.0], 0.2, np.arange(2))[0][0, 0, 0] == pytest.approx(
        free_est._field_motion(top, 0.0, top - [0.2, 0.0], 0.2, np.arange(2))[0][0, 0, 0]
    )


def test_path_distances_refuse_walking_distances_of_another_shape(setup):
    _, g, walk, _ = setup
    with pytest.raises(am.ParameterError, match=r"walk must be \(nodes, goals\)"):
        am.PathDistances(g, walk=walk[:, :1])


def test_the_walk_round_robots_reads_the_walk_the_distances_were_built_with(setup):
    _, g, walk, _ = setup
    built = am.PathDistances(g, robot_radius=1.0, worker_width=0.6, walk=walk)
    built.update([ROBOT])
    plain = am.PathDistances(g, robot_radius=1.0, worker_width=0.6)
    plain.update([ROBOT])
    got = built.walking_detour()
    assert built.walking_detour(walk) is got  # the same walk: the kept result
    assert np.array_equal(built.walking_detour(walk.copy()), got)  # an equal copy is the same walk
    assert np.array_equal(got[np.isfinite(got)], plain.walking_detour(walk)[np.isfinite(got)])
    with pytest.raises(am.ParameterError, match="differs from the walk="):
        built.walking_detour(walk + 1.0)
    with pytest.raises(am.ParameterError, match="built without one"):
        plain.walking_detour()
    with pytest.raises(am.ParameterError, match=r"walk must be \(nodes, goals\)"):
        plain.walking_detour(walk[:, :1])


def test_kept_distances_equal_a_fresh_search_where_ways_are_closed_per_goal():
    """With ways closed per goal (the hole), the distances kept across robot moves (each goal
    searched again only when a changed cut may lie on its shortest paths) are bit for bit a
    fresh search's, and the walk round the robots is a fresh one's too."""
    from aislemind.estimation import Estimator

    g = _hole_corridors()
    walk = Estimator(g)._node_field
    d = am.PathDistances(g, robot_radius=1.0, walk=walk)
    assert d.closed.any()
    rng = np.random.default_rng(11)
    searched = 0
    for _ in range(60):
        robots = np.column_stack([rng.uniform(0.5, 19.5, 2), rng.choice([1.0, 3.1], 2)])
        d.update(robots)
        fresh = am.PathDistances(g, robot_radius=1.0, walk=walk)
        assert np.array_equal(d.matrix, fresh._solve(d.blocked))
        fresh.update(robots)
        assert np.array_equal(d.walking_detour(walk), fresh.walking_detour(walk))
        searched += bool(d.blocked.any())
    assert searched > 20


@pytest.mark.parametrize(("wall", "gap", "spacing"), [(1.0, 0.05, 1.0), (2.4, 0.3, 1.0), (1.0, 0.05, 0.5), (3.0, 0.3, 0.5)])
def test_a_gap_through_a_thick_wall_is_no_way_round_a_robot(wall, gap, spacing):
    """The holed corridors with a thicker wall (back-to-back racks 1-3 m deep) and a gap
    through it a point passes and the body does not: a slot 0.3 m wide, or a hole a cell
    wide. Nodes now lie inside the gap, where the body's walk to N is ``inf``: a way between
    such a node and one the walker reaches (only one end finite) is no way to N either.
    Closing only ways with both ends finite left N 31-33 m from the south corridor, as
    without the robot (found in review)."""
    from aislemind.estimation import Estimator

    t, w = round(wall / RES), max(1, round(gap / RES))
    free = np.ones((82 + t, 400), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    free[41 : 41 + t, 40:] = False
    free[41 : 41 + t, 240 : 240 + w] = True
    top = (41 + t) * RES
    grid = OccupancyGrid(free=free, resolution=RES, origin=(0.0, 0.0, 0.0))
    g = am.build_graph(grid, [am.Goal("N", 18.5, top + 1.0), am.Goal("S", 18.5, 1.0)], node_spacing=spacing)
    est = Estimator(g)
    inside = (np.abs(g.node_xy[:, 0] - 12.0) < 1.0) & (g.node_xy[:, 1] > 2.1) & (g.node_xy[:, 1] < top)
    assert inside.any()  # the graph runs through the gap, with nodes in it
    south = np.array([[15.0, 1.0], [12.0, 1.0]])
    free_d = est._field_distances(south, np.zeros(2), np.arange(2))[0][:, 0, 0]
    assert np.all(free_d > 25.0)  # round by the west end without the robot
    est.update_robots([[6.0, top + 1.0]])
    with_robot = est._field_distances(south, np.zeros(2), np.arange(2))[0][:, 0, :]
    assert np.isinf(with_robot[:, 0]).all() and np.isfinite(with_robot[:, 1]).all()
