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


def _standing(est, hz=20.0, seconds=10.0, noise=0.03, seed=1, theta=None):
    """A worker walking east for 2 s, then standing at (6, 10) for ``seconds`` while the
    tracker jitters by ``noise`` metres a coordinate: the updates while standing, and the
    estimates."""
    rng = np.random.default_rng(seed)
    for k in range(int(2 * hz)):
        est.update(k / hz, 3.6 + 1.2 * k / hz, 10.0, theta)
    est.updates = 0
    out = []
    for k in range(int(seconds * hz)):
        jx, jy = rng.normal(0.0, noise, 2)
        e = est.update(2.0 + k / hz, 6.0 + jx, 10.0 + jy, theta)
        if e is not None:
            out.append(e)
    return est.updates, out


def test_tracker_noise_of_a_worker_standing_is_not_a_turn(graph):
    """Without a heading, the direction of motion is measured over min_step: a worker standing
    with 3 cm of tracker noise at 20 Hz updated at every pose (each jitter read as a new
    direction, a turn), about 20 updates a second for nothing; now at max_interval and on the
    jitter's rare longer strays. The paper's trigger (min_step None) is as it was."""
    n, est = _standing(Estimator(graph, Params.preset("default")))
    assert n <= 25, n  # 10 s: 20 at max_interval, a few for strays; it was 191 of 200 poses
    # standing in the corridor between goals: not irrational, not committed to a goal
    assert all(e.state != "irrational" for e in est)
    assert est[-1].state == "unknown"
    n_paper, _ = _standing(Estimator(graph, Params.preset("paper")))
    assert n_paper > 100  # the paper's heading since the last pose: its turns trigger as before


# (0.2 m from x = 3.1: the summed steps come out a hair under 0.2 m at some poses, which a test
# of "at least min_step" without its round-off allowance reads as no motion, from pose 40 on)
@pytest.mark.parametrize(("step", "sway", "x0"), [(0.24, 0.01, 3.0), (0.2, 0.0, 3.1)])
def test_headings_from_motion_equal_the_given_ones_at_walking_rates(graph, step, sway, x0):
    """At 5 Hz a walking worker moves min_step or more a pose (also exactly min_step, less
    round-off), so the direction of motion is the step's own, as before: estimates without
    theta equal those with the step's heading."""
    rng = np.random.default_rng(3)
    xy = np.array([x0, 10.0])
    walk = []
    for k in range(50):  # east, then north up the corridor
        move = np.array([step, 0.0]) if xy[0] < 11.0 else np.array([0.0, step])
        xy = xy + move + rng.normal(0.0, sway, 2)
        walk.append((0.2 * k, *xy))
    p = Params.preset("default")
    bare, headed = Estimator(graph, p), Estimator(graph, p)
    prev = None
    for t, x, y in walk:
        a = bare.update(t, x, y)
        th = None if prev is None else float(np.arctan2(y - prev[1], x - prev[0]))
        b = headed.update(t, x, y, th)
        prev = (x, y)
        assert (a is None) == (b is None)
        if a is not None:
            assert a.probabilities == b.probabilities
