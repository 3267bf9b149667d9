"""The live service on a real broker: Mosquitto (AISLEMIND_TEST_MQTT, or 127.0.0.1:1883), else
the embedded amqtt broker (see ``tests/_service.py``; the skip reason of
``test_service_broker_is_mosquitto`` says which ran)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _service import (
    Mosquitto,
    Probe,
    ServiceThread,
    clear_retained,
    discover_broker,
    intentions,
    publish_lab1,
    unique,
    wait_health,
)
from aislemind.service import Engine, EngineConfig, shard_of
from aislemind.service._publish import plan_messages
from aislemind.service._schemas import load_schema, validator
from aislemind.twin import simulate
from test_service_engine import DAY0, MALFORMED, assert_same, reference

EXE = Path(sys.executable).with_name("aislemind")


@pytest.fixture(scope="session")
def broker():
    info, emb = discover_broker()  # conftest.py's summary says when it is the embedded one
    yield info
    if emb is not None:
        emb.stop()


@pytest.fixture(scope="module")
def lab1():
    return simulate("lab-1")


@pytest.fixture(scope="module")
def plan(lab1):
    return plan_messages(lab1, start_us=DAY0, site="SITE")


def test_service_broker_is_mosquitto(broker):
    if broker.kind != "mosquitto":
        pytest.skip(broker.note)
    assert broker.port > 0


def send_plan(probe: Probe, plan, site: str, worker: str = "w1", poses_only: bool = False, start: int = 0, stop: int | None = None) -> int:
    """Publish the plan's robot and pose messages for ``site`` / ``worker``; returns poses sent."""
    n = 0
    for _, topic, payload in plan.messages[start:stop]:
        if topic.endswith("/truth") or (poses_only and not topic.endswith("/pose")):
            continue
        if topic.endswith("/pose"):
            topic = f"aislemind/v1/{site}/workers/{worker}/pose"
            n += 1
        elif topic.endswith("/connection"):
            continue
        else:
            topic = topic.replace("uagv/v2/twin/", f"uagv/v2/{site}/")
        probe.publish(topic, payload)
    return n


def test_service_end_to_end_publish_serve_equals_offline(broker, lab1, tmp_path):
    """``aislemind publish lab-1`` and ``aislemind serve`` (two processes) on the broker:
    the intentions equal the offline estimates on the same poses and robot frames; every
    message we publish validates against our schemas; OFFLINE on a clean stop."""
    site = unique("e2e")
    url = broker.url
    goals = tmp_path / "goals.yaml"
    goals.write_text("goals:\n" + "".join(f"  - {{id: {g.id}, x: {g.x}, y: {g.y}}}\n" for g in lab1.goals))
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/#"])
    # --manufacturer: only this run's robots, not those of a run of the suite beside this one
    serve = subprocess.Popen(
        [str(EXE), "serve", "--map", "lab", "--goals", str(goals), "--broker", url, "--site", site, "--map-id", "lab",
         "--stats-interval", "0.5", "--quiet", "--manufacturer", site],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        validator(load_schema("service")).validate(wait_health(probe, site, "ONLINE"))
        pub = publish_lab1(url, site)
        assert pub.returncode == 0, pub.stderr
        ref = reference(lab1)
        got = intentions(probe, len(ref))
        assert_same(got, ref)
        v = validator(load_schema("intention"))
        for a in got:
            v.validate(a)
            assert a["workerId"] == "w1" and a["mapId"] == "lab"
        assert [a["headerId"] for a in got] == list(range(1, len(got) + 1))
        paths = [a for a in got if a["predictedPath"]]
        assert paths and all(a["predictedPath"][-1] == {"x": g.x, "y": g.y} for a in paths for g in lab1.goals if g.id == a["state"])
        _, p, _ = probe.wait_for(lambda t, p, r: t.endswith("/service/stats") and json.loads(p)["messagesIn"].get("pose", 0) == len(lab1))
        stats = json.loads(p)
        validator(load_schema("stats")).validate(stats)
        assert stats["rejected"] == {} and stats["intentionsOut"] == len(ref) and stats["robots"] == 2
        serve.send_signal(signal.SIGTERM)
        assert serve.wait(20) == 0
        assert wait_health(probe, site, "OFFLINE")["state"] == "OFFLINE"
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.wait(10)
        probe.close()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service"]
                       + [f"uagv/v2/{site}/{r}/connection" for r in ("parked", "mobile")])


def test_service_last_will_when_killed(broker, tmp_path):
    site = unique("will")
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/service"])
    serve = subprocess.Popen([str(EXE), "serve", "--map", "lab", "--broker", broker.url, "--site", site, "--quiet"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_health(probe, site, "ONLINE")
        serve.kill()
        serve.wait(10)
        assert wait_health(probe, site, "CONNECTIONBROKEN", timeout=30)["state"] == "CONNECTIONBROKEN"
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.wait(10)
        probe.close()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service"])


def test_service_live_goals_and_malformed_over_mqtt(broker, lab1, plan):
    """Retained goals add and remove a goal for the workers; the reserved ids are refused;
    every malformed class is counted and the worker's intentions stay those of the offline
    estimator on the good poses."""
    site = unique("goals")
    # only this test's robots (send_plan publishes them as manufacturer ``site``): a run of the
    # suite beside this one on the same broker must not put its robots in our fleet
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site, map_id="lab", manufacturers=(site,)))
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/#"])
    goal_topic = f"aislemind/v1/{site}/goals"
    # a retained goal already on the broker before the service starts
    probe.publish(f"{goal_topic}/R113", {"x": 18.5, "y": 6.0}, qos=1, retain=True)
    svc = ServiceThread(eng, broker.host, broker.port, stats_interval=0.2)
    try:
        wait_health(probe, site, "ONLINE")
        probe.wait_for(lambda t, p, r: t.endswith("/stats") and "R113" in json.loads(p)["goals"])
        probe.publish(f"{goal_topic}/unknown", {"x": 1.5, "y": 1.4}, qos=1, retain=True)
        probe.publish(f"{goal_topic}/irrational", {"x": 1.5, "y": 1.4}, qos=1)
        pose_topic = f"aislemind/v1/{site}/workers/w1/pose"
        sent = send_plan(probe, plan, site)
        for _reason, bad in MALFORMED:
            probe.publish(pose_topic, bad)
        # the offline estimator with the same goal added before the first pose
        from aislemind.estimation import Estimator
        from aislemind.graph import Goal, build_graph

        g3 = build_graph(lab1.scenario.floorplan.grid, lab1.goals, node_spacing=1.0)
        est = Estimator(g3.with_goals([*lab1.goals, Goal("R113", 18.5, 6.0)]))
        ref, frame = [], -2
        for t, (x, y), th in zip(lab1.t, lab1.xy, lab1.theta):
            k = lab1.robots.frame_index(float(t))
            rob = None
            if k != frame:
                frame, rob = k, lab1.robots.at(float(t))
            e = est.update(float(t), float(x), float(y), float(th), rob)
            if e is not None:
                ref.append(e)
        got = intentions(probe, len(ref))
        assert set(got[0]["goals"]) == {"R117", "R17", "R108", "R113"}
        assert_same(got, ref)
        probe.publish(f"{goal_topic}/R113", b"", qos=1, retain=True)
        probe.wait_for(lambda t, p, r: t.endswith("/stats") and "R113" not in json.loads(p)["goals"])
        probe.publish(pose_topic, {"timestamp": "2026-12-15T00:01:00Z", "x": 1.5, "y": 1.4, "theta": 0.0})
        probe.publish(pose_topic, {"timestamp": "2026-12-15T00:01:00.600Z", "x": 1.6, "y": 1.4, "theta": 0.0})
        last = intentions(probe, 1, timeout=30)
        # up to the last pose's intention: the stats below count every pose only once it is handled
        while last[-1]["poseTimestamp"] != "2026-12-15T00:01:00.600Z":
            last = intentions(probe, 1)
        assert set(last[-1]["goals"]) == {"R117", "R17", "R108"}
        stats = svc.call(lambda: eng.stats_payload())
        expect = {}
        for reason, _ in MALFORMED:
            expect[reason] = expect.get(reason, 0) + 1
        expect["reserved_goal_id"] = 2
        assert stats["rejected"] == expect
        assert stats["messagesIn"]["pose"] == sent + len(MALFORMED) + 2 and stats["errors"] == 0
    finally:
        svc.stop()
        probe.close()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service", f"{goal_topic}/R113", f"{goal_topic}/unknown"])
    assert svc.error is None


def test_service_two_shards_estimate_each_worker_once(broker, lab1, plan):
    site = unique("shard")
    grid = lab1.scenario.floorplan.grid
    engines = [Engine(grid, lab1.goals, config=EngineConfig(site=site, shard=(i, 2))) for i in (1, 2)]
    probe = Probe(broker.host, broker.port, [f"aislemind/v1/{site}/#"])
    svcs = [ServiceThread(e, broker.host, broker.port, stats_interval=0.5) for e in engines]
    workers = [f"w{k}" for k in range(8)]
    assert {shard_of(w, 2) for w in workers} == {1, 2}
    try:
        for _ in svcs:
            wait_health(probe, site, "ONLINE")
        # the first 60 poses of lab-1 for every worker, interleaved, robots once
        poses = [m for m in plan.messages if m[1].endswith("/pose")][:60]
        for _, _, payload in poses:
            for w in workers:
                probe.publish(f"aislemind/v1/{site}/workers/{w}/pose", payload)
        ref = reference(lab1, [(t, p["x"], p["y"], p["theta"]) for t, _, p in poses])
        got = intentions(probe, len(ref) * len(workers))
        by_worker = {w: [a for a in got if a["workerId"] == w] for w in workers}
        for w in workers:
            assert [a["headerId"] for a in by_worker[w]] == list(range(1, len(ref) + 1))  # once, in order
            assert_same(by_worker[w], ref)
        owned = [set(svc.call(lambda e=e: list(e.workers))) for svc, e in zip(svcs, engines)]
        assert owned[0] | owned[1] == set(workers) and not owned[0] & owned[1]
        assert all(shard_of(w, 2) == i + 1 for i in range(2) for w in owned[i])
    finally:
        for s in svcs:
            s.stop()
        probe.close()
        clear_retained(broker.host, broker.port, [f"aislemind/v1/{site}/service"])


def test_service_broker_restart_keeps_beliefs(lab1, plan):
    """A Mosquitto process of our own stops mid-shift and comes back on the same port: the
    service reconnects, resubscribes and goes on with every belief (the intentions over the
    whole run equal the offline estimates)."""
    mq = Mosquitto()
    if mq.exe is None:
        pytest.skip("no mosquitto binary on this machine: the broker-restart test needs a broker process it can stop")
    site = unique("restart")
    mq.start()
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site=site))
    svc = ServiceThread(eng, "127.0.0.1", mq.port, stats_interval=0.5)
    probe = None
    try:
        probe = Probe("127.0.0.1", mq.port, [f"aislemind/v1/{site}/#"])
        wait_health(probe, site, "ONLINE")
        half = len(plan.messages) // 2
        send_plan(probe, plan, site, stop=half)
        ref = reference(lab1)
        n_first = sum(1 for e in ref if e.t <= plan.messages[half - 1][0])
        first = intentions(probe, n_first)
        probe.close()
        probe = None
        mq.stop()
        deadline = time.monotonic() + 10
        while svc.call(lambda: svc.service.connected.is_set()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not svc.call(lambda: svc.service.connected.is_set())
        mq.start()
        probe = Probe("127.0.0.1", mq.port, [f"aislemind/v1/{site}/#"])
        wait_health(probe, site, "ONLINE", timeout=30)
        send_plan(probe, plan, site, start=half)
        second = intentions(probe, len(ref) - n_first)
        assert_same(first + second, ref)
        assert svc.service.reconnects >= 1 and svc.service.connections == 2
        assert len(eng.workers) == 1
    finally:
        svc.stop()
        if probe is not None:
            probe.close()
        mq.stop()
    assert svc.error is None


def test_service_tls_and_password(lab1, plan, tmp_path, monkeypatch):
    """mqtts:// with a CA file and a username, the password from AISLEMIND_MQTT_PASSWORD, on a
    Mosquitto of our own that refuses anonymous clients; a wrong password only retries."""
    import shutil

    import paho.mqtt.client as mqtt

    from aislemind.service._mqtt import BrokerSettings

    mq = Mosquitto()
    if mq.exe is None or not shutil.which("openssl") or not shutil.which("mosquitto_passwd"):
        pytest.skip("needs mosquitto, mosquitto_passwd and openssl")
    crt, key, pw = tmp_path / "server.crt", tmp_path / "server.key", tmp_path / "pw"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=127.0.0.1",
                    "-addext", "subjectAltName=IP:127.0.0.1", "-keyout", str(key), "-out", str(crt)],
                   check=True, capture_output=True)
    subprocess.run(["mosquitto_passwd", "-b", "-c", str(pw), "svc", "s3cret"], check=True, capture_output=True)
    conf = tmp_path / "mosquitto.conf"
    import getpass

    # as root, mosquitto would switch to its own user, who cannot read pytest's tmp_path: stay us
    conf.write_text(f"user {getpass.getuser()}\nlistener {mq.port} 127.0.0.1\ncafile {crt}\ncertfile {crt}\nkeyfile {key}\n"
                    f"allow_anonymous false\npassword_file {pw}\n")
    mq.start(str(conf))
    svcs = []
    try:
        monkeypatch.setenv("AISLEMIND_MQTT_PASSWORD", "wrong")
        bad = BrokerSettings.from_url(f"mqtts://127.0.0.1:{mq.port}", username="svc", ca_file=str(crt))
        monkeypatch.setenv("AISLEMIND_MQTT_PASSWORD", "s3cret")
        good = BrokerSettings.from_url(f"mqtts://127.0.0.1:{mq.port}", username="svc", ca_file=str(crt))
        assert good.tls and good.password == "s3cret" and bad.password == "wrong"
        eng_bad = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site="tlsbad"))
        svcs.append(ServiceThread(eng_bad, "", 0, settings=bad))
        eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site="tls"))
        svcs.append(ServiceThread(eng, "", 0, settings=good))
        q: list = []
        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=unique("tlsprobe-"))
        c.tls_set(ca_certs=str(crt))
        c.username_pw_set("svc", "s3cret")
        c.on_message = lambda cl, u, m: q.append((m.topic, bytes(m.payload)))
        c.connect("127.0.0.1", mq.port)
        c.loop_start()
        c.subscribe("aislemind/v1/#", qos=1)
        deadline = time.monotonic() + 30
        while not any(t == "aislemind/v1/tls/service" and b"ONLINE" in p for t, p in q) and time.monotonic() < deadline:
            time.sleep(0.05)
        for _, topic, payload in plan.messages[:120]:
            if topic.endswith("/pose"):
                c.publish("aislemind/v1/tls/workers/w1/pose", json.dumps(payload)).wait_for_publish(5)
        while not any(t.endswith("/intention") for t, _ in q) and time.monotonic() < deadline:
            time.sleep(0.05)
        c.loop_stop()
        c.disconnect()
        assert any(t == "aislemind/v1/tls/service" and b"ONLINE" in p for t, p in q)
        assert any(t == "aislemind/v1/tls/workers/w1/intention" for t, _ in q)
        assert not any(t.startswith("aislemind/v1/tlsbad/") for t, _ in q)
        assert svcs[0].service.connections == 0 and svcs[0].service.reconnects >= 1
    finally:
        for s in svcs:
            s.stop()
        mq.stop()
    assert all(s.error is None for s in svcs)


def test_service_embedded_broker_end_to_end(lab1, plan):
    """``serve`` without ``--broker``: the embedded amqtt broker carries poses in and intentions out."""
    import asyncio

    from aislemind.service import Service, embedded_broker
    from aislemind.service._mqtt import BrokerSettings, make_client

    async def main() -> list[dict]:
        async with embedded_broker(port=None) as port:
            b = BrokerSettings(port=port)
            eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, config=EngineConfig(site="emb"))
            svc = Service(eng, b, stats_interval=1.0)
            stop = asyncio.Event()
            task = asyncio.create_task(svc.run(stop))
            got: list[dict] = []
            async with make_client(b) as c:
                await c.subscribe("aislemind/v1/emb/#")
                async for m in c.messages:
                    if m.topic.value == "aislemind/v1/emb/service" and json.loads(m.payload)["state"] == "ONLINE":
                        break
                poses = [p for _, t, p in plan.messages if t.endswith("/pose")][:40]
                for p in poses:
                    await c.publish("aislemind/v1/emb/workers/w1/pose", json.dumps(p))
                async with asyncio.timeout(30):
                    async for m in c.messages:
                        if m.topic.value.endswith("/intention"):
                            got.append(json.loads(m.payload))
                            if len(got) == 3:
                                break
            stop.set()
            await asyncio.wait_for(task, 10)
            return got

    got = asyncio.run(main())
    assert [a["headerId"] for a in got] == [1, 2, 3]
    v = validator(load_schema("intention"))
    for a in got:
        v.validate(a)


def test_service_live_demo_runs_on_the_embedded_broker():
    from _cli import run

    proc = run("live-demo", "lab-1", "--speed", "0", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "embedded MQTT broker" in proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("live-demo lab-1: 564 poses in, ")
    assert int(last.split(", ")[1].split()[0]) > 150  # intentions out (~220 on lab-1 since min_step)


def test_serve_quiet_prints_only_the_addresses_it_serves_on(tmp_path):
    """``serve --quiet`` on the embedded broker: no start lines, only the broker's address
    (a user needs it to connect); without --quiet the start lines are there."""
    from _cli import run

    rec = tmp_path / "rec.mcap"
    loud = run("serve", "--map", "lab", "--duration", "0.5", "--record", rec, timeout=120)
    quiet = run("serve", "--map", "lab", "--duration", "0.5", "--record", rec, "--quiet", timeout=120)
    assert loud.returncode == quiet.returncode == 0, loud.stderr + quiet.stderr
    assert "serving site" in loud.stderr and "recording to" in loud.stderr
    lines = quiet.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aislemind: embedded MQTT broker on mqtt://127.0.0.1:"), quiet.stderr
    assert quiet.stdout.startswith("serve: 0 messages in")


def test_service_cli_errors():
    from _cli import assert_one_line_error, run

    assert_one_line_error(run("serve", "--map", "lab", "--broker", "http://x"), "--broker must be mqtt://")
    assert_one_line_error(run("serve", "--map", "lab", "--shard", "3/2", "--broker", "mqtt://127.0.0.1:1"), "--shard")
    assert_one_line_error(run("serve", "--map", "lab", "--site", "a/b", "--broker", "mqtt://127.0.0.1:1"), "--site")
    assert_one_line_error(run("publish", "lab-1", "--speed", "-1", "--broker", "mqtt://127.0.0.1:1"), "--speed")
    assert_one_line_error(run("publish", "lab-1", "--start", "noon", "--broker", "mqtt://127.0.0.1:1"), "--start")
    assert_one_line_error(run("live-demo", "--speed", "-2"), "--speed")
    # a broker nobody runs: one line, not aiomqtt's traceback; topic levels checked as serve checks them
    assert_one_line_error(run("publish", "lab-1", "--speed", "0", "--broker", "mqtt://127.0.0.1:1"),
                          r"--broker mqtt://127.0.0.1:1: cannot reach the broker \(\[Errno 111\] Connection refused\)")
    demo = run("live-demo", "lab-1", "--http", "off", "--broker", "mqtt://127.0.0.1:1", timeout=120)
    assert demo.returncode == 2 and "Traceback" not in demo.stderr
    assert demo.stderr.strip().splitlines()[-1].startswith("aislemind: error: --broker mqtt://127.0.0.1:1: cannot reach the broker")
    assert_one_line_error(run("publish", "lab-1", "--site", "#", "--broker", "mqtt://127.0.0.1:1"), "--site must be one topic level")
    assert_one_line_error(run("publish", "lab-1", "--site", "a/b", "--broker", "mqtt://127.0.0.1:1"), "--site must be one topic level")
    assert_one_line_error(run("serve", "--map", "lab", "--site", "a\tb", "--broker", "mqtt://127.0.0.1:1"), "printable characters")

