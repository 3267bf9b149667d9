"""The simulated benchmark suite: deterministic legs whose labels and truth follow the scripts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from aislemind import ParameterError
from aislemind.evaluation import BEHAVIOURS, evaluate_suite, make_leg, suite_legs
from aislemind.evaluation._report import change_kinds
from aislemind.evaluation._suite import (
    MAX_DURATION,
    MIN_DURATION,
    RATE,
    suite_graph,
    suite_seeds,
    suite_world,
)

RES = 0.1  # coarse maps keep the tests fast
WORLDS = ("lab", "gen-4x5")


@pytest.fixture(scope="module")
def legs():
    return suite_legs("all", quick=True, worlds=WORLDS, resolution=RES)


def test_a_leg_depends_only_on_world_behaviour_and_seed():
    a = make_leg("lab", "change-of-mind", 2, resolution=RES)
    make_leg("lab", "wandering", 0, resolution=RES)  # other draws in between change nothing
    b = make_leg("lab", "change-of-mind", 2, resolution=RES)
    assert_array_equal(a.poses, b.poses)
    assert a.truth == b.truth and a.label == b.label and a.meta == b.meta
    c = make_leg("lab", "change-of-mind", 5, resolution=RES)
    assert not (len(c.poses) == len(a.poses) and np.array_equal(c.poses, a.poses))


def test_parallel_generation_gives_the_same_legs(legs):
    again = suite_legs("all", quick=True, worlds=WORLDS, resolution=RES, workers=2)
    assert [leg.source for leg in again] == [leg.source for leg in legs]
    for x, y in zip(again, legs, strict=True):
        assert_array_equal(x.poses, y.poses)


def test_every_world_behaviour_and_seed_once(legs):
    keys = [(leg.meta["world"], leg.meta["behaviour"], leg.meta["seed"]) for leg in legs]
    assert sorted(keys) == sorted((w, b, s) for w in WORLDS for b in BEHAVIOURS for s in suite_seeds("all", True))


def test_splits_are_disjoint_and_cover_all_seeds():
    for quick in (False, True):
        train, test = set(suite_seeds("train", quick)), set(suite_seeds("test", quick))
        assert train and test and not train & test
        assert train | test == set(suite_seeds("all", quick))
    assert suite_seeds("test") == [2, 5, 8, 11]
    with pytest.raises(ParameterError, match="split must be"):
        suite_seeds("held-out")


def test_label_is_the_goal_where_the_worker_ended(legs):
    for leg in legs:
        goals = {g.id: (g.x, g.y) for g in suite_world(leg.meta["world"], RES).goals}
        end = leg.poses[-1, 1:3]
        dist = {gid: math.dist(end, xy) for gid, xy in goals.items()}
        assert min(dist, key=dist.get) == leg.label, leg.source
        assert dist[leg.label] < 0.8, (leg.source, dist[leg.label])
        assert leg.truth[-1][1] == leg.label, leg.source


def test_legs_last_10_to_40_seconds_at_the_suite_rate(legs):
    for leg in legs:
        assert MIN_DURATION <= leg.duration <= MAX_DURATION, leg.source
        assert_array_equal(np.round(np.diff(leg.poses[:, 0]) * RATE, 6), 1.0)


def test_change_of_mind_is_in_the_truth_where_the_script_put_it(legs):
    cases = [leg for leg in legs if leg.meta["behaviour"] == "change-of-mind"]
    assert cases
    for leg in cases:
        (t_a, first), (t_b, second) = leg.truth[:2]
        assert first != second == leg.label, leg.truth
        assert leg.meta["switch_at"] <= t_b < leg.meta["switch_at"] + 1 / RATE + 1e-9
        assert change_kinds(leg.truth) == ["mind"]


def test_wandering_and_standing_are_in_the_truth_where_the_script_put_them(legs):
    for leg in legs:
        states = [s for _, s in leg.truth]
        if leg.meta["behaviour"] == "wandering":
            k = states.index("irrational")
            start, end = leg.meta["wander"]
            assert start <= leg.truth[k][0] < start + 1 / RATE + 1e-9
            assert end <= leg.truth[k + 1][0] < end + 2 / RATE + 1e-9
            assert change_kinds(leg.truth)[k - 1] == "wandering"
        elif leg.meta["behaviour"] == "hesitation":
            k = states.index("unknown")
            assert leg.meta["wait"][0] <= leg.truth[k][0] < leg.meta["wait"][0] + 1 / RATE + 1e-9
        else:
            assert "irrational" not in states and "unknown" not in states, leg.truth


def test_detour_legs_carry_robots_and_others_none(legs):
    for leg in legs:
        if leg.meta["behaviour"] == "detour":
            assert leg.robots is not None and len(leg.robots) == len(leg.poses)
            assert all(r.shape[1] == 2 and len(r) >= 1 for r in leg.robots)
        else:
            assert leg.robots is None


def test_change_kinds_by_hand():
    truth = [(0.0, "A"), (2.0, "B"), (3.0, "irrational"), (5.0, "B"), (6.0, "unknown"), (7.0, "A")]
    assert change_kinds(truth) == ["mind", "wandering", "other", "other", "other"]


def test_evaluate_suite_keeps_the_order_of_mixed_worlds(legs):
    from aislemind.evaluation import CostDifference

    mixed = [legs[0], legs[-1], legs[1]]
    tab = evaluate_suite(CostDifference, mixed, node_spacing=1.0, workers=1)
    assert [r.source for r in tab.legs] == [leg.source for leg in mixed]
    assert (
        suite_graph(mixed[0].meta["world"], 1.0, RES).goal_ids != suite_graph(mixed[1].meta["world"], 1.0, RES).goal_ids
    )


def test_unknown_world_and_behaviour_are_refused():
    with pytest.raises(ParameterError, match="unknown suite world 'mars'"):
        suite_legs(worlds=["mars"])
    with pytest.raises(ParameterError, match="unknown behaviour 'dance'"):
        make_leg("lab", "dance", 0)
