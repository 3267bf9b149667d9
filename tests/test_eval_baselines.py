"""Baselines on hand-built halls: the goal walked to wins; value iteration equals Dijkstra."""

from __future__ import annotations

import functools
import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import aislemind as am
from aislemind.estimation import UNKNOWN
from aislemind.evaluation import CostDifference, GridValueIteration, ProgressRule
from aislemind.evaluation._baselines import coarse_free, value_iteration
from aislemind.twin import generate_warehouse


@functools.cache
def _hall() -> am.VoronoiGraph:
    # 14 m x 6 m: two 4 m x 2 m rack blocks in the middle; goals at the two upper corners
    layout = generate_warehouse(1, 2, block_width=4, block_depth=2, aisle=2, cross_aisle=2, border=2, resolution=0.1)
    grid = am.rasterize(layout)
    return am.build_graph(grid, [am.Goal("A", 1.0, 5.0), am.Goal("B", 13.0, 5.0)])


RECOGNIZERS = {
    "cost-difference graph": lambda g: CostDifference(g, distance="graph"),
    "cost-difference euclidean": lambda g: CostDifference(g, distance="euclidean"),
    "cost-difference field": lambda g: CostDifference(g, distance="field"),
    "value iteration": lambda g: GridValueIteration(g, cell=0.4),
    "recent progress": lambda g: ProgressRule(g, rule="recent", window=1.0),
    "share covered": lambda g: ProgressRule(g, rule="covered"),
}


@pytest.mark.parametrize("name", list(RECOGNIZERS))
@pytest.mark.parametrize(("x0", "x1", "goal"), [(7.0, 11.0, "B"), (7.0, 3.0, "A")])
def test_walking_straight_to_a_goal_makes_it_the_favourite(name: str, x0: float, x1: float, goal: str) -> None:
    g = _hall()
    rec = RECOGNIZERS[name](g)
    heading = 0.0 if x1 > x0 else math.pi
    est = None
    for i, x in enumerate(np.linspace(x0, x1, 21)):
        est = rec.update(0.2 * i, float(x), 1.0, heading)
    assert est is not None
    assert est.best_goal == goal
    assert est.state == goal
    assert est.p_goals[g.goal_ids.index(goal)] > 0.9
    assert_allclose(est.p_goals.sum() + est.p_unknown + est.p_irrational, 1.0, rtol=1e-12)


def test_first_pose_is_a_tie_and_reads_unknown() -> None:
    est = CostDifference(_hall()).update(0.0, 7.0, 1.0)
    assert est is not None
    assert_allclose(est.p_goals, [0.5, 0.5], rtol=1e-12)
    assert est.state == UNKNOWN


def test_cost_difference_matches_hand_computed_euclidean_value() -> None:
    # start (7, 1), walk 2 m right to (9, 1): for B at (13, 5) the remaining straight line
    # plus 2 m minus the initial straight line; beta = 0.5 / m
    rec = CostDifference(_hall(), distance="euclidean", beta=0.5)
    rec.update(0.0, 7.0, 1.0)
    est = rec.update(1.0, 9.0, 1.0)
    cd_a = 2.0 + math.hypot(8.0, 4.0) - math.hypot(6.0, 4.0)
    cd_b = 2.0 + math.hypot(4.0, 4.0) - math.hypot(6.0, 4.0)
    w = np.exp(-0.5 * np.array([cd_a, cd_b]))
    assert_allclose(rec.cost_difference(), [cd_a, cd_b], rtol=1e-12)
    assert_allclose(est.p_goals, w / w.sum(), rtol=1e-12)


def test_robot_cutting_the_aisle_changes_graph_cost_difference() -> None:
    g = _hall()
    free, blocked = CostDifference(g), CostDifference(g)
    for i, x in enumerate(np.linspace(7.0, 9.0, 5)):
        a = free.update(0.2 * i, float(x), 1.0)
        b = blocked.update(0.2 * i, float(x), 1.0, robots=[[11.5, 1.0]])
    assert a is not None and b is not None
    # with the lower aisle cut towards B, moving right is worse evidence for B
    assert b.p_goals[1] < a.p_goals[1]


def test_progress_rules_differ_on_a_walk_that_turns_back() -> None:
    # along the lower aisle: 4 s towards A (left), then 2 s back towards B (right), 1 m/s
    g = _hall()
    xs = np.concatenate([np.linspace(7.0, 3.0, 21), np.linspace(3.0, 5.0, 11)[1:]])
    recent, covered = ProgressRule(g, rule="recent", window=1.0), ProgressRule(g, rule="covered")
    for i, x in enumerate(xs):
        a = recent.update(0.2 * i, float(x), 1.0)
        b = covered.update(0.2 * i, float(x), 1.0)
    assert a is not None and b is not None
    assert a.state == "B"  # the last second walked towards B
    assert b.state == "A"  # but the walker is still closer to A than where it started
    assert_allclose(a.p_goals, [0.0, 1.0])
    assert a.p_unknown == a.p_irrational == 0.0


def test_progress_rule_ties_before_any_progress_and_skips_bad_poses() -> None:
    rec = ProgressRule(_hall(), rule="recent")
    est = rec.update(0.0, 7.0, 1.0)
    assert est is not None
    assert_allclose(est.p_goals, [0.5, 0.5])
    assert est.state == UNKNOWN
    assert rec.update(0.1, float("nan"), 1.0) is None
    assert rec.update(0.2, 500.0, 1.0) is None  # off the map: no walking distance
    assert rec.skipped == 2


def test_progress_rule_refuses_unknown_rule_and_bad_window() -> None:
    with pytest.raises(am.ParameterError, match="rule"):
        ProgressRule(_hall(), rule="nearest")  # type: ignore[arg-type]
    with pytest.raises(am.ParameterError, match="window"):
        ProgressRule(_hall(), window=0.0)


pose = st.tuples(st.floats(-3.0, 17.0), st.floats(-3.0, 9.0))


@settings(derandomize=True, max_examples=40, deadline=None)
@given(
    poses=st.lists(pose, min_size=1, max_size=12),
    distance=st.sampled_from(["graph", "euclidean"]),
    robot=st.none() | pose,
)
def test_cost_difference_probabilities_sum_to_one_and_are_finite(poses, distance, robot) -> None:
    rec = CostDifference(_hall(), distance=distance)
    robots = None if robot is None else [robot]
    for i, (x, y) in enumerate(poses):
        est = rec.update(0.1 * i, x, y, robots=robots)
        assert est is not None
        assert np.isfinite(est.p_goals).all() and np.isfinite(est.v).all()
        assert (est.p_goals >= 0).all()
        assert_allclose(est.p_goals.sum() + est.p_unknown + est.p_irrational, 1.0, rtol=1e-12)


def test_non_finite_pose_is_skipped_and_counted() -> None:
    rec = CostDifference(_hall())
    assert rec.update(0.0, float("nan"), 1.0) is None
    assert rec.skipped == 1


# -- value iteration -----------------------------------------------------------
def _dijkstra(free: np.ndarray, goal: tuple[int, int], cell: float) -> np.ndarray:
    """Brute-force shortest paths to ``goal`` on the 8-connected grid, diagonals not cutting corners."""
    rows, cols = free.shape
    dist = np.full(free.shape, np.inf)
    dist[goal] = 0.0
    heap = [(0.0, goal)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == dc == 0:
                    continue
                r2, c2 = r + dr, c + dc
                if not (0 <= r2 < rows and 0 <= c2 < cols and free[r2, c2]):
                    continue
                if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                    continue
                nd = d + cell * math.hypot(dr, dc)
                if nd < dist[r2, c2]:
                    dist[r2, c2] = nd
                    heapq.heappush(heap, (nd, (r2, c2)))
    return dist


def test_value_iteration_equals_dijkstra_on_a_small_map() -> None:
    layout = am.Layout(
        name="small",
        outline=[(0, 0), (4, 0), (4, 3), (0, 3)],
        racks=[am.maps.Rack(x=2.0, y=1.2, width=2.0, depth=0.6)],
        walls=[am.maps.Wall(points=[(3.0, 3.0), (3.0, 1.8)], thickness=0.2)],
    )
    grid = am.rasterize(layout, resolution=0.1)
    free, k = coarse_free(grid, 0.2)
    assert k == 2
    goals = np.array([[2, 2], [12, 17]])
    assert free[2, 2] and free[12, 17]
    V, iterations = value_iteration(free, goals, 0.2)
    assert iterations > 1
    for i, (r, c) in enumerate(goals):
        ref = -_dijkstra(free, (int(r), int(c)), 0.2)
        assert_allclose(V[i][np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-9)
        assert np.array_equal(np.isfinite(V[i]), np.isfinite(ref))
    assert not np.isfinite(V[:, ~free]).any()


def test_value_iteration_replans_when_a_robot_blocks_the_way() -> None:
    g = _hall()
    rec = GridValueIteration(g, cell=0.4)
    before = rec.V.copy()
    start = rec._cell_of(np.array([9.5, 1.0]), snap=False)
    assert rec.replan([[11.0, 1.0]]) > 0.0
    assert rec.replans == 1 and len(rec.replan_seconds) == 2
    assert rec.replan([[11.0, 1.0]]) == 0.0  # same cells blocked: nothing to do
    assert rec.replans == 1
    # the way to B along the lower aisle is cut: from (9.5, 1) it is now longer
    assert rec.V[1][tuple(start)] < before[1][tuple(start)] - 0.5
    assert rec.free.sum() < rec.static_free.sum()
    assert rec.replan(None) > 0.0
    assert_allclose(rec.V[np.isfinite(before)], before[np.isfinite(before)], rtol=1e-12)


def test_cost_difference_on_walking_distances_is_the_field_plus_the_robots_detour() -> None:
    from aislemind.graph._field import sample_field, walking_distance_field

    g = _hall()
    rec = CostDifference(g, distance="field")
    p = np.array([7.0, 1.0])
    want = [float(sample_field(walking_distance_field(g.grid, (goal.x, goal.y)), g.grid, p)) for goal in g.goals]
    assert_allclose(rec._cost(p), want, rtol=1e-6)
    # round the blocks from below the middle: longer than the straight line, by the field
    assert rec._cost(p)[0] > math.dist(p, (1.0, 5.0)) + 0.1
    # a robot closing the 2 m aisle between the blocks adds the graph's detour, never less than 0
    rec.update(0.0, 7.0, 1.0, None, np.array([[7.0, 3.0]]))
    assert np.all(rec._cost(p) >= np.array(want) - 1e-9)
