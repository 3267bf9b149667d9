"""``serve --record`` and ``aislemind replay``: every input and intention in MCAP, rotated by
size; a replay gives the intentions the service published (to 1e-9) and those of the offline
estimator; damaged and foreign files give one line, not a traceback."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _service import Probe, ServiceThread, clear_retained, intentions, publish_lab1, unique, wait_health
from aislemind.service import Engine, EngineConfig
from aislemind.service._publish import plan_messages
from aislemind.service._record import EVENT_GOALS, EVENT_TICK, RAW, Recorder, segment_path, segment_paths
from aislemind.service._replay import compare_intentions, open_recording, replay
from aislemind.service._schemas import load_schema, validator
from aislemind.twin import simulate
from test_service_engine import DAY0, assert_same, reference

EXE = Path(sys.executable).with_name("aislemind")


@pytest.fixture(scope="module")
def lab1():
    return simulate("lab-1")


def assert_same_intentions(got: list[dict], want: list[dict]) -> None:
    """Same workers, pose times, states, goal sets, predicted paths; probabilities within 1e-9."""
    assert len(got) == len(want) > 0
    assert compare_intentions(got, want) <= 1e-9
    for a, b in zip(got, want):
        assert a["headerId"] == b["headerId"] and a["predictedPath"] == b["predictedPath"]
        assert list(a["goals"]) == list(b["goals"])


def mcap_channels(path: Path) -> dict[str, tuple[str, str, str]]:
    """topic -> (message encoding, schema name, schema encoding) of a finished MCAP file."""
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        s = make_reader(fh).get_summary()
    return {c.topic: (c.message_encoding, s.schemas[c.schema_id].name if c.schema_id else "",
                      s.schemas[c.schema_id].encoding if c.schema_id else "") for c in s.channels.values()}


def test_recording_engine_direct_rotates_and_replays_exactly(lab1, tmp_path):
    """The twin run through the engine with live goal changes, expiry ticks and a non-JSON
    payload, recorded into files of at most 150 kB: the replay of all files gives the same
    intentions as recorded (to 1e-9, the same paths); the recorded ones equal the engine's."""
    plan = plan_messages(lab1, start_us=DAY0)
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    published = []
    base = tmp_path / "run.mcap"
    with Recorder(base, eng, max_bytes=150_000) as rec:
        for i, (_, topic, payload) in enumerate(plan.messages):
            if topic.endswith("/truth"):
                continue
            out = eng.handle(topic, json.dumps(payload).encode())
            if out is not None:
                published.append(out.payload)
            if i == 200:
                eng.handle("aislemind/v1/default/goals/R113", b'{"x": 18.5, "y": 6.0}')
                assert eng.rebuild_now()
            if i == 600:
                eng.handle("aislemind/v1/default/goals/R17", b"")  # an empty payload: raw channel
                assert eng.rebuild_now()
            if i % 100 == 0:
                eng.tick()
    assert eng.taps == []
    files = rec.files
    assert len(files) >= 2 and files[0] == segment_path(base, 1) == tmp_path / "run-0001.mcap"
    assert segment_paths(base) == files
    assert all(f.stat().st_size <= 150_000 for f in files)
    topics = set().union(*(mcap_channels(f) for f in files))
    assert {RAW, EVENT_GOALS, EVENT_TICK, "aislemind/v1/default/workers/w1/pose",
            "aislemind/v1/default/workers/w1/intention", "uagv/v2/twin/parked/state"} <= topics
    ch = mcap_channels(files[0])
    assert ch["aislemind/v1/default/workers/w1/pose"] == ("json", "aislemind.pose", "jsonschema")
    assert ch["uagv/v2/twin/parked/visualization"] == ("json", "vda5050.2.1.0.visualization", "jsonschema")
    res = replay(base)
    assert len(res.recorded) == len(published)
    for a, b in zip(res.recorded, published):
        assert a == b
    assert_same_intentions(res.intentions, res.recorded)
    assert {"R113"} <= set(res.intentions[-1]["goals"]) and "R17" not in res.intentions[-1]["goals"]
    assert res.engine.stats.messages_in == eng.stats.messages_in
    # every file also replays on its own (from the goal set in use when it began)
    later = replay(files[-1])
    assert later.intentions and set(later.intentions[0]["goals"]) == set(later.recorded[0]["goals"])


def test_recording_keep_deletes_oldest(lab1, tmp_path):
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    plan = plan_messages(lab1, start_us=DAY0)
    with Recorder(tmp_path / "k.mcap", eng, max_bytes=100_000, keep=2) as rec:
        for _, topic, payload in plan.messages:
            eng.handle(topic, json.dumps(payload).encode())
    names = sorted(p.name for p in tmp_path.glob("k-*.mcap"))
    assert len(rec.files) == 2 and names == [p.name for p in rec.files] and names[0] != "k-0001.mcap"


def test_recording_service_on_broker_with_live_goals(broker, lab1):
    """The MQTT service with a recorder, goals changed while poses flow (the rebuild runs in a
    thread, so where it lands depends on timing: the recording says where): the replay gives
    exactly the intentions a subscriber received."""
    site = unique("rec")
    plan = plan_messages(lab1, start_us=DAY0, site=site, manufacturer=site)
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, manufacturers=(site,)))
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/#"])
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="aislemind-rec-"))
    rec = Recorder(tmp / "live.mcap", eng, max_bytes=300_000).attach()
    svc = ServiceThread(eng, broker.host, broker.port, stats_interval=0.3)
    goal_topic = f"aislemind/v1/{site}/goals"
    try:
        wait_health(probe, site, "ONLINE")
        msgs = [(t, p) for _, t, p in plan.messages if not t.endswith("/truth") and not t.endswith("/connection")]
        n_poses = sum(t.endswith("/pose") for t, _ in msgs)
        for i, (topic, payload) in enumerate(msgs):
            probe.publish(topic, payload)
            if i == len(msgs) // 3:
                probe.publish(f"{goal_topic}/R113", {"x": 18.5, "y": 6.0}, qos=1)
            if i == 2 * len(msgs) // 3:
                probe.publish(f"{goal_topic}/R17", b"", qos=1)
        # wherever the rebuilds landed among the poses: once both are in, two poses more
        end = time.monotonic() + 90
        while svc.call(lambda: list(eng.goals)) != ["R117", "R108", "R113"]:
            assert time.monotonic() < end, "the goal changes were not installed"
            time.sleep(0.1)
        pose_topic = f"aislemind/v1/{site}/workers/w1/pose"
        for ts, x in (("2026-12-15T00:01:00Z", 1.5), ("2026-12-15T00:01:00.600Z", 1.6)):
            probe.publish(pose_topic, {"timestamp": ts, "x": x, "y": 1.4, "theta": 0.0})
        n_poses += 2
        while svc.call(lambda: eng.stats.messages_in.get("pose", 0)) < n_poses:
            assert time.monotonic() < end, "the service did not take every pose"
            time.sleep(0.1)
        n = svc.call(lambda: eng.stats.intentions)
        got = [json.loads(probe.wait_for(lambda t, p, r: t.endswith("/intention"), 60)[1]) for _ in range(n)]
    finally:
        svc.stop()
        rec.close()
        probe.close()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service"])
    assert svc.error is None
    res = replay(tmp / "live.mcap")
    assert len(got) == len(res.recorded) == eng.stats.intentions
    assert_same_intentions(res.intentions, got)
    assert "R113" in res.intentions[-1]["goals"] and "R17" not in res.intentions[-1]["goals"]


def test_recording_cli_serve_publish_replay(broker, lab1, tmp_path):
    """``aislemind serve --record`` and ``aislemind publish lab-1`` as two processes on the broker;
    ``aislemind replay`` gives the intentions a subscriber received and the offline estimates."""
    site = unique("recli")
    url = broker.url
    goals = tmp_path / "goals.yaml"
    goals.write_text("goals:\n" + "".join(f"  - {{id: {g.id}, x: {g.x}, y: {g.y}}}\n" for g in lab1.goals))
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/#"])
    record = tmp_path / "shift.mcap"
    serve = subprocess.Popen(
        [str(EXE), "serve", "--map", "lab", "--goals", str(goals), "--broker", url, "--site", site, "--quiet",
         "--manufacturer", site, "--record", str(record), "--record-max-bytes", "70000"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        wait_health(probe, site, "ONLINE")
        pub = publish_lab1(url, site)
        assert pub.returncode == 0, pub.stderr
        ref = reference(lab1)
        got = intentions(probe, len(ref))
        assert_same(got, ref)
        serve.send_signal(signal.SIGTERM)
        assert serve.wait(30) == 0
        assert serve.stderr.read() == ""  # --quiet: no start lines (test_service_mqtt.py has them without)
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.wait(10)
        probe.close()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service"]
                       + [f"uagv/v2/{site}/{r}/connection" for r in ("parked", "mobile")])
    files = segment_paths(record)
    assert len(files) >= 2 and all(f.stat().st_size <= 70_000 for f in files)
    out = tmp_path / "replayed.jsonl"
    r = subprocess.run([str(EXE), "replay", str(record), "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert f"{len(ref)} intentions ({len(ref)} recorded; equal to the recorded ones)" in r.stdout
    replayed = [json.loads(line) for line in out.read_text().splitlines()]
    assert_same_intentions(replayed, got)
    v = validator(load_schema("intention"))
    for a in replayed[:20]:
        v.validate(a)
    # other parameters: other intentions, told as a difference
    prm = tmp_path / "p.yaml"
    prm.write_text("preset: paper\n")
    r2 = subprocess.run([str(EXE), "replay", str(record), "--params", str(prm)], capture_output=True, text=True, timeout=120)
    assert r2.returncode == 0, r2.stderr
    assert "recorded;" in r2.stdout and "equal to the recorded ones" not in r2.stdout


def _write_small_recording(lab1, path: Path) -> Recorder:
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    plan = plan_messages(lab1, start_us=DAY0)
    with Recorder(path, eng, max_bytes=100_000) as rec:  # small chunks
        for _, topic, payload in plan.messages[:400]:
            eng.handle(topic, json.dumps(payload).encode())
    return rec


def test_recording_bad_files_one_line(lab1, tmp_path):
    rec = _write_small_recording(lab1, tmp_path / "ok.mcap")
    data = rec.files[0].read_bytes()
    cases = {
        "missing": (tmp_path / "nothing.mcap", "no such recording"),
        "garbage": (tmp_path / "garbage.mcap", "not an MCAP recording"),
        "foreign": (tmp_path / "foreign.mcap", "not an aislemind recording"),
        "empty": (tmp_path / "empty.mcap", "not an MCAP recording"),
    }
    cases["garbage"][0].write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8)))
    cases["empty"][0].write_bytes(b"")
    # bytes flipped inside the floorplan attachment (a zip): its CRC fails (was a traceback, exit 1)
    at = data.index(b"free.npy") + 200
    bad = bytearray(data)
    bad[at : at + 64] = bytes(255 - b for b in bad[at : at + 64])
    cases["floorplan"] = (tmp_path / "floorplan.mcap", "its floorplan cannot be read")
    cases["floorplan"][0].write_bytes(bytes(bad))
    from mcap.writer import Writer

    with cases["foreign"][0].open("wb") as fh:
        w = Writer(fh)
        w.start()
        w.finish()
    for name, (path, text) in cases.items():
        r = subprocess.run([str(EXE), "replay", str(path)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (name, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("aislemind: error: ") and text in lines[0], (name, r.stderr)
    # cut short (a killed recorder) or damaged in the middle of a chunk: a warning, what came
    # before replays (damage is found by the chunk's CRC and its compression; 64 zero bytes
    # between two records would read as unknown records, which MCAP readers skip)
    from mcap.reader import make_reader

    with rec.files[0].open("rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    mid = chunks[len(chunks) // 2]
    at = mid.chunk_start_offset + mid.chunk_length // 2
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    (tmp_path / "dmg.mcap").write_bytes(data[:at] + bytes(64) + data[at + 64:])
    full = replay(rec.files[0])
    for name in ("cut", "dmg"):
        r = subprocess.run([str(EXE), "replay", str(tmp_path / f"{name}.mcap")], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert "aislemind: warning:" in r.stderr and "Traceback" not in r.stderr
        with pytest.warns(UserWarning, match="ends early or is damaged"):
            part = replay(tmp_path / f"{name}.mcap")
        assert part.truncated == [str(tmp_path / f"{name}.mcap")]
        assert 0 < len(part.intentions) < len(full.intentions)
        assert_same_intentions(part.intentions, full.intentions[: len(part.intentions)])
        # a cut between a pose and its intention leaves one replayed intention unrecorded: the
        # summary compares those recorded (it said "differing" for a file a kill -9 cut short)
        extra = len(part.intentions) - len(part.recorded)
        assert extra in (0, 1)
        assert "equal to the recorded ones" in r.stdout and ("ends early" in r.stdout) == (extra == 1), r.stdout
    # cut exactly between two records (after a middle chunk and its message indexes): still
    # a recording that ends early
    at = mid.chunk_start_offset + mid.chunk_length + mid.message_index_length
    (tmp_path / "clean-cut.mcap").write_bytes(data[:at])
    with pytest.warns(UserWarning, match="ends early"):
        part = replay(tmp_path / "clean-cut.mcap")
    assert 0 < len(part.intentions) < len(full.intentions)


def test_recording_settings_and_max_bytes_checked(lab1, tmp_path):
    from aislemind._errors import ParameterError

    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site="s1", robot_stale=3.0))
    with pytest.raises(ParameterError, match="at least"):
        Recorder(tmp_path / "x.mcap", eng, max_bytes=1000)
    with pytest.raises(ParameterError, match="keep"):
        Recorder(tmp_path / "x.mcap", eng, keep=0)
    for folder in (tmp_path, f"{tmp_path / 'new'}/"):  # not 'new-0001.mcap' beside the folder
        with pytest.raises(ParameterError, match=r"is a folder \(give a file name in it, such as .*shift\.mcap\)"):
            Recorder(folder, eng)
    with Recorder(tmp_path / "s.mcap", eng):
        pass
    r = open_recording(tmp_path / "s.mcap")
    assert r.site == "s1" and r.config() == eng.config and r.params() == eng.params
    assert np.array_equal(r.grid().free, eng.grid.free) and r.grid().origin == eng.grid.origin
    assert [(g.id, g.x, g.y) for g in r.goals()] == [(g.id, g.x, g.y) for g in lab1.goals]


def test_optional_packages_not_imported_and_missing_one_is_one_line(lab1, tmp_path, monkeypatch):
    """``import aislemind`` (and its CLI and service modules) loads none of mcap, rosbags,
    foxglove; without mcap, --record and replay are one line."""
    code = ("import sys, aislemind, aislemind.cli, aislemind.service, aislemind.io, aislemind.service._record, "
            "aislemind.service._replay, aislemind.service._foxglove, aislemind.io._bag; "
            "print(sorted(m for m in ('mcap', 'rosbags', 'foxglove') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stderr
    import importlib.util

    from aislemind._errors import ParameterError

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mcap" else real(name, *a))
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    with pytest.raises(ParameterError, match=r"--record needs the Python package 'mcap': pip install 'aislemind\[ros\]'"):
        Recorder(tmp_path / "x.mcap", eng)
    with pytest.raises(ParameterError, match="replay needs"):
        open_recording(tmp_path / "x.mcap")


def test_recording_refused_goal_set_replays(lab1, tmp_path):
    """A goal set the graph refused (the service's rebuild failed: Engine.refuse_wanted) is in
    the recording: the replay's engine ends with the same goals, pending set and counts."""
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    plan = plan_messages(lab1, start_us=DAY0)
    with Recorder(tmp_path / "g.mcap", eng):
        for i, (_, topic, payload) in enumerate(plan.messages[:900]):
            eng.handle(topic, json.dumps(payload).encode())
            if i == 300:
                eng.handle("aislemind/v1/default/goals/R113", b'{"x": 18.5, "y": 6.0}')
                assert eng.goals_pending
                eng.refuse_wanted()  # as Service._rebuild_goals does when build_template raises
                assert not eng.goals_pending
            if i == 600:  # the same message again: asked for anew, and this time taken
                eng.handle("aislemind/v1/default/goals/R113", b'{"x": 18.5, "y": 6.0}')
                assert eng.rebuild_now()
    res = replay(tmp_path / "g.mcap")
    assert_same_intentions(res.intentions, res.recorded)
    assert list(res.engine.goals) == list(eng.goals) == ["R117", "R17", "R108", "R113"]
    assert res.engine.stats.rejected == eng.stats.rejected and eng.stats.rejected["goal_not_on_floor"] == 1
    assert not res.engine.goals_pending


def test_recording_unwritable_paths_one_line(lab1, tmp_path):
    from aislemind._errors import InputError

    (tmp_path / "afile").write_text("x")
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    with pytest.raises(InputError, match="cannot write the recording"):
        Recorder(tmp_path / "afile" / "x.mcap", eng)
    rec = _write_small_recording(lab1, tmp_path / "ok.mcap")
    (tmp_path / "adir").mkdir()
    for out, text in (
        (tmp_path / "adir", "is a directory"),
        (rec.files[0], "replay writes JSON Lines"),  # not overwritten: no recording is named .jsonl
        (tmp_path / "out.csv", "out.csv: replay writes JSON Lines"),  # it wrote JSON Lines into a .csv
    ):
        r = subprocess.run([str(EXE), "replay", str(rec.files[0]), "-o", str(out)], capture_output=True, text=True, timeout=60)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and text in lines[0], r.stderr


def test_a_file_full_of_channels_is_followed_by_the_next(lab1, tmp_path, monkeypatch):
    """MCAP numbers a file's channels with 16 bits: once a service had seen 65 536 topics (worker
    ids come and go over a shift) the writer's struct.error stopped it. A file takes at most
    MAX_CHANNELS (here 5) and the next one begins; every message is in the files, and they
    replay as recorded."""
    from aislemind.service import _record

    monkeypatch.setattr(_record, "MAX_CHANNELS", 5)
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    base = tmp_path / "many.mcap"
    n = 12
    with Recorder(base, eng) as rec:
        for i in range(n):
            topic = f"aislemind/v1/default/workers/u{i}/pose"
            eng.handle(topic, json.dumps({"timestamp": "2026-12-25T14:00:00Z", "x": 1.8, "y": 13.7}).encode())
    assert rec.failed is None
    assert len(rec.files) >= 3
    assert all(len(mcap_channels(f)) <= 5 for f in rec.files)
    seen = set().union(*(mcap_channels(f) for f in rec.files))
    assert {f"aislemind/v1/default/workers/u{i}/pose" for i in range(n)} <= seen
    res = replay(base)
    assert res.engine.stats.messages_in == eng.stats.messages_in
