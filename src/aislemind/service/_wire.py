"""The service's own MQTT connection: paho-mqtt 2.x driven by the asyncio loop, in batches.

aiomqtt (also over paho) hands messages over one by one through an asyncio queue, wakes the
loop once per packet (paho's ``loop_read`` reads one QoS 0 packet a call, in three ``recv``
calls) and sends every published packet with its own ``send``: 115-300 µs of CPU per message in
and reply out at 5000 messages/s (``benchmarks/mqtt_clients.py``). Here paho keeps the protocol
(CONNECT, will, keepalive, subscriptions, QoS 1 and 2 flows, TLS, username), and this module:

- reads the socket in 64 KiB chunks and cuts them into packets; a QoS 0 PUBLISH (a pose, a
  robot message: nearly everything) becomes a :class:`Message` at once, any other packet is
  handed to paho, in stream order; :meth:`WireClient.next_batch` takes every message so far;
- builds QoS 0 PUBLISH packets itself and writes everything queued (paho's packets too) with
  one ``send`` on the loop's next turn (or at :meth:`WireClient.flush`), the rest when the socket
  is writable again.

The connection's failures raise :class:`BrokerError` (an ``aiomqtt.MqttError``, so callers that
catch aiomqtt's errors catch these too).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import ssl
import uuid
from typing import NamedTuple, cast

import aiomqtt
import paho.mqtt.client as mqtt

__all__ = ["BrokerError", "Message", "WireClient"]


class BrokerError(aiomqtt.MqttError):
    """The broker refused us, went away, or did not answer in time."""


class Message(NamedTuple):
    """A message received: topic, payload, whether the broker sent it as retained."""

    topic: str
    payload: bytes
    retain: bool


class _Wire:
    """What paho sees as its socket. Reading: the socket's bytes are cut into packets here; a QoS 0
    PUBLISH (nearly every message) becomes a :class:`Message` at once, any other packet is
    handed to paho to read, in stream order. Writing: packets are gathered and written together."""

    CHUNK = 65536
    MAX_CHUNKS = 16  # per readable event (1 MiB), then the loop's other callbacks get a turn

    def __init__(self, sock, loop: asyncio.AbstractEventLoop, on_error, deliver) -> None:
        self._sock = sock
        self._fd = sock.fileno()
        self._ssl = isinstance(sock, ssl.SSLSocket)
        self._loop = loop
        self._on_error = on_error
        self._deliver = deliver  # (topic, payload, retain) of a QoS 0 PUBLISH
        self._raw = bytearray()  # bytes read, not yet a whole packet
        self._pbuf = bytearray()  # whole packets for paho
        self._ppos = 0
        self.eof = False
        self._wbuf: list[bytes] = []
        self._flush_soon = False
        self._writer = False
        self.closed = False

    # -- paho's side ---------------------------------------------------------------------
    def recv(self, n: int) -> bytes:
        avail = len(self._pbuf) - self._ppos
        if avail <= 0:
            if self.eof:
                return b""
            raise BlockingIOError
        out = bytes(self._pbuf[self._ppos:self._ppos + n])
        self._ppos += len(out)
        if self._ppos >= len(self._pbuf):
            self._pbuf.clear()
            self._ppos = 0
        return out

    def paho_pending(self) -> bool:
        return self._ppos < len(self._pbuf)

    # -- reading -----------------------------------------------------------------------------
    def pump(self, paho_read) -> None:
        """Read what the socket has and dispatch its packets: ``deliver`` for QoS 0 PUBLISH,
        ``paho_read()`` right after each other packet is queued for paho (so messages keep
        their order whichever way they go)."""
        sock = self._sock
        for _ in range(self.MAX_CHUNKS):
            try:
                data = sock.recv(self.CHUNK)
            except (BlockingIOError, InterruptedError, ssl.SSLWantReadError, ssl.SSLWantWriteError):
                break
            if not data:
                self.eof = True
                break
            self._raw += data
            if len(data) < self.CHUNK and not (self._ssl and sock.pending() > 0):
                break  # the socket is very likely empty: spare the recv that would say so
        self._parse(paho_read)
        if self.eof:
            paho_read()

    def _parse(self, paho_read) -> None:
        raw, deliver = self._raw, self._deliver
        n, i = len(raw), 0
        while n - i >= 2:
            b0 = raw[i]
            rem, mult, j = 0, 1, i + 1
            while j < n and j - i <= 4:
                b = raw[j]
                rem += (b & 127) * mult
                mult *= 128
                j += 1
                if not b & 128:
                    break
            else:
                if j - i > 4:  # a length of more than 4 bytes: paho's to refuse
                    self._pbuf += raw[i:]
                    i = n
                    paho_read()
                break
            end = j + rem
            if end > n:
                break
            if b0 & 0xF6 == 0x30 and rem >= 2 and 2 + ((raw[j] << 8) | raw[j + 1]) <= rem:  # PUBLISH, QoS 0
                t_end = j + 2 + ((raw[j] << 8) | raw[j + 1])
                try:
                    topic = raw[j + 2:t_end].decode("utf-8")
                except UnicodeDecodeError:
                    topic = ""  # not a topic of ours: the engine counts it (bad_topic)
                deliver(topic, bytes(raw[t_end:end]), bool(b0 & 1))
            else:
                self._pbuf += raw[i:end]
                paho_read()
            i = end
        if i:
            del raw[:i]

    # -- writing -----------------------------------------------------------------------------
    def send_publish(self, topic: bytes, payload: bytes, retain: bool) -> None:
        """A QoS 0 PUBLISH packet, queued with the others (paho's own packets go through send)."""
        rem = 2 + len(topic) + len(payload)
        head = bytearray((0x31 if retain else 0x30,))
        while True:
            b, rem = rem % 128, rem // 128
            head.append(b | 128 if rem else b)
            if not rem:
                break
        head += len(topic).to_bytes(2, "big")
        head += topic
        self._wbuf.append(bytes(head))
        self._wbuf.append(payload)
        if not self._flush_soon:
            self._flush_soon = True
            self._loop.call_soon(self.flush)

    def send(self, data) -> int:
        if self.closed:
            raise OSError("connection closed")
        self._wbuf.append(bytes(data))
        if not self._flush_soon:
            self._flush_soon = True
            self._loop.call_soon(self.flush)
        return len(data)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self._wbuf:  # a DISCONNECT paho sent just before closing, best effort
            with contextlib.suppress(OSError, ValueError):
                self._sock.send(b"".join(self._wbuf))
            self._wbuf.clear()
        self.detach()
        self._sock.close()

    def __getattr__(self, name: str):  # fileno, pending, setsockopt, ...
        return getattr(self._sock, name)

    # -- ours ------------------------------------------------------------------------------
    def flush(self) -> None:
        """Write what paho sent since the last flush; the rest when the socket is writable."""
        self._flush_soon = False
        if self.closed or not self._wbuf:
            return
        data = self._wbuf[0] if len(self._wbuf) == 1 else b"".join(self._wbuf)
        self._wbuf.clear()
        try:
            n = self._sock.send(data)
        except (BlockingIOError, ssl.SSLWantWriteError, ssl.SSLWantReadError):
            n = 0
        except OSError as exc:
            self._on_error(exc)
            return
        if n < len(data):
            self._wbuf.append(data[n:])
            if not self._writer:
                self._loop.add_writer(self._fd, self.flush)
                self._writer = True
        elif self._writer:
            self._loop.remove_writer(self._fd)
            self._writer = False

    def detach(self) -> None:
        """Stop the loop watching the socket."""
        with contextlib.suppress(ValueError, OSError):
            self._loop.remove_reader(self._fd)
            if self._writer:
                self._loop.remove_writer(self._fd)
        self._writer = False


class WireClient:
    """One MQTT 3.1.1 connection on the running loop (``async with`` connects and disconnects).

    Parameters
    ----------
    host, port : str, int
    client_id : str, optional
        Default ``aislemind-<random>``.
    keepalive : int
        Seconds.
    username, password : str, optional
    will : (topic, payload), optional
        A retained QoS 1 last will.
    tls_context : ssl.SSLContext, optional
    timeout : float
        Seconds to wait for the connection, a SUBACK or a PUBACK.
    """

    def __init__(self, host: str, port: int, *, client_id: str | None = None, keepalive: int = 30,
                 username: str | None = None, password: str | None = None, will: tuple[str, bytes] | None = None,
                 tls_context: ssl.SSLContext | None = None, timeout: float = 5.0) -> None:
        self.host, self.port, self.keepalive, self.timeout = host, port, keepalive, timeout
        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=client_id or f"aislemind-{uuid.uuid4().hex[:12]}",
                        protocol=mqtt.MQTTv311)
        c.max_queued_messages_set(0)
        if username:
            c.username_pw_set(username, password)
        if will is not None:
            c.will_set(will[0], will[1], qos=1, retain=True)
        if tls_context is not None:
            c.tls_set_context(tls_context)
        c.on_connect = self._on_connect
        c.on_disconnect = self._on_disconnect
        c.on_message = self._on_message
        c.on_subscribe = self._on_subscribe
        c.on_socket_close = self._on_socket_close
        self._client = c
        self._wire: _Wire | None = None
        self._inbox: list[Message] = []
        self._ready: asyncio.Event | None = None
        self._failure: BaseException | None = None
        self._connack: asyncio.Future | None = None
        self._pending: dict[int, asyncio.Future] = {}  # mid: PUBACK / SUBACK
        self._misc: asyncio.Task | None = None
        self._leaving = False

    # -- connection ------------------------------------------------------------------------
    async def __aenter__(self) -> WireClient:
        await self.connect()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.disconnect()

    async def connect(self) -> None:
        loop = asyncio.get_running_loop()
        self._loop = loop
        self._ready = asyncio.Event()
        self._connack = loop.create_future()
        c = self._client
        try:  # name lookup, TCP and TLS handshakes block: in a thread
            await asyncio.wait_for(asyncio.to_thread(c.connect, self.host, self.port, self.keepalive), self.timeout)
        except (OSError, TimeoutError, ssl.SSLError, ValueError) as exc:
            with contextlib.suppress(Exception):
                c._sock_close()
            raise BrokerError(f"cannot connect to {self.host}:{self.port}: {exc}") from exc
        raw = cast(socket.socket, c.socket())  # TCP (or TLS) transport: a socket once connected
        with contextlib.suppress(OSError):
            # small messages go out at once (Nagle and the peer's delayed ACK hold them ~40 ms)
            raw.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._wire = _Wire(raw, loop, self._fail, self._deliver)
        c._sock = self._wire  # paho reads and writes through the wire from now on
        loop.add_reader(raw.fileno(), self._on_readable)
        self._misc = loop.create_task(self._misc_loop())
        try:
            await self._wait(self._connack)
        except BaseException:
            self._close()
            raise

    async def disconnect(self) -> None:
        """Send DISCONNECT and close (the broker then drops the last will)."""
        self._leaving = True
        if self._wire is not None and not self._wire.closed:
            with contextlib.suppress(Exception):
                self._client.disconnect()
        self._close()

    def _close(self) -> None:
        if self._misc is not None:
            self._misc.cancel()
        if self._wire is not None:
            self._wire.close()
        with contextlib.suppress(Exception):
            self._client._sock_close()

    # -- messages in -----------------------------------------------------------------------
    async def next_batch(self) -> list[Message]:
        """Every message received since the last call (at least one), in arrival order; raises
        :class:`BrokerError` once the connection is lost and nothing is left to take."""
        while not self._inbox:
            if self._failure is not None:
                raise self._failure
            ready = self._ready
            assert ready is not None  # set by connect()
            ready.clear()
            await ready.wait()
        batch, self._inbox = self._inbox, []
        return batch

    def _on_readable(self) -> None:
        wire, ready = self._wire, self._ready
        assert wire is not None and ready is not None  # the reader is added by connect(), after both
        try:
            wire.pump(self._paho_read)
        except Exception as exc:  # noqa: BLE001 - a read failing: the connection is unusable
            self._fail(exc)
        if self._inbox:
            ready.set()

    def _paho_read(self) -> None:
        """Let paho read the packets queued for it (CONNACK, SUBACK, PUBACK, QoS 1 messages, the end)."""
        c, w = self._client, self._wire
        assert w is not None  # called from _on_readable only
        while w.paho_pending() or (w.eof and not w.closed):
            rc = c.loop_read()
            if rc != mqtt.MQTT_ERR_SUCCESS or (w.eof and not w.paho_pending()):
                self._fail(BrokerError(f"connection lost ({mqtt.error_string(rc)})"))
                return

    def _deliver(self, topic: str, payload: bytes, retain: bool) -> None:
        self._inbox.append(Message(topic, payload, retain))

    # -- messages out ----------------------------------------------------------------------
    def publish_nowait(self, topic: str, payload: bytes, qos: int = 0, retain: bool = False) -> None:
        """Queue a message; it goes out with the others on the loop's next turn (or :meth:`flush`).
        QoS 0 packets are built here (paho builds the rest: ids, acknowledgements)."""
        if self._failure is not None:
            raise self._failure
        if qos == 0 and self._wire is not None and not self._wire.closed and isinstance(payload, bytes):
            t = topic.encode("utf-8")
            if t and len(t) <= 65535 and b"+" not in t and b"#" not in t and b"\0" not in t:
                self._wire.send_publish(t, payload, retain)
                return
        info = self._client.publish(topic, payload, qos, retain)
        if info.rc != mqtt.MQTT_ERR_SUCCESS:
            raise BrokerError(f"publish failed ({mqtt.error_string(info.rc)})")

    async def publish(self, topic: str, payload: bytes, qos: int = 0, retain: bool = False) -> None:
        """Publish; for QoS 1 and 2 wait for the broker's acknowledgement."""
        if qos == 0:
            self.publish_nowait(topic, payload, 0, retain)
            return
        if self._failure is not None:
            raise self._failure
        self._client.on_publish = self._on_publish  # only while an acknowledgement is awaited
        info = self._client.publish(topic, payload, qos, retain)
        if info.rc != mqtt.MQTT_ERR_SUCCESS:
            raise BrokerError(f"publish failed ({mqtt.error_string(info.rc)})")
        if info.is_published():
            return
        fut = self._pending[info.mid] = self._loop.create_future()
        try:
            await self._wait(fut)
        finally:
            self._pending.pop(info.mid, None)
            if not self._pending:
                self._client.on_publish = None

    def flush(self) -> None:
        """Write the messages queued so far now."""
        if self._wire is not None:
            self._wire.flush()

    async def subscribe(self, topics: list[tuple[str, int]]) -> None:
        if self._failure is not None:
            raise self._failure
        rc, mid = self._client.subscribe(topics)
        if rc != mqtt.MQTT_ERR_SUCCESS:
            raise BrokerError(f"subscribe failed ({mqtt.error_string(rc)})")
        assert mid is not None  # paho gives a message id whenever the subscribe succeeded
        fut = self._pending[mid] = self._loop.create_future()
        try:
            await self._wait(fut)
        finally:
            self._pending.pop(mid, None)

    # -- waiting -----------------------------------------------------------------------------
    async def _wait(self, fut: asyncio.Future) -> None:
        self.flush()
        try:
            await asyncio.wait_for(fut, self.timeout)
        except TimeoutError:
            raise BrokerError("the broker did not answer in time") from None

    def _fail(self, exc: BaseException) -> None:
        if self._failure is None:
            self._failure = exc if isinstance(exc, BrokerError) else BrokerError(f"connection lost: {exc}")
            if self._wire is not None:
                self._wire.detach()
        for fut in [self._connack, *self._pending.values()]:
            if fut is not None and not fut.done():
                fut.set_exception(self._failure)
                fut.exception()  # retrieved: whoever awaits it still gets it; nobody may
        if self._ready is not None:
            self._ready.set()

    async def _misc_loop(self) -> None:
        """Keepalive: paho sends PINGREQ and notices a silent broker."""
        while True:
            await asyncio.sleep(1.0)
            if self._client.loop_misc() != mqtt.MQTT_ERR_SUCCESS:
                if not self._leaving:
                    self._fail(BrokerError("keepalive: the broker stopped answering"))
                return

    # -- paho callbacks (on the loop's thread, inside loop_read) ---------------------------
    def _on_connect(self, client, userdata, flags, reason_code, properties) -> None:
        if self._connack is None or self._connack.done():
            return
        if reason_code.is_failure:
            self._connack.set_exception(BrokerError(f"connection refused: {reason_code}"))
        else:
            self._connack.set_result(None)

    def _on_disconnect(self, client, userdata, flags, reason_code, properties) -> None:
        if not self._leaving:
            self._fail(BrokerError(f"disconnected: {reason_code}"))

    def _on_message(self, client, userdata, message) -> None:  # QoS 1 and 2 (paho acknowledges them)
        try:
            topic = message.topic
        except UnicodeDecodeError:
            topic = ""
        self._inbox.append(Message(topic, message.payload, bool(message.retain)))

    def _on_subscribe(self, client, userdata, mid, reason_codes, properties) -> None:
        fut = self._pending.get(mid)
        if fut is None or fut.done():
            return
        bad = [rc for rc in reason_codes if rc.is_failure]
        if bad:
            fut.set_exception(BrokerError(f"subscription refused: {bad[0]}"))
        else:
            fut.set_result(None)

    def _on_publish(self, client, userdata, mid, reason_code, properties) -> None:
        fut = self._pending.get(mid)
        if fut is not None and not fut.done():
            fut.set_result(None)

    def _on_socket_close(self, client, userdata, sock) -> None:
        if self._wire is not None:
            self._wire.detach()
