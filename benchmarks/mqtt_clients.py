"""MQTT client libraries for the service: RATE messages/s in and as many out, CPU and latency.

A source process publishes pose-sized messages (QoS 0) at RATE/s with their send time in the
payload; the client under test (its own process) receives each and publishes an
intention-sized reply; a sink process receives the replies and measures the latency from the
source's send to the sink's receipt. Reported: the client process's CPU per message (in + out),
latency p50/p99 and losses. Variants:

- ``aiomqtt``: aiomqtt's message iterator, one ``await publish`` per reply (the service before);
- ``aiomqtt-drain``: aiomqtt, every message already queued taken at once, replies published
  with paho's non-blocking publish (no await per message);
- ``paho-thread``: paho-mqtt 2.x with its network thread (``loop_start``), reply from the callback;
- ``paho-async``: paho-mqtt 2.x driven by the service's own asyncio reader and writer
  (:class:`aislemind.service._wire.WireClient`): every packet in a 64 KiB read parsed at once,
  the replies written with one ``send`` per loop turn.

    .venv/bin/python benchmarks/mqtt_clients.py --rate 5000 --seconds 6
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import socket
import sys
import time
import uuid

import numpy as np

REPLY = b"x" * 420  # an intention is 300-600 bytes


def _client(cid):
    import paho.mqtt.client as mqtt

    c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=cid)
    c.max_queued_messages_set(0)
    return c


def source(host, port, topic, rate, seconds, ready, go, out):
    c = _client(f"src-{uuid.uuid4().hex[:6]}")
    c.connect(host, port)
    c.socket().setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    c.loop_start()
    ready.set()
    go.wait()
    n = int(rate * seconds)
    t0 = time.perf_counter()
    for i in range(n):
        d = t0 + i / rate - time.perf_counter()
        if d > 0:
            time.sleep(d)
        c.publish(f"{topic}/w{i % 500}/pose", json.dumps({"t": time.time(), "i": i, "x": 12.3456789, "y": 45.678901, "theta": 1.5707963}))
    time.sleep(1.0)
    c.loop_stop()
    c.disconnect()
    out.put(n)


def sink(host, port, topic, ready, stop, out):
    lat = []

    def on_message(c, u, m):
        now = time.time()
        lat.append(now - float(m.payload[: m.payload.index(b" ")]))

    c = _client(f"sink-{uuid.uuid4().hex[:6]}")
    c.on_message = on_message
    c.connect(host, port)
    c.socket().setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    c.subscribe(f"{topic}/+/reply")
    c.loop_start()
    time.sleep(0.5)
    ready.set()
    stop.wait()
    c.loop_stop()
    out.put(lat)


def _reply(payload: bytes) -> bytes:
    d = json.loads(payload)
    return repr(d["t"]).encode() + b" " + REPLY


def under_test(kind, host, port, topic, ready, stop, out):
    import psutil

    proc = psutil.Process()
    n = [0]
    if kind == "paho-thread":
        c = _client(f"ut-{uuid.uuid4().hex[:6]}")

        def on_message(cl, u, m):
            n[0] += 1
            cl.publish(m.topic[:-4] + "reply", _reply(m.payload))

        c.on_message = on_message
        c.connect(host, port)
        c.socket().setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        c.subscribe(f"{topic}/+/pose")
        c.loop_start()
        time.sleep(0.5)
        ready.set()
        cpu0 = proc.cpu_times()
        stop.wait()
        cpu1 = proc.cpu_times()
        c.loop_stop()
    else:
        import asyncio

        async def main():
            if kind == "paho-async":
                from aislemind.service._wire import WireClient

                c = WireClient(host, port, client_id=f"ut-{uuid.uuid4().hex[:6]}")
                await c.connect()
                await c.subscribe([(f"{topic}/+/pose", 0)])
                ready.set()
                cpu0 = proc.cpu_times()

                async def consume():
                    while True:
                        for m in await c.next_batch():
                            n[0] += 1
                            c.publish_nowait(m.topic[:-4] + "reply", _reply(m.payload))

                task = asyncio.create_task(consume())
                while not stop.is_set():
                    await asyncio.sleep(0.1)
                cpu1 = proc.cpu_times()
                task.cancel()
                await c.disconnect()
                return cpu0, cpu1
            import aiomqtt

            async with aiomqtt.Client(host, port, identifier=f"ut-{uuid.uuid4().hex[:6]}",
                                      socket_options=((socket.IPPROTO_TCP, socket.TCP_NODELAY, 1),)) as c:
                await c.subscribe(f"{topic}/+/pose")
                ready.set()
                cpu0 = proc.cpu_times()
                queue = c._queue

                async def consume():
                    async for first in c.messages:
                        m = first
                        while True:
                            n[0] += 1
                            t = m.topic.value[:-4] + "reply"
                            if kind == "aiomqtt":
                                await c.publish(t, _reply(bytes(m.payload)))
                            else:
                                c._client.publish(t, _reply(bytes(m.payload)))
                            if kind == "aiomqtt":
                                break
                            try:
                                m = queue.get_nowait()
                            except asyncio.QueueEmpty:
                                break

                task = asyncio.create_task(consume())
                while not stop.is_set():
                    await asyncio.sleep(0.1)
                cpu1 = proc.cpu_times()
                task.cancel()
                return cpu0, cpu1

        cpu0, cpu1 = asyncio.run(main())
    out.put((n[0], cpu1.user + cpu1.system - cpu0.user - cpu0.system))


def measure(kind, host, port, rate, seconds):
    ctx = mp.get_context("spawn")
    topic = f"mqttbench{uuid.uuid4().hex[:8]}"
    q_src, q_sink, q_ut = ctx.Queue(), ctx.Queue(), ctx.Queue()
    r1, r2, r3, go, stop = ctx.Event(), ctx.Event(), ctx.Event(), ctx.Event(), ctx.Event()
    ps = [ctx.Process(target=sink, args=(host, port, topic, r1, stop, q_sink)),
          ctx.Process(target=under_test, args=(kind, host, port, topic, r2, stop, q_ut)),
          ctx.Process(target=source, args=(host, port, topic, rate, seconds, r3, go, q_src))]
    for p in ps:
        p.start()
    for r in (r1, r2, r3):
        r.wait(30)
    go.set()
    n_sent = q_src.get(timeout=seconds + 60)
    stop.set()
    lat = np.array(q_sink.get(timeout=30)) * 1e3
    n_in, cpu = q_ut.get(timeout=30)
    for p in ps:
        p.join(10)
    return {"client": kind, "sent": n_sent, "received": n_in, "replies": len(lat),
            "cpu_us_per_msg": cpu / max(1, n_in) * 1e6, "cpu_share": cpu / seconds,
            "p50_ms": float(np.percentile(lat, 50)) if len(lat) else float("nan"),
            "p99_ms": float(np.percentile(lat, 99)) if len(lat) else float("nan")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=5000)
    ap.add_argument("--seconds", type=float, default=6)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=1883)
    ap.add_argument("--clients", nargs="+", default=["aiomqtt", "aiomqtt-drain", "paho-thread", "paho-async"])
    args = ap.parse_args(argv)
    print("| client | sent | received | replies | CPU µs/msg (in+out) | CPU share | p50 ms | p99 ms |")
    print("|---|---|---|---|---|---|---|---|")
    for k in args.clients:
        r = measure(k, args.host, args.port, args.rate, args.seconds)
        print(f"| {r['client']} | {r['sent']} | {r['received']} | {r['replies']} | {r['cpu_us_per_msg']:.1f} | "
              f"{r['cpu_share']:.2f} | {r['p50_ms']:.2f} | {r['p99_ms']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
