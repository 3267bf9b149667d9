"""``serve --foxglove``: a Foxglove WebSocket server (foxglove-sdk) showing the engine live. A
client speaking the Foxglove protocol (``websockets``) sees the advertised channels, gets the
map and graph on subscribing, and the intentions, workers and robots as the engine has them."""

from __future__ import annotations

import asyncio
import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from _service import clear_retained, discover_broker, unique  # noqa: E402
from aislemind._errors import ParameterError  # noqa: E402
from aislemind.service import Engine  # noqa: E402
from aislemind.service._broker import free_port  # noqa: E402
from aislemind.service._foxglove import FoxgloveBridge, parse_host_port  # noqa: E402
from aislemind.service._publish import plan_messages  # noqa: E402
from aislemind.twin import simulate  # noqa: E402
from test_service_engine import DAY0  # noqa: E402

EXE = Path(sys.executable).with_name("aislemind")
CHANNELS = {
    "/map": ("protobuf", "foxglove.Grid"),
    "/graph": ("protobuf", "foxglove.SceneUpdate"),
    "/robots": ("protobuf", "foxglove.SceneUpdate"),
    "/workers": ("protobuf", "foxglove.SceneUpdate"),
    "/aislemind/intention": ("json", "intention"),
    "/aislemind/robots": ("json", "aislemind.foxglove.robots"),
    "/aislemind/workers": ("json", "aislemind.foxglove.workers"),
    "/aislemind/goals": ("json", "aislemind.foxglove.goals"),
}


@pytest.fixture(scope="module")
def lab1():
    return simulate("lab-1")


async def advertised(url: str, timeout: float = 20.0):
    """Connect; return (websocket, {topic: channel}) once every channel of CHANNELS is advertised."""
    end = time.monotonic() + timeout
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"])
            break
        except OSError:
            if time.monotonic() > end:
                raise
            await asyncio.sleep(0.2)
    chans: dict[str, dict] = {}
    info = None
    while not set(CHANNELS) <= set(chans):
        m = json.loads(await asyncio.wait_for(ws.recv(), max(end - time.monotonic(), 0.1)))
        if m["op"] == "serverInfo":
            info = m
        elif m["op"] == "advertise":
            chans.update({c["topic"]: c for c in m["channels"]})
    assert info is not None and info["name"].startswith("aislemind")
    return ws, chans


async def collect(ws, seconds: float) -> dict[int, list[bytes]]:
    """messageData payloads per subscription id for ``seconds``."""
    got: dict[int, list[bytes]] = {}
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        try:
            m = await asyncio.wait_for(ws.recv(), left)
        except TimeoutError:
            break
        if isinstance(m, bytes) and m[0] == 1:  # messageData: op, subscription id, log time, payload
            (sid,) = struct.unpack_from("<I", m, 1)
            got.setdefault(sid, []).append(m[13:])
    return got


def test_foxglove_channels_map_and_live_state(lab1):
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    plan = plan_messages(lab1, start_us=DAY0)
    bridge = FoxgloveBridge(eng, port=0, rate=20.0)

    async def main():
        with bridge:
            ws, chans = await advertised(bridge.url)
            for topic, (enc, schema) in CHANNELS.items():
                assert (chans[topic]["encoding"], chans[topic]["schemaName"]) == (enc, schema), topic
            assert json.loads(chans["/aislemind/intention"]["schema"])["required"]  # the intention JSON Schema
            topics = list(CHANNELS)
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": chans[t]["id"]} for i, t in enumerate(topics)]}))
            static = await collect(ws, 1.0)
            sid = {t: i for i, t in enumerate(topics)}
            # the static channels arrive on subscribing, as the bridge built them
            assert static[sid["/map"]][-1] == bridge._static["/map"][1].encode()
            assert len(static[sid["/map"]][-1]) >= eng.grid.free.size
            assert json.loads(static[sid["/aislemind/goals"]][-1]) == {
                "goals": [{"id": g.id, "x": g.x, "y": g.y} for g in lab1.goals]}
            assert static[sid["/graph"]]
            outs = []
            last_pose = None
            for _, topic, payload in plan.messages:
                if topic.endswith("/truth"):
                    continue
                o = eng.handle(topic, json.dumps(payload).encode())
                if topic.endswith("/pose"):
                    last_pose = payload
                if o is not None:
                    outs.append(o.payload)
                await asyncio.sleep(0)
            live = await collect(ws, 1.5)  # the trailing update shows the last state
            await ws.close()
            return outs, last_pose, live, sid

    outs, last_pose, live, sid = asyncio.run(main())
    got = [json.loads(b) for b in live[sid["/aislemind/intention"]]]
    assert got == outs and len(outs) > 100
    workers = json.loads(live[sid["/aislemind/workers"]][-1])["workers"]
    assert len(workers) == 1
    w = workers[0]
    assert w["id"] == "w1" and (w["x"], w["y"]) == (last_pose["x"], last_pose["y"])
    assert w["state"] == outs[-1]["state"]
    p = outs[-1]["goals"].get(w["state"], outs[-1].get(w["state"]))
    assert w["p"] == p
    robots = json.loads(live[sid["/aislemind/robots"]][-1])["robots"]
    assert sorted(r["id"] for r in robots) == ["twin/mobile", "twin/parked"]
    assert {r["id"]: (r["x"], r["y"]) for r in robots} == {rid: r.xy for rid, r in eng.robots.items()}
    assert live[sid["/workers"]] and live[sid["/robots"]]
    assert eng.taps == []


def test_foxglove_host_port_and_busy_port(lab1):
    assert parse_host_port(None) == ("127.0.0.1", 8765)
    assert parse_host_port("0.0.0.0:9001") == ("0.0.0.0", 9001)
    assert parse_host_port(":9002") == ("127.0.0.1", 9002)
    assert parse_host_port("[::1]:9003") == ("::1", 9003)
    for bad in ("host:port", "h:70000"):
        with pytest.raises(ParameterError):
            parse_host_port(bad)
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    with FoxgloveBridge(eng, port=0) as a:
        with pytest.raises(ParameterError, match="cannot start the server"):
            FoxgloveBridge(eng, port=a.port)


def test_foxglove_cli_serve(lab1, tmp_path):
    """``aislemind serve --foxglove 127.0.0.1:PORT``: a client sees the channels; a taken port is one line."""
    info, emb = discover_broker()
    site = unique("fox")
    port = free_port()
    goals = tmp_path / "goals.yaml"
    goals.write_text("goals:\n" + "".join(f"  - {{id: {g.id}, x: {g.x}, y: {g.y}}}\n" for g in lab1.goals))
    serve = subprocess.Popen(
        [str(EXE), "serve", "--map", "lab", "--goals", str(goals), "--broker", info.url, "--site", site, "--quiet",
         "--manufacturer", site, "--foxglove", f"127.0.0.1:{port}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        async def main():
            ws, chans = await advertised(f"ws://127.0.0.1:{port}", timeout=60)
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": chans["/aislemind/goals"]["id"]}]}))
            got = await collect(ws, 1.0)
            await ws.close()
            return got

        got = asyncio.run(main())
        assert [g["id"] for g in json.loads(got[7][-1])["goals"]] == [g.id for g in lab1.goals]
        busy = subprocess.run([str(EXE), "serve", "--map", "lab", "--broker", info.url, "--site", site + "b", "--quiet",
                               "--foxglove", f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=120)
        lines = busy.stderr.strip().splitlines()
        assert busy.returncode == 2 and lines[-1].startswith("aislemind: error: --foxglove 127.0.0.1:") and "Traceback" not in busy.stderr
        serve.send_signal(signal.SIGTERM)
        assert serve.wait(30) == 0
        assert f"Foxglove on ws://127.0.0.1:{port}" in serve.stderr.read()
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.wait(10)
        clear_retained(info.host, info.port, [f"aislemind/v1/{site}/service", f"aislemind/v1/{site}b/service"])
        if emb is not None:
            emb.stop()


def test_foxglove_replay_paced(lab1, tmp_path):
    """``aislemind replay REC --foxglove HOST:PORT --speed 2``: a recording shown live again; a
    Foxglove client receives the replayed intentions (those ``replay -o`` writes)."""
    from aislemind.service._record import Recorder

    class Clock:  # the twin run's own time as the engine's clock: log times 10 s apart, not 0.1 s
        t = 0.0

        def __call__(self):
            return self.t

    clock = Clock()
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals, clock=clock)
    plan = plan_messages(lab1, start_us=DAY0)
    with Recorder(tmp_path / "r.mcap", eng, max_bytes=10_000_000):
        for t, topic, payload in plan.messages:
            if t > 6.0:
                break
            clock.t = 1000.0 + t
            eng.handle(topic, json.dumps(payload).encode())
    port = free_port()
    out = tmp_path / "i.jsonl"
    proc = subprocess.Popen([str(EXE), "replay", str(tmp_path / "r-0001.mcap"), "--foxglove", f"127.0.0.1:{port}",
                             "--speed", "1", "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        async def main():
            ws, chans = await advertised(f"ws://127.0.0.1:{port}", timeout=60)
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 1, "channelId": chans["/aislemind/intention"]["id"]},
                {"id": 2, "channelId": chans["/aislemind/workers"]["id"]}]}))
            got: dict[int, list[bytes]] = {}
            try:
                while True:
                    m = await asyncio.wait_for(ws.recv(), 20)
                    if isinstance(m, bytes) and m[0] == 1:
                        (sid,) = struct.unpack_from("<I", m, 1)
                        got.setdefault(sid, []).append(m[13:])
            except (websockets.ConnectionClosed, TimeoutError):
                pass
            return got

        got = asyncio.run(main())
        assert proc.wait(60) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    replayed = [json.loads(line) for line in out.read_text().splitlines()]
    seen = [json.loads(b) for b in got[1]]
    assert len(seen) >= 10 and len(replayed) >= len(seen)
    # the client joined during the replay: what it saw is the tail of the replay, message for message
    assert [(a["poseTimestamp"], a["goals"]) for a in seen] == [(a["poseTimestamp"], a["goals"]) for a in replayed[-len(seen):]]
    assert json.loads(got[2][-1])["workers"][0]["state"] == replayed[-1]["state"]


def test_a_crowd_subscribing_at_once_gets_the_map_once_each_not_once_per_client(lab1):
    """40 clients subscribe to /map together. Each send of a static channel reaches every client
    subscribed, so answering each subscription with a send gave every client up to 40 maps (N²
    in all: 500 clients took the service to 10 GB). Now a burst is answered once, and once more
    for the late ones: every client has the map, and none has more than 3."""
    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    bridge = FoxgloveBridge(eng, port=0)
    n = 40

    async def one():
        ws, chans = await advertised(bridge.url)
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": chans["/map"]["id"]}]}))
        return ws

    async def main():
        with bridge:
            clients = await asyncio.gather(*[one() for _ in range(n)])
            got = await asyncio.gather(*[collect(ws, 3.0) for ws in clients])
            for ws in clients:
                await ws.close()
            return [len(g.get(3, [])) for g in got], got[0][3][-1]

    counts, last = asyncio.run(main())
    assert last == bridge._static["/map"][1].encode()
    assert min(counts) >= 1, counts
    assert max(counts) <= 3, counts


def test_a_subscription_answered_while_the_goals_change_never_leaves_the_old_goals_last(lab1):
    """A subscription's send of /aislemind/goals runs on the server's (or a timer's) thread. It
    took the goals in force, and when the goal set changed before it logged them, the old set
    reached the clients after the new one: they showed stale goals until the next change. Now
    the send and a new set's build and send are one after the other."""
    import threading

    from aislemind.graph import Goal

    eng = Engine(lab1.scenario.floorplan.grid, lab1.goals)
    bridge = FoxgloveBridge(eng, port=0)

    class Gate:
        """A channel whose first message waits until released; records what it was given."""

        def __init__(self) -> None:
            self.sent: list[dict] = []
            self.entered, self.release = threading.Event(), threading.Event()

        def log(self, msg) -> None:
            if not self.entered.is_set():
                self.entered.set()
                assert self.release.wait(10)
            self.sent.append(msg)

    with bridge:
        gate = Gate()
        bridge.goals_json = gate
        bridge._build_static()  # the goals channel is the gate from now on
        old = sorted(g["id"] for g in bridge._static["/aislemind/goals"][1]["goals"])
        subscriber = threading.Thread(target=bridge._send_static, args=("/aislemind/goals",))
        subscriber.start()
        assert gate.entered.wait(10)  # it holds the old set, and has not logged it yet
        moved = Goal("late", lab1.goals[0].x, lab1.goals[0].y)
        eng.goals = {moved.id: moved}
        changer = threading.Thread(target=bridge.on_goals, args=((moved,),))
        changer.start()
        changer.join(0.5)  # without the lock it logs the new set now, before the old one
        gate.release.set()
        subscriber.join(10)
        changer.join(10)
    assert [sorted(g["id"] for g in m["goals"]) for m in gate.sent] == [old, ["late"]]
