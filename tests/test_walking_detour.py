"""The walk a robot forces round itself, against fast marching with the robot in the map.

A ring of two 2 m aisles round a rack block: a robot centred in the bottom aisle closes it,
so every node whose way to the goal ran along the bottom aisle must walk round by the top.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import aislemind as am
from aislemind.graph import field_sample, walking_distance_fields
from aislemind.maps import OccupancyGrid

RES = 0.05
ROBOT = np.array([10.0, 1.0])


def ring() -> OccupancyGrid:
    """Free 20 m x 8 m, walled round, a block at x 3..17, y 2..6: aisles 2 m wide all round."""
    rows, cols = round(8.0 / RES), round(20.0 / RES)
    free = np.zeros((rows + 2, cols + 2), dtype=bool)
    free[1:-1, 1:-1] = True
    free[round(2.0 / RES) + 1 : round(6.0 / RES) + 1, round(3.0 / RES) + 1 : round(17.0 / RES) + 1] = False
    return OccupancyGrid(free=free, resolution=RES, origin=(-RES, -RES, 0.0), source="ring")


@pytest.fixture(scope="module")
def setup():
    grid = ring()
    g = am.build_graph(grid, [am.Goal("B", 18.5, 1.0), am.Goal("T", 10.0, 7.0)], node_spacing=1.0)
    fields = walking_distance_fields(grid, [(q.x, q.y) for q in g.goals], {})
    walk = field_sample(fields, np.arange(len(fields)), grid.world_to_continuous(g.node_xy))
    d = am.PathDistances(g, robot_radius=1.0, worker_width=0.6)
    return grid, g, walk, d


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


def test_computed_once_per_change_of_the_cuts(setup):
    grid, g, walk, d = setup
    d.update([ROBOT])
    first = d.walking_detour(walk)
    assert d.walking_detour(walk) is first  # shared by every estimator reading these distances
    assert not first.flags.writeable
    d.update([ROBOT + [0.05, 0.0]])  # the same edges cut: kept
    assert d.walking_detour(walk) is first
    d.update([[10.0, 7.0]])
    assert d.walking_detour(walk) is not first
