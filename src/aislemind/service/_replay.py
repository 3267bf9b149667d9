"""``aislemind replay FILE.mcap``: re-estimate a recording of ``aislemind serve --record``.

The recording holds every input message in arrival order, the goal sets the engine
installed and its expiry checks (see :mod:`aislemind.service._record`). Replaying feeds
them, in the same order and with the recorded log times as the engine's clock, to a fresh
:class:`~aislemind.service.Engine` built from the recording's own floorplan, settings,
goals and parameters (or parameters given instead): with the same parameters it gives the
same intentions the service published.
"""

from __future__ import annotations

import base64
import json
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._errors import InputError
from .._warnings import AislemindWarning
from ._record import (
    EVENT_GOALS,
    EVENT_REFUSED,
    EVENT_TICK,
    FORMAT,
    RAW,
    goals_from_json,
    grid_from_npz,
    require,
    segment_paths,
)

if TYPE_CHECKING:
    from ..estimation import Params
    from ._engine import Engine

__all__ = ["Recording", "ReplayResult", "compare_intentions", "open_recording", "recording_size", "replay"]


@dataclass
class Recording:
    """What a recording's first file says about the service that wrote it."""

    paths: list[Path]
    meta: dict[str, str]
    floorplan: bytes

    @property
    def site(self) -> str:
        return self.meta.get("site", "")

    def params(self) -> Params:
        from ..estimation import Params

        doc = json.loads(self.meta["params"])
        known = {f.name for f in fields(Params)}
        # parameters added since: off, as the code that recorded the file had them
        older = {"persistence": 0.0, "reorientation": 0.0}
        return Params(**{**older, **{k: v for k, v in doc.items() if k in known}})

    def config(self):
        from ._engine import EngineConfig

        doc = json.loads(self.meta["config"])
        for k in ("shard", "vda_prefixes", "manufacturers"):
            if k in doc and isinstance(doc[k], list):
                doc[k] = tuple(doc[k])
        known = {f.name for f in fields(EngineConfig)}
        return EngineConfig(**{k: v for k, v in doc.items() if k in known})

    def grid(self):
        try:
            return grid_from_npz(self.floorplan, source=f"{self.paths[0].name}:floorplan.npz")
        except Exception as exc:  # noqa: BLE001 - zipfile, numpy and array errors alike: the file is damaged
            raise InputError(f"{self.paths[0]}: recording damaged: its floorplan cannot be read ({type(exc).__name__}: {exc})") from None

    def goals(self):
        return goals_from_json(json.loads(self.meta.get("goals", "[]")))


@dataclass
class ReplayResult:
    """The intentions a replay gave and the ones the recording holds (payload dicts, in order)."""

    intentions: list[dict] = field(default_factory=list)
    recorded: list[dict] = field(default_factory=list)
    messages: int = 0
    truncated: list[str] = field(default_factory=list)  # the files that end early (a killed service)
    engine: Engine | None = None


def _records(path: Path, cut: list[str] | None = None) -> Iterator[Any]:
    """The data-section records of one MCAP file; a file that ends early (not closed) stops
    with an :class:`AislemindWarning` (and its name added to ``cut``), a file that is not MCAP
    raises :class:`InputError`."""
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    try:
        fh = path.open("rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot read recording ({exc.strerror or exc})") from None
    with fh:
        n = 0
        try:
            for rec in StreamReader(fh, validate_crcs=True, record_size_limit=1 << 30).records:
                if isinstance(rec, DataEnd):
                    return
                n += 1
                yield rec
        except Exception as exc:  # noqa: BLE001 - only the MCAP parser runs here (a consumer's errors stay its own)
            what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            if n == 0:
                raise InputError(f"{path}: not an MCAP recording ({what})") from None
            warnings.warn(f"{path}: recording ends early or is damaged after {n} records ({what}); "
                          "replayed what came before", AislemindWarning, stacklevel=2)
            if cut is not None:
                cut.append(str(path))
            return
        # the records ran out cleanly between two of them, but a closed recording ends with
        # its DataEnd record: this one was cut short there (a killed recorder)
        if n == 0:
            raise InputError(f"{path}: not an MCAP recording (no records)")
        warnings.warn(f"{path}: recording ends early or is damaged after {n} records (no data end); "
                      "replayed what came before", AislemindWarning, stacklevel=2)
        if cut is not None:
            cut.append(str(path))


def open_recording(path: str | Path) -> Recording:
    """A recording of ``aislemind serve --record``: its files and the first file's metadata
    and floorplan.

    Parameters
    ----------
    path : str or Path
        One file, or ``FILE.mcap`` whose segments ``FILE-0001.mcap``, ... exist.

    Returns
    -------
    Recording

    Raises
    ------
    InputError
        No such file, not MCAP, or not written by ``aislemind serve --record``.
    """
    from mcap.records import Attachment, Metadata

    require("mcap", "replay")
    paths = segment_paths(path)
    if not paths:
        raise InputError(f"{path}: no such recording (nor {Path(path).stem}-0001{Path(path).suffix or '.mcap'})")
    meta: dict[str, str] | None = None
    floor: bytes | None = None
    for rec in _records(paths[0]):
        if isinstance(rec, Metadata) and rec.name == "aislemind.recording":
            meta = dict(rec.metadata)
        elif isinstance(rec, Attachment) and rec.name == "floorplan.npz":
            floor = rec.data
        if meta is not None and floor is not None:
            break
    if meta is None or floor is None or meta.get("format") != FORMAT:
        raise InputError(f"{paths[0]}: not an aislemind recording (no '{FORMAT}' metadata and floorplan)")
    return Recording(paths, meta, floor)


def replay(path: str | Path, params: Params | None = None, progress=None, on_engine=None,
           speed: float | None = None) -> ReplayResult:
    """Re-estimate a recording.

    Parameters
    ----------
    path : str or Path
        The recording (see :func:`open_recording`).
    params : Params, optional
        Parameters to estimate with (default: the recorded ones).
    progress : callable, optional
        ``progress(iterator) -> iterator`` wrapped round the message stream (a progress bar).
    on_engine : callable, optional
        Called with the replay's engine before the first message (to add taps, e.g. a
        :class:`~aislemind.service.FoxgloveBridge`).
    speed : float, optional
        Pace the messages at this many times their recorded rate (None or 0: as fast as possible).

    Returns
    -------
    ReplayResult
        Every intention in order, with ``timestamp`` set to its pose message's log time, and
        the recorded intentions.
    """
    from ._engine import Engine
    from ._messages import format_timestamp

    rec = open_recording(path)
    now = [0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        engine = Engine(rec.grid(), rec.goals(), params or rec.params(), rec.config(), clock=lambda: now[0])
    origin = rec.meta.get("originUs", "")
    if origin:
        engine.origin_us = int(origin)
    result = ReplayResult(engine=engine)
    stream = _messages(rec.paths, result.truncated)
    if progress is not None:
        stream = progress(stream)
    if on_engine is not None:
        on_engine(engine)
    start: tuple[float, int] | None = None
    for topic, log_time, data in stream:
        now[0] = log_time / 1e9
        if speed:
            if start is None:
                start = (time.monotonic(), log_time)
            ahead = start[0] + (log_time - start[1]) / 1e9 / speed - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
        if topic == RAW:
            doc = json.loads(data)
            topic, data = doc["topic"], base64.b64decode(doc["payloadBase64"])
        elif topic == EVENT_GOALS:
            goals = goals_from_json(json.loads(data)["goals"])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                engine.install(goals, engine.build_template(goals))
            continue
        elif topic == EVENT_TICK:
            engine.tick()
            continue
        elif topic == EVENT_REFUSED:
            engine.refuse_wanted()
            continue
        elif topic.endswith("/intention") and engine.classify(topic) is None:
            result.recorded.append(json.loads(data))
            continue
        result.messages += 1
        out = engine.handle(topic, data)
        if out is not None:
            payload = dict(out.payload)
            payload["timestamp"] = format_timestamp(log_time // 1000)
            result.intentions.append(payload)
    return result


def _messages(paths: list[Path], cut: list[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time ns, data) of every message of every file, in recording order (the
    names of files that end early added to ``cut``)."""
    from mcap.records import Channel, Message

    for p in paths:
        channels: dict[int, str] = {}
        for rec in _records(p, cut):
            if isinstance(rec, Channel):
                channels[rec.id] = rec.topic
            elif isinstance(rec, Message):
                topic = channels.get(rec.channel_id)
                if topic is None:
                    raise InputError(f"{p}: message on channel {rec.channel_id}, which the file never declares")
                yield topic, rec.log_time, rec.data


def compare_intentions(a: list[dict], b: list[dict]) -> float:
    """The largest difference between two intention lists' probabilities.

    Parameters
    ----------
    a, b : list of dict
        Intention payloads in order (e.g. the two lists of a :func:`replay` result).

    Returns
    -------
    float
        The largest absolute difference of any goal's, *unknown*'s or *irrational*'s
        probability; ``inf`` when the lists' lengths, workers, pose times, states or goal
        sets differ.
    """
    if len(a) != len(b):
        return float("inf")
    worst = 0.0
    for x, y in zip(a, b):
        if (x["workerId"], x["poseTimestamp"], x["state"]) != (y["workerId"], y["poseTimestamp"], y["state"]):
            return float("inf")
        if set(x["goals"]) != set(y["goals"]):
            return float("inf")
        for g, p in x["goals"].items():
            worst = max(worst, abs(p - y["goals"][g]))
        worst = max(worst, abs(x["unknown"] - y["unknown"]), abs(x["irrational"] - y["irrational"]))
    return worst


def recording_size(paths: list[Path]) -> int:
    """The number of messages in a recording's files, from their summaries: for a progress bar.

    Parameters
    ----------
    paths : list of Path
        The files (``Recording.paths`` of :func:`open_recording`).

    Returns
    -------
    int
        0 when a file cannot be read or has no summary (e.g. one not closed cleanly).
    """
    from mcap.reader import make_reader

    total = 0
    for p in paths:
        try:
            with p.open("rb") as fh:
                summary = make_reader(fh).get_summary()
        except Exception:  # noqa: BLE001 - only a hint for the progress bar
            return 0
        if summary is None or summary.statistics is None:
            return 0
        total += summary.statistics.message_count
    return total
