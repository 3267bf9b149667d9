"""``aislemind serve --record FILE.mcap``: every input message and every intention, in MCAP.

The :class:`Recorder` is one of the engine's taps (:attr:`Engine.taps`): it sees each MQTT
message before the engine handles it and each intention after, and writes them to MCAP
(the ``mcap`` package) as JSON channels with JSON Schemas, one channel per MQTT topic:

=======================================  ============================================
channel                                  what
=======================================  ============================================
``aislemind/v1/SITE/workers/ID/pose``    worker poses (schema ``aislemind.pose``)
``aislemind/v1/SITE/goals/ID``           goal messages (``aislemind.goal``)
``uagv/v2/MAN/SERIAL/state`` ...         VDA 5050 state / visualization / connection
                                         (the official 2.1.0 or 3.0.0 schemas)
``aislemind/v1/SITE/workers/ID/intention`` intentions published (``aislemind.intention``)
``aislemind/recorder/raw``               inputs whose payload is not JSON (an empty goal
                                         message removes a goal), base64
``aislemind/recorder/goals``             a goal set the engine installed
``aislemind/recorder/goals-refused``     a goal set asked for was refused (the old one kept)
``aislemind/recorder/tick``              the engine's expiry check ran
=======================================  ============================================

Each message's log time is wall-clock nanoseconds, advanced by the engine's monotonic clock
(so it never goes back), and it is also the clock :func:`~aislemind.service.replay`
gives the engine. Every file starts with a metadata record ``aislemind.recording`` (site,
engine settings, parameters, the goal set then in use) and the floorplan as an attachment
``floorplan.npz``, so it replays on its own.

Rotation. A file is closed before it would pass ``max_bytes`` and the next one opened:
``FILE-0001.mcap``, ``FILE-0002.mcap``, ... (``keep`` bounds how many stay on disk).
"""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import logging
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._errors import InputError, ParameterError
from ._messages import MAX_PAYLOAD, format_timestamp

if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import BinaryIO

    from mcap.writer import Writer

    from ..graph import Goal
    from ._engine import Engine, Outgoing

__all__ = [
    "DEFAULT_MAX_BYTES",
    "EVENT_GOALS",
    "EVENT_REFUSED",
    "EVENT_TICK",
    "FORMAT",
    "RAW",
    "Recorder",
    "grid_from_npz",
    "require",
    "grid_to_npz",
    "segment_path",
    "segment_paths",
]

log = logging.getLogger("aislemind.service")

FORMAT = "aislemind-recording/1"
DEFAULT_MAX_BYTES = 256 * 1024 * 1024
MIN_MAX_BYTES = 64 * 1024
RAW = "aislemind/recorder/raw"
EVENT_GOALS = "aislemind/recorder/goals"
EVENT_TICK = "aislemind/recorder/tick"
EVENT_REFUSED = "aislemind/recorder/goals-refused"

_RAW_SCHEMA = {
    "title": "aislemind.recorder.raw",
    "description": "An input message whose payload is not a JSON document, as received.",
    "type": "object",
    "required": ["topic", "payloadBase64"],
    "properties": {"topic": {"type": "string"}, "payloadBase64": {"type": "string"}},
}
_GOALS_SCHEMA = {
    "title": "aislemind.recorder.goals",
    "description": "The goal set the engine installed (after goal messages changed it).",
    "type": "object",
    "required": ["goals"],
    "properties": {
        "goals": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["id", "x", "y"],
                "properties": {"id": {"type": "string"}, "x": {"type": "number"}, "y": {"type": "number"}},
            },
        }
    },
}
_REFUSED_SCHEMA = {
    "title": "aislemind.recorder.goals-refused",
    "description": "The graph could not take the goal set asked for; the one in use stays.",
    "type": "object",
}
_TICK_SCHEMA = {
    "title": "aislemind.recorder.tick",
    "description": "The engine dropped silent workers and stale robots at this time.",
    "type": "object",
}


#: channels one file takes before the next is begun: MCAP numbers them with 16 bits, and a
#: service that saw 65 536 topics (worker ids come and go over a shift, two topics each)
#: stopped with the writer's struct.error
MAX_CHANNELS = 60_000


def require(module: str, what: str) -> None:
    """Raise a one-line :class:`ParameterError` when an optional package is missing."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise ParameterError(f"{what} needs the Python package {module!r}: pip install 'aislemind[ros]'")


def segment_path(path: str | Path, index: int) -> Path:
    """``FILE.mcap`` -> ``FILE-0001.mcap`` for ``index`` 1."""
    p = Path(path)
    suffix = p.suffix or ".mcap"
    return p.with_name(f"{p.stem if p.suffix else p.name}-{index:04d}{suffix}")


def segment_paths(path: str | Path) -> list[Path]:
    """The files of a recording: ``path`` itself when it exists, else its segments
    ``FILE-0001.mcap``, ``FILE-0002.mcap``, ... in order (empty when there are none)."""
    p = Path(path)
    if p.is_file():
        return [p]
    stem = p.stem if p.suffix else p.name
    suffix = p.suffix or ".mcap"
    found = []
    for q in p.parent.glob(f"{stem}-[0-9][0-9][0-9][0-9]{suffix}"):
        found.append((int(q.stem[len(stem) + 1:]), q))
    return [q for _, q in sorted(found)]


def grid_to_npz(grid) -> bytes:
    """An :class:`~aislemind.maps.OccupancyGrid` as ``.npz`` bytes (free, unknown, resolution, origin)."""
    buf = io.BytesIO()
    arrays = {
        "free": np.asarray(grid.free, dtype=bool),
        "resolution": np.array(grid.resolution, dtype=float),
        "origin": np.array(grid.origin, dtype=float),
    }
    if grid.unknown is not None:
        arrays["unknown"] = np.asarray(grid.unknown, dtype=bool)
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]  # numpy stub: a ** dict could fill its allow_pickle: bool
    return buf.getvalue()


def grid_from_npz(data: bytes, source: str):
    """Inverse of :func:`grid_to_npz`."""
    from ..maps import OccupancyGrid

    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        unknown = z["unknown"] if "unknown" in z.files else None
        return OccupancyGrid(
            free=z["free"], resolution=float(z["resolution"]), origin=tuple(float(v) for v in z["origin"]),  # type: ignore[arg-type]
            unknown=unknown, source=source,
        )


def goals_json(goals) -> list[dict]:
    """Goals as JSON-able dicts (id, x, y, and added_at / removed_at when set)."""
    out = []
    for g in goals:
        d = {"id": g.id, "x": float(g.x), "y": float(g.y)}
        if g.added_at is not None:
            d["addedAt"] = float(g.added_at)
        if g.removed_at is not None:
            d["removedAt"] = float(g.removed_at)
        out.append(d)
    return out


def goals_from_json(items: list[dict]) -> tuple[Goal, ...]:
    """Inverse of :func:`goals_json`."""
    from ..graph import Goal

    return tuple(Goal(str(d["id"]), float(d["x"]), float(d["y"]), d.get("addedAt"), d.get("removedAt")) for d in items)


def _is_json(payload: bytes) -> bool:
    """Whether ``payload`` is one strict JSON document (no NaN / Infinity) of at most
    :data:`MAX_PAYLOAD` bytes: it goes on its topic's JSON channel, else on :data:`RAW`."""
    if not payload or len(payload) > MAX_PAYLOAD:
        return False
    try:
        _loads(payload)
    except (ValueError, UnicodeDecodeError, RecursionError):  # orjson.JSONDecodeError is a ValueError
        return False
    return True


def _strict_loads(payload: bytes) -> object:
    return json.loads(payload, parse_constant=_refuse)


_loads: Callable[[bytes], object]
try:  # orjson (if installed) is strict already and several times faster
    from orjson import loads as _loads
except ImportError:  # pragma: no cover - orjson is optional
    _loads = _strict_loads


def _refuse(name: str) -> float:
    raise ValueError(name)


def _vda_version(prefix: str) -> str | None:
    last = prefix.rsplit("/", 1)[-1].lower()
    return {"v2": "2.1.0", "v3": "3.0.0"}.get(last)


class Recorder:
    """Write everything an :class:`~aislemind.service.Engine` sees and says to MCAP files.

    Parameters
    ----------
    path : str or Path
        ``FILE.mcap``; the files written are ``FILE-0001.mcap``, ``FILE-0002.mcap``, ...
    engine : Engine
        The engine to record; :meth:`attach` adds the recorder to its taps.
    max_bytes : int
        A file is closed before it would grow past this many bytes (at least 64 KiB).
    keep : int or None
        Keep at most this many files, deleting the oldest (None: keep all).
    compression : bool
        zstd-compress the chunks.
    flush_seconds : float
        Write the chunk in progress out at least this often (log time), so that a service
        killed without a clean stop loses at most this much of its recording.

    Raises
    ------
    ParameterError
        When ``max_bytes`` or ``keep`` is out of range, or a file's fixed part (floorplan and
        settings) leaves no room for messages.
    """

    @staticmethod
    def check_path(path: str | Path) -> None:
        """Refuse a folder as the recording's name (``recs/`` would be recorded as
        ``recs-0001.mcap`` beside it): a :class:`ParameterError` naming a file to give."""
        if Path(path).is_dir() or str(path).endswith(("/", "\\")):
            raise ParameterError(f"--record {path}: is a folder (give a file name in it, such as {Path(path) / 'shift.mcap'})")

    def __init__(
        self,
        path: str | Path,
        engine: Engine,
        max_bytes: int = DEFAULT_MAX_BYTES,
        keep: int | None = None,
        compression: bool = True,
        flush_seconds: float = 1.0,
    ) -> None:
        if max_bytes < MIN_MAX_BYTES:
            raise ParameterError(f"--record-max-bytes must be at least {MIN_MAX_BYTES} (got {max_bytes})")
        if keep is not None and keep < 1:
            raise ParameterError(f"--record-keep must be at least 1 (got {keep})")
        self.check_path(path)
        self.path = Path(path)
        self.engine = engine
        self.max_bytes = int(max_bytes)
        self.keep = keep
        self.compression = compression
        self.files: list[Path] = []  # the files on disk, oldest first
        self._index = 0
        self.messages = 0
        self.failed: str | None = None
        self._wall0 = time.time_ns()
        self._mono0 = engine.clock()
        self._last_ns = 0
        self.flush_seconds = flush_seconds
        self._flushed_ns = 0
        self._writer: Writer | None = None
        self._stream: BinaryIO | None = None
        self._floorplan = grid_to_npz(engine.grid)
        self._open()

    # -- the engine's taps ---------------------------------------------------------
    def attach(self) -> Recorder:
        """Add to the engine's taps (and return self)."""
        self.engine.taps.append(self)
        return self

    def now_ns(self) -> int:
        """Log time: wall-clock ns at start plus the engine clock's advance (never going back)."""
        t = self._wall0 + round((self.engine.clock() - self._mono0) * 1e9)
        self._last_ns = max(t, self._last_ns)
        return self._last_ns

    def on_input(self, topic: str, payload: bytes) -> None:
        if _is_json(payload):
            self._write(topic, payload, self._schema_for)
        else:
            doc = {"topic": topic, "payloadBase64": base64.b64encode(payload[: MAX_PAYLOAD + 1]).decode()}
            self._write(RAW, json.dumps(doc).encode(), ("aislemind.recorder.raw", _RAW_SCHEMA))

    def on_output(self, out: Outgoing) -> None:
        from ._schemas import load_schema

        data = json.dumps(out.payload, separators=(",", ":"), allow_nan=False).encode()
        self._write(out.topic, data, ("aislemind.intention", load_schema("intention")))

    def on_goals(self, goals) -> None:
        self._write(EVENT_GOALS, json.dumps({"goals": goals_json(goals)}).encode(), ("aislemind.recorder.goals", _GOALS_SCHEMA))

    def on_tick(self) -> None:
        self._write(EVENT_TICK, b"{}", ("aislemind.recorder.tick", _TICK_SCHEMA))

    def on_goals_refused(self) -> None:
        self._write(EVENT_REFUSED, b"{}", ("aislemind.recorder.goals-refused", _REFUSED_SCHEMA))

    # -- files -----------------------------------------------------------------------
    def _schema_for(self, topic: str) -> tuple[str, dict] | None:
        """The (name, JSON Schema) of an input topic's channel (None: schemaless)."""
        from ._schemas import load_schema, vda_schema

        kind_id = self.engine.classify(topic)
        kind = kind_id[0] if kind_id else None
        if kind in ("pose", "goal"):
            return f"aislemind.{kind}", load_schema(kind)
        if kind in ("state", "visualization", "connection"):
            for p in self.engine.config.vda_prefixes:
                if topic.startswith(p + "/"):
                    v = _vda_version(p)
                    if v is not None:
                        return f"vda5050.{v}.{kind}", vda_schema(v, kind)
        return None

    def _metadata(self, index: int) -> dict[str, str]:
        eng = self.engine
        cfg = dataclasses.asdict(eng.config)
        from .. import __version__

        return {
            "format": FORMAT,
            "segment": str(index),
            "site": eng.config.site,
            "started": format_timestamp(time.time_ns() // 1000),
            "config": json.dumps(cfg),
            "params": json.dumps(dataclasses.asdict(eng.params)),
            "goals": json.dumps(goals_json(eng.goals.values())),
            "wanted": json.dumps(goals_json(eng.wanted.values())),
            "originUs": "" if eng.origin_us is None else str(eng.origin_us),
            "floorplanSource": str(eng.grid.source),
            "aislemind": __version__,
        }

    def _open(self) -> None:
        require("mcap", "--record")
        from mcap.writer import CompressionType, Writer

        self._index += 1
        index = self._index
        path = segment_path(self.path, index)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = stream = path.open("wb")
        except OSError as exc:
            if index == 1:  # at start: the command line's fault, one line
                raise InputError(f"{path}: cannot write the recording ({exc.strerror or exc})") from None
            raise
        self._chunk_size = max(4096, min(1024 * 1024, self.max_bytes // 16))
        self._writer = writer = Writer(
            stream, chunk_size=self._chunk_size,
            compression=CompressionType.ZSTD if self.compression else CompressionType.NONE,
        )
        writer.start(profile="", library="aislemind")
        writer.add_metadata("aislemind.recording", self._metadata(index))
        t = self.now_ns()
        writer.add_attachment(create_time=t, log_time=t, name="floorplan.npz", media_type="application/x-npz",
                              data=self._floorplan)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._summary_reserve = 1024
        self._pending = 0
        self._size_seen = stream.tell()
        self._chunks = 0
        self._file_messages = 0
        self._flushed_ns = self._last_ns
        self.files.append(path)
        if self._size_seen + self._summary_reserve + 4096 >= self.max_bytes:
            raise ParameterError(
                f"--record-max-bytes {self.max_bytes} leaves no room for messages: the floorplan and settings "
                f"at the start of every file take {self._size_seen} bytes"
            )
        if self.keep is not None:
            while len(self.files) > self.keep:
                old = self.files.pop(0)
                old.unlink(missing_ok=True)

    def _channel(self, topic: str, schema) -> int:
        """The channel id of ``topic``; ``schema`` (name, doc), None, or a function of the topic
        giving them, is used when the channel is new in this file."""
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        writer = self._writer
        assert writer is not None  # called by _write only, with a file open
        if callable(schema):
            schema = schema(topic)
        sid = 0
        if schema is not None:
            name, doc = schema
            sid = self._schemas.get(name, 0)
            if not sid:
                data = json.dumps(doc).encode()
                sid = writer.register_schema(name=name, encoding="jsonschema", data=data)
                self._schemas[name] = sid
                self._summary_reserve += len(data) + len(name) + 32  # repeated in the summary
        cid = writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self._channels[topic] = cid
        # the channel repeated in the summary, its count in the statistics, its index per chunk
        self._summary_reserve += 2 * len(topic) + 64
        return cid

    def _write(self, topic: str, data: bytes, schema) -> None:
        if self._writer is None or self.failed is not None:
            return
        try:
            t = self.now_ns()
            need = len(data) + len(topic) + 64
            full = topic not in self._channels and len(self._channels) >= MAX_CHANNELS
            if (full or self._estimate() + need > self.max_bytes) and self._file_messages:
                self._rotate()
            cid = self._channel(topic, schema)
            self._writer.add_message(channel_id=cid, log_time=t, publish_time=t, data=data, sequence=self.messages)
            self.messages += 1
            self._file_messages += 1
            if t - self._flushed_ns >= self.flush_seconds * 1e9:  # a killed service loses at most this much
                self._writer.flush()
                self._flushed_ns = t
            assert self._stream is not None  # open whenever the writer is
            size = self._stream.tell()
            if size != self._size_seen:  # a chunk went out (the message just added included)
                self._size_seen, self._pending = size, 0
                self._chunks += 1
            else:
                self._pending += len(data) + 56  # the record and its message index entry
        except Exception as exc:  # noqa: BLE001 - a full disk, or anything else the recorder meets, must not stop the service
            self.failed = f"{exc.strerror or exc}" if isinstance(exc, OSError) else f"{type(exc).__name__}: {exc}"
            log.error("recording stopped: %s: %s", self.files[-1] if self.files else self.path, self.failed)

    def _estimate(self) -> int:
        """An upper bound of the current file's size if it were closed now."""
        n_ch = len(self._channels)
        return (self._size_seen + self._pending + self._summary_reserve
                + (self._chunks + 1) * (96 + 12 * n_ch) + self._pending // 4 + 512)

    def _rotate(self) -> None:
        self._finish()
        self._open()

    def _finish(self) -> None:
        if self._writer is not None:
            self._writer.finish()
            assert self._stream is not None  # open whenever the writer is
            self._stream.close()
            self._writer = None

    def close(self) -> None:
        """Finish the current file (footer and index); the recorder writes nothing more."""
        try:
            self._finish()
        except OSError as exc:
            log.error("recording: cannot finish %s: %s", self.files[-1], exc.strerror or exc)
        if self in self.engine.taps:
            self.engine.taps.remove(self)

    def __enter__(self) -> Recorder:
        return self.attach()

    def __exit__(self, *exc) -> None:
        self.close()
