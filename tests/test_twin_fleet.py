"""Robot fleets of the digital twin: the paper's random walk rules, planned paths, parked robots."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aislemind import InputError, ParameterError
from aislemind.maps import load_map
from aislemind.twin import (
    combine_tracks,
    corridor_groups,
    generate_warehouse,
    load_planned_paths,
    parked_track,
    planned_paths_from_data,
    planned_track,
    random_walk,
)


@pytest.fixture(scope="module")
def large():
    return load_map("large", resolution=0.2).layout


def _edges(walk):
    return {(i, j) for i, nb in enumerate(walk.neighbours) for j in nb}


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_walk_rules_hold_over_long_runs(large, seed):
    walk = random_walk(large, 24, duration=1500.0, speed=1.0, rng=np.random.default_rng(seed))
    steps = walk.steps
    assert steps.shape[1] == 24 and len(steps) > 400
    edges = _edges(walk)
    moves = 0
    for i in range(1, len(steps)):
        # never two robots on one node
        assert len(set(steps[i].tolist())) == 24
        for r in range(24):
            a, b = int(steps[i - 1, r]), int(steps[i, r])
            if a != b:
                moves += 1
                assert (a, b) in edges, f"step {i}: robot {r} jumped {walk.node_ids[a]} -> {walk.node_ids[b]}"
        # no two robots swap places along an edge
        prev = {int(n): r for r, n in enumerate(steps[i - 1])}
        for r in range(24):
            other = prev.get(int(steps[i, r]))
            if other is not None and other != r:
                assert steps[i, other] != steps[i - 1, r]
    assert moves > 0.5 * 24 * (len(steps) - 1)  # mostly moving, not stuck


def test_random_walk_never_returns_at_once_unless_forced(large):
    walk = random_walk(large, 24, duration=1500.0, rng=np.random.default_rng(7))
    steps = walk.steps
    occupied_before = [set(s.tolist()) for s in steps]
    returns = 0
    for r in range(steps.shape[1]):
        track = steps[:, r]
        left_from = -1  # the node the robot last left
        for i in range(1, len(track)):
            a, b = int(track[i - 1]), int(track[i])
            if a == b:
                continue
            if b == left_from:
                returns += 1
                # forced: every other neighbour was taken at the start of the step
                others = [j for j in walk.neighbours[a] if j != b and j not in occupied_before[i - 1]]
                assert not others, f"robot {r} went straight back to {walk.node_ids[b]} at step {i}"
            left_from = a


def test_random_walk_starts_equally_spaced_on_three_corridors(large):
    groups = corridor_groups(large)
    assert [g[0][0] for g in groups] == ["L", "M", "E"]
    walk = random_walk(large, 24, duration=0.0, rng=np.random.default_rng(0))
    start = [walk.node_ids[i] for i in walk.steps[0]]
    for g in groups:
        on = [g.index(n) for n in start if n in g]
        assert len(on) == 8
        gaps = np.diff(sorted(on))
        assert gaps.max() - gaps.min() <= 1


def test_random_walk_waits_when_another_robot_picked_the_node():
    # a line of three nodes: robots at both ends both want the middle one
    from aislemind.maps import Layout

    layout = Layout.model_validate(
        {
            "outline": [[0, 0], [10, 0], [10, 3], [0, 3]],
            "network": {
                "nodes": [{"id": "a", "x": 1, "y": 1.5}, {"id": "m", "x": 5, "y": 1.5}, {"id": "b", "x": 9, "y": 1.5}],
                "edges": [["a", "m"], ["m", "b"]],
            },
        }
    )
    walk = random_walk(layout, 2, duration=30.0, groups=[["a"], ["b"]], rng=np.random.default_rng(0))
    first = [walk.node_ids[i] for i in walk.steps[1]]
    assert sorted(first) in (["a", "m"], ["b", "m"])  # exactly one moved, the other waited


def test_random_walk_positions_follow_edges_at_speed(large):
    walk = random_walk(large, 6, duration=60.0, speed=0.8, rng=np.random.default_rng(5))
    track = walk.track(duration=60.0, rate=10.0)
    pts = np.stack(track.frames)
    step = np.hypot(*np.diff(pts, axis=0).transpose(2, 0, 1))
    assert step.max() <= 0.8 * 0.1 + 1e-9
    assert_allclose(walk.positions(walk.step_times[3]), walk.node_xy[walk.steps[3]], atol=1e-9)


def test_random_walk_is_reproducible(large):
    a = random_walk(large, 24, duration=100.0, rng=np.random.default_rng(11))
    b = random_walk(large, 24, duration=100.0, rng=np.random.default_rng(11))
    assert np.array_equal(a.steps, b.steps)


def test_random_walk_rejects_too_many_robots():
    layout = generate_warehouse(1, 2, resolution=0.2)
    with pytest.raises(ParameterError, match="do not fit"):
        random_walk(layout, 30, duration=1.0, rng=np.random.default_rng(0))


# -- planned paths -----------------------------------------------------------------


def test_planned_path_interpolates_and_times_by_speed(large):
    (p,) = planned_paths_from_data(
        {
            "robots": [
                {
                    "id": "r",
                    "speed": 2.0,
                    "path": [{"x": 0, "y": 0, "t": 1.0, "wait": 1.0}, {"x": 4, "y": 0}, {"node": "L0"}],
                }
            ]
        },
        "test",
        large,
    )
    assert_allclose(p.at(0.0), [0, 0])
    assert_allclose(p.at(2.0), [0, 0], atol=1e-6)  # waiting
    assert_allclose(p.at(3.0), [2, 0], atol=1e-6)  # 2 m/s after the wait
    assert_allclose(p.at(4.0), [4, 0], atol=1e-6)
    l0 = large.node("L0")
    assert_allclose(p.at(100.0), [l0.x, l0.y])


def test_planned_paths_from_json_file(tmp_path, large):
    f = tmp_path / "plan.json"
    f.write_text(json.dumps([{"id": 7, "path": [{"node": "L0", "t": 0}, {"node": "L1", "t": 5}]}]))
    (p,) = load_planned_paths(f, large)
    assert p.id == "7"
    track = planned_track([p], duration=5.0, rate=2.0)
    assert len(track) == 11 and track.ids[0] == ("7",)
    assert_allclose(track.at(5.0)[0], [large.node("L1").x, large.node("L1").y])


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"robots": [{"id": "r", "path": [{"node": "NOPE"}]}]}, r"robots\.0\.path\.0\.node.*no node 'NOPE'"),
        ({"robots": [{"id": "r", "path": [{"x": 1}]}]}, r"robots\.0\.path\.0.*either node, or x and y"),
        (
            {"robots": [{"id": "r", "path": [{"x": 1, "y": 1, "t": 5}, {"x": 2, "y": 1, "t": 4}]}]},
            r"path\.1\.t.*comes before",
        ),
        ({"robots": [{"id": "r", "path": []}]}, r"robots\.0\.path"),
        ({"robots": [{"id": "r", "speed": -1, "path": [{"x": 1, "y": 1}]}]}, r"robots\.0\.speed"),
        (
            {"robots": [{"id": "r", "path": [{"x": 1, "y": 1}]}, {"id": "r", "path": [{"x": 1, "y": 1}]}]},
            "duplicate robot id 'r'",
        ),
    ],
)
def test_planned_path_errors_name_the_field(data, match, large):
    with pytest.raises(InputError, match=match):
        planned_paths_from_data(data, "plan.json", large)


def test_planned_path_file_not_json(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text("{robots: ")
    with pytest.raises(InputError, match="bad.json: not valid JSON"):
        load_planned_paths(f)


def test_parked_and_combined_tracks():
    a = parked_track([(1.0, 2.0)], ["p"], duration=1.0, rate=10.0)
    b = parked_track([(3.0, 4.0), (5.0, 6.0)], ["q", "r"], duration=1.0, rate=10.0)
    c = combine_tracks([a, b])
    assert c.ids[3] == ("p", "q", "r")
    assert_allclose(c.at(0.55), [[1, 2], [3, 4], [5, 6]])
    with pytest.raises(ParameterError, match="same frame times"):
        combine_tracks([a, parked_track([(0, 0)], ["z"], duration=2.0, rate=10.0)])
