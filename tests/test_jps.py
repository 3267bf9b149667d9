"""JuPedSim walkers: legs that arrive, stay on the free floor, cut corners (not graph
walks), change their mind and walk round parked robots, deterministically."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("jupedsim", reason="JuPedSim legs need the optional 'jps' extra (pip install 'aislemind[jps]')")
pytest.importorskip("shapely", reason="JuPedSim legs need shapely (the optional 'jps' extra)")

from aislemind._errors import ParameterError  # noqa: E402
from aislemind.evaluation._jps import JPS_BEHAVIOURS, jupedsim_leg, jupedsim_legs, walkable_area  # noqa: E402
from aislemind.evaluation._suite import suite_graph, suite_world  # noqa: E402
from aislemind.graph import PathDistances  # noqa: E402

WORLD = "gen-4x5"


def _goal_xy(world, gid):
    g = next(g for g in suite_world(world).goals if g.id == gid)
    return np.array([g.x, g.y])


def test_walkable_area_matches_the_grid():
    grid = suite_world(WORLD).grid
    area = walkable_area(grid)
    assert len(area.interiors) == 20  # one hole per rack block
    free_area = grid.free.sum() * grid.resolution**2
    assert area.area == pytest.approx(free_area, rel=0.01)


@pytest.mark.parametrize("seed", [0, 1])
def test_plain_leg_arrives_on_free_floor(seed):
    leg = jupedsim_leg(WORLD, "plain", seed)
    assert leg.meta["simulator"] == "jupedsim" and leg.meta["world"] == WORLD and leg.meta["behaviour"] == "plain"
    assert leg.truth == ((0.0, leg.label),) and leg.robots is None
    end = np.hypot(*(leg.poses[-1, 1:3] - _goal_xy(WORLD, leg.label)))
    assert end <= 0.8  # within 0.5 m, or removed by the 0.35 m exit stage one sample later
    assert suite_world(WORLD).grid.is_free(leg.poses[:, 1:3]).all()
    assert 8.0 <= leg.length and leg.duration <= 60.0
    np.testing.assert_allclose(np.diff(leg.poses[:, 0]), 0.2)
    speed = leg.length / leg.duration
    assert 1.0 <= speed <= 1.45


def test_walks_cut_corners_unlike_the_graph():
    """Goal-to-goal walks are shorter than the Voronoi graph's path between the goals."""
    g = suite_graph(WORLD, None)
    gid = list(g.goal_ids)
    dist = PathDistances(g).matrix
    checked = 0
    for seed in range(6):
        leg = jupedsim_leg(WORLD, "plain", seed)
        if leg.start is None:
            continue
        graph_way = dist[g.goal_nodes[gid.index(leg.start)], gid.index(leg.label)]
        assert leg.length < 0.95 * graph_way, (seed, leg.length, graph_way)
        checked += 1
    assert checked >= 1


def test_change_of_mind_switches_truth():
    leg = jupedsim_leg(WORLD, "change-of-mind", 0)
    (t0, first), (t1, final) = leg.truth
    assert t0 == 0.0 and first != final == leg.label
    assert t1 == leg.meta["switch_at"] and leg.t0 < t1 < leg.t1
    assert t1 in leg.poses[:, 0]
    # heading for the first goal until the switch, then arrives at the other one
    i = int(np.searchsorted(leg.poses[:, 0], t1))
    d_first = np.hypot(*(leg.poses[: i + 1, 1:3] - _goal_xy(WORLD, first)).T)
    assert d_first[-1] < d_first[0]
    assert np.hypot(*(leg.poses[-1, 1:3] - _goal_xy(WORLD, final))) <= 0.8


def test_detour_walks_round_a_parked_robot():
    leg = jupedsim_leg(WORLD, "detour", 1)
    assert leg.robots is not None and len(leg.robots) == len(leg.poses)
    robot = leg.robots[0]
    assert robot.shape == (1, 2) and all(np.array_equal(r, robot) for r in leg.robots)
    goals = np.array([[g.x, g.y] for g in suite_world(WORLD).goals])
    assert np.hypot(*(goals - robot[0]).T).min() >= 2.0
    assert np.hypot(*(leg.poses[:, 1:3] - robot[0]).T).min() >= 1.1  # 1 m disc + 0.2 m body, less noise
    assert suite_world(WORLD).grid.is_free(leg.poses[:, 1:3]).all()


def test_blocked_walks_the_long_way_round_a_robot_that_closes_the_way():
    """The robot closes the agent's shortest way (its disc and the gaps beside it too narrow for
    a body): the agent walks at least 3 m more than that way, and the estimator's rule cuts a
    way of the graph there too (less than a worker's width left beside the disc)."""
    from aislemind.estimation import Estimator
    from aislemind.evaluation._suite import suite_graph

    leg = jupedsim_leg("narrow-9x4", "blocked", 0)
    assert leg.meta["robots"] == "blocking" and leg.robots is not None
    assert leg.length >= leg.meta["route"] + 3.0 - 0.5  # the long way round (pose noise aside)
    est = Estimator(suite_graph("narrow-9x4", 1.0))
    est.update_robots(leg.robots[0])
    assert est.distances.blocked.any()
    # wide-staging's aisles are all wider than the disc and a body: no such leg there
    assert jupedsim_legs("wide-staging", [0], behaviours=["blocked"]) == []


@pytest.mark.parametrize(("world", "seed"), [("narrow-9x4", 0), ("large", 1)])
def test_a_blocking_robot_closes_the_way_for_fast_marching_too(world, seed):
    """JuPedSim's router is not always shortest: in 'lab' it sent agents 3.5 m the long way
    round a robot at a rack corner that left 2.4 m free beside it (those draws are now
    rejected). Every 'blocked' robot makes the true shortest walk (fast marching, the disc and the gaps too narrow for
    a body taken out) at least 3 m longer than the walk without it."""
    import dataclasses

    from aislemind.evaluation._jps import AGENT_RADIUS, BLOCKED_EXTRA, ROBOT_RADIUS
    from aislemind.graph import sample_field, walking_distance_field

    leg = jupedsim_leg(world, "blocked", seed)
    grid = suite_world(world).grid
    start, goal = leg.poses[0, 1:3], next((g.x, g.y) for g in suite_world(world).goals if g.id == leg.label)
    robot = leg.robots[0][0]
    rows, cols = grid.shape
    xy = grid.cell_to_world(np.indices((rows, cols)).transpose(1, 2, 0))
    closed = np.hypot(xy[..., 0] - robot[0], xy[..., 1] - robot[1]) <= ROBOT_RADIUS + 2 * AGENT_RADIUS
    without = dataclasses.replace(grid, free=grid.free & ~closed)
    free_walk = float(sample_field(walking_distance_field(grid, goal), grid, start))
    round_walk = float(sample_field(walking_distance_field(without, goal), without, start))
    assert round_walk >= free_walk + BLOCKED_EXTRA - 0.5  # the start is a noisy pose: half a metre of slack


def test_a_robot_the_router_alone_calls_blocking_is_not_drawn():
    """'lab', seed 2: every draw whose robot JuPedSim's router routes 3 m round leaves a way
    past it for fast marching (the robot at a rack corner with 2.4 m free beside it, before
    the check); no 'blocked' leg is left for this seed."""
    from aislemind._errors import InputError

    with pytest.raises(InputError, match="no JuPedSim blocked leg in lab for seed 2"):
        jupedsim_leg("lab", "blocked", 2)


def test_deterministic_for_a_seed():
    a = jupedsim_leg(WORLD, "change-of-mind", 3)
    b = jupedsim_leg(WORLD, "change-of-mind", 3)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert a.truth == b.truth and a.label == b.label and a.start == b.start
    assert not np.array_equal(a.poses[:5], jupedsim_leg(WORLD, "change-of-mind", 4).poses[:5])


def test_legs_of_a_heldout_world_and_errors():
    legs = jupedsim_legs("dense-3x3", [0], rate=4.0)
    assert [leg.meta["behaviour"] for leg in legs] == list(JPS_BEHAVIOURS)
    grid = suite_world("dense-3x3").grid
    for leg in legs:
        assert grid.is_free(leg.poses[:, 1:3]).all()
        np.testing.assert_allclose(np.diff(leg.poses[:, 0]), 0.25)
    with pytest.raises(ParameterError, match="unknown JuPedSim behaviour"):
        jupedsim_legs(WORLD, [0], behaviours=["wandering"])
    with pytest.raises(ParameterError, match="rate"):
        jupedsim_leg(WORLD, "plain", 0, rate=0.0)
