"""The live service: VDA 5050 robot fleets and worker poses over MQTT in, intentions out.

``aislemind serve`` runs :class:`Service` (the MQTT side) around an :class:`Engine` (one
template estimator per site, one spawned estimator per worker); ``aislemind publish``
plays a digital-twin run onto a broker (:func:`plan_messages`, :func:`publish_run`);
:func:`embedded_broker` starts an MQTT broker in the process when no ``--broker`` is
given. The message contract is in the README ("Live service") and in the JSON Schemas
under ``aislemind/service/schemas/``.

Beside the service: the dashboard (:func:`parse_http`, :func:`listen`,
:func:`serve_with_dashboard`; the ``web`` extra, :func:`web_available`), Foxglove
(:class:`FoxgloveBridge`), and recordings (:class:`Recorder` writes them;
:func:`open_recording`, :func:`replay` and :func:`compare_intentions` re-estimate them).

The MQTT, web, Foxglove and MCAP libraries are imported only when a command needs them:
the names below from those modules load on first use.
"""

from typing import TYPE_CHECKING

from ._engine import DEFAULT_VDA_PREFIXES, TOPIC_ROOT, Engine, EngineConfig, Outgoing, parse_shard, shard_of
from ._messages import (
    MAX_ID,
    MAX_PAYLOAD,
    REASONS,
    Rejected,
    check_topic_level,
    format_timestamp,
    good_id,
    parse_timestamp,
)

if TYPE_CHECKING:
    from ._broker import embedded_broker
    from ._foxglove import FoxgloveBridge, parse_host_port
    from ._http import listen, parse_http, serve_with_dashboard, web_available
    from ._mqtt import BrokerSettings, Service, make_client
    from ._publish import plan_messages, publish_run, start_time
    from ._record import Recorder
    from ._replay import compare_intentions, open_recording, recording_size, replay

__all__ = [
    "DEFAULT_VDA_PREFIXES",
    "MAX_ID",
    "MAX_PAYLOAD",
    "REASONS",
    "TOPIC_ROOT",
    "BrokerSettings",
    "Engine",
    "EngineConfig",
    "FoxgloveBridge",
    "Outgoing",
    "Recorder",
    "Rejected",
    "Service",
    "check_topic_level",
    "compare_intentions",
    "embedded_broker",
    "format_timestamp",
    "good_id",
    "listen",
    "make_client",
    "open_recording",
    "parse_host_port",
    "parse_http",
    "parse_shard",
    "parse_timestamp",
    "plan_messages",
    "publish_run",
    "recording_size",
    "replay",
    "serve_with_dashboard",
    "shard_of",
    "start_time",
    "web_available",
]

# name -> the private module that defines it, imported on first use (PEP 562)
_LAZY = {
    "embedded_broker": "_broker",
    "FoxgloveBridge": "_foxglove",
    "parse_host_port": "_foxglove",
    "listen": "_http",
    "parse_http": "_http",
    "serve_with_dashboard": "_http",
    "web_available": "_http",
    "BrokerSettings": "_mqtt",
    "Service": "_mqtt",
    "make_client": "_mqtt",
    "plan_messages": "_publish",
    "publish_run": "_publish",
    "start_time": "_publish",
    "Recorder": "_record",
    "compare_intentions": "_replay",
    "open_recording": "_replay",
    "recording_size": "_replay",
    "replay": "_replay",
}


def __getattr__(name: str):
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'aislemind.service' has no attribute {name!r}")
