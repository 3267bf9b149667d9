"""Helpers for the live-service tests: which broker, a probe client, a service in a thread.

The broker: ``AISLEMIND_TEST_MQTT`` (``mqtt://HOST:PORT``, what ``.ci/run`` passes), else a
Mosquitto at 127.0.0.1:1883 when one listens, else an embedded amqtt broker started for the
session (the test summary says so: ``test_service_broker_is_mosquitto`` is skipped with the
reason, and a line is added to the terminal summary). ``AISLEMIND_TEST_MQTT=embedded`` forces
the embedded broker.
"""

from __future__ import annotations

import asyncio
import json
import os
import queue
import shutil
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from urllib.parse import urlsplit

import paho.mqtt.client as mqtt

from aislemind.service._broker import free_port, port_in_use

ENV = "AISLEMIND_TEST_MQTT"


class BrokerInfo:
    def __init__(self, host: str, port: int, kind: str, note: str) -> None:
        self.host, self.port, self.kind, self.note = host, port, kind, note

    @property
    def url(self) -> str:
        return f"mqtt://{self.host}:{self.port}"


class _EmbeddedThread:
    """An amqtt broker on its own loop in a daemon thread."""

    def __init__(self) -> None:
        self.port = free_port()
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)
        self.thread.start()
        if not self._ready.wait(20):
            raise RuntimeError("embedded broker did not start")

    async def _main(self) -> None:
        from aislemind.service._broker import embedded_broker

        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        async with embedded_broker(self.port):
            self._ready.set()
            await self._stop.wait()

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(10)


def discover_broker() -> tuple[BrokerInfo, _EmbeddedThread | None]:
    url = os.environ.get(ENV)
    if url == "embedded":  # force the fallback (to test it on a machine with Mosquitto)
        emb = _EmbeddedThread()
        return BrokerInfo("127.0.0.1", emb.port, "embedded", embedded_note() or ""), emb
    if url:
        p = urlsplit(url)
        return BrokerInfo(p.hostname or "127.0.0.1", p.port or 1883, "mosquitto", f"{ENV}={url}"), None
    if port_in_use("127.0.0.1", 1883):
        return BrokerInfo("127.0.0.1", 1883, "mosquitto", "the MQTT broker at 127.0.0.1:1883"), None
    emb = _EmbeddedThread()
    return BrokerInfo("127.0.0.1", emb.port, "embedded", embedded_note() or ""), emb


def embedded_note() -> str | None:
    """What the test summary says when the service tests run on the embedded broker (None when
    :func:`discover_broker` finds a real one); nothing is started."""
    url = os.environ.get(ENV)
    if url == "embedded":
        return f"{ENV}=embedded: the service tests ran on the embedded amqtt broker"
    if url or port_in_use("127.0.0.1", 1883):
        return None
    return f"no Mosquitto ({ENV} unset, nothing on 127.0.0.1:1883): the service tests ran on the embedded amqtt broker"


def unique(prefix: str = "t") -> str:
    return f"{prefix}{uuid.uuid4().hex[:10]}"


class Probe:
    """A synchronous test client (paho, network thread): subscribe, publish, wait for messages."""

    def __init__(self, host: str, port: int, subscriptions: list[str] = (), client_id: str | None = None) -> None:
        self.q: queue.Queue[tuple[str, bytes, bool]] = queue.Queue()
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=client_id or unique("probe-"))
        self.c.on_message = lambda c, u, m: self.q.put((m.topic, bytes(m.payload), bool(m.retain)))
        subscribed = threading.Event()
        self.c.on_subscribe = lambda *a: subscribed.set()
        self.c.connect(host, port, keepalive=30)
        self.c.loop_start()
        for s in subscriptions:
            subscribed.clear()
            self.c.subscribe(s, qos=1)
            if not subscribed.wait(10):
                raise RuntimeError(f"no SUBACK for {s}")

    def publish(self, topic: str, payload: bytes | str | dict, qos: int = 0, retain: bool = False) -> None:
        if isinstance(payload, dict):
            payload = json.dumps(payload)
        info = self.c.publish(topic, payload, qos=qos, retain=retain)
        info.wait_for_publish(10)

    def wait_for(self, pred, timeout: float = 30.0) -> tuple[str, bytes, bool]:
        """The first message (topic, payload, retained) for which ``pred`` holds; others are dropped."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError("no matching message")
            try:
                msg = self.q.get(timeout=left)
            except queue.Empty:
                raise TimeoutError("no matching message") from None
            if pred(*msg):
                return msg

    def drain(self) -> list[tuple[str, bytes, bool]]:
        out = []
        while True:
            try:
                out.append(self.q.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        self.c.loop_stop()
        self.c.disconnect()


def wait_health(probe: Probe, site: str, state: str = "ONLINE", timeout: float = 60.0) -> dict:
    topic = f"aislemind/v1/{site}/service"
    _, payload, _ = probe.wait_for(lambda t, p, r: t == topic and p and json.loads(p)["state"] == state, timeout)
    return json.loads(payload)


def intentions(probe: Probe, n: int, timeout: float = 60.0) -> list[dict]:
    """The next ``n`` intention messages the probe receives (decoded)."""
    out = []
    while len(out) < n:
        _, p, _ = probe.wait_for(lambda t, p, r: t.endswith("/intention"), timeout)
        out.append(json.loads(p))
    return out


def publish_lab1(url: str, site: str) -> subprocess.CompletedProcess:
    """``aislemind publish lab-1`` at full speed onto ``url`` for ``site`` (its own manufacturer),
    from a fixed start time, as the end-to-end tests replay it."""
    exe = Path(sys.executable).with_name("aislemind")
    return subprocess.run(
        [str(exe), "publish", "lab-1", "--broker", url, "--site", site, "--speed", "0",
         "--start", "2026-12-15T00:00:00Z", "--manufacturer", site],
        capture_output=True, text=True, timeout=120,
    )


def clear_retained(host: str, port: int, topics: list[str]) -> None:
    """Remove retained messages (empty retained payloads) so the shared broker stays clean."""
    c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=unique("clean-"))
    c.connect(host, port)
    c.loop_start()
    for t in topics:
        c.publish(t, b"", qos=1, retain=True).wait_for_publish(5)
    c.loop_stop()
    c.disconnect()


class ServiceThread:
    """``Service.run`` on its own event loop in a thread, stopped cleanly by :meth:`stop`."""

    def __init__(self, engine, host: str, port: int, settings=None, **kw) -> None:
        from aislemind.service._mqtt import BrokerSettings, Service

        self.service = Service(engine, settings or BrokerSettings(host=host, port=port), **kw)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._started = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        self._started.wait(10)

    def _run(self) -> None:
        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._stop = asyncio.Event()
            self._started.set()
            await self._serve()

        try:
            asyncio.run(main())
        except BaseException as exc:  # noqa: BLE001 - surfaced by the test
            self.error = exc
            self._failed()

    async def _serve(self) -> None:
        """What runs on the loop (subclasses add tasks beside the service)."""
        assert self._stop is not None
        await self.service.run(self._stop)

    def _failed(self) -> None:
        """Called on the service thread when the loop ended with an error."""

    def call(self, fn):
        """Run ``fn()`` on the service's loop and return its result (thread-safe access to the engine)."""
        async def wrap():
            return fn()

        return asyncio.run_coroutine_threadsafe(wrap(), self._loop).result(10)

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None and self.thread.is_alive():
            self._loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(15)


class Mosquitto:
    """A Mosquitto process of our own on a free port (for the broker-restart test)."""

    def __init__(self, port: int | None = None) -> None:
        self.exe = shutil.which("mosquitto") or ("/usr/sbin/mosquitto" if os.path.exists("/usr/sbin/mosquitto") else None)
        self.port = port or free_port()
        self.proc: subprocess.Popen | None = None

    def start(self, config: str | None = None) -> None:
        """Start it: ``-p PORT``, or with ``config`` (a mosquitto.conf path) if given."""
        assert self.exe is not None
        args = ["-c", config] if config else ["-p", str(self.port)]
        self.proc = subprocess.Popen([self.exe, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        end = time.monotonic() + 10
        while time.monotonic() < end:
            with socket.socket() as s:
                s.settimeout(0.2)
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None
