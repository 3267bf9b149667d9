"""What the default must get right in rooms it has never seen: open floor, robots in wide
space, two goals in line, arrival. Hand-built maps; each case states what a worker does."""

from __future__ import annotations

import numpy as np
import pytest

import aislemind as am
from _worlds import FORK_GOALS, assert_same_estimates, fork_layout, run, walk
from aislemind.estimation import Estimator, Params
from aislemind.graph import Goal, PathDistances
from aislemind.maps import Layout

RES = 0.1


def _graph(layout, goals, params):
    return am.build_graph(am.rasterize(layout), goals, node_spacing=params.node_spacing)


def wide_aisle() -> Layout:
    """A 40 m long, 6 m wide aisle (y 0..6) between two rack rows, open at both ends."""
    return Layout(name="wide", resolution=RES, outline=[(0, 0), (40, 0), (40, 6), (0, 6)])


def open_room() -> Layout:
    """A 20 m x 20 m empty room with three scattered pallets."""
    return Layout(
        name="open",
        resolution=RES,
        outline=[(0, 0), (20, 0), (20, 20), (0, 20)],
        obstacles=[[(6, 6), (7, 6), (7, 7), (6, 7)], [(13, 4), (14, 4), (14, 5), (13, 5)], [(9, 14), (10, 14), (10, 15), (9, 15)]],
    )


def _states(out, t_from=-np.inf, t_to=np.inf):
    return [e.state for e in out if t_from <= e.t <= t_to]


def test_a_robot_in_a_wide_aisle_is_walked_round_not_an_alarm():
    p = Params.preset("default")
    goals = (Goal("E", 38.0, 3.0), Goal("W", 2.0, 3.0))
    g = _graph(wide_aisle(), goals, p)
    robot = np.array([[20.0, 3.0]])
    # the robot leaves the goal beyond reachable with a short detour
    dist = PathDistances(g, p.robot_radius, worker_width=p.worker_width)
    free = dist.matrix.copy()
    dist.update(robot)
    e = g.goal_ids.index("E")
    assert np.all(np.isfinite(dist.matrix[:, e]))
    assert np.nanmax(dist.matrix[:, e] - free[:, e]) < 2.0
    # a worker walking east swerves round the robot and keeps heading for E
    path = [(5.0, 3.0), (17.5, 3.0), (19.0, 4.6), (21.0, 4.6), (22.5, 3.0), (36.0, 3.0)]
    out = run(Estimator(g, p), walk(path, noise=0.02), robots=robot)
    assert "irrational" not in _states(out)
    assert _states(out, 17.0 / 1.4 + 1.0)[-1] == "E"
    swerve = [e for e in out if 17.5 / 1.4 <= e.t <= 22.0 / 1.4]
    assert all(e.probabilities["irrational"] < 0.2 for e in swerve)


def test_a_robot_in_a_narrow_aisle_blocks_it():
    p = Params.preset("default")
    layout = Layout(name="narrow", resolution=RES, outline=[(0, 0), (30, 0), (30, 2), (0, 2)])
    g = _graph(layout, (Goal("E", 28.0, 1.0),), p)
    dist = PathDistances(g, p.robot_radius, worker_width=p.worker_width)
    dist.update(np.array([[15.0, 1.0]]))
    west = np.flatnonzero(g.node_xy[:, 0] < 13.0)
    assert np.all(np.isinf(dist.matrix[west, 0]))


def test_open_floor_walking_straight_to_a_goal_commits_early():
    p = Params.preset("default")
    goals = (Goal("A", 18.0, 18.0), Goal("B", 18.0, 2.0), Goal("C", 2.0, 18.0), Goal("D", 10.0, 2.5))
    g = _graph(open_room(), goals, p)
    # north from the south-west corner, then diagonally across the room to A (no other goal ahead)
    out = run(Estimator(g, p), walk([(2.0, 2.0), (3.0, 9.0), (17.5, 17.5)], noise=0.02))
    t_end = out[-1].t
    late = _states(out, 0.5 * t_end)
    assert late.count("A") / len(late) > 0.7
    assert not any(s in ("B", "C") for s in late)


@pytest.mark.parametrize("stop_at", ["near", "far"])
def test_two_goals_in_line_are_told_apart_by_where_the_worker_stops(stop_at):
    p = Params.preset("default")
    layout = Layout(name="aisle", resolution=RES, outline=[(0, 0), (3, 0), (3, 40), (0, 40)])
    goals = (Goal("near", 1.5, 20.0), Goal("far", 1.5, 32.0), Goal("back", 1.5, 2.0))
    g = _graph(layout, goals, p)
    end = 20.0 if stop_at == "near" else 32.0
    poses = walk([(1.5, 6.0), (1.5, end - 0.3)], noise=0.02)
    # then stand at the goal for 3 s, swaying a little as a tracked person does
    rng = np.random.default_rng(4)
    t_last = poses[-1][0]
    poses += [(t_last + 0.1 * k, 1.5 + rng.normal(0, 0.03), end - 0.3 + rng.normal(0, 0.03), np.pi / 2) for k in range(1, 31)]
    out = run(Estimator(g, p), poses)
    assert out[-1].state == stop_at
    assert out[-1].probabilities[stop_at] > 0.5
    # while both lie ahead, the model does not pick the wrong one
    wrong = "far" if stop_at == "near" else "near"
    assert wrong not in _states(out, 0.0, (end - 6.0) / 1.4) or stop_at == "far"


@pytest.mark.parametrize("persistence", [None, 0.0, (2.0, 0.0)])
def test_walking_away_from_every_goal_in_the_open_is_irrational(persistence):
    """With the default's ``persistence`` (and without it, and with every move keeping the
    direction): the wanderer keeps its direction as the goal-directed walker does, so a walk
    straight away from every goal is the wanderer's (a random-direction wanderer would only
    tie with goals behind the walker, each move as likely under both)."""
    p = Params.preset("default")
    if isinstance(persistence, tuple):
        p = p.replace(persistence=persistence[0], reorientation=persistence[1])
    elif persistence is not None:
        p = p.replace(persistence=persistence)
    goals = (Goal("A", 18.0, 18.0), Goal("B", 18.0, 2.0))
    g = _graph(open_room(), goals, p)
    out = run(Estimator(g, p), walk([(14.0, 10.0), (2.0, 10.0)], noise=0.02))
    assert out[-1].state == "irrational"


def test_the_paper_preset_keeps_the_papers_robot_rule():
    p = Params.preset("paper")
    assert p.worker_width is None and p.distance == "paper" and p.emission == "paper"
    goals = (Goal("E", 38.0, 3.0), Goal("W", 2.0, 3.0))
    g = _graph(wide_aisle(), goals, p)
    dist = PathDistances(g, p.robot_radius, worker_width=p.worker_width)
    dist.update(np.array([[20.0, 3.0]]))
    assert np.isinf(dist.matrix[g.goal_nodes[1], 0])  # the 1 m disc cuts the aisle's only Voronoi edge


def test_spawned_estimators_share_the_floorplan_work_and_estimate_alone():
    p = Params.preset("default")
    goals = (Goal("A", 18.0, 18.0), Goal("B", 18.0, 2.0))
    g = _graph(open_room(), goals, p)
    first = Estimator(g, p)
    second = first.spawn()
    assert second._fields is first._fields and second._dist is first._dist
    walk_a = walk([(2.0, 10.0), (17.0, 17.0)], noise=0.02, seed=1)
    walk_b = walk([(2.0, 10.0), (17.0, 3.0)], noise=0.02, seed=2)
    robots = np.array([[10.0, 10.0]])
    alone_a = run(Estimator(g, p), walk_a, robots=robots)
    alone_b = run(Estimator(g, p), walk_b, robots=robots)
    together_a, together_b = [], []
    for pa, pb in zip(walk_a, walk_b):  # interleaved, as a service would feed them
        for est, pose, out in ((first, pa, together_a), (second, pb, together_b)):
            e = est.update(*pose, robots)
            if e is not None:
                out.append(e)
    for alone, together in ((alone_a, together_a), (alone_b, together_b)):
        assert [e.state for e in alone] == [e.state for e in together]
        np.testing.assert_allclose([e.p_goals for e in alone], [e.p_goals for e in together], rtol=0, atol=1e-12)


@pytest.mark.parametrize("distance", ["field", "geodesic", "paper", "sight", "euclidean", "line", "approach"])
def test_the_rational_emission_with_any_distance_survives_standing_and_turning(distance):
    p = Params.preset("default").replace(distance=distance)
    goals = (Goal("A", 18.0, 18.0), Goal("B", 18.0, 2.0))
    g = _graph(open_room(), goals, p)
    est = Estimator(g, p)
    poses = walk([(2.0, 10.0), (9.0, 12.0)], noise=0.0)
    t = poses[-1][0]
    # stand still for 2 s (heartbeat updates with r = 0), then turn on the spot
    poses += [(t + 0.1 * k, 9.0, 12.0, 0.3) for k in range(1, 21)]
    poses += [(t + 2.0 + 0.1 * k, 9.0, 12.0, 0.3 + 0.5 * k) for k in range(1, 6)]
    out = run(est, poses)
    assert len(out) > 10
    for e in out:
        assert np.isfinite(e.p_goals).all() and abs(sum(e.probabilities.values()) - 1.0) < 1e-9


def test_spawned_estimators_see_the_robots_any_of_them_was_given():
    p = Params.preset("default")
    layout = Layout(name="narrow", resolution=RES, outline=[(0, 0), (30, 0), (30, 2), (0, 2)])
    g = _graph(layout, (Goal("E", 28.0, 1.0), Goal("W", 2.0, 1.0)), p)
    first = Estimator(g, p)
    second = first.spawn()
    robot = np.array([[15.0, 1.0]])  # closes the 2 m aisle
    first.update(0.0, 5.0, 1.0, 0.0, robot)
    assert second._robots.shape == (1, 2) and np.isinf(second._dist.matrix[g.node_xy[:, 0] < 13.0][:, 0]).all()
    poses = walk([(5.0, 1.0), (12.0, 1.0)])
    out = run(second, poses)  # robots=None: the known ones
    # it walks as an estimator told of the robot, not as one that never heard of it (walking
    # east towards E is progress towards it without the robot, and says nothing about it
    # while the robot closes the aisle)
    assert_same_estimates(out, run(Estimator(g, p), poses, robots=robot))
    free = run(Estimator(g, p), poses)
    assert all(a.probabilities["E"] < b.probabilities["E"] for a, b in zip(out[5:], free[5:]))


def test_visible_detour_makes_the_distance_the_shortest_way_through_a_node_in_sight():
    """Where robots lengthen the way through the nodes in sight, the position walks that way
    (its distance becomes it: the detour added is ``cut - walk``); where they do not, nothing
    is added. A node whose way is shorter than the position's own walking distance by more
    than a metre and 1 % is no way to the goal (the walker cannot walk straight to it: it is
    seen through a hole a body does not pass). Brute force over random cases."""
    from aislemind.estimation import _jit

    rng = np.random.default_rng(3)
    for _ in range(50):
        P, K, g = rng.integers(1, 6), rng.integers(1, 7), rng.integers(1, 4)
        approach = rng.uniform(0, 5, (P, K))
        visible = rng.random((P, K)) < 0.6
        base = rng.uniform(0, 30, (K, g))
        detour = np.where(rng.random((K, g)) < 0.2, np.inf, rng.uniform(0, 10, (K, g)) * (rng.random((K, g)) < 0.5))
        walk = np.where(rng.random((P, g)) < 0.1, np.inf, rng.uniform(0, 30, (P, g)))  # inf: no walk reaches
        got = _jit.visible_detour(approach, visible, base, detour, walk)
        for p in range(P):
            for j in range(g):
                short = 0.99 * walk[p, j] - 1.0 if np.isfinite(walk[p, j]) else -np.inf
                ways = [
                    (approach[p, k] + base[k, j], approach[p, k] + base[k, j] + detour[k, j])
                    for k in range(K)
                    if visible[p, k] and approach[p, k] + base[k, j] >= short
                ]
                free = min(f for f, _ in ways) if ways else np.inf
                cut = min(c for _, c in ways) if ways else np.inf
                if not ways or cut <= free:
                    want = 0.0
                else:
                    want = max(cut - walk[p, j], cut - free) if np.isfinite(walk[p, j]) else cut - free
                assert not np.isnan(got[p, j])
                assert got[p, j] == want or (np.isinf(want) and np.isinf(got[p, j]))
                if ways and cut > free and np.isfinite(cut) and walk[p, j] <= free:
                    assert walk[p, j] + got[p, j] == pytest.approx(cut)  # the distance is the way round


def test_walking_the_long_way_round_a_robot_never_counts_as_faster_than_walking():
    """Two goals behind a robot that blocks the short way (lab-block, the worker walks the long
    way round): the evidence per direction sample stays in the range walks without robots
    reach (about 1.35 nats). Weighting each node's detour by the heading's association gave up
    to 5 nats to one goal of the two the long way serves alike, and called it for 20 s."""
    from aislemind.evaluation import suite_legs
    from aislemind.evaluation._suite import suite_graph

    leg = next(
        lg for lg in suite_legs(split="train", worlds=["lab"], behaviours=["detour"]) if lg.meta.get("seed") == 4
    )
    assert leg.meta.get("robots") == "parked"
    est = Estimator(suite_graph("lab", 1.0))
    top, calls = [], []
    for k, row in enumerate(leg.poses):
        e = est.update(*row, robots=leg.robots[k])
        if e is not None:
            top.append(float(np.max(est._evidence[0])))
            calls.append(e.state)
    assert max(top) < 1.5
    # the shared long way (the first 80 % of the walk) is not one goal's: R108 is never the
    # state for long before the worker turns to R17 at the end
    early = calls[: int(0.8 * len(calls))]
    assert early.count("R108") < 0.2 * len(early)
    assert calls[-1] == "R17"


def _arc_room():
    """An empty 20 m room; the worker leaves (2, 10) heading east, at B (18, 10), and curves
    south to A (12, 3) (a quadratic Bézier: east at the start, south at the end)."""
    layout = Layout(name="room", resolution=RES, outline=[(0, 0), (20, 0), (20, 20), (0, 20)])
    goals = (Goal("A", 12.0, 3.0), Goal("B", 18.0, 10.0), Goal("C", 2.0, 18.0), Goal("D", 18.0, 18.0))
    s = np.linspace(0.0, 1.0, 60)[:, None]
    p0, p1, p2 = np.array([2.0, 10.0]), np.array([12.0, 10.0]), np.array([12.0, 3.0])
    return layout, goals, (1 - s) ** 2 * p0 + 2 * s * (1 - s) * p1 + s**2 * p2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_walker_who_keeps_its_direction_is_not_called_for_the_goal_it_started_towards(seed):
    """With ``persistence`` the walker turns towards its goal over a few moves: the direction it
    left in (straight at B) weighs less, so B, which it never heads for after the start, is
    given less while it curves towards A (without persistence B reaches about 0.5 in the first
    60 % of the walk, 0.46-0.52 in these three walks; 0.09-0.16 with κ_p = 2 and every move keeping
    the direction, 0.20-0.29 with the default's half of them picked anew), and A is the goal
    named at the end either way."""
    layout, goals, arc = _arc_room()
    poses = walk(arc, noise=0.02, seed=seed)
    most_b, end = {}, {}
    for kp, rho in ((0.0, 0.0), (2.0, 0.0), (2.0, 0.5)):
        p = Params.preset("default").replace(persistence=kp, reorientation=rho)
        out = run(Estimator(_graph(layout, goals, p), p), poses)
        half = [e for e in out if e.t <= 0.6 * out[-1].t]
        most_b[kp, rho] = max(e.probabilities["B"] for e in half)
        end[kp, rho] = out[-1].best_goal
    # every move keeping the direction: 0.09-0.16; the default, half of them picked anew, 0.20-0.29
    assert most_b[2.0, 0.0] < 0.5 * most_b[0.0, 0.0]
    assert most_b[2.0, 0.0] < most_b[2.0, 0.5] < 0.65 * most_b[0.0, 0.0]
    assert set(end.values()) == {"A"}


def test_persistence_keeps_a_walk_up_to_a_robot_that_closes_the_only_way_rational():
    """A goal robots close off can be walked towards only its usual way, and a move towards it
    is then no evidence for it: no more likely than the wandering walker's move. With
    ``persistence`` the wanderer keeps its direction too, so walking straight up the corridor
    would favour it over the closed goal if "no evidence" still meant a random walker's
    likelihood (it read irrational 0.57 at 2 m from the robot); it means the wanderer's."""
    p = Params.preset("default")
    assert p.persistence == 2.0
    g = _graph(fork_layout(), FORK_GOALS, p)
    out = run(Estimator(g, p), walk([(3, 10), (11, 10), (11, 13.5)]), robots=np.array([[11.0, 15.5]]))
    assert len(out) > 20 and all(e.state != "irrational" for e in out)


@pytest.mark.parametrize("bad", [-0.5, float("nan")])
def test_persistence_must_be_a_non_negative_number(bad):
    from aislemind import ParameterError

    with pytest.raises(ParameterError, match="persistence"):
        Params.preset("default").replace(persistence=bad)


def test_the_turns_are_those_of_the_moves_the_distances_are_measured_on():
    """``persistence``'s turns, row by row: the real move's, then each alternative's on the
    free points of the circle in the order the distances take them (``_alternatives``)."""
    p = Params.preset("default")
    assert p.persistence == 2.0
    g = _graph(wide_aisle(), (Goal("E", 38.0, 3.0),), p)
    est = Estimator(g, p)
    est._move_dir = 0.3
    l_prev, xy = np.array([5.0, 0.15]), np.array([5.2, 0.25])  # near the wall: some alternatives are off the floor
    r = float(np.hypot(*(xy - l_prev)))
    alts = est._alternatives(l_prev, r)
    assert 1 < len(alts) < p.n_positions
    turn, wander = est._turns(xy, l_prev, r, len(alts) + 1)
    dirs = np.arctan2(*(np.vstack([xy, alts]) - l_prev).T[::-1])
    np.testing.assert_allclose(turn, np.cos(dirs - 0.3), atol=1e-12)
    ref = 2.0 * turn[0] - np.log(np.mean(np.exp(2.0 * turn[1:])))
    rho = p.reorientation  # half the moves pick their direction anew: the random walker's ratio, 1
    assert rho == 0.5
    assert wander == pytest.approx(np.log((1 - rho) * np.exp(ref) + rho), abs=1e-12)
    assert est._move_dir == pytest.approx(dirs[0])
    keep = Estimator(g, p.replace(reorientation=0.0))  # every move keeps the direction
    keep._move_dir = 0.3
    assert keep._turns(xy, l_prev, r, len(alts) + 1)[1] == pytest.approx(ref, abs=1e-12)
