"""The live service: VDA 5050 robot fleets and worker poses over MQTT in, intentions out.

``aislemind serve`` runs :class:`Service` (the MQTT side) around an :class:`Engine` (one
template estimator per site, one spawned estimator per worker); ``aislemind publish``
plays a digital-twin run onto a broker (:func:`plan_messages`, :func:`publish_run`);
:func:`embedded_broker` starts an MQTT broker in the process when no ``--broker`` is
given. The message contract is in the README ("Live service") and in the JSON Schemas
under ``aislemind/service/schemas/``.

The MQTT libraries are imported only when a command needs them.
"""

from ._engine import DEFAULT_VDA_PREFIXES, TOPIC_ROOT, Engine, EngineConfig, Outgoing, parse_shard, shard_of
from ._messages import MAX_PAYLOAD, REASONS, Rejected, format_timestamp, parse_timestamp

__all__ = [
    "DEFAULT_VDA_PREFIXES",
    "MAX_PAYLOAD",
    "REASONS",
    "TOPIC_ROOT",
    "BrokerSettings",
    "Engine",
    "EngineConfig",
    "Outgoing",
    "Rejected",
    "Service",
    "embedded_broker",
    "format_timestamp",
    "parse_shard",
    "parse_timestamp",
    "plan_messages",
    "publish_run",
    "shard_of",
]


def __getattr__(name: str):
    if name in ("BrokerSettings", "Service"):
        from . import _mqtt

        return getattr(_mqtt, name)
    if name in ("plan_messages", "publish_run"):
        from . import _publish

        return getattr(_publish, name)
    if name == "embedded_broker":
        from ._broker import embedded_broker

        return embedded_broker
    raise AttributeError(f"module 'aislemind.service' has no attribute {name!r}")
