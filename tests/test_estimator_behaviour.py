"""Claims of the paper, on hand-built maps. Every one must hold for the default model.

They also run for the ``paper`` preset; a claim the paper's own model fails is a
strict expected failure whose reason states what was measured.
"""

import numpy as np
import pytest

from _worlds import FORK_GOALS, LOOP_GOALS, fork_layout, graph_for, loop_layout, run, walk
from aislemind.estimation import Estimator, Params
from aislemind.graph import Goal

PRESETS = ["default", "paper"]


def paper_fails(reason):
    return pytest.param("paper", marks=pytest.mark.xfail(strict=True, reason=reason))


@pytest.fixture(scope="module")
def fork_graphs():
    return {name: graph_for(fork_layout(), FORK_GOALS, Params.preset(name)) for name in PRESETS}


def estimator(graphs, preset):
    return Estimator(graphs[preset], Params.preset(preset))


@pytest.mark.parametrize(
    "preset",
    [
        "default",
        paper_fails(
            "measured: the paper's model reaches N only 2.6 s before arrival and falls back to "
            "unknown (N 0.39, unknown 0.57) a second before arrival: with sigma = 7 cm most "
            "alternatives tie and v carries little evidence"
        ),
    ],
)
def test_walking_the_shortest_way_to_one_goal_makes_it_the_favourite(fork_graphs, preset):
    # west arm to the junction, then north towards N (19 m away in all)
    out = run(estimator(fork_graphs, preset), walk([(3, 10), (11, 10), (11, 18.5)]))
    before_arrival = [e for e in out if e.t <= out[-1].t - 1.0][-1]  # a second before the end
    assert before_arrival.state == "N"
    assert before_arrival.probabilities["N"] > 0.5
    assert before_arrival.probabilities["N"] > 3 * max(before_arrival.probabilities[g] for g in ("S", "W"))


@pytest.mark.parametrize("preset", PRESETS)
def test_a_stretch_shared_by_two_goals_keeps_unknown_on_top(fork_graphs, preset):
    # walking east along the west arm approaches N and S equally, and leaves W
    out = run(estimator(fork_graphs, preset), walk([(3, 10), (9.5, 10)]))
    late = out[len(out) // 2 :]
    assert all(e.state == "unknown" for e in late)
    for e in late:
        p = e.probabilities
        assert min(p["N"], p["S"]) > p["W"]


@pytest.mark.parametrize(
    "preset",
    [
        "default",
        paper_fails(
            "measured: with alpha = 0.5 per update the paper's model forgets within ~5 updates; "
            "at the end G1 (passed) has 0.75 and G2 0.02"
        ),
    ],
)
def test_history_a_passed_goal_stays_below_the_other(preset):
    params = Params.preset(preset)
    g = graph_for(loop_layout(), LOOP_GOALS, params)
    # east along the bottom, past the middle corridor (the shortest way to G1),
    # then north along the east corridor, where both G1 and G2 get closer
    out = run(Estimator(g, params), walk([(1, 1), (23, 1), (23, 8)]))
    climbing = [e for e in out if e.t > 23.5 / 1.4]  # after the turn north at x = 23
    assert climbing
    for e in climbing:
        assert e.probabilities["G1"] < e.probabilities["G2"]


@pytest.mark.parametrize(
    "preset",
    [
        "default",
        paper_fails(
            "measured: the paper's model turns irrational only about 4 s after the worker "
            "leaves every goal behind (v ties while sigma = 7 cm)"
        ),
    ],
)
def test_walking_away_from_every_goal_for_over_a_second_is_irrational(fork_graphs, preset):
    # from the junction into the east dead end: away from N, S and W
    out = run(estimator(fork_graphs, preset), walk([(3, 10), (11, 10), (19, 10)]))
    t_enter = 8.0 / 1.4  # reaching the junction
    assert all(e.state != "irrational" for e in out if e.t < t_enter - 0.5)
    late = [e for e in out if e.t > t_enter + 3.0]
    assert late and all(e.state == "irrational" for e in late)


@pytest.mark.parametrize(
    "preset",
    [
        "default",
        paper_fails(
            "measured: the robot does lower N, but without it the paper's model leaves N and S "
            "tied (0.118 each) after 2.5 m of walking north: there is no lead to lower"
        ),
    ],
)
def test_a_robot_on_the_path_lowers_that_goal(fork_graphs, preset):
    poses = walk([(3, 10), (11, 10), (11, 13.5)])
    free = run(estimator(fork_graphs, preset), poses)
    blocked = run(estimator(fork_graphs, preset), poses, robots=np.array([[11.0, 15.5]]))
    # while the worker walks north into the blocked stretch, N is lower than without the robot;
    # the walk is not irrational: the robot closes the only way to N, so walking up to it is no
    # evidence for N (it cannot be reached that way now) and none against it, while each step
    # speaks against S and W. Until 18 Dec a cut-off goal counted as the worst move at every
    # step, and this walk up to a robot standing 2 m ahead read irrational 0.8-0.9 (the old
    # clause here, "the state is not N", held only by that false alarm)
    stretch = [i for i, e in enumerate(free) if e.t > 8.0 / 1.4 + 1.0]
    assert stretch
    for i in stretch:
        assert blocked[i].probabilities["N"] < free[i].probabilities["N"]
        if preset == "default":
            assert blocked[i].state != "irrational"
    # and without the robot, N is the leading goal at the end of that stretch
    last = free[stretch[-1]].probabilities
    assert last["N"] > max(last["S"], last["W"])


@pytest.mark.parametrize(
    "preset",
    [
        "default",
        paper_fails("measured: as for a goal known from the start, the paper's model is back at unknown a second before arrival"),
    ],
)
def test_a_goal_added_mid_run_becomes_the_favourite_when_walked_to(preset):
    params = Params.preset(preset)
    goals = (Goal("N", 11.0, 19.0, added_at=4.0), Goal("S", 11.0, 1.0), Goal("W", 0.8, 10.0))
    est = Estimator(graph_for(fork_layout(), goals, params), params)
    out = run(est, walk([(3, 10), (11, 10), (11, 18.5)]))
    assert all(e.goal_ids == ("S", "W") for e in out if e.t < 4.0)
    assert all("N" in e.goal_ids for e in out if e.t >= 4.0)
    assert out[-10].state == "N"


@pytest.mark.parametrize("preset", PRESETS)
def test_a_removed_goals_probability_moves_to_unknown(fork_graphs, preset):
    est = estimator(fork_graphs, preset)
    out = run(est, walk([(3, 10), (11, 10), (11, 16)]))
    before = out[-1].probabilities
    est.remove_goal("N")
    after = dict(zip(est.active_goals, est._hmm.probabilities))  # the belief right after removal
    p = est._hmm.probabilities
    assert est.active_goals == ("S", "W")
    assert p[2] == pytest.approx(before["unknown"] + before["N"], rel=1e-9)
    assert after["S"] == pytest.approx(before["S"], rel=1e-9)


def test_most_likely_path_has_one_state_per_estimate(fork_graphs):
    est = estimator(fork_graphs, "default")
    out = run(est, walk([(3, 10), (11, 10), (11, 18.5)]))
    est.remove_goal("W")  # a goal change between observations adds no entry
    path = est.most_likely_path()
    assert len(path) == len(out)
    assert path[-1] == out[-1].state == "N"
    assert set(path) <= {"N", "S", "W", "unknown", "irrational"}
