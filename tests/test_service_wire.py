"""The service's MQTT wire: QoS 0 PUBLISH packets cut from the byte stream (in any split), other
packets handed to paho in stream order, QoS 0 PUBLISH packets built as paho builds them."""

from __future__ import annotations

import asyncio

import paho.mqtt.client as mqtt
import pytest

from aislemind.service._wire import _Wire


def publish_packet(topic: str, payload: bytes, qos: int = 0, retain: bool = False, mid: int = 1) -> bytes:
    """A PUBLISH packet as paho's own encoder writes it."""
    c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, protocol=mqtt.MQTTv311)
    sent: list[bytes] = []
    c._sock = object()  # "connected": _send_publish encodes only then
    c._packet_queue = lambda command, packet, mid, qos, info=None: sent.append(bytes(packet)) or 0
    try:
        c._send_publish(mid, topic.encode(), payload, qos, retain)
    finally:
        c._sock = None
    return sent[0]


class FakeSock:
    def __init__(self, chunks: list[bytes]) -> None:
        self.chunks = list(chunks)

    def fileno(self) -> int:
        return -1

    def recv(self, n: int) -> bytes:
        if not self.chunks:
            raise BlockingIOError
        return self.chunks.pop(0)


def run_stream(stream: bytes, cut: list[int]):
    pieces = [stream[a:b] for a, b in zip([0, *cut], [*cut, len(stream)])]
    got: list[tuple] = []
    loop = asyncio.new_event_loop()
    try:
        w = _Wire(FakeSock([]), loop, lambda exc: None, lambda t, p, r: got.append(("msg", t, p, r)))

        def paho_read():
            while w.paho_pending():
                b0 = w.recv(1)
                got.append(("paho", b0[0] & 0xF0))
                w._ppos, w._pbuf = 0, bytearray()  # the test's paho takes the whole packet

        for piece in pieces:
            w._sock.chunks.append(piece)
            w.pump(paho_read)
    finally:
        loop.close()
    return got


@pytest.mark.parametrize("step", [1, 3, 7, 50, 100_000])
def test_service_wire_cuts_qos0_publish_in_any_split_and_keeps_order(step):
    big = b"x" * 70_000  # a length of three bytes
    packets = [
        publish_packet("a/b/pose", b'{"x": 1}'),
        publish_packet("goals/G", b'{"x": 2}', qos=1, retain=True, mid=7),  # paho's
        publish_packet("a/r", big, retain=True),
        bytes([0xD0, 0x00]),  # PINGRESP: paho's
        publish_packet("\u00e9t\u00e9", b""),
    ]
    stream = b"".join(packets)
    got = run_stream(stream, list(range(step, len(stream), step)))
    assert got == [
        ("msg", "a/b/pose", b'{"x": 1}', False),
        ("paho", 0x30),
        ("msg", "a/r", big, True),
        ("paho", 0xD0),
        ("msg", "\u00e9t\u00e9", b"", False),
    ]


def test_service_wire_builds_qos0_publish_as_paho_does():
    loop = asyncio.new_event_loop()
    try:
        for topic, payload, retain in [("aislemind/v1/s/workers/w1/intention", b"{}", False), ("t", b"y" * 200, True), ("t" * 300, b"z" * 20_000, False)]:
            w = _Wire(FakeSock([]), loop, lambda exc: None, lambda *a: None)
            w.send_publish(topic.encode(), payload, retain)
            assert b"".join(w._wbuf) == publish_packet(topic, payload, retain=retain)
    finally:
        loop.close()
