"""When the estimator updates: after min_step metres (default), on a cell change (paper)."""

from __future__ import annotations

import numpy as np
import pytest

from _worlds import FORK_GOALS, fork_layout, graph_for
from aislemind import ParameterError
from aislemind.estimation import Estimator, Params


@pytest.fixture(scope="module")
def graph():
    return graph_for(fork_layout(), FORK_GOALS, Params.preset("default"))


def _times(est, step, n=40, dt=0.05, x0=3.0):
    # walking east along y = 10 from x0 in steps of `step` metres, heading constant
    out = []
    for k in range(n):
        e = est.update(k * dt, x0 + k * step, 10.0, 0.0)
        if e is not None:
            out.append(k)
    return out


def test_default_updates_every_min_step_metres(graph):
    p = Params.preset("default").replace(max_interval=None)
    ks = _times(Estimator(graph, p), 0.051)  # 0.2 m = 4 poses (0.204 m)
    assert ks[:4] == [4, 8, 12, 16]
    assert np.all(np.diff(ks) == 4)


def test_max_interval_still_updates_a_worker_standing(graph):
    p = Params.preset("default")  # max_interval 0.5 s
    ks = _times(Estimator(graph, p), 0.0, n=40, dt=0.05)
    assert ks == [10, 20, 30]


def test_paper_updates_on_every_cell_change(graph):
    # the graph's cells are 0.1 m: every second 5 cm step enters a new cell
    p = Params.preset("paper")
    res = graph.grid.resolution
    ks = _times(Estimator(graph, p), res / 2, x0=3.0 + res / 4)  # poses a quarter cell off the boundaries
    assert ks[:3] == [2, 4, 6]
    assert np.all(np.diff(ks) == 2)


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_min_step_must_be_positive_or_null(bad):
    with pytest.raises(ParameterError, match="min_step"):
        Params.preset("default").replace(min_step=bad)
    assert Params.preset("default").replace(min_step=None).min_step is None


def test_the_first_heading_seen_in_motion_is_no_turn(graph):
    # without theta the heading comes from motion: the first one seen must not count as a
    # turn from the unknown heading of the first pose, so the walk with headings given and
    # the walk without them update at the same poses
    p = Params.preset("default").replace(max_interval=None)
    walk = [(0.1 * k, 3.0 + 0.14 * k, 10.0) for k in range(30)]  # east along the corridor
    est_bare, est_head = Estimator(graph, p), Estimator(graph, p)
    bare = [k for k, (t, x, y) in enumerate(walk) if est_bare.update(t, x, y) is not None]
    headed = [k for k, (t, x, y) in enumerate(walk) if est_head.update(t, x, y, 0.0) is not None]
    assert bare == headed
    assert bare[0] == 2  # 0.28 m after the first pose
