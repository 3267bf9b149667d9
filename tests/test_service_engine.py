"""The service engine without a broker: equal to the offline estimator, malformed messages
counted and harmless, robots and workers expiring, live goals, shards, the predicted path."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from aislemind.estimation import Estimator
from aislemind.graph import Goal, build_graph, walking_distance_field
from aislemind.service import Engine, EngineConfig, format_timestamp, parse_shard, shard_of
from aislemind.service._messages import MAX_PAYLOAD, REASONS
from aislemind.service._path import goal_field, predicted_path
from aislemind.service._publish import plan_messages
from aislemind.service._schemas import load_schema, validator
from aislemind.twin import replay_estimator, simulate

DAY0 = 1_797_292_800_000_000  # 2026-12-15T00:00:00Z, microseconds


@pytest.fixture(scope="module")
def lab1():
    return simulate("lab-1")


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def reference(result, poses: list[tuple[float, float, float, float]] | None = None):
    """The offline path (``replay_estimator``, as ``aislemind estimate``) on the given poses."""
    return replay_estimator(result, graph=build_graph(result.scenario.floorplan.grid, result.goals, node_spacing=1.0), poses=poses)


def feed(engine: Engine, plan) -> list[dict]:
    out = []
    for _, topic, payload in plan.messages:
        if topic.endswith("/truth"):  # not subscribed by the service
            continue
        o = engine.handle(topic, json.dumps(payload).encode())
        if o is not None:
            out.append(o.payload)
    return out


def assert_same(intentions: list[dict], ref) -> None:
    assert len(intentions) == len(ref)
    for a, e in zip(intentions, ref):
        assert a["state"] == e.state
        assert list(a["goals"]) == list(e.goal_ids)
        np.testing.assert_allclose([a["goals"][g] for g in e.goal_ids], e.p_goals, rtol=0, atol=1e-9)
        assert abs(a["unknown"] - e.p_unknown) <= 1e-9 and abs(a["irrational"] - e.p_irrational) <= 1e-9


def test_service_engine_equals_offline_on_lab1(lab1):
    plan = plan_messages(lab1, start_us=DAY0)
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    got = feed(eng, plan)
    ref = reference(lab1)
    assert len(ref) > 150  # lab-1 gives ~220 estimates since the default updates every 0.2 m walked (min_step)
    assert_same(got, ref)
    assert eng.stats.rejected == {} and eng.stats.errors == 0
    assert eng.stats.messages_in["pose"] == len(lab1)
    # the robots were cut once per change on the shared distances, and the worker saw them
    assert len(eng.robots) == 2
    assert any(a["state"] not in ("unknown", "irrational") for a in got)


def test_service_intentions_and_stats_validate(lab1):
    plan = plan_messages(lab1, start_us=DAY0)
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(map_id="lab"))
    got = feed(eng, plan)
    v = validator(load_schema("intention"))
    for a in got:
        v.validate(a)
        total = sum(a["goals"].values()) + a["unknown"] + a["irrational"]
        assert abs(total - 1.0) < 1e-9
        assert (a["predictedPath"] == []) == (a["state"] in ("unknown", "irrational"))
    validator(load_schema("stats")).validate(eng.stats_payload())
    pv = validator(load_schema("pose"))
    tv = validator(load_schema("truth"))
    for _, topic, payload in plan.messages:
        if topic.endswith("/pose"):
            pv.validate(payload)
        elif topic.endswith("/truth"):
            tv.validate(payload)


def test_service_publisher_vda_messages_validate_against_official_schemas(lab1):
    from aislemind.service._schemas import vda_schema

    plan = plan_messages(lab1, start_us=DAY0)
    vals = {k: validator(vda_schema("2.1.0", k)) for k in ("state", "visualization", "connection")}
    seen = set()
    for _, topic, payload in plan.messages:
        kind = topic.rsplit("/", 1)[1]
        if topic.startswith("uagv/v2/"):
            vals[kind].validate(payload)
            seen.add(kind)
        else:
            assert topic.startswith("aislemind/v1/default/workers/w1/")
    assert {"state", "visualization"} <= seen


def pose(ts_us: int, x: float, y: float, theta: float | None = None, **extra) -> bytes:
    d = {"timestamp": format_timestamp(ts_us), "x": x, "y": y, **extra}
    if theta is not None:
        d["theta"] = theta
    return json.dumps(d).encode()


MALFORMED = [
    ("not_json", b"{not json"),
    ("not_json", b"\xff\xfe"),
    ("wrong_type", b"[1, 2]"),
    ("wrong_type", b'{"timestamp": "2026-12-15T00:00:01Z", "x": "1", "y": 2}'),
    ("wrong_type", b'{"timestamp": "2026-12-15T00:00:01Z", "x": true, "y": 2}'),
    ("wrong_type", b'{"timestamp": "2026-12-15T00:00:01Z", "y": 2}'),
    ("wrong_type", b'{"timestamp": 17, "x": 1, "y": 2}'),
    ("non_finite", b'{"timestamp": "2026-12-15T00:00:01Z", "x": NaN, "y": 2}'),
    ("non_finite", b'{"timestamp": "2026-12-15T00:00:01Z", "x": 1e999, "y": 2}'),
    ("non_finite", b'{"timestamp": "2026-12-15T00:00:01Z", "x": 1, "y": 2, "theta": -Infinity}'),
    ("bad_timestamp", b'{"timestamp": "yesterday", "x": 1, "y": 2}'),
    ("bad_timestamp", b'{"timestamp": "2026-12-15T00:00:01", "x": 1, "y": 2}'),
    # year 1 (a zeroed clock): before 1970, no time an intention can carry (it was an internal
    # error at every pose, or "1-01-01T00:00:01.000Z" published, no RFC 3339 time)
    ("bad_timestamp", b'{"timestamp": "0001-01-01T00:00:01+01:00", "x": 1, "y": 2}'),
    ("bad_timestamp", b'{"timestamp": "0001-01-01T00:00:01Z", "x": 1, "y": 2}'),
    ("oversized", json.dumps({"timestamp": "2026-12-15T00:00:01Z", "x": 1, "y": 2, "pad": "x" * MAX_PAYLOAD}).encode()),
    ("unknown_map_id", b'{"timestamp": "2099-12-15T00:00:01Z", "x": 1, "y": 2, "mapId": "other"}'),
    ("time_going_back", b'{"timestamp": "2000-01-01T00:00:00Z", "x": 1, "y": 2}'),
]


def test_service_malformed_poses_counted_belief_untouched(lab1):
    """Every malformed class between good poses: counted by reason, and the worker's intentions
    equal the offline estimates on the good poses alone."""
    plan = plan_messages(lab1, start_us=DAY0)
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(map_id="lab"))
    topic = "aislemind/v1/default/workers/w1/pose"
    got, expect = [], Counter_()
    n_pose = 0
    for _, tp, payload in plan.messages:
        if tp.endswith("/truth"):
            continue
        o = eng.handle(tp, json.dumps(payload).encode())
        if o is not None:
            got.append(o.payload)
        if tp == topic:
            n_pose += 1
            if n_pose >= 3 and n_pose % 20 == 0:
                reason, bad = MALFORMED[(n_pose // 20) % len(MALFORMED)]
                # a repeat of the last pose is time going back too
                for r, b in ((reason, bad), ("time_going_back", json.dumps(payload).encode())):
                    assert eng.handle(topic, b) is None
                    expect[r] += 1
    for reason, bad in MALFORMED:  # each class at least once
        eng.handle(topic, bad)
        expect[reason] += 1
    assert dict(eng.stats.rejected) == dict(expect)
    assert set(eng.stats.rejected) <= set(REASONS)
    assert_same(got, reference(lab1))


class Counter_(dict):
    def __missing__(self, key):
        return 0


def test_service_malformed_robot_and_goal_messages(lab1):
    grid = lab1.scenario.floorplan.grid
    eng = Engine(grid, lab1.goals, config=EngineConfig(map_id="lab"))
    vda = "uagv/v2/acme/r1/state"
    cases = [
        (vda, b"nope", "not_json"),
        (vda, b'{"agvPosition": {"x": "a", "y": 1, "theta": 0, "mapId": "lab", "positionInitialized": true}}', "wrong_type"),
        (vda, b'{"agvPosition": {"x": 1, "y": 1e999, "theta": 0, "mapId": "lab", "positionInitialized": true}}', "non_finite"),
        (vda, b'{"agvPosition": {"x": 1, "y": 1, "theta": 0, "mapId": "floor2", "positionInitialized": true}}', "unknown_map_id"),
        (vda, b'{"agvPosition": {"x": 1, "y": 1, "theta": 0, "mapId": "lab", "positionInitialized": "yes"}}', "wrong_type"),
        ("vda5050/v3/acme/r1/connection", b'{"connectionState": "MAYBE"}', "wrong_type"),
        ("aislemind/v1/default/goals/unknown", b'{"x": 5, "y": 5}', "reserved_goal_id"),
        ("aislemind/v1/default/goals/irrational", b"", "reserved_goal_id"),
        ("aislemind/v1/default/goals/G", b'{"x": -50, "y": 5}', "goal_not_on_floor"),
        ("aislemind/v1/default/goals/G", b'{"x": 5}', "wrong_type"),
        ("aislemind/v1/default/goals/G", b'{"x": 5, "y": NaN}', "non_finite"),
        ("aislemind/v1/default/workers/w1/nope", b"{}", "bad_topic"),
    ]
    for topic, payload, reason in cases:
        before = eng.stats.rejected[reason]
        assert eng.handle(topic, payload) is None
        assert eng.stats.rejected[reason] == before + 1, (topic, payload)
    assert eng.robots == {} and not eng.goals_pending


def test_service_vda_versions_localisation_and_stale_robots(lab1):
    clock = Clock()
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(robot_stale=10.0), clock=clock)
    p2 = {"agvPosition": {"x": 12.0, "y": 11.0, "theta": 0.0, "mapId": "lab", "positionInitialized": True}}
    p3 = {"mobileRobotPosition": {"x": 4.0, "y": 4.2, "theta": 0.0, "mapId": "lab", "localized": True}}
    eng.handle("uagv/v2/acme/a/visualization", json.dumps(p2).encode())
    eng.handle("vda5050/v3/acme/b/state", json.dumps(p3).encode())
    p3_lost = {"mobileRobotPosition": {**p3["mobileRobotPosition"], "localized": False, "x": 9.0}}
    eng.handle("vda5050/v3/acme/c/state", json.dumps(p3_lost).encode())
    eng.handle("uagv/v2/acme/d/state", b'{"headerId": 1}')  # a state without a position
    assert list(eng.robots) == ["acme/a", "acme/b"]
    assert eng.stats.ignored == {"not_localized": 1, "no_position": 1}
    np.testing.assert_array_equal(eng.robot_positions(), [[12.0, 11.0], [4.0, 4.2]])
    eng.handle("uagv/v2/acme/a/connection", b'{"connectionState": "CONNECTIONBROKEN"}')
    eng.handle("vda5050/v3/acme/b/connection", b'{"connectionState": "CONNECTION_BROKEN"}')
    clock.t += 9.0
    eng.tick()
    assert list(eng.robots) == ["acme/a", "acme/b"]  # kept as obstacles for robot_stale seconds
    eng.handle("vda5050/v3/acme/b/state", json.dumps(p3).encode())  # b is back
    clock.t += 1.5
    eng.tick()
    assert list(eng.robots) == ["acme/b"]
    eng.handle("vda5050/v3/acme/b/connection", b'{"connectionState": "OFFLINE"}')
    clock.t += 10.0
    eng.tick()
    assert eng.robots == {}


def test_service_manufacturers_scope_the_fleet(lab1):
    """--manufacturer: robots of other fleets on a shared broker are neither subscribed nor obstacles."""
    from aislemind._errors import ParameterError

    cfg = EngineConfig(manufacturers=("acme",))
    assert ("uagv/v2/acme/+/state", 0) in cfg.subscriptions() and not any("/+/+/" in t for t, _ in cfg.subscriptions())
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=cfg)
    pos = {"agvPosition": {"x": 12.0, "y": 11.0, "theta": 0.0, "mapId": "lab", "positionInitialized": True}}
    eng.handle("uagv/v2/acme/a/visualization", json.dumps(pos).encode())
    eng.handle("uagv/v2/other/a/visualization", json.dumps(pos).encode())
    eng.handle("uagv/v2/other/a/connection", b'{"connectionState": "OFFLINE"}')
    assert list(eng.robots) == ["acme/a"] and eng.stats.ignored == {"other_manufacturer": 2}
    assert ("uagv/v2/+/+/state", 0) in EngineConfig().subscriptions()  # default: every robot on the broker
    with pytest.raises(ParameterError, match="--manufacturer"):
        EngineConfig(manufacturers=("a/b",))


def test_service_robots_applied_once_per_change_not_per_worker(lab1, monkeypatch):
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    calls = []
    dist = eng.template._dist
    orig = dist.update
    monkeypatch.setattr(dist, "update", lambda r: calls.append(len(r)) or orig(r))
    for k in range(5):  # five workers
        eng.handle(f"aislemind/v1/default/workers/w{k}/pose", pose(DAY0, 1.5, 13.6))
    eng.handle("uagv/v2/acme/a/visualization", json.dumps({"agvPosition": {"x": 12.0, "y": 11.0, "theta": 0.0, "mapId": "lab", "positionInitialized": True}}).encode())
    for k in range(5):
        eng.handle(f"aislemind/v1/default/workers/w{k}/pose", pose(DAY0 + 100_000, 1.6, 13.6))
    assert calls == [1]
    assert all(w.est._robots is eng._robots_arr for w in eng.workers.values())


def test_service_worker_timeout_drops_belief(lab1):
    clock = Clock()
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(worker_timeout=30.0), clock=clock)
    eng.handle("aislemind/v1/default/workers/a/pose", pose(DAY0, 1.5, 13.6))
    eng.handle("aislemind/v1/default/workers/b/pose", pose(DAY0, 1.5, 13.6))
    clock.t += 20
    eng.handle("aislemind/v1/default/workers/b/pose", pose(DAY0 + 20_000_000, 1.6, 13.6))
    clock.t += 15
    eng.tick()
    assert list(eng.workers) == ["b"]


def test_service_live_goals_add_move_remove(lab1):
    """Goals changed live: a new template, each worker's belief carried over; the result equals
    an estimator that had the same goal changes applied directly."""
    grid = lab1.scenario.floorplan.grid
    plan = plan_messages(lab1, start_us=DAY0)
    eng = Engine(grid, lab1.goals)
    ref = Estimator(build_graph(grid, lab1.goals, node_spacing=1.0))
    track, frame = lab1.robots, -2
    changes = {150: ("add", Goal("R113", 18.5, 6.0)), 300: ("remove", "R17")}
    for t, topic, payload in plan.messages:
        if topic.endswith("/truth"):
            continue
        if not topic.endswith("/pose"):
            eng.handle(topic, json.dumps(payload).encode())
            continue
        k = int(payload["headerId"])
        if k in changes:
            what, g = changes[k]
            if what == "add":
                eng.handle("aislemind/v1/default/goals/R113", json.dumps({"x": g.x, "y": g.y}).encode())
                ref.add_goal(g)
            else:
                eng.handle(f"aislemind/v1/default/goals/{g}", b"")
                ref.remove_goal(g)
            assert eng.goals_pending
            assert eng.rebuild_now()
        out = eng.handle(topic, json.dumps(payload).encode())
        fi = track.frame_index(t)
        rob = None
        if fi != frame:
            frame, rob = fi, track.at(t)
        e = ref.update(t, payload["x"], payload["y"], payload["theta"], rob)
        assert (out is None) == (e is None)
        if e is not None:
            assert_same([out.payload], [e])
    assert list(eng.goals) == ["R117", "R108", "R113"]
    # moving a goal keeps its id (and its probability) and gives it a new field
    f_before = goal_field(eng.template, "R113").copy()
    eng.handle("aislemind/v1/default/goals/R113", b'{"x": 14.0, "y": 13.6}')
    eng.rebuild_now()
    assert list(eng.goals) == ["R117", "R108", "R113"] and (eng.goals["R113"].x, eng.goals["R113"].y) == (14.0, 13.6)
    assert not np.array_equal(goal_field(eng.template, "R113"), f_before)
    # the same position again changes nothing
    eng.handle("aislemind/v1/default/goals/R113", b'{"x": 14.0, "y": 13.6}')
    assert not eng.goals_pending


def test_service_reserved_goal_ids_refused_at_start(lab1):
    from aislemind import GoalError

    with pytest.raises(GoalError, match="reserved"):
        Engine(lab1.scenario.floorplan.grid, [Goal("unknown", 1.5, 1.4)])


def test_service_shards_partition_workers():
    ids = [f"worker-{k}" for k in range(400)]
    for n in (1, 2, 3, 7):
        owners = [[i for i in range(1, n + 1) if shard_of(w, n) == i] for w in ids]
        assert all(len(o) == 1 for o in owners)
        if n > 1:
            counts = np.bincount([o[0] for o in owners], minlength=n + 1)[1:]
            assert counts.min() > 400 / n * 0.6  # every shard gets a fair share
    assert parse_shard("2/3") == (2, 3)
    from aislemind import ParameterError

    for bad in ("0/2", "3/2", "a/b", "1"):
        with pytest.raises(ParameterError):
            parse_shard(bad)


def _along(a, b, res):
    """Points every 1/20 cell along a segment, off the steps' ends and middles: a diagonal step
    between two cells passes exactly through the corner they share, which touches no other cell."""
    n = max(2, int(math.hypot(*(b - a)) / (0.05 * res)) + 1)
    return a + ((np.arange(n) + 0.3) / n)[:, None] * (b - a)


def test_service_predicted_path_walks_down_the_field(lab1):
    grid = lab1.scenario.floorplan.grid
    eng = Engine(grid, lab1.goals)
    est = eng.template
    for g in lab1.goals:
        f = goal_field(est, g.id)
        for start in [(1.5, 13.6), (18.5, 1.4), (12.0, 11.0), (16.0, 1.4)]:
            path = predicted_path(grid, f, start, (g.x, g.y))
            assert path[0] == start and path[-1] == (g.x, g.y)
            pts = np.array(path)
            assert grid.is_free(pts).all()
            # every straight piece of the thinned path stays on free floor: it cuts no rack corner
            for a, b in zip(pts[:-1], pts[1:]):
                assert grid.is_free(_along(a, b, grid.resolution)).all()
            # its length is the walking distance: no walk on the free floor is shorter than a
            # point's (the default's walker keeps 0.2 m off corners, which the thinned
            # polyline may cut by up to its tolerance), and it is no detour
            length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
            d = float(f[grid.cell_of(*start)])
            point = float(walking_distance_field(grid, (g.x, g.y))[grid.cell_of(*start)])
            assert point - 3 * grid.resolution <= length <= 1.05 * d + 3 * grid.resolution


def test_service_predicted_paths_cut_no_corner_from_anywhere(lab1):
    """From 150 random free cells to every goal: thinned, yet every piece on free cells (the
    thinning once cut rack corners by up to a cell, which a keep-out zone then drew through a rack)."""
    grid = lab1.scenario.floorplan.grid
    est = Engine(grid, lab1.goals).template
    rng = np.random.default_rng(0)
    cells = np.argwhere(grid.free)
    points = 0
    for g in lab1.goals:
        f = goal_field(est, g.id)
        for r, c in cells[rng.integers(len(cells), size=150)]:
            start = tuple(float(v) for v in np.ravel(grid.cell_to_world((r, c))))
            pts = np.array(predicted_path(grid, f, start, (g.x, g.y)))
            if not len(pts):
                continue
            points += len(pts)
            for a, b in zip(pts[:-1], pts[1:]):
                assert grid.is_free(_along(a, b, grid.resolution)).all(), (g.id, start, a, b)
    assert points < 12 * 3 * 150  # still thinned: a handful of corners per path, not its cells


def test_service_predicted_path_to_a_goal_just_inside_a_rack_is_still_thinned(lab1):
    """A goal a cell inside a rack face (the graph moves it to the floor with a warning; the
    message keeps the goal's own position): the last piece ends inside the rack, the rest is thinned."""
    grid = lab1.scenario.floorplan.grid
    goal = Goal("face", 3.025, 2.825)  # one cell inside the lower-left rack's corner
    assert not grid.is_free(np.array([[goal.x, goal.y]])).all()
    with pytest.warns(Warning, match="inside an obstacle"):
        est = Estimator(build_graph(grid, [goal], node_spacing=1.0))
    for start in [(1.5, 13.6), (18.5, 1.4), (10.0, 14.0)]:
        path = predicted_path(grid, goal_field(est, "face"), start, (goal.x, goal.y))
        assert path[-1] == (goal.x, goal.y) and 2 <= len(path) <= 10


def test_service_timestamps_round_trip():
    from aislemind.service import parse_timestamp

    for us in (DAY0, DAY0 + 100_000, DAY0 + 123_456, 0, 1_700_000_000_123_000):
        assert parse_timestamp(format_timestamp(us)) == us
    assert format_timestamp(DAY0 + 100_000) == "2026-12-15T00:00:00.100Z"
    assert parse_timestamp("2026-12-15T01:00:00.1+01:00") == DAY0 + 100_000
    assert parse_timestamp("2026-12-15T00:00:00.1234567Z") == DAY0 + 123_456


def test_service_path_memo_equals_predicted_path(lab1):
    """The worker's reused cell chain gives exactly predict_path's points, and is reused."""
    from aislemind.service._path import PathMemo

    grid = lab1.scenario.floorplan.grid
    eng = Engine(grid, lab1.goals)
    est = eng.template
    hits = 0
    for g in lab1.goals:
        f, col = goal_field(est, g.id), est._goal_col[g.id]
        memo = PathMemo()
        for xy in lab1.xy[::2]:
            start = (float(xy[0]), float(xy[1]))
            before = None if memo.cells is None else (memo.cells, memo.pos)
            got = memo.path(grid, goal_field(est, g.id), start, (g.x, g.y), est._fields, col)
            hits += before is not None and memo.cells is before[0]
            assert got == predicted_path(grid, f, start, (g.x, g.y))
    assert hits > 0


def test_service_warm_up_leaves_the_shared_distances_as_built(lab1):
    """The engine's scratch worker (compiled code loaded at start) cuts the shared distances for
    robots and puts them back: no robots, the distances of a fresh estimator."""
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    fresh = Estimator(eng.template.graph, eng.params)
    assert len(eng.template._robots) == 0 and not eng.template._dist.blocked.any()
    np.testing.assert_array_equal(eng.template._dist.matrix, fresh._dist.matrix)


def test_service_stats_time_the_updates_apart_from_every_pose(lab1):
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    got = feed(eng, plan_messages(lab1, start_us=DAY0))
    st = eng.stats_payload()
    validator(load_schema("stats")).validate(st)
    assert st["engineUpdateMs"]["samples"] == len(got) == st["intentionsOut"]
    assert st["engineMs"]["samples"] == len(lab1) > len(got)


def test_the_service_logs_a_gap_the_body_cannot_pass(caplog):
    # the engine silences the warnings that building its estimators repeats at every rebuild,
    # but a map whose floor a body cannot reach (two rooms joined by a 0.35 m slit) is logged,
    # once, and not again when the goal set changes
    from aislemind.maps import OccupancyGrid

    free = np.zeros((160, 240), bool)
    free[:, :100] = True
    free[:, 140:] = True
    free[76:83, 100:140] = True
    grid = OccupancyGrid(free, 0.05, source="slit.yaml")
    goals = [Goal("E", 10.0, 4.0), Goal("W", 1.0, 7.0)]
    with caplog.at_level("WARNING", logger="aislemind.service"):
        eng = Engine(grid, goals)
        eng.build_template((*goals, Goal("N", 3.0, 7.5)))
    said = [r.getMessage() for r in caplog.records if "a gap narrower than 0.40 m" in r.getMessage()]
    assert len(said) == 1 and said[0].startswith("slit.yaml:")


def test_service_counts_poses_off_the_floor_and_makes_no_worker_of_them(lab1):
    """A pose outside the map, or deep inside an obstacle, is skipped by the estimator: the
    service counts it as rejected (it is not silently taken in), makes no worker of a first
    such pose, and a worker's estimate carries on from its last good pose."""
    from scipy import ndimage as ndi

    grid = lab1.scenario.floorplan.grid
    eng = Engine(grid, lab1.goals, config=EngineConfig())
    topic = "aislemind/v1/default/workers/w1/pose"
    assert eng.handle(topic, pose(DAY0, 500.0, 500.0)) is None
    assert dict(eng.stats.rejected) == {"pose_off_map": 1} and "w1" not in eng.workers
    # an obstacle cell farther from free floor than the pose tolerance
    depth = ndi.distance_transform_edt(~grid.free) * grid.resolution
    r, c = np.unravel_index(int(np.argmax(depth)), depth.shape)
    assert depth[r, c] > eng.params.pose_tolerance
    deep = grid.cell_to_world(np.array([r + 0.5, c + 0.5]))
    ts = DAY0 + 1_000_000
    good = []
    for i, (x, y) in enumerate(lab1.xy[:40]):
        ts += 100_000
        eng.handle(topic, pose(ts, float(x), float(y)))
        good.append((ts, x, y))
        if i == 20:
            ts += 100_000
            assert eng.handle(topic, pose(ts, 500.0, 500.0)) is None
            ts += 100_000
            assert eng.handle(topic, pose(ts, float(deep[0]), float(deep[1]))) is None
    assert dict(eng.stats.rejected) == {"pose_off_map": 2, "pose_in_obstacle": 1}
    assert set(eng.stats.rejected) <= set(REASONS)
    w = eng.workers["w1"]
    assert w.last_us == good[-1][0]
    np.testing.assert_allclose(w.est.position, good[-1][1:], atol=grid.resolution)


@pytest.mark.parametrize("name", ["robot_stale", "worker_timeout", "corridor_width"])
def test_engine_options_are_named_as_the_command_line_gives_them(name):
    from aislemind import ParameterError

    with pytest.raises(ParameterError, match=rf"^--{name.replace('_', '-')} must be a positive number \(got -1\.0\)$"):
        EngineConfig(**{name: -1.0})


def test_service_counts_poses_in_unmapped_space_as_their_own_reason():
    """A pose deep in a ROS map's unknown grey is rejected as pose_in_unknown (not as inside an
    obstacle), a reason the stats schema lists; no worker is made of it."""
    from aislemind.maps import OccupancyGrid

    free = np.zeros((60, 100), bool)
    free[10:50, 10:60] = True
    unknown = np.zeros_like(free)
    unknown[10:50, 60:100] = True
    grid = OccupancyGrid(free=free, resolution=0.1, origin=(0.0, 0.0, 0.0), unknown=unknown, source="slam")
    eng = Engine(grid, [Goal("a", 2.0, 2.5)], config=EngineConfig())
    topic = "aislemind/v1/default/workers/w1/pose"
    assert eng.handle(topic, pose(DAY0, 8.0, 3.0)) is None
    assert eng.handle(topic, pose(DAY0 + 100_000, 3.0, 0.5)) is None
    assert dict(eng.stats.rejected) == {"pose_in_unknown": 1, "pose_in_obstacle": 1} and "w1" not in eng.workers
    assert "pose_in_unknown" in REASONS
    assert "pose_in_unknown" in load_schema("stats")["properties"]["rejected"]["description"]


def _walk(eng: Engine, wid: str, t0_us: int, n: int, *, dt_us: int = 200_000, x0: float = 1.5) -> list:
    """n poses walking east along lab's top aisle from t0_us; the intentions they gave."""
    out = []
    for k in range(n):
        o = eng.handle(f"aislemind/v1/default/workers/{wid}/pose", pose(t0_us + k * dt_us, x0 + 0.25 * k, 13.6))
        if o is not None:
            out.append(o.payload)
    return out


def test_one_timestamp_stamped_ahead_costs_two_poses_not_the_worker(lab1):
    """A pose stamped two hours ahead between good ones is taken (it advances the clock); the
    next two good poses are refused as going back, the third shows the clock was wrong and the
    worker starts again from it (its belief afresh), so intentions resume at once. One from
    the year 2100 is refused outright (a day ahead of the service's clock), also as a first pose."""
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    far = 4_102_444_800_000_000  # 2100-01-01T00:00:00Z
    assert eng.handle("aislemind/v1/default/workers/w/pose", pose(far, 4.0, 13.6)) is None
    assert eng.stats.rejected == {"time_in_future": 1} and not eng.workers
    before = _walk(eng, "w", DAY0, 10)
    ahead = eng.handle("aislemind/v1/default/workers/w/pose", pose(DAY0 + 7200 * 1_000_000, 4.0, 13.6))
    after = _walk(eng, "w", DAY0 + 10 * 200_000, 10, x0=1.5 + 2.5)
    assert eng.stats.rejected == {"time_in_future": 1, "time_going_back": 2}
    assert eng.stats.ignored["worker_clock_reset"] == 1 and eng.stats.errors == 0
    assert eng.workers["w"].last_us == DAY0 + 19 * 200_000
    assert after and after[0]["poseTimestamp"] >= format_timestamp(DAY0 + 12 * 200_000)
    # the worker's headerId goes on after the reset (it began at 1 again: a consumer that drops
    # repeats by worker and headerId lost the intentions after it)
    ids = [p["headerId"] for p in before + ([ahead.payload] if ahead is not None else []) + after]
    assert ids == sorted(set(ids))


def test_a_pose_a_moment_ahead_or_a_repeat_does_not_reset_the_worker(lab1):
    """Poses less than 2 s behind the last (a repeat, a pose stamped a second ahead) are refused
    and heal as the clock goes on: no reset, the belief kept."""
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    _walk(eng, "w", DAY0, 10)
    est = eng.workers["w"].est
    eng.handle("aislemind/v1/default/workers/w/pose", pose(DAY0 + 3_000_000, 4.0, 13.6))  # 1.2 s ahead
    for k in range(5):  # the clock catches up: refused until past it
        eng.handle("aislemind/v1/default/workers/w/pose", pose(DAY0 + 2_000_000 + k * 200_000, 4.25 + 0.25 * k, 13.6))
    assert eng.stats.rejected == {"time_going_back": 5} and "worker_clock_reset" not in eng.stats.ignored
    assert eng.workers["w"].est is est


def test_a_clock_that_jumps_ahead_for_good_gives_the_offline_estimates(lab1):
    """A worker whose poses pause for an hour (or whose clock jumps an hour): nothing refused,
    and the intentions equal the estimator's on the same poses."""
    grid, goals = lab1.scenario.floorplan.grid, lab1.goals
    eng = Engine(grid, goals)
    ref_est = eng.template.spawn()
    hour = 3600 * 1_000_000
    stamps = [DAY0 + k * 200_000 for k in range(10)] + [DAY0 + hour + k * 200_000 for k in range(10)]
    got, ref = [], []
    for k, ts in enumerate(stamps):
        x = 1.5 + 0.25 * k
        o = eng.handle("aislemind/v1/default/workers/w/pose", pose(ts, x, 13.6))
        if o is not None:
            got.append((o.payload["state"], o.payload["unknown"]))
        e = ref_est.update((ts - DAY0) / 1e6, x, 13.6)
        if e is not None:
            ref.append((e.state, float(e.p_unknown)))
    assert eng.stats.rejected == {} and got == ref and len(got) > 10


def test_workers_beyond_max_workers_and_bad_ids_are_counted_not_kept(lab1):
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(max_workers=3))
    for i in range(5):
        eng.handle(f"aislemind/v1/default/workers/w{i}/pose", pose(DAY0, 1.5, 13.6))
    assert sorted(eng.workers) == ["w0", "w1", "w2"] and eng.stats.rejected["too_many_workers"] == 2
    eng.handle("aislemind/v1/default/workers/w0/pose", pose(DAY0 + 200_000, 1.75, 13.6))  # a known worker goes on
    assert eng.workers["w0"].last_us == DAY0 + 200_000
    for bad in ("x" * 201, "tab\there", "zw\u200bsp", " "):
        eng.handle(f"aislemind/v1/default/workers/{bad}/pose", pose(DAY0, 1.5, 13.6))
        eng.handle(f"aislemind/v1/default/goals/{bad}", json.dumps({"x": 4.0, "y": 13.7}).encode())
    assert eng.stats.rejected["bad_id"] == 8 and eng.stats.errors == 0
    assert set(eng.stats.rejected) <= set(REASONS)
    eng.handle("aislemind/v1/default/workers/" + "y" * 200 + "/pose", pose(DAY0, 1.5, 13.6))
    assert eng.stats.rejected["too_many_workers"] == 3  # a good id of 200 characters: only the cap refuses it
    with pytest.raises(Exception, match="--max-workers"):
        EngineConfig(max_workers=0)


def test_robots_off_the_map_and_beyond_max_robots_are_counted_not_kept(lab1):
    """A robot nowhere near the floor blocks nothing (ignored, and a known one is dropped);
    one just off the edge, within its radius and the worker width its sight lines keep, is kept; new robots beyond --max-robots are refused."""
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(max_robots=2))
    x0, x1, y0, y1 = lab1.scenario.floorplan.grid.extent

    def state(serial: str, x: float, y: float) -> None:
        body = {"agvPosition": {"x": x, "y": y, "theta": 0.0, "mapId": "lab", "positionInitialized": True}}
        eng.handle(f"uagv/v2/twin/{serial}/state", json.dumps(body).encode())

    state("a", 12.0, 11.0)
    state("b", x1 + 1.5, y0 + 1.0)  # 1.5 m off the east edge: the sight lines round it (radius + worker width) reach the floor
    assert sorted(eng.robots) == ["twin/a", "twin/b"]
    state("c", 12.0, 5.0)
    assert eng.stats.rejected["too_many_robots"] == 1 and "twin/c" not in eng.robots
    for x, y in ((1e308, 0.0), (-1e6, 5.0), (x1 + 50.0, y1)):
        state("a", x, y)
    assert sorted(eng.robots) == ["twin/b"] and eng.stats.ignored["robot_off_map"] == 3
    state("c", 12.0, 5.0)  # room again
    assert sorted(eng.robots) == ["twin/b", "twin/c"]
    eng.handle("uagv/v2/twin/" + "s" * 201 + "/state", b"{}")
    assert eng.stats.rejected["bad_id"] == 1 and eng.stats.errors == 0
    assert set(eng.stats.rejected) <= set(REASONS)


def test_what_the_estimator_notes_about_a_pose_is_counted(lab1):
    """A 12 m jump in 0.1 s (taken as the new reference) and a pose a few cm inside a rack
    (moved onto the floor) are counted in stats.ignored, once each."""
    grid = lab1.scenario.floorplan.grid
    eng = Engine(grid, lab1.goals)
    _walk(eng, "w", DAY0, 5)
    eng.handle("aislemind/v1/default/workers/w/pose", pose(DAY0 + 1_100_000, 14.5, 13.6))
    assert eng.stats.ignored["tracking_jump"] == 1
    # an obstacle cell a cell away from free floor
    occ = np.argwhere(~grid.free[1:-1, 1:-1] & grid.free[1:-1, 2:]) + 1
    r, c = occ[len(occ) // 2]
    x, y = grid.cell_to_world([r + 0.5, c + 0.5])
    assert not grid.is_free([x, y])
    eng.handle("aislemind/v1/default/workers/v/pose", pose(DAY0, float(x), float(y)))
    assert eng.stats.ignored["pose_moved_to_floor"] == 1 and "v" in eng.workers
    assert eng.stats.ignored["tracking_jump"] == 1 and eng.stats.errors == 0


def test_goals_refused_for_want_of_room_come_in_as_goals_leave(lab1):
    """More retained goals than the model holds: the ones beyond are refused (too_many_goals)
    and wait, first come first served; as goals are removed the first waiting come in. An
    instance that saw the set grow and shrink then holds what a fresh one holds given the goals
    still retained (the refused ones were forgotten: the two held different sets)."""
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    room = eng.params.max_goals - len(eng.wanted)
    spots = [(1.5 + 0.25 * i, 13.6) for i in range(room + 6)]
    assert all(bool(eng.grid.is_free(np.array(s))) for s in spots)
    retained = {}
    for i, (x, y) in enumerate(spots):
        retained[f"G{i}"] = json.dumps({"x": x, "y": y}).encode()
        eng.handle(f"aislemind/v1/default/goals/G{i}", retained[f"G{i}"])
    assert eng.stats.rejected["too_many_goals"] == 6
    assert list(eng.waiting) == [f"G{i}" for i in range(room, room + 6)]
    for gid in ("G0", "G1", "G2", "G3"):
        eng.handle(f"aislemind/v1/default/goals/{gid}", b"")
        del retained[gid]
    assert len(eng.wanted) == eng.params.max_goals and list(eng.waiting) == [f"G{room + 4}", f"G{room + 5}"]
    fresh = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    for gid, payload in retained.items():
        fresh.handle(f"aislemind/v1/default/goals/{gid}", payload)
    assert set(fresh.wanted) == set(eng.wanted) and list(fresh.waiting) == list(eng.waiting)
    eng.handle(f"aislemind/v1/default/goals/G{room + 5}", b"")  # a waiting goal removed: gone from the queue
    assert list(eng.waiting) == [f"G{room + 4}"]
