"""The fused update (``_jit.field_motion``: alternatives, field samples, robots' detours and the
way round their discs, motion validation in one compiled call) gives the estimates of the
step-by-step path (``Estimator._fused = False``), on the twin's scenarios and on walks past
robots that cut ways (the association-weighted detour)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from _worlds import FORK_GOALS, assert_same_estimates, fork_layout, graph_for, walk
from aislemind.estimation import Estimator, Params
from aislemind.twin import estimator_graph, replay_estimator, simulate

PARAMS = Params.preset("default")


def _both(monkeypatch, run):
    """``run()`` with the fused update and with the step-by-step one; how many step-by-step
    updates added a robots' detour."""
    calls = []
    orig = Estimator._robot_detour

    def counted(self, *a):
        out = orig(self, *a)
        calls.append(out is not None)
        return out

    fused = run()
    with monkeypatch.context() as m:
        m.setattr(Estimator, "_fused", False)
        m.setattr(Estimator, "_robot_detour", counted)
        plain = run()
    return fused, plain, sum(calls)


@pytest.mark.parametrize("name", ["lab-1", "lab-2", "large-known", "large-added", "large-24"])
def test_fused_update_equals_the_step_by_step_one_on_the_twin_scenarios(name, monkeypatch):
    result = simulate(name)
    graph = estimator_graph(result, PARAMS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fused, plain, _ = _both(monkeypatch, lambda: replay_estimator(result, PARAMS, graph))
    assert_same_estimates(fused, plain)


def test_fused_update_equals_the_step_by_step_one_past_robots_that_cut_ways(monkeypatch):
    graph = graph_for(fork_layout(), FORK_GOALS, PARAMS)
    # up the corridor from the south, round the fork, west; robots in the corridor north of
    # the fork (they cut it: 2 m wide) and on the west arm, moving a little every pose
    poses = np.array(walk([(11.0, 2.0), (11.0, 10.0), (2.0, 10.0)], noise=0.02, seed=3))
    frames = [np.array([[11.0 + 0.1 * np.sin(k / 7), 14.0 + 0.01 * k], [6.0 - 0.005 * k, 10.2]]) for k in range(len(poses))]

    def run():
        return Estimator(graph, PARAMS).run(poses, frames)

    fused, plain, detours = _both(monkeypatch, run)
    assert detours > 5  # the robots' detour was taken
    assert_same_estimates(fused, plain)
