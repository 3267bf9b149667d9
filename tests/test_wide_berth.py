"""A cautious worker's way round the robots (``Params.wide_berth``).

A ring of two 3 m aisles round a rack block, goals at the two ends of the bottom aisle.
A robot in the bottom aisle leaves 1 m free beside it: a worker fits (``worker_width``
0.6 m), but a cautious one, who wants 1.5 m beside a robot carrying a rack, walks the long
way round by the top aisle. Both are rational walks from S to B.
"""

from __future__ import annotations

import numpy as np
import pytest

import aislemind as am
from _worlds import aisle_ring
from aislemind import ParameterError
from aislemind.estimation import Estimator, Params
from aislemind.maps import OccupancyGrid

RES = 0.05
ROBOT = np.array([10.0, 1.0])  # disc y 0..2 in the 0..3 m aisle: 1 m left above it
START = (1.2, 1.5)
GOAL = am.Goal("B", 18.8, 1.5)


def ring() -> OccupancyGrid:
    """Free 20 m x 9 m, walled round, a block at x 3..17, y 3..6: aisles 3 m wide all round."""
    return aisle_ring(9.0, (3.0, 6.0), RES)


@pytest.fixture(scope="module")
def graph():
    return am.build_graph(ring(), [GOAL, am.Goal("S", *START)], node_spacing=1.0)


def walk(points, speed=1.2, rate=10.0) -> np.ndarray:
    """Poses (n, 3) ``t, x, y`` along a polyline at a steady speed."""
    pts = np.asarray(points, float)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.arange(0.0, seg.sum(), speed / rate)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    xy = np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1)
    return np.column_stack([s / speed, xy])


LONG_WAY = walk([START, (1.5, 7.5), (18.5, 7.5), (18.8, 1.5)])  # up, along the top aisle, down
SHORT_WAY = walk([START, (8.0, 2.5), (12.0, 2.5), (GOAL.x, GOAL.y)])  # through the 1 m beside the robot


def states(graph, poses, params):
    est = Estimator(graph, params)
    out = est.run(poses, robots=[ROBOT])
    return est, out


def test_the_robot_leaves_a_worker_room_but_not_a_wide_berth(graph):
    narrow = am.PathDistances(graph, robot_radius=1.0, worker_width=0.6)
    wide = am.PathDistances(graph, robot_radius=1.0, worker_width=1.5)
    narrow.update([ROBOT])
    wide.update([ROBOT])
    assert not narrow.blocked.any()
    assert wide.blocked.any()


def test_a_cautious_worker_walking_the_long_way_round_is_rational(graph):
    # the usual way counts only the squeeze past the robot: walking up and away reads as
    # approaching no goal (the phenomenon the second way is for)
    _, plain = states(graph, LONG_WAY, Params(wide_berth=None))
    assert any(e.state == "irrational" for e in plain)
    est, both = states(graph, LONG_WAY, Params(wide_berth=1.5))
    assert [e.state for e in both].count("irrational") == 0
    assert max(e.p_irrational for e in both) < 0.5
    # B, not unknown, from the first metres up the side aisle on: the long way fits B alone
    up = [e for e in both if e.t > 2.0]
    assert up and all(e.state == "B" for e in up)
    assert set(est._route) == {"B", "S"}  # the two ways differed for both goals, and were weighed


def test_spawned_estimators_share_the_second_way_and_keep_their_own_weights(graph):
    est = Estimator(graph, Params(wide_berth=1.5))
    est.run(LONG_WAY[:60], robots=[ROBOT])
    weights = dict(est._route)
    assert weights
    other = est.spawn()
    assert other._dist_wide is est._dist_wide  # the cuts are floorplan work, shared
    cut_before = est._dist_wide.blocked.copy()
    other.update_robots([[10.0, 8.0]])  # the robot drives to the top aisle: both estimators see it
    assert est._dist_wide.blocked.any() and not np.array_equal(est._dist_wide.blocked, cut_before)
    other.run(SHORT_WAY)
    assert est._route == weights  # the route weights are each estimator's own belief


def test_squeezing_past_is_still_rational_and_settles_on_the_goal(graph):
    _, plain = states(graph, SHORT_WAY, Params(wide_berth=None))
    _, both = states(graph, SHORT_WAY, Params(wide_berth=1.5))
    assert all(e.state != "irrational" for e in both)
    assert both[-1].state == plain[-1].state == "B"
    # the second way costs the squeeze little: B's probability at the end within 0.1
    assert both[-1].p_goals[0] > plain[-1].p_goals[0] - 0.1


def test_where_the_two_ways_agree_nothing_changes(graph):
    # no robot on the ring; on an open hall (the block taken out), a robot that leaves 3.5 m
    # beside it either way
    grid = ring()
    hall = am.build_graph(OccupancyGrid(free=np.pad(np.ones((grid.shape[0] - 2, grid.shape[1] - 2), bool), 1),
                                        resolution=RES, origin=grid.origin, source="hall"), [GOAL, am.Goal("S", *START)],
                          node_spacing=1.0)
    for g, robots in ((graph, []), (hall, [[10.0, 4.5]])):
        wide = am.PathDistances(g, robot_radius=1.0, worker_width=1.5)
        wide.update(robots)
        assert not wide.blocked.any()
        # a point walker (body_radius 0) keeping no direction (persistence 0): the reference below
        # was taken before the default had a body and persistence
        a = Estimator(g, Params(wide_berth=None, body_radius=0.0, persistence=0.0)).run(LONG_WAY, robots=robots)
        b = Estimator(g, Params(wide_berth=1.5, body_radius=0.0, persistence=0.0)).run(LONG_WAY, robots=robots)
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert x.state == y.state
            np.testing.assert_array_equal(x.p_goals, y.p_goals)
            assert (x.p_unknown, x.p_irrational) == (y.p_unknown, y.p_irrational)
    # and as the code before the second way (abcf53d) gave them on the hall (equal to the last
    # bit on the machine they were taken on; 1e-12 leaves room for another numpy's rounding),
    # taken again on 18 Dec when headings from motion came to be measured over min_step: this
    # walk has no theta and moves 0.14 m a pose, so its heading is now taken over two poses,
    # and the turns at its corners give one update fewer (121 before)
    assert len(b) == 120
    np.testing.assert_allclose(b[-1].p_goals, [0.9464924332854877, 0.00021692645950056172], rtol=1e-12)
    assert b[-1].p_unknown == pytest.approx(0.05309156474768459, rel=1e-12)
    assert sum(e.p_goals[0] for e in b) == pytest.approx(80.5901330364612, rel=1e-12)


def test_the_step_by_step_path_gives_the_same_estimates(graph, monkeypatch):
    fast_est = Estimator(graph, Params(wide_berth=1.5))
    fused = fast_est.run(LONG_WAY[::3], robots=[ROBOT])
    one_way = Estimator(graph, Params(wide_berth=None)).run(LONG_WAY[::3], robots=[ROBOT])
    monkeypatch.setattr(Estimator, "_fused", False)
    slow_est = Estimator(graph, Params(wide_berth=1.5))
    slow = slow_est.run(LONG_WAY[::3], robots=[ROBOT])
    assert fast_est._route and slow_est._route  # the second way was used on both paths
    assert [e.state for e in fused] == [e.state for e in slow]
    np.testing.assert_allclose([e.p_goals for e in fused], [e.p_goals for e in slow], atol=1e-6)
    assert max(abs(a.p_irrational - b.p_irrational) for a, b in zip(fused, one_way)) > 0.5  # and it mattered


def test_mixing_stays_between_the_two_ways_and_follows_the_one_that_fits():
    est = Estimator.__new__(Estimator)
    est.params = Params(wide_berth=1.5)
    est._route = {}
    usual, cautious = np.array([-1.0, 0.5]), np.array([0.8, 0.5])
    est.updates = 0
    first = est._mix_routes(0.0, ("A", "B"), usual, cautious, 4.0)
    # even odds: the mixture of the two likelihoods of 4 direction samples
    assert first[0] == pytest.approx(np.logaddexp(np.log(0.5) - 4.0, np.log(0.5) + 3.2) / 4.0, abs=1e-12)
    assert est._route["A"][0] == pytest.approx(4.0 * 1.8)  # log-odds of the cautious way: + scale (wide - usual)
    assert first[1] == 0.5 and "B" not in est._route  # the ways agree for B: untouched
    mixed = [est._mix_routes(0.2 * k, ("A", "B"), usual, cautious, 4.0)[0] for k in range(1, 6)]
    assert est._route["A"][0] == 8.0  # capped: either way can come back
    assert mixed[0] > first[0] and all(np.diff(mixed) >= 0) and cautious[0] - mixed[-1] < 1e-3  # the cautious way fits: it takes over
    # forgotten at alpha: after a long pause the weights are even again
    later = est._mix_routes(60.0, ("A", "B"), usual, cautious, 4.0)[0]
    assert later == pytest.approx(first[0], abs=1e-9)


def test_the_second_way_is_an_option_kept_only_where_it_can_differ(graph):
    assert Params().wide_berth is None and Estimator(graph, Params())._dist_wide is None  # off by default
    assert Estimator(graph, Params(wide_berth=1.5))._dist_wide is not None
    for name in ("paper", "paper-euclidean", "geodesic"):
        assert Estimator(graph, Params.preset(name).replace(wide_berth=1.5))._dist_wide is None  # their distances have no use for it
    for p in (Params(distance="geodesic"), Params(emission="paper"),
              Params(worker_width=None),  # the paper's rule cuts every edge a disc meets: no berth is wider
              Params(worker_width=1.5), Params(worker_width=2.0)):  # a berth no wider than the usual way's
        assert Estimator(graph, p.replace(wide_berth=1.5))._dist_wide is None


def test_a_goal_added_after_the_robots_gets_the_second_way_cut_too(graph):
    est = Estimator(graph, Params(wide_berth=1.5))
    est.update(0.0, *START, robots=[ROBOT])
    est.add_goal(am.Goal("M", 10.0, 7.5))
    assert est._dist_wide is not None and est._dist_wide.blocked.any() and not est._dist.blocked.any()
    assert est._dist_wide.matrix.shape[1] == 3


def test_removing_a_goal_drops_its_route_weights(graph):
    est = Estimator(graph, Params(wide_berth=1.5))
    est.run(LONG_WAY[:60], robots=[ROBOT])
    assert "B" in est._route
    est.remove_goal("B")
    assert "B" not in est._route


@pytest.mark.parametrize("bad", [-0.5, float("nan"), float("inf")])
def test_a_bad_wide_berth_is_refused_in_one_line(bad):
    with pytest.raises(ParameterError, match="wide_berth") as exc:
        Params(wide_berth=bad)
    assert "\n" not in str(exc.value)


def test_wide_berth_reads_from_yaml(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("wide_berth: 2\n")
    assert Params.from_yaml(f).wide_berth == 2.0
    f.write_text("wide_berth: null\n")
    assert Params.from_yaml(f).wide_berth is None
