"""An MQTT broker inside the process (amqtt), for ``serve`` / ``publish`` without ``--broker``.

It binds 127.0.0.1 only and allows anonymous clients: a demo on one machine, not a
production broker (production and the tests use Mosquitto).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
from collections.abc import AsyncIterator

__all__ = ["embedded_broker", "free_port"]

DEFAULT_PORT = 1883


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on at the moment (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def port_in_use(host: str, port: int) -> bool:
    """Whether something accepts TCP connections at host:port."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.3)
        return s.connect_ex((host, port)) == 0


@contextlib.asynccontextmanager
async def embedded_broker(port: int | None = None, host: str = "127.0.0.1") -> AsyncIterator[int]:
    """Run an amqtt broker on ``host:port`` for the duration of the block; yields the port.

    Parameters
    ----------
    port : int, optional
        Default: 1883 when free, else a free port the OS picks.
    host : str
        Interface to bind (default loopback only).
    """
    from amqtt.broker import Broker

    if port is None:
        port = DEFAULT_PORT if not port_in_use(host, DEFAULT_PORT) else free_port(host)
    for name in ("amqtt", "transitions"):
        logging.getLogger(name).setLevel(logging.WARNING)
    config = {
        "listeners": {"default": {"type": "tcp", "bind": f"{host}:{port}"}},
        "plugins": {"amqtt.plugins.authentication.AnonymousAuthPlugin": {"allow_anonymous": True}},
    }
    broker = Broker(config)
    await broker.start()
    try:
        yield port
    finally:
        # the last messages (the service's OFFLINE health, a client's will) reach the
        # subscribers before the broker stops: up to a second for its queue to drain
        queue = getattr(broker, "_broadcast_queue", None)  # amqtt's, not a public attribute
        for _ in range(100):
            if queue is None or queue.empty():
                break
            await asyncio.sleep(0.01)
        with contextlib.suppress(Exception):
            await asyncio.wait_for(broker.shutdown(), 5.0)
