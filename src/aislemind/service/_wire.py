"""The service's own MQTT connection: paho-mqtt 2.x driven by the asyncio loop, in batches.

aiomqtt (also over paho) hands messages over one by one through an asyncio queue, wakes the
loop once per packet (paho's ``loop_read`` reads one QoS 0 packet a call) and sends every
published packet with its own ``send``: ~130 µs of CPU per message in and reply out at 5000
messages/s (``benchmarks/mqtt_clients.py``). Here paho keeps the protocol (CONNECT, will,
keepalive, QoS 1 flows, TLS, username) and this module only moves bytes:

- reading: the socket is read in 64 KiB chunks and paho parses every packet in the chunk in
  one loop callback; the messages wait in a list that :meth:`WireClient.next_batch` takes whole;
- writing: the packets paho sends are gathered and written with one ``send`` on the loop's next
  turn (or at :meth:`WireClient.flush`), the rest when the socket is writable again.

The connection's failures raise :class:`BrokerError` (an ``aiomqtt.MqttError``, so callers that
catch aiomqtt's errors catch these too).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import ssl
import uuid

import aiomqtt
import paho.mqtt.client as mqtt

__all__ = ["BrokerError", "WireClient"]


class BrokerError(aiomqtt.MqttError):
    """The broker refused us, went away, or did not answer in time."""


class _Wire:
    """What paho sees as its socket: reads served from 64 KiB chunks, writes gathered."""

    CHUNK = 65536

    def __init__(self, sock, loop: asyncio.AbstractEventLoop, on_error) -> None:
        self._sock = sock
        self._fd = sock.fileno()
        self._ssl = isinstance(sock, ssl.SSLSocket)
        self._loop = loop
        self._on_error = on_error
        self._rbuf = b""
        self._rpos = 0
        self._wbuf: list[bytes] = []
        self._flush_soon = False
        self._writer = False
        self.closed = False

    # -- paho's side ---------------------------------------------------------------------
    def recv(self, n: int) -> bytes:
        buf, pos = self._rbuf, self._rpos
        if pos >= len(buf):
            buf = self._sock.recv(self.CHUNK)  # BlockingIOError / SSLWantReadError: paho's to handle
            if not buf:
                return b""
            pos = 0
        end = pos + n
        self._rbuf, self._rpos = buf, min(end, len(buf))
        return buf if pos == 0 and end >= len(buf) else buf[pos:end]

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
    def buffered(self) -> bool:
        """Whether bytes already read wait for paho (then its next packet may be complete)."""
        return self._rpos < len(self._rbuf) or (self._ssl and self._sock.pending() > 0)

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
        self._inbox: list[mqtt.MQTTMessage] = []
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
        raw = c.socket()
        with contextlib.suppress(OSError):
            # small messages go out at once (Nagle and the peer's delayed ACK hold them ~40 ms)
            raw.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._wire = _Wire(raw, loop, self._fail)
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
    async def next_batch(self) -> list[mqtt.MQTTMessage]:
        """Every message received since the last call (at least one), in arrival order; raises
        :class:`BrokerError` once the connection is lost and nothing is left to take."""
        while not self._inbox:
            if self._failure is not None:
                raise self._failure
            self._ready.clear()
            await self._ready.wait()
        batch, self._inbox = self._inbox, []
        return batch

    def _on_readable(self) -> None:
        c, w = self._client, self._wire
        try:
            while True:
                rc = c.loop_read()
                if rc != mqtt.MQTT_ERR_SUCCESS:
                    self._fail(BrokerError(f"connection lost ({mqtt.error_string(rc)})"))
                    break
                if w.closed or not w.buffered():
                    break
        except Exception as exc:  # noqa: BLE001 - paho raising in a read: the connection is unusable
            self._fail(exc)
        if self._inbox:
            self._ready.set()

    # -- messages out ----------------------------------------------------------------------
    def publish_nowait(self, topic: str, payload: bytes, qos: int = 0, retain: bool = False) -> None:
        """Queue a message; it goes out with the others on the loop's next turn (or :meth:`flush`)."""
        if self._failure is not None:
            raise self._failure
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

    def _on_message(self, client, userdata, message) -> None:
        self._inbox.append(message)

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
