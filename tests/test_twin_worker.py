"""Simulated workers: they reach their goals, and their recorded truth matches what they did."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial import cKDTree

from aislemind import InputError, ParameterError
from aislemind.graph import Goal, PathDistances, build_graph, load_goals
from aislemind.maps import load_map
from aislemind.twin import (
    PoseNoise,
    WorkerParams,
    add_pose_noise,
    parked_track,
    planned_paths_from_data,
    planned_track,
    read_trajectory_csv,
    simulate_worker,
)
from aislemind.twin._scenario import _builtin_goals

RES = 0.1


@pytest.fixture(scope="module")
def lab():
    fp = load_map("lab", resolution=RES)
    layout = fp.layout
    goals = list(load_goals(_builtin_goals("lab"), layout)) + [Goal("P", layout.node("P").x, layout.node("P").y)]
    graph = build_graph(fp.grid, goals)
    places = {n.id: (n.x, n.y) for n in layout.network.nodes}
    return fp, graph, places


@pytest.fixture(scope="module")
def large():
    fp = load_map("large", resolution=RES)
    graph = build_graph(fp.grid, load_goals(_builtin_goals("large"), fp.layout))
    places = {n.id: (n.x, n.y) for n in fp.layout.network.nodes}
    return fp, graph, places


def spans(truth):
    """Runs of equal labels: [(label, first index, last index)]."""
    out = []
    for i, lab in enumerate(truth):
        if out and out[-1][0] == lab:
            out[-1][2] = i
        else:
            out.append([lab, i, i])
    return [tuple(s) for s in out]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("goal", ["R117", "R17", "R108"])
def test_go_reaches_the_goal(lab, goal, seed):
    _, graph, places = lab
    tr = simulate_worker(graph, [{"go": goal}], start=places["R32"], rng=np.random.default_rng(seed))
    g = graph.goals[graph.goal_ids.index(goal)]
    assert math.dist(tr.xy[-1], (g.x, g.y)) < 0.5
    assert set(tr.truth) == {goal}
    assert any(e[1] == f"arrived at {goal}" for e in tr.events)
    # it walked: about the preferred speed on the way
    path = np.hypot(*np.diff(tr.xy, axis=0).T).sum()
    assert 0.8 * 1.2 < path / tr.t[-1] < 1.25 * 1.2


def test_truth_labels_span_the_right_times(lab):
    _, graph, places = lab
    script = [{"go": "R17"}, {"wait": 2.0}, {"wander": 5.0}, {"go": "R108"}, {"go": "P"}]
    tr = simulate_worker(graph, script, start=places["R32"], rng=np.random.default_rng(3))
    runs = spans(tr.truth)
    assert [r[0] for r in runs] == ["R17", "standing", "wandering", "R108", "P"]
    dt = 0.1
    _, a, b = runs[1]
    assert (b - a + 1) * dt == pytest.approx(2.0, abs=dt + 1e-9)
    assert np.hypot(*(tr.xy[a : b + 1] - tr.xy[a]).T).max() < 0.3  # stands still
    _, a, b = runs[2]
    assert (b - a + 1) * dt == pytest.approx(5.0, abs=dt + 1e-9)
    assert math.dist(tr.xy[-1], places["P"]) < 0.5
    assert np.array_equal(np.unique(tr.step), np.arange(5))


def test_until_time_switches_goal_at_that_time(lab):
    _, graph, places = lab
    tr = simulate_worker(
        graph, [{"go": "R117", "until_time": 6.0}, {"go": "P"}], start=places["R32"], rng=np.random.default_rng(4)
    )
    first = tr.truth.index("P")
    assert tr.t[first] == pytest.approx(6.0, abs=1e-9)
    assert set(tr.truth[:first]) == {"R117"}


def test_until_node_switches_goal_at_the_node(lab):
    _, graph, places = lab
    tr = simulate_worker(
        graph,
        [{"go": "R117", "until_node": "R29"}, {"go": "R17"}],
        start=places["R32"],
        places=places,
        rng=np.random.default_rng(0),
    )
    first = tr.truth.index("R17")
    assert math.dist(tr.xy[first], places["R29"]) <= 0.75 + 0.15
    assert set(tr.truth[:first]) == {"R117"}
    # turned back: the walk to R17 from R29 leaves the top aisle westwards
    assert tr.xy[first + 50, 0] < tr.xy[first, 0] - 2.0


def test_detour_around_a_parked_robot(lab):
    _, graph, places = lab
    robot = places["R29"]
    track = parked_track([robot], ["r"], duration=120.0, rate=10.0)
    tr = simulate_worker(graph, [{"go": "R117"}], start=places["R32"], robots=track, rng=np.random.default_rng(0))
    g = graph.goals[graph.goal_ids.index("R117")]
    assert math.dist(tr.xy[-1], (g.x, g.y)) < 0.5
    assert np.hypot(*(tr.xy - robot).T).min() > 1.0  # never through the robot's disc
    assert tr.xy[:, 1].min() < 2.5  # went round by the bottom aisle


def test_replans_when_a_robot_cuts_the_way(lab):
    _, graph, places = lab
    (plan,) = planned_paths_from_data(
        {
            "robots": [
                {
                    "id": "m",
                    "speed": 0.8,
                    "path": [{"node": "R106", "t": 0}, {"node": "R106", "t": 4}, {"node": "R107"}, {"node": "R101"}],
                }
            ]
        },
        "test",
        load_map("lab", resolution=RES).layout,
    )
    track = planned_track([plan], duration=120.0, rate=10.0)
    tr = simulate_worker(graph, [{"go": "R117"}], start=places["R32"], robots=track, rng=np.random.default_rng(1))
    replans = [t for t, e in tr.events if e.startswith("replanned to R117")]
    assert replans and 3.0 < replans[0] < 10.0
    # it turned round: heading west some seconds after replanning, and ends at the goal (a
    # first replan may bend the way round the robot before it has entered the aisle)
    i = int(np.searchsorted(tr.t, max(r for r in replans if r < 10.0)))
    assert tr.xy[i + 30, 0] < tr.xy[i, 0] - 1.0
    g = graph.goals[graph.goal_ids.index("R117")]
    assert math.dist(tr.xy[-1], (g.x, g.y)) < 0.5
    robot_at = np.array([track.at(t)[0] for t in tr.t])
    assert np.hypot(*(tr.xy - robot_at).T).min() > 0.8


def _path_distance(graph, xy):
    """(n, g) path distance from the nearest graph node to each goal, metres."""
    dist = PathDistances(graph)
    _, idx = cKDTree(graph.node_xy).query(xy)
    return dist.matrix[idx]


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_wandering_does_not_approach_any_goal(large, seed):
    _, graph, _ = large
    start = (18.0, 13.8)  # middle corridor, between the rack rows
    tr = simulate_worker(graph, [{"wander": 40.0}], start=start, rng=np.random.default_rng(seed))
    assert set(tr.truth) == {"wandering"}
    walked = np.hypot(*np.diff(tr.xy, axis=0).T).sum()
    assert walked > 15.0  # it did wander
    d = _path_distance(graph, tr.xy)
    margin = WorkerParams().wander_margin
    # never more than the margin (plus the granularity of nodes) closer to any goal than at the start
    assert (d - d[0]).min() > -(margin + 3.0)


def test_a_goal_directed_walk_fails_the_wandering_check(large):
    # the same measure flags a worker who does approach a goal (so the check above can fail)
    _, graph, _ = large
    tr = simulate_worker(graph, [{"go": "cyan", "for": 40.0}], start=(18.0, 13.8), rng=np.random.default_rng(0))
    d = _path_distance(graph, tr.xy)
    assert (d - d[0]).min() < -(WorkerParams().wander_margin + 3.0)


def test_hesitation_slows_down_at_crossings(large):
    _, graph, places = large
    always = WorkerParams(hesitation=1.0, hesitation_time=(1.5, 1.5))
    never = WorkerParams(hesitation=0.0)
    a = simulate_worker(graph, [{"go": "brown"}], start=places["L1"], params=always, rng=np.random.default_rng(0))
    b = simulate_worker(graph, [{"go": "brown"}], start=places["L1"], params=never, rng=np.random.default_rng(0))
    assert any("hesitates" in e for _, e in a.events)
    assert not any("hesitates" in e for _, e in b.events)
    assert a.t[-1] > b.t[-1] + 1.0
    assert set(a.truth) == {"brown"}  # hesitating is still heading for the goal


def test_hesitate_at_a_named_place(large):
    _, graph, places = large
    tr = simulate_worker(
        graph,
        [{"go": "purple", "hesitate_at": ["L0"]}],
        start=places["L2"],
        places=places,
        params=WorkerParams(hesitation=0.0),
        rng=np.random.default_rng(0),
    )
    assert [e for _, e in tr.events if "hesitates" in e] == ["hesitates at L0"]


def test_head_orientation_follows_the_walking_direction(lab):
    _, graph, places = lab
    tr = simulate_worker(graph, [{"go": "R117"}], start=places["R32"], rng=np.random.default_rng(2))
    d = np.diff(tr.xy, axis=0)
    moving = np.hypot(*d.T) > 0.05
    walk_dir = np.arctan2(d[:, 1], d[:, 0])[moving]
    off = np.angle(np.exp(1j * (tr.theta[:-1][moving] - walk_dir)))
    assert abs(np.angle(np.mean(np.exp(1j * off)))) < math.radians(5)
    assert 0.02 < np.std(off) < math.radians(30)  # looks around, but mostly ahead


def test_unknown_target_and_bad_start(lab):
    _, graph, places = lab
    with pytest.raises(ParameterError, match="'X' is not a goal"):
        simulate_worker(graph, [{"go": "X"}], start=places["R32"])
    with pytest.raises(ParameterError, match="not on the walkable floor"):
        simulate_worker(graph, [{"go": "R17"}], start=(10.0, 7.5))
    with pytest.raises(ParameterError, match="exactly one of 'go', 'wait' or 'wander'"):
        simulate_worker(graph, [{"go": "R17", "wait": 1}], start=places["R32"])


def test_deterministic_with_a_seed(lab):
    _, graph, places = lab
    a = simulate_worker(graph, [{"go": "R108"}, {"wander": 3}], start=places["R32"], rng=np.random.default_rng(9))
    b = simulate_worker(graph, [{"go": "R108"}, {"wander": 3}], start=places["R32"], rng=np.random.default_rng(9))
    assert_allclose(a.xy, b.xy, rtol=0, atol=0)
    assert a.truth == b.truth


# -- tracker noise -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("preset", "pos", "head_deg"), [("vr", 0.0019, 0.3), ("hololens", math.hypot(0.02, 0.03), 3.0)]
)
def test_pose_noise_presets(preset, pos, head_deg):
    n = 20000
    t = np.arange(n) * 0.1
    xy = np.zeros((n, 2))
    th = np.zeros(n)
    nxy, nth = add_pose_noise(t, xy, th, PoseNoise.preset(preset), np.random.default_rng(0))
    assert np.std(nxy[:, 0]) == pytest.approx(pos, rel=0.15)
    assert np.std(nth) == pytest.approx(math.radians(head_deg), rel=0.1)
    assert np.all(np.abs(nth) <= math.pi)


def test_pose_noise_none_is_identity():
    t = np.arange(5.0)
    xy = np.arange(10.0).reshape(5, 2)
    nxy, nth = add_pose_noise(t, xy, np.zeros(5), PoseNoise.preset("none"), np.random.default_rng(0))
    assert_allclose(nxy, xy, rtol=0, atol=0)


# -- recorded trajectories ------------------------------------------------------------


def test_read_trajectory_csv(tmp_path):
    f = tmp_path / "walk.csv"
    f.write_text("t,x,y,truth\n0,0,0,A\n1,1,0,A\n2,1,1,wandering\n")
    tr = read_trajectory_csv(f)
    assert tr.truth == ("A", "A", "wandering")
    assert_allclose(tr.theta[:2], [0.0, math.pi / 2])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("a,b\n1,2\n", "needs a header with t, x, y"),
        ("t,x,y\n0,0,0\n1,zz,0\n", "line 3: t, x, y must be numbers"),
        ("t,x,y\n1,0,0\n1,1,0\n", "line 3: time 1 s does not come after 1 s"),
        ("t,x,y\n", "no samples"),
    ],
)
def test_read_trajectory_csv_errors(tmp_path, text, match):
    f = tmp_path / "walk.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=match):
        read_trajectory_csv(f)


def test_walks_round_a_robot_in_open_floor_instead_of_turning_back():
    """A robot parked in the middle of a room 8 m wide leaves 3 m beside it: the worker bends
    its way round the disc (never into it, at most 2 m off the straight line) and arrives, as
    a person would. Under the paper's rule the robot cut the room's only Voronoi edge and the
    worker stood, with no way left."""
    from aislemind.maps import OccupancyGrid

    res = 0.1
    free = np.zeros((82, 242), bool)
    free[1:-1, 1:-1] = True
    grid = OccupancyGrid(free=free, resolution=res, origin=(-res, -res, 0.0), source="room 24 x 8 m")
    graph = build_graph(grid, [Goal("W", 2.0, 4.0), Goal("E", 22.0, 4.0)])
    robot = (12.0, 4.0)
    track = parked_track([robot], ["r"], duration=60.0, rate=10.0)
    tr = simulate_worker(graph, [{"go": "E"}], start=(2.0, 4.0), robots=track, rng=np.random.default_rng(3))
    assert any(e.startswith("arrived at E") for _, e in tr.events), tr.events
    assert math.dist(tr.xy[-1], (22.0, 4.0)) < 0.5
    assert np.hypot(*(tr.xy - robot).T).min() > 1.0  # never through the robot's disc
    assert np.abs(tr.xy[:, 1] - 4.0).max() < 2.0  # round it, not a detour
    walked = float(np.hypot(*np.diff(tr.xy, axis=0).T).sum())
    assert walked < 20.0 + 2.0
    # two robots side by side: round both as one, never into either disc (bent round each in
    # turn, the way round the first ran into the second)
    pair = [(11.0, 4.4), (12.4, 3.6)]
    tr = simulate_worker(graph, [{"go": "E"}], start=(2.0, 4.0), robots=parked_track(pair, ["a", "b"], duration=60.0, rate=10.0),
                         rng=np.random.default_rng(3))
    assert any(e.startswith("arrived at E") for _, e in tr.events), tr.events
    assert min(np.hypot(*(tr.xy - r).T).min() for r in pair) > 1.0
