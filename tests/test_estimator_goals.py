"""Estimator.with_goals, spawn(carry=...) and goal_field: the public API the live service uses
to change the goal set under running beliefs and to read the predicted path's field."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import aislemind as am
from _worlds import FORK_GOALS, assert_same_estimates, fork_layout, graph_for, walk
from aislemind.estimation import Estimator, Params
from aislemind.estimation._estimator import _SHARED
from aislemind.graph._field import sample_field, walking_distance_fields

PARAMS = Params.preset("default")
N, S, W = FORK_GOALS
# W moved, S removed, E added (on the east arm)
NEW_GOALS = (N, am.Goal("W", 1.5, 10.0), am.Goal("E", 19.0, 10.0))
ROBOTS = np.array([[11.0, 14.0]])


@pytest.fixture(scope="module")
def graph():
    return graph_for(fork_layout(), FORK_GOALS, PARAMS)


def _walk_in(est, poses):
    out = []
    for t, x, y, th in poses:
        e = est.update(t, x, y, th)
        if e is not None:
            out.append(e)
    return out


def _old_handover(old_template, new_goals, worker):
    """What the service did before the public API: spawn from a template on the relinked graph,
    copy the worker's own attributes over, remove and add the goals that changed."""
    template = old_template.spawn()
    template._set_graph(old_template.graph.with_goals(new_goals))
    template._dist.update(old_template._robots)
    template._robots = old_template._robots
    est = template.spawn()
    est.__dict__.update({k: v for k, v in worker.__dict__.items() if k not in _SHARED})
    old_ids, new_ids = list(old_template.graph.goal_ids), [g.id for g in new_goals]
    for gid in [g for g in old_ids if g not in new_ids]:
        if gid in est._hmm.goal_ids:
            est.remove_goal(gid)
    for gid in [g for g in new_ids if g not in old_ids]:
        if gid not in est._hmm.goal_ids:
            est.add_goal(gid)
    return est


def _walked(graph):
    template = Estimator(graph, PARAMS)
    template.update_robots(ROBOTS)
    worker = template.spawn()
    # up the corridor from the south end, then (after the goals change) west
    first = walk([(11.0, 2.0), (11.0, 8.0)], seed=1)
    _walk_in(worker, first)
    later = walk([(11.0, 8.0), (11.0, 10.0), (4.0, 10.0)], t0=first[-1][0] + 0.1, seed=2)
    return template, worker, later


def test_with_goals_carries_the_belief_as_the_old_service_path_did(graph):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        template, worker, later = _walked(graph)
        before = worker._hmm.labels, worker._hmm.probabilities.copy(), worker.updates
        ref = _old_handover(template, NEW_GOALS, _walked(graph)[1])  # an identical walk, handed over the old way
        new = worker.with_goals(NEW_GOALS)
    assert new.graph.goal_ids == ("N", "W", "E")
    assert new.active_goals == ref.active_goals == ("N", "W", "E")
    np.testing.assert_array_equal(new._hmm.probabilities, ref._hmm.probabilities)
    # the continuing goals keep their probability; S's went to unknown; E entered as add_goal does
    p_old = dict(zip(before[0], before[1]))
    p_new = dict(zip(new._hmm.labels, new._hmm.probabilities))
    norm = 1.0 + max(min(p_old["N"], p_old["W"]), 0.1)  # add_goal (after S left) renormalises
    assert p_new["N"] == pytest.approx(p_old["N"] / norm, abs=1e-12)
    assert p_new["W"] == pytest.approx(p_old["W"] / norm, abs=1e-12)
    assert p_new["unknown"] == pytest.approx((p_old["unknown"] + p_old["S"]) / norm, abs=1e-12)
    # the robots known cut the new graph; the pose history goes on (same updates afterwards)
    assert np.array_equal(new._robots, ROBOTS) and new.distances is not worker.distances
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert_same_estimates(_walk_in(new, later), _walk_in(ref, later), v=False)
    # a copy: the estimator it came from is unchanged and goes on as before
    assert worker._hmm.labels == before[0] and worker.updates == before[2]
    np.testing.assert_array_equal(worker._hmm.probabilities, before[1])


def test_spawn_carry_moves_the_belief_onto_the_new_template(graph):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        template, worker, later = _walked(graph)
        ref = _old_handover(template, NEW_GOALS, _walked(graph)[1])
        new_template = template.with_goals(NEW_GOALS)
        assert new_template.active_goals == () and new_template.updates == 0  # the template's fresh belief
        n = worker.updates
        moved = new_template.spawn(carry=worker)
    assert moved.updates == n and moved.active_goals == ("N", "W", "E")
    assert moved.distances is new_template.distances and moved.goal_field("E") is new_template.goal_field("E")
    assert worker.updates == 0 and worker.active_goals == () and worker.position is None  # moved, not copied
    np.testing.assert_array_equal(moved._hmm.probabilities, ref._hmm.probabilities)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert_same_estimates(_walk_in(moved, later), _walk_in(ref, later), v=False)


def test_with_goals_of_a_fresh_estimator_starts_fresh_and_reuses_unmoved_fields(graph):
    est = Estimator(graph, PARAMS)
    new = est.with_goals(NEW_GOALS)
    assert new.active_goals == () and new.updates == 0
    assert new.goal_field("N") is not est.goal_field("N")
    np.testing.assert_array_equal(new.goal_field("N"), est.goal_field("N"))  # the goal did not move
    assert not np.array_equal(new.goal_field("W"), est.goal_field("W"))  # it moved


def test_goal_field_is_the_walking_distance_field_read_only_and_shared(graph):
    est = Estimator(graph, PARAMS)
    f = est.goal_field("N")
    assert f is est.goal_field("N") and f is est.spawn().goal_field("N")
    assert f.shape == graph.grid.shape and f.dtype == np.float32 and not f.flags.writeable
    np.testing.assert_array_equal(f, walking_distance_fields(graph.grid, [(N.x, N.y)], body_radius=PARAMS.body_radius)[0])
    pts = np.array([[11.0, 5.0], [3.0, 10.0], [15.5, 9.7]])
    np.testing.assert_array_equal(est.walking_distance("N", pts), sample_field(f, graph.grid, pts))
    with pytest.raises(am.GoalError, match="no goal"):
        est.goal_field("nowhere")
    with pytest.raises(am.ParameterError, match="distance='field'"):
        Estimator(graph, Params.preset("paper")).goal_field("N")
