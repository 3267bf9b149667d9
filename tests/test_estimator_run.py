"""Estimator.run, the batch entry point: the same estimates as feeding update() pose by pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import aislemind as am
from _worlds import FORK_GOALS, assert_same_estimates, fork_layout, graph_for, run, walk
from aislemind import InputError
from aislemind.estimation import Estimator, Params

PARAMS = Params.preset("default")


@pytest.fixture(scope="module")
def graph():
    return graph_for(fork_layout(), FORK_GOALS, PARAMS)


def _by_update(est, rows, frames):
    out = []
    for row, rob in zip(rows, frames):
        th = None if len(row) == 3 or math.isnan(row[3]) else float(row[3])
        e = est.update(float(row[0]), float(row[1]), float(row[2]), th, rob)
        if e is not None:
            out.append(e)
    return out


def _same(a, b):
    assert len(a) == len(b) > 5
    for x, y in zip(a, b):
        assert x.t == y.t and x.state == y.state
        assert_array_equal(x.p_goals, y.p_goals)
        assert x.p_unknown == y.p_unknown and x.p_irrational == y.p_irrational


def test_run_equals_updates_with_robot_frames_per_pose(graph):
    rows = np.array(walk([(3, 10), (11, 10), (11, 18.5)]))
    frames = [None] * len(rows)
    frames[0] = np.array([[11.0, 4.0]])
    frames[len(rows) // 2] = np.array([[11.0, 3.0], [15.0, 10.0]])
    _same(Estimator(graph, PARAMS).run(rows, frames), _by_update(Estimator(graph, PARAMS), rows, frames))


def test_run_with_one_robot_frame_and_without_headings(graph):
    rows = np.array(walk([(3, 10), (11, 10), (19, 10)]))[:, :3]  # t, x, y: heading from motion
    robots = np.array([[11.0, 4.0]])
    ref = _by_update(Estimator(graph, PARAMS), rows, [robots] * len(rows))
    _same(Estimator(graph, PARAMS).run(rows, robots), ref)
    nan_theta = np.column_stack([rows, np.full(len(rows), np.nan)])
    _same(Estimator(graph, PARAMS).run(nan_theta, robots), ref)


def test_run_carries_the_belief_on(graph):
    rows = np.array(walk([(3, 10), (11, 10), (11, 18.5)]))
    whole = Estimator(graph, PARAMS).run(rows)
    est = Estimator(graph, PARAMS)
    half = len(rows) // 2
    _same(est.run(rows[:half]) + est.run(rows[half:]), whole)


@pytest.mark.parametrize("poses", [np.zeros((4, 2)), np.zeros(4), np.zeros((3, 5))])
def test_run_refuses_poses_of_the_wrong_shape(graph, poses):
    with pytest.raises(InputError, match="poses must be an"):
        Estimator(graph, PARAMS).run(poses)


def test_run_on_no_poses_gives_no_estimates_and_keeps_the_belief(graph):
    rows = np.array(walk([(3, 10), (11, 10), (11, 18.5)]))
    est = Estimator(graph, PARAMS)
    first = est.run(rows[:20])
    for nothing in ([], np.zeros((0, 3)), np.zeros((0, 4))):
        assert est.run(nothing) == []
    _same(first + est.run(rows[20:]), Estimator(graph, PARAMS).run(rows))


def test_run_refuses_a_frame_count_that_does_not_match(graph):
    rows = np.array(walk([(3, 10), (11, 10)]))
    with pytest.raises(InputError, match="robot frames for"):
        Estimator(graph, PARAMS).run(rows, [None, np.zeros((1, 2))])


def test_position_heading_distances_and_walking_distance(graph):
    est = Estimator(graph, PARAMS)
    assert est.position is None and est.heading is None
    est.update(0.0, 3.0, 10.0)  # no theta, no motion yet: the heading is unknown
    assert est.heading is None
    est.update(0.1, 3.2, 10.0)
    assert est.position == pytest.approx([3.2, 10.0]) and est.heading == pytest.approx(0.0)
    est.position[0] = 99.0  # a copy: the estimator's own pose stays
    assert est.position[0] == pytest.approx(3.2)
    assert est.distances is est.spawn().distances  # shared
    gid = graph.goal_ids[0]
    g = graph.goals[0]
    # at the goal the walking distance is 0; from a point in sight, never shorter than the straight line
    assert est.walking_distance(gid, (g.x, g.y)) == pytest.approx(0.0, abs=graph.grid.resolution)  # bilinear: within a cell
    d = est.walking_distance(gid, [[3.0, 10.0], [3.2, 10.0]])
    assert d.shape == (2,) and np.all(d >= np.hypot(g.x - 3.2, g.y - 10.0) - 0.05)
    with pytest.raises(am.GoalError, match="no goal"):
        est.walking_distance("nowhere", (3.0, 10.0))
    with pytest.raises(am.ParameterError, match="distance='field'"):
        Estimator(graph, Params.preset("paper")).walking_distance(gid, (3.0, 10.0))


def test_a_goal_added_live_keeps_the_robots_cutting_the_new_graph(graph):
    # a robot known before a new goal arrives must cut the new graph's ways too (it used to
    # be forgotten until the robots moved)
    robots = np.array([[11.0, 10.0]])
    est = Estimator(graph, PARAMS)
    est.update_robots(robots)
    est.update(0.0, 3.0, 10.0, 0.0)
    est.add_goal(am.Goal("new", 15.0, 10.0))
    fresh = am.PathDistances(est.graph, PARAMS.robot_radius, worker_width=PARAMS.worker_width)
    fresh.update(robots)
    assert fresh.blocked.any()  # the robot does cut a way here
    assert np.array_equal(est.distances.blocked, fresh.blocked)
    assert np.array_equal(est.distances.matrix, fresh.matrix)


def test_a_goal_added_before_the_first_update_is_active_once(graph):
    # the HMM is made on the first update (or the first goal change) from the graph's goals:
    # a new goal linked before it is among them, and adding it again said "already active"
    est = Estimator(graph, PARAMS)
    est.add_goal(am.Goal("new", 15.0, 10.0))
    assert est.active_goals == (*graph.goal_ids, "new")
    with pytest.raises(am.GoalError, match="already active"):
        est.add_goal("new")  # a second time it is
    out = est.run([(0.1 * k, 2.0 + 0.12 * k, 10.0, 0.0) for k in range(20)])
    assert out and all(e.goal_ids == (*graph.goal_ids, "new") for e in out)
    assert all(abs(sum(e.p_goals) + e.p_unknown + e.p_irrational - 1.0) < 1e-9 for e in out)


def test_run_reads_a_generator_of_rows_as_the_rows(graph):
    rows = [(0.1 * k, 3.0 + 0.14 * k, 10.0) for k in range(30)]
    p = Params.preset("default")
    got = Estimator(graph, p).run(r for r in rows)
    want = Estimator(graph, p).run(rows)
    assert len(got) == len(want) > 0
    assert all(a.probabilities == b.probabilities for a, b in zip(got, want, strict=True))


@pytest.mark.parametrize(
    ("poses", "message"),
    [
        ([(0.0, 1.0, 2.0), (1.0, 2.0)], r"array of numbers t, x, y\[, theta\] \(rows of unequal length\)"),
        ([("a", "b", "c")], r"array of numbers .*could not convert string to float"),
    ],
)
def test_run_names_poses_it_cannot_read(graph, poses, message):
    with pytest.raises(InputError, match=message):
        Estimator(graph).run(poses)


def test_goals_that_are_not_goals_are_named(graph):
    """A tuple or a dict where a Goal belongs (build_graph, with_goals) is a GoalError naming
    which, not an AttributeError from inside the graph builder."""
    est = Estimator(graph)
    with pytest.raises(am.GoalError, match=r"goal 2 is a tuple \(\('B', 11.0, 1.0\)\), not a Goal: make it with Goal\(id, x, y\)"):
        est.with_goals([am.Goal("A", 11.0, 19.0), ("B", 11.0, 1.0)])
    with pytest.raises(am.GoalError, match="goals must be a sequence of Goal, not str"):
        am.build_graph(graph.grid, "AB")


def test_a_belief_from_another_floorplan_is_not_carried(graph):
    """spawn(carry=...) takes over a worker's poses and belief: from an estimator of another
    floorplan (another grid) that is refused; a spawned sibling is taken."""
    other = Estimator(am.build_graph(am.rasterize(am.Layout(outline=[(0, 0), (6, 0), (6, 4), (0, 4)], resolution=0.1))))
    est = Estimator(graph)
    with pytest.raises(InputError, match="carry was built on another floorplan"):
        est.spawn(carry=other)
    with pytest.raises(InputError, match="carry must be an Estimator, not str"):
        est.spawn(carry="w1")
    sibling = est.spawn()
    sibling.update(0.0, 3.0, 10.0)
    assert est.spawn(carry=sibling).position is not None


@pytest.mark.parametrize("robots", [[{"id": "r1", "x": 10.5, "y": 9.0}], ["r1", "r2"]])
def test_run_names_robots_that_are_neither_a_frame_nor_frames(graph, robots):
    """Robots as records (a list of dicts) or names: an InputError naming one, not "1 robot
    frames for 30 poses"."""
    rows = [(0.1 * k, 3.0 + 0.14 * k, 10.0) for k in range(30)]
    with pytest.raises(InputError, match=r"robots must be \(k, 2\) positions x, y in metres, or one such frame per pose \(got "):
        Estimator(graph).run(rows, robots=robots)


def test_a_pose_given_as_arrays_is_counted_as_such_and_changes_nothing(graph):
    """x and y as one-element arrays (a row sliced as ``row[1:2]``) are not numbers: the pose
    is skipped and counted by what it is, and the next good pose is taken as if it had not
    come."""
    est, ref = Estimator(graph), Estimator(graph)
    assert est.update(0.0, np.array([3.0]), np.array([10.0])) is None
    assert est.update(0.1, "three", 10.0) is None
    assert est.report.counts == {"pose with an array where one number belongs": 1, "pose with a non-numeric value": 1}
    poses = [(0.2 + 0.1 * k, 3.0 + 0.14 * k, 10.0) for k in range(20)]
    out = run(est, poses)
    assert len(out) > 5
    assert_same_estimates(out, run(ref, poses))
