"""Invariants of the estimator and its kernels, for any input."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import aislemind as am
from _reference import association, modulated_distance, validation, wrap_angle
from _worlds import FORK_GOALS, fork_layout, graph_for
from aislemind import InputError
from aislemind.estimation import Estimator, Params

GRAPHS = {name: graph_for(fork_layout(), FORK_GOALS, Params.preset(name)) for name in ("default", "paper")}

coord = st.one_of(
    st.floats(-3, 23, allow_nan=False),
    st.just(math.nan),
    st.just(math.inf),
    st.sampled_from([10.0, 11.0, 11.5, 3.0]),  # inside the corridors: many valid poses
)
pose = st.tuples(
    st.floats(0.0, 0.5, allow_nan=False),  # time step (0: repeated time)
    coord,
    coord,
    st.one_of(st.none(), st.floats(-10, 10, allow_nan=False), st.just(math.nan)),
)


def _check(e):
    p = np.concatenate([e.p_goals, [e.p_unknown, e.p_irrational]])
    assert np.isfinite(p).all() and (p >= 0).all()
    assert p.sum() == pytest.approx(1.0, abs=1e-9)
    assert np.isfinite(e.v).all() and ((e.v >= 0) & (e.v <= 1)).all()
    assert e.state in e.probabilities


@pytest.mark.parametrize("preset", ["default", "paper"])
@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(steps=st.lists(pose, min_size=1, max_size=40))
def test_every_estimate_is_a_distribution_for_any_pose_sequence(preset, steps):
    est = Estimator(GRAPHS[preset], Params.preset(preset))
    t = 0.0
    for dt, x, y, th in steps:
        t += dt
        e = est.update(t, x, y, th)
        if e is not None:
            _check(e)


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_standing_still_spinning_and_jumping(preset):
    est = Estimator(GRAPHS[preset], Params.preset(preset))
    seen = []
    t = 0.0
    for k in range(40):  # spin on the spot
        t += 0.1
        seen.append(est.update(t, 3.0, 10.0, k * 0.7))
    for _ in range(20):  # stand still
        t += 0.1
        seen.append(est.update(t, 3.0, 10.0, 0.0))
    for x, y in [(11.0, 18.0), (3.0, 10.0), (50.0, 50.0), (5.0, 5.0), (11.0, 2.0)]:  # jumps, off map, in a wall
        t += 0.1
        seen.append(est.update(t, x, y))
    for e in seen:
        if e is not None:
            _check(e)
    assert est.report.counts["pose outside the map"] == 1
    assert est.report.counts["pose deep inside an obstacle"] == 1
    assert est.report.counts["pose jump faster than max_speed (taken as the new reference)"] >= 2


def test_a_glitch_far_ahead_in_time_does_not_stop_the_estimate_for_good():
    """One pose stamped far in the future (1e9 s) among poses at 10 Hz. It comes after a gap
    longer than max_gap, so it only becomes the reference; the poses after it are more than
    max_gap behind it, as after a restarted clock: the third of them in a row is the new
    reference and the walk goes on (every one of them was skipped as not advancing, and the
    estimator gave nothing more, for good). The belief is kept: the walk ends as without the
    glitch."""
    walk = [(0.1 * k, 3.0 + 0.14 * k, 10.0, 0.0) for k in range(60)]
    clean = Estimator(GRAPHS["default"], Params())
    ref = [e for e in (clean.update(*w) for w in walk) if e is not None]
    glitched = list(walk)
    glitched[10] = (1e9, *walk[10][1:])
    est = Estimator(GRAPHS["default"], Params())
    out = [e for e in (est.update(*w) for w in glitched) if e is not None]
    c = est.report.counts
    assert c["pose whose time went back by more than max_gap (the clock restarted: taken as the new reference)"] == 1
    assert c["pose whose time does not advance"] == 2  # the two before the third
    assert len(out) >= len(ref) - 4
    assert out[-1].state == ref[-1].state
    assert out[-1].probabilities[ref[-1].state] == pytest.approx(ref[-1].probabilities[ref[-1].state], abs=0.05)


def test_a_restarted_clock_brings_the_goals_in_force_at_the_new_time():
    """Goals on a schedule follow the clock back: a goal removed at 5 s is active again once
    the clock restarts at 0, and one added at 8 s is gone again."""
    g = GRAPHS["default"]
    first, second = g.goals[0], g.goals[1]
    sched = am.build_graph(
        g.grid, [am.Goal(first.id, first.x, first.y, removed_at=5.0), am.Goal(second.id, second.x, second.y, added_at=8.0)],
        node_spacing=1.0,
    )
    est = Estimator(sched, Params())
    for k in range(100):
        est.update(0.1 * k, 3.0 + 0.1 * k, 10.0, 0.0)
    assert est.active_goals == (second.id,)
    for k in range(3):  # the clock starts again: the third pose in a row far behind shows it
        est.update(0.5 + 0.1 * k, 3.0, 10.0, 0.0)
    assert est.active_goals == (first.id,)


def test_one_late_pose_is_skipped_and_costs_nothing():
    """A single message delivered 11 s late (a redelivery, a batch) is one pose far behind: it is
    skipped, as any pose whose time does not advance, and the walk ends as without it (taken
    for a restarted clock it reset the reference, and scheduled goals left and came back)."""
    walk = [(0.1 * k, 3.0 + 0.08 * k, 10.0, 0.0) for k in range(140)]
    clean = Estimator(GRAPHS["default"], Params())
    ref = [e for e in (clean.update(*w) for w in walk) if e is not None]
    assert len(ref) > 40
    late = walk[:130] + [(walk[130][0] - 11.0, *walk[20][1:])] + walk[130:]
    est = Estimator(GRAPHS["default"], Params())
    out = [e for e in (est.update(*w) for w in late) if e is not None]
    assert est.report.counts == {"pose whose time does not advance": 1}
    assert [e.probabilities for e in out] == [e.probabilities for e in ref]


def test_a_restart_that_swaps_many_goals_stays_within_the_goals_the_model_holds():
    """After a restart the goals that leave go first, then those that join: four leaving and
    four joining among five the model holds (beta 2 /s) raised GoalError when a join came first."""
    g = GRAPHS["default"]
    base = g.goals[0]
    early = [am.Goal(f"early{i}", base.x, base.y + 0.2 * i, added_at=0.0, removed_at=100.0) for i in range(4)]
    late = [am.Goal(f"late{i}", base.x + 0.2 * i, base.y, added_at=100.0) for i in range(4)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", am.AislemindWarning)  # (goals close together)
        sched = am.build_graph(g.grid, [*early, *late], node_spacing=1.0)
    p = Params(beta=2.0)
    assert p.max_goals == 5
    est = Estimator(sched, p)
    for k in range(20):
        est.update(150.0 + 0.1 * k, 3.0 + 0.14 * k, 10.0, 0.0)
    assert set(est.active_goals) == {f"late{i}" for i in range(4)}
    for k in range(3):
        est.update(10.0 + 0.1 * k, 3.0, 10.0, 0.0)
    assert set(est.active_goals) == {f"early{i}" for i in range(4)}


def test_a_worker_standing_still_stays_unknown_whatever_the_number_of_goals():
    """A worker stands 60 s with 2 cm of tracker noise. The updates that come for the time
    alone carry no evidence and hold the belief: stepping the chain on them let the online
    Viterbi message drift to the state it leaves least often, and with five goals or more
    (g β > α) that was a goal, the one the noise favoured (0.26 for g3, unknown 0.14, found
    by a new user's trial). Now the walk ends as it began: unknown."""
    fp = am.load_map("example")
    goals = [am.Goal("north", 15, 16.5), am.Goal("south", 24, 1.5), am.Goal("g3", 28.5, 13), am.Goal("g4", 1.5, 16),
             am.Goal("g5", 19.5, 18.5), am.Goal("g6", 28.5, 2.0)]
    rng = np.random.default_rng(0)
    poses = [(0.1 * k, 10.5 + rng.normal(0, 0.02), 9 + rng.normal(0, 0.02)) for k in range(600)]
    for n in (2, 4, 5, 6):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", am.AislemindWarning)  # (six goals are warned about)
            out = Estimator(am.build_graph(fp.grid, goals[:n], node_spacing=1.0)).run(poses)
        assert len(out) > 100  # it updates (every max_interval), and holds
        assert all(e.state == "unknown" for e in out), n
        assert out[-1].p_unknown > 0.9


def test_inputs_are_not_mutated():
    robots = np.array([[11.0, 15.0]])
    keep = robots.copy()
    est = Estimator(GRAPHS["default"], Params())
    for k in range(10):
        est.update(0.1 * k, 3.0 + 0.14 * k, 10.0, 0.0, robots)
    assert_allclose(robots, keep, atol=0)


def test_bad_poses_are_counted_not_raised():
    est = Estimator(GRAPHS["default"], Params())
    assert est.update(0.0, 3.0, 10.0, 0.0) is None  # the first pose only sets the reference
    assert est.update(0.1, math.nan, 10.0) is None
    assert est.update(0.2, 3.2, 10.0) is not None
    assert est.update(0.15, 3.4, 10.0) is None  # time went backwards
    assert est.update(0.2, 3.4, 10.0) is None  # repeated time
    assert est.update(0.3, -40.0, 10.0) is None
    assert est.update(0.8, 3.4, 8.97) is not None  # 3 cm inside the wall: moved onto the floor
    c = est.report.counts
    assert c["pose with a NaN or infinite value"] == 1
    assert c["pose whose time does not advance"] == 2
    assert c["pose outside the map"] == 1
    assert c["pose inside an obstacle (moved to the nearest free cell)"] == 1


def test_association_does_not_underflow_far_from_every_node():
    pos = np.array([[0.0, 0.0]])
    nodes = np.array([[30.0, 0.0], [31.0, 0.0], [0.0, -45.0]])
    c, ok = association(pos, np.array([0.0]), nodes, np.ones((1, 3), bool), sigma=np.sqrt(0.005))
    assert ok.all()
    assert_allclose(c.sum(axis=-1), 1.0, atol=1e-12)
    assert c[0, 0, 0] == pytest.approx(1.0)  # nearest visible node wins, no 0/0


def test_association_reference_values():
    pos = np.array([[0.0, 0.0]])
    nodes = np.array([[1.0, 0.0], [0.0, 2.0]])
    sigma = 1.0
    c, ok = association(pos, np.array([0.0]), nodes, np.ones((1, 2), bool), sigma)
    w = np.array([np.exp(-0.5) * (np.pi - 0) / np.pi**2, np.exp(-2.0) * (np.pi - np.pi / 2) / np.pi**2])
    assert_allclose(c[0, 0], w / w.sum(), rtol=1e-12)
    # occluded nodes get nothing; no visible node: not ok
    c, ok = association(pos, np.array([0.0]), nodes, np.array([[False, True]]), sigma)
    assert_allclose(c[0, 0], [0.0, 1.0], atol=1e-15)
    c, ok = association(pos, np.array([0.0]), nodes, np.zeros((1, 2), bool), sigma)
    assert not ok.any() and (c == 0).all()


def test_modulated_distance_paper_and_approach():
    c = np.array([0.25, 0.75])
    f = np.array([[10.0, np.inf], [4.0, 6.0]])
    d = modulated_distance(c, f)
    assert_allclose(d, [0.25 * 10 + 0.75 * 4, 6.0], rtol=1e-12)  # a cut-off node leaves goal 2's sum
    d = modulated_distance(c, f, approach=np.array([1.0, 2.0]))
    assert_allclose(d, [0.25 * 11 + 0.75 * 6, 8.0], rtol=1e-12)
    assert np.isinf(modulated_distance(c, np.full((2, 1), np.inf)))[0]


def test_validation_ties_infinite_and_clipping():
    v, ok = validation(np.array([2.0, 5.0, 1.0]), np.array([[1.0, 5.0, 3.0], [3.0, 5.0, 2.0]]))
    assert_allclose(v, [0.5, 0.0, 1.0], atol=1e-12)  # (3 - 2) / 2; tie -> 0; (3 - 1)/1 clipped to 1
    assert ok.tolist() == [True, False, True]
    v, ok = validation(np.array([np.inf, 1.0]), np.array([[np.inf, 2.0], [1.0, np.inf]]))
    assert v[0] == 0.0 and ok[0]  # worker cut off from goal 0
    assert not ok[1]  # a single finite alternative: no spread


def test_wrap_angle():
    assert_allclose(wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi / 2, 0.1])), [-np.pi, -np.pi, -np.pi / 2, 0.1], atol=1e-12)


def test_goal_limits_at_the_estimator():
    from aislemind import AislemindWarning, GoalError
    from aislemind.graph import Goal

    params = Params.preset("paper")  # g_max = 9
    spots = [(11.0, 1.0 + 2.0 * k) for k in range(9)] + [(1.0 + k, 10.0) for k in range(2)]
    goals = [Goal(f"G{k}", x, y) for k, (x, y) in enumerate(spots)]
    g = graph_for(fork_layout(), goals[:5], params)
    est = Estimator(g, params)
    est.update(0.0, 3.0, 10.0, 0.0)
    with pytest.warns(AislemindWarning, match="6 active goals"):
        est.add_goal(goals[5])
    assert est.active_goals[-1] == "G5"
    for goal in goals[6:9]:
        with pytest.warns(AislemindWarning):
            est.add_goal(goal)
    with pytest.raises(GoalError, match="at most 9 goals"):
        est.add_goal(goals[9])
    e = est.update(0.1, 3.14, 10.0, 0.0)
    assert e is not None and len(e.goal_ids) == 9


@pytest.mark.parametrize("dt", [0.01, 0.1, 0.85, 3.0, 60.0])
@pytest.mark.parametrize("g", [0, 1, 5, 9])
def test_per_second_rates_give_a_valid_transition_matrix_for_any_gap(dt, g):
    from _reference import transition_matrix

    p = Params()
    a, b, c, d = p.per_update(dt, g)
    t = transition_matrix(g, a, b, c, d)
    assert (t >= 0).all()
    assert_allclose(t.sum(axis=1), 1.0, atol=1e-12)
    # the unknown state's exits follow the rates: leave within dt with 1 - exp(-(g beta + gamma) dt)
    assert 1 - t[g, g] == pytest.approx(-np.expm1(-(g * p.beta + p.gamma) * dt), rel=1e-12)


def test_a_long_pause_does_not_break_the_estimator():
    est = Estimator(GRAPHS["default"], Params())
    for k in range(10):
        est.update(0.1 * k, 3.0 + 0.14 * k, 10.0, 0.0)
    assert est.update(30.0, 4.6, 10.0, 0.0) is None  # 29 s later, a little further on: a new reference
    e = est.update(30.2, 4.9, 10.0, 0.0)
    assert e is not None
    _check(e)


def test_line_distance_is_the_straight_line_plus_the_robot_detour():
    params = Params(distance="line")
    g = graph_for(fork_layout(), FORK_GOALS, params)
    est = Estimator(g, params)
    positions = np.array([[11.0, 12.0]])
    cols = np.arange(3)
    d, ok = est._distances(positions, np.array([np.pi / 2]), cols)
    straight = np.hypot(*(est._goal_xy - positions[0]).T)
    assert_allclose(d[0, 0], straight, rtol=1e-12)  # no robot: no detour
    est.update(0.0, 11.0, 11.0, np.pi / 2, robots=np.array([[11.0, 15.0]]))  # blocks the way to N
    d, ok = est._distances(positions, np.array([np.pi / 2]), cols)
    assert np.isinf(d[0, 0, 0])  # N is cut off
    assert_allclose(d[0, 0, 1:], straight[1:], rtol=1e-12)


def test_goal_geodesic_lies_between_the_straight_line_and_the_voronoi_path():
    from aislemind.graph import PathDistances

    g = GRAPHS["default"]
    geo = g.goal_geodesic
    graph_path = PathDistances(g).matrix
    straight = np.hypot(*(g.node_xy[:, None, :] - np.array([[gl.x, gl.y] for gl in g.goals])[None]).transpose(2, 0, 1))
    assert (geo >= straight - 1e-9).all()
    assert (geo <= graph_path + 1e-9).all()


def test_goal_geodesic_in_an_open_room_is_the_straight_line():
    import aislemind as am
    from aislemind.graph import Goal

    layout = am.Layout(name="room", resolution=0.1, outline=[(0, 0), (12, 0), (12, 8), (0, 8)])
    g = am.build_graph(am.rasterize(layout), [Goal("A", 2.0, 2.0), Goal("B", 10.0, 6.5)], node_spacing=1.0)
    straight = np.hypot(*(g.node_xy[:, None, :] - np.array([[2.0, 2.0], [10.0, 6.5]])[None]).transpose(2, 0, 1))
    assert_allclose(g.goal_geodesic, straight, atol=1e-9)  # every node sees both goals


@pytest.mark.parametrize(
    "text, message",
    [
        ("use_heading: 'no'\n", "'use_heading' must be true or false"),
        ("n_headings: 2.5\n", "'n_headings' must be a whole number"),
        ("alpha: -1\n", "'alpha' must be a positive rate"),
        ("preset: nope\n", "unknown preset 'nope'"),
        ("distance: straight\n", "'distance' must be"),
        ("- 1\n- 2\n", "must be a mapping"),
        ("sigma: null\n", "'sigma' must be a number"),
        ("sigma: wide\n", "'sigma' must be a number"),
        ("bogus: 1\n", "unknown parameter 'bogus'"),
        ("body_radius: 100\n", "'body_radius' must be 0 to 1 metre, a person's half-width \\(got 100.0\\)"),
        ("sigma: 5e-1e\n", "'sigma' must be a number \\(got '5e-1e'\\)"),
    ],
)
def test_bad_parameter_files_name_the_problem(tmp_path, text, message):
    from aislemind import InputError

    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(InputError, match=message):
        Params.from_yaml(f)


def test_parameter_file_overrides_a_preset(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("preset: paper\nsigma: 0.3\nn_headings: 4\n")
    p = Params.from_yaml(f)
    assert (p.name, p.sigma, p.n_headings, p.alpha) == ("paper", 0.3, 4, 0.5)
    # numbers with an exponent and no dot, which YAML 1.1 reads as text
    f.write_text("sigma: 5e-1\nconcentration: 2E0\narrival_rate: -3e+0\n")
    with pytest.raises(InputError, match="'arrival_rate' must be"):
        Params.from_yaml(f)
    f.write_text("sigma: 5e-1\nconcentration: 2E0\n")
    p = Params.from_yaml(f)
    assert (p.sigma, p.concentration) == (0.5, 2.0)


def test_sight_shortcut_equals_tracing_every_line():
    # the tube shortcut must give what tracing each position's sight line gives
    rng = np.random.default_rng(3)
    est = Estimator(GRAPHS["default"], Params())
    grid = est.graph.grid
    nodes = est.graph.node_xy
    checked = mismatched = 0
    for _ in range(1500):
        centre = rng.uniform([0.5, 0.5], [19.5, 19.5])
        if not grid.is_free(centre):
            continue
        r = rng.uniform(0.05, 0.6)
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        pos = centre + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        pos = np.vstack([centre, pos[grid.is_free(pos)]])
        spread = float(np.max(np.hypot(*(pos - pos.mean(axis=0)).T)))
        rc = grid.world_to_continuous(np.vstack([pos, pos.mean(axis=0)]))
        got = est._sight(rc, spread, np.arange(len(nodes)))
        ref = grid.line_of_sight(pos[:, None, :], nodes[None, :, :])
        mismatched += int((got != ref).sum())
        checked += got.size
    assert checked > 10_000
    assert mismatched == 0


def test_parameter_file_takes_null_where_a_parameter_allows_it(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("evidence_step: null\nnode_spacing: null\nsigma: 1\n")
    p = Params.from_yaml(f)
    assert (p.evidence_step, p.node_spacing, p.sigma) == (None, None, 1.0)
    assert isinstance(p.sigma, float)


def test_a_pose_in_unmapped_space_is_said_to_be_there():
    """A ROS map's unknown grey is not an obstacle: a pose deep in it is skipped as 'deep inside
    unmapped space' (the service's rejected reason pose_in_unknown), one a few cm in is moved
    onto the floor and said so; an obstacle is still called one."""
    free = np.zeros((60, 100), bool)
    free[10:50, 10:60] = True  # the mapped room; x 6-10 m unmapped, the rest walls
    unknown = np.zeros_like(free)
    unknown[10:50, 60:100] = True
    grid = am.OccupancyGrid(free=free, resolution=0.1, origin=(0.0, 0.0, 0.0), unknown=unknown, source="slam")
    est = Estimator(am.build_graph(grid, [am.Goal("a", 2.0, 2.5)], node_spacing=1.0))
    est.update(0.0, 3.0, 3.0)
    assert est.update(0.5, 8.0, 3.0) is None  # 2 m into the unmapped grey
    est.update(1.0, 6.02, 3.0)  # 2 cm in
    est.update(1.5, 3.0, 0.5)  # 0.5 m into the wall below the room
    c = est.report.counts
    assert c["pose deep inside unmapped space"] == 1
    assert c["pose inside unmapped space (moved to the nearest free cell)"] == 1
    assert c["pose deep inside an obstacle"] == 1


def test_unknown_emits_the_even_mixture_of_the_two_best_goals():
    """Unknown's ratio is the mean of the two best goals' likelihood ratios (one goal: of it and
    a random walker's 1; none: 1), by brute force over random evidence."""
    from aislemind.estimation._estimator import _unknown_loglik

    rng = np.random.default_rng(3)
    for g in range(0, 7):
        for _ in range(20):
            s = rng.normal(0.0, 3.0, g)
            ratios = sorted(np.exp(s).tolist() + ([1.0] if g == 1 else []))
            want = 1.0 if g == 0 else (ratios[-1] + ratios[-2]) / 2
            assert math.exp(_unknown_loglik(s)) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_a_tracking_gap_is_no_move(preset):
    """A worker lost for 60 s and found 8 m on (0.13 m/s: no jump) did not walk a straight
    8 m: the pose becomes the new reference, counted, and the belief is as it was before the
    gap; the first move after it counts again."""
    est = Estimator(GRAPHS[preset], Params.preset(preset))
    ref = Estimator(GRAPHS[preset], Params.preset(preset))
    last = None
    for k in range(15):
        last = est.update(0.2 * k, 3.0 + 0.28 * k, 10.0, 0.0)
        ref.update(0.2 * k, 3.0 + 0.28 * k, 10.0, 0.0)
    assert last is not None
    assert est.update(62.8, 11.0, 14.0, math.pi / 2) is None
    assert est.report.counts["pose after a tracking gap longer than max_gap (taken as the new reference)"] == 1
    nxt = est.update(63.0, 11.0, 14.3, math.pi / 2)
    assert nxt is not None
    _check(nxt)
    # a pose within max_gap is still a move: the reference estimator validates it
    assert ref.update(4.0, 8.3, 10.0, 0.0) is not None
    assert "pose after a tracking gap longer than max_gap (taken as the new reference)" not in ref.report.counts


def test_robots_off_the_map_are_counted_not_silently_ignored():
    """Robot positions in millimetres (or in another frame) lie far off the map: they cut
    nothing, as before, and each is counted in the report (it said nothing, and the estimate
    was the one without robots). A robot within a disc of the map's edge is not counted."""
    est = Estimator(GRAPHS["default"], Params())
    walk = [(0.1 * k, 3.0 + 0.14 * k, 10.0, 0.0) for k in range(20)]
    est.run(walk, robots=[[10500.0, 9000.0], [11.0, 15.0]])
    assert est.report.counts["robot position outside the map (no effect; metres in the map's frame?)"] == 1
    edge = Estimator(GRAPHS["default"], Params())
    edge.update_robots([[-0.5, 10.0]])  # half a metre off the edge: a disc of 1 m reaches in
    assert not edge.report.counts


def test_tracker_noise_at_walking_speed_is_no_jump_but_a_jump_is():
    """20 cm of noise per axis at 10 Hz (a UWB tag) puts two poses 0.1 s apart up to 0.6 m
    apart: against max_speed 4 m/s alone (0.5 m) one pose in six was taken for a tracking
    jump (54 of 307 in a new user's walk). The jump test allows for pose_tolerance (0.5 m)
    of localisation error; a jump of 3 m is still one."""
    rng = np.random.default_rng(1)
    walk = [(0.1 * k, 3.0 + 0.06 * k + rng.normal(0, 0.2), 10.0 + rng.normal(0, 0.2), None) for k in range(140)]
    est = Estimator(GRAPHS["default"], Params())
    for w in walk:
        est.update(*w)
    jumps = "pose jump faster than max_speed (taken as the new reference)"
    n = est.report.counts.get(jumps, 0)
    assert n <= 2
    est.update(14.1, walk[-1][1] - 3.0, 10.0)
    assert est.report.counts.get(jumps, 0) == n + 1


def test_an_unknown_parameter_is_named_by_the_constructor_too():
    """``Params(foo=1)`` names the parameter and the known ones, as ``replace`` and a --params
    file do (it was the dataclass's bare TypeError)."""
    from aislemind import ParameterError

    with pytest.raises(ParameterError, match=r"unknown parameter 'foo' \(known: name, sigma,"):
        Params(foo=1)
    assert Params(alpha=0.4).alpha == 0.4
