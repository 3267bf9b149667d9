"""The MQTT side of ``aislemind serve``: connection, health, stats, reconnect with backoff.

One asyncio loop, one MQTT connection (paho-mqtt driven by the loop, :mod:`._wire`: every
message already received taken at once, the intentions written together). Messages are
handled in arrival order by the :class:`~aislemind.service.Engine`; goal changes rebuild the
template estimator in a worker thread while poses keep flowing.
"""

from __future__ import annotations

import asyncio
import gc
import json
import logging
import os
import socket
import ssl
import time
import uuid
from dataclasses import dataclass
from types import ModuleType
from typing import Any
from urllib.parse import urlsplit

from .._errors import ParameterError
from ._engine import Engine
from ._messages import format_timestamp

__all__ = ["BrokerSettings", "Service", "make_client", "service_client"]

log = logging.getLogger("aislemind.service")

PASSWORD_ENV = "AISLEMIND_MQTT_PASSWORD"


@dataclass(frozen=True)
class BrokerSettings:
    """Where and how to connect.

    Attributes
    ----------
    host : str
    port : int
    tls : bool
        ``mqtts://`` URLs (default port 8883).
    username, password : str or None
        The password comes from ``AISLEMIND_MQTT_PASSWORD`` (never from the command line).
    client_id : str or None
        None: ``aislemind-<random>``.
    keepalive : int
        Seconds.
    ca_file : str or None
        CA bundle for TLS (default: the system's).
    insecure : bool
        TLS without certificate checks (testing only).
    """

    host: str = "127.0.0.1"
    port: int = 1883
    tls: bool = False
    username: str | None = None
    password: str | None = None
    client_id: str | None = None
    keepalive: int = 30
    ca_file: str | None = None
    insecure: bool = False

    def __post_init__(self) -> None:
        # MQTT carries the keepalive in 16 bits: 65535 s (about 18 h) at most
        if isinstance(self.keepalive, bool) or not isinstance(self.keepalive, int) or not 1 <= self.keepalive <= 65535:
            raise ParameterError(f"--keepalive must be 1 to 65535 seconds (got {self.keepalive})")

    @classmethod
    def from_url(cls, url: str, **kw) -> BrokerSettings:
        """``mqtt://HOST[:PORT]`` or ``mqtts://HOST[:PORT]``; the password is read from the environment."""
        parts = urlsplit(url)
        if parts.scheme not in ("mqtt", "mqtts", "tcp", "ssl") or not parts.hostname:
            raise ParameterError(f"--broker must be mqtt://HOST:PORT or mqtts://HOST:PORT (got {url!r})")
        tls = parts.scheme in ("mqtts", "ssl")
        try:
            port = parts.port or (8883 if tls else 1883)
        except ValueError:
            raise ParameterError(f"--broker: bad port in {url!r}") from None
        if kw.get("username") and kw.get("password") is None:
            kw["password"] = os.environ.get(PASSWORD_ENV)
        return cls(host=parts.hostname, port=port, tls=tls, **kw)

    @property
    def url(self) -> str:
        return f"{'mqtts' if self.tls else 'mqtt'}://{self.host}:{self.port}"


def _tls_context(b: BrokerSettings) -> ssl.SSLContext | None:
    if not b.tls:
        return None
    ctx = ssl.create_default_context(cafile=b.ca_file)
    if b.insecure:
        ctx.check_hostname = False
        ctx.verify_mode = ssl.CERT_NONE
    return ctx


def service_client(b: BrokerSettings, *, will: tuple[str, bytes] | None = None, client_id: str | None = None):
    """The service's own connection (:class:`~aislemind.service._wire.WireClient`: paho-mqtt
    on the loop, messages in and out in batches), not yet connected; retained QoS 1 last will."""
    from ._wire import WireClient

    return WireClient(
        b.host, b.port, client_id=client_id or b.client_id, keepalive=b.keepalive, username=b.username,
        password=b.password, will=will, tls_context=_tls_context(b), timeout=5.0,
    )


def make_client(b: BrokerSettings, *, will: tuple[str, bytes] | None = None, client_id: str | None = None, **kw):
    """An MQTT client for a broker, not yet connected (the publisher, the dashboard's goal
    editor, tests; the service itself uses :func:`service_client`).

    Parameters
    ----------
    b : BrokerSettings
        The broker: address, credentials, TLS, keepalive and client id.
    will : (str, bytes), optional
        Topic and payload of a retained QoS 1 last will.
    client_id : str, optional
        Instead of ``b.client_id`` (default: a random ``aislemind-...`` id).
    **kw
        Passed on to ``aiomqtt.Client``.

    Returns
    -------
    aiomqtt.Client
        Enter it (``async with``) to connect.
    """
    import aiomqtt

    tls_context = _tls_context(b)
    return aiomqtt.Client(
        b.host,
        b.port,
        username=b.username,
        password=b.password,
        identifier=client_id or b.client_id or f"aislemind-{uuid.uuid4().hex[:12]}",
        keepalive=b.keepalive,
        will=None if will is None else aiomqtt.Will(will[0], will[1], qos=1, retain=True),
        tls_context=tls_context,
        timeout=5.0,
        # small messages go out at once: without this, Nagle's algorithm and the peer's
        # delayed ACK hold an intention that follows another for ~40 ms
        socket_options=((socket.IPPROTO_TCP, socket.TCP_NODELAY, 1),),
        **kw,
    )


_orjson: ModuleType | None
try:  # a fast JSON serialiser (Apache-2.0 OR MIT); the standard library's when it is missing
    import orjson as _orjson
except ImportError:  # pragma: no cover - orjson is a dependency
    _orjson = None


def _dump(payload: dict) -> bytes:
    """``payload`` as compact JSON (orjson: ~10x faster than json.dumps, the same values)."""
    if _orjson is not None:
        return _orjson.dumps(payload)
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()


class Service:
    """``aislemind serve``: the engine on an MQTT broker, for as long as the shift lasts.

    Parameters
    ----------
    engine : Engine
    broker : BrokerSettings
    stats_interval : float
        Seconds between ``service/stats`` messages (and worker / robot expiry checks).
    max_backoff : float
        Upper bound of the reconnect delay, seconds (it starts at 0.1 s and doubles).
    """

    FLUSH_EVERY = 0.002  # seconds of work after which the intentions so far are written
    YIELD_EVERY = 0.05  # seconds of work after which other tasks get the loop

    def __init__(self, engine: Engine, broker: BrokerSettings, stats_interval: float = 5.0, max_backoff: float = 1.0) -> None:
        if not stats_interval > 0:
            raise ParameterError(f"--stats-interval must be positive (got {stats_interval})")
        self.engine = engine
        self.broker = broker
        self.stats_interval = stats_interval
        self.max_backoff = max_backoff
        self.reconnects = 0
        self.connections = 0
        self.attempts = 0  # connects tried, the first included
        self.connected = asyncio.Event()
        self._rebuild: asyncio.Task | None = None

    @property
    def health_topic(self) -> str:
        return f"{self.engine.config.base}/service"

    def _health(self, state: str) -> bytes:
        return _dump({"state": state, "timestamp": format_timestamp(time.time_ns() // 1000), "shard": "/".join(map(str, self.engine.config.shard))})

    async def run(self, stop: asyncio.Event | None = None) -> None:
        """Serve until ``stop`` is set (then publish OFFLINE and disconnect cleanly)."""
        import aiomqtt

        # what exists now (floorplan, graph, fields, compiled code: hundreds of thousands of
        # objects) stays for the whole shift: out of the collector's sight, a full collection
        # costs microseconds instead of 100-250 ms, which every intention then waited for
        gc.collect()
        gc.freeze()
        stop = stop or asyncio.Event()
        backoff = 0.1
        while not stop.is_set():
            try:
                self.attempts += 1
                client = service_client(self.broker, will=(self.health_topic, _dump({"state": "CONNECTIONBROKEN"})))
                async with client:
                    self.connections += 1
                    backoff = 0.1
                    await client.subscribe([(t, q) for t, q in self.engine.config.subscriptions()])
                    await client.publish(self.health_topic, self._health("ONLINE"), qos=1, retain=True)
                    log.info("connected to %s, subscribed", self.broker.url)
                    self.connected.set()
                    await self._session(client, stop)
                    if stop.is_set():
                        await client.publish(self.health_topic, self._health("OFFLINE"), qos=1, retain=True)
                        await self._publish_stats(client)
            except aiomqtt.MqttError as exc:
                self.connected.clear()
                if stop.is_set():
                    break
                me = asyncio.current_task()
                if me is not None and me.cancelling():  # a cancel that reached us as a failed connect
                    raise asyncio.CancelledError from exc
                self.reconnects += 1
                log.warning("broker %s: %s; reconnecting in %.1f s", self.broker.url, exc, backoff)
                try:
                    await asyncio.wait_for(stop.wait(), backoff)
                except TimeoutError:
                    pass
                backoff = min(2 * backoff, self.max_backoff)
        self.connected.clear()
        if self._rebuild is not None:
            self._rebuild.cancel()

    async def _session(self, client, stop: asyncio.Event) -> None:
        """Consume messages and publish stats until stop or a broken connection (re-raised)."""
        consume = asyncio.create_task(self._consume(client))
        ticker = asyncio.create_task(self._ticker(client))
        stopper = asyncio.create_task(stop.wait())
        t: asyncio.Task[Any]
        try:
            done, _ = await asyncio.wait({consume, ticker, stopper}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in (consume, ticker, stopper):
                t.cancel()
            await asyncio.gather(consume, ticker, stopper, return_exceptions=True)
        for t in done:
            if t is not stopper and t.exception() is not None:
                raise t.exception()  # type: ignore[misc]

    async def _consume(self, client) -> None:
        """Every message received since the last turn, in arrival order, through the engine;
        the intentions go out together (every ``FLUSH_EVERY`` seconds of work within a long
        batch, so that the first of them do not wait for the last)."""
        eng = self.engine
        lat = eng.stats.latency
        handle, publish, clock = eng.handle, client.publish_nowait, time.perf_counter
        while True:
            batch = await client.next_batch()
            flushed = start = clock()
            for message in batch:
                t0 = clock()
                try:
                    topic = message.topic
                except UnicodeDecodeError:
                    topic = ""  # counted as bad_topic
                out = handle(topic, message.payload)
                if out is not None:
                    publish(out.topic, _dump(out.payload), out.qos, out.retain)
                    t1 = clock()
                    lat.append(t1 - t0)
                    if t1 - flushed > self.FLUSH_EVERY:
                        client.flush()
                        flushed = t1
                if eng.goals_pending and (self._rebuild is None or self._rebuild.done()):
                    self._rebuild = asyncio.create_task(self._rebuild_goals())
                if clock() - start > self.YIELD_EVERY:  # let the ticker (and a dashboard) run
                    client.flush()
                    await asyncio.sleep(0)
                    flushed = start = clock()
            client.flush()

    async def _rebuild_goals(self) -> None:
        """Build templates for the goal set asked for until it stops changing (a retained burst
        of goals at subscribe time gives one rebuild, not one per goal)."""
        eng = self.engine
        await asyncio.sleep(0.05)
        while eng.goals_pending:
            goals = tuple(eng.wanted.values())
            try:
                template = await asyncio.to_thread(eng.build_template, goals)
            except Exception as exc:  # noqa: BLE001 - a goal the graph cannot take: refuse the change
                log.warning("goal set %s refused: %s", [g.id for g in goals], exc)
                eng.refuse_wanted()
                return
            eng.install(goals, template)
            log.info("goals now %s", list(eng.goals))

    async def _ticker(self, client) -> None:
        while True:
            await asyncio.sleep(self.stats_interval)
            self.engine.tick()
            await self._publish_stats(client)

    async def _publish_stats(self, client) -> None:
        await client.publish(f"{self.health_topic}/stats", _dump(self.engine.stats_payload(self.reconnects)), qos=0)
