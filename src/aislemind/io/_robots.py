"""Robot fleet positions over time, as JSON Lines."""

from __future__ import annotations

import json
import math
from collections.abc import Generator, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError
from .._validation import open_input, skip_time_outliers
from ._report import SkipReport

__all__ = ["MAX_LINE", "RobotStream", "RobotTrack", "read_robots", "write_robots"]


@dataclass(frozen=True, eq=False)
class RobotTrack:
    """The fleet's positions, piecewise constant in time.

    Each frame holds from its time until the next frame's. Before the first frame
    there are no robots.

    Attributes
    ----------
    times : (f,) ndarray of float, seconds, strictly increasing
    frames : tuple of (k_i, 2) ndarrays, metres
    ids : tuple of tuple of str
    """

    times: NDArray[np.float64]
    frames: tuple[NDArray[np.float64], ...]
    ids: tuple[tuple[str, ...], ...]

    def frame_index(self, t: float) -> int:
        """Index of the frame in force at time t (-1 before the first)."""
        return int(np.searchsorted(self.times, t, side="right")) - 1

    def at(self, t: float) -> NDArray[np.float64]:
        """(k, 2) robot positions at time ``t`` seconds, metres (empty before the first frame)."""
        i = self.frame_index(t)
        return self.frames[i] if i >= 0 else np.zeros((0, 2))

    def __len__(self) -> int:
        return len(self.times)


MAX_LINE = 1 << 20
"""Longest robots line read, bytes (about 20 000 robots); longer lines are skipped unread."""


def read_robots(path: str | Path) -> tuple[RobotTrack, SkipReport]:
    """Read a robots file: one JSON object per line, ``{"t": s, "robots": [{"id", "x", "y"}]}``.

    Blank lines and lines starting with ``#`` are ignored. A malformed line (bad
    JSON, a number too long or nesting too deep for JSON, a line longer than
    :data:`MAX_LINE` bytes, missing or non-finite ``t``/``x``/``y``, time not after
    the previous line, time far ahead of the lines after it) is skipped and counted
    in the returned report; a robot entry with bad coordinates is dropped from its
    frame and counted. The whole file is held in memory: to follow a long file in
    step with the poses, use :class:`RobotStream`.

    Raises
    ------
    InputError
        When the file cannot be read.
    """
    report = SkipReport(Path(path).name)
    times: list[float] = []
    frames: list[NDArray[np.float64]] = []
    ids: list[tuple[str, ...]] = []
    for t, pts, names in _frames(Path(path), report):
        times.append(t)
        frames.append(pts)
        ids.append(names)
    return RobotTrack(np.array(times, dtype=float), tuple(frames), tuple(ids)), report


class RobotStream:
    """A robots file read lazily, frame by frame, in step with increasing query times.

    The same reading rules as :func:`read_robots`, and the same :meth:`at` /
    :meth:`frame_index` for times that do not go back; memory stays that of a few
    frames however long the file. A query earlier than the frame in force returns
    that frame (the file is not read backwards). :attr:`report` counts the bad lines
    read so far. Use as a context manager, or :meth:`close` it.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.report = SkipReport(self.path.name)
        self._it = _frames(self.path, self.report)
        self._index = -1
        self._current: tuple[float, NDArray[np.float64], tuple[str, ...]] | None = None
        self._next = self._pull()

    def _pull(self) -> tuple[float, NDArray[np.float64], tuple[str, ...]] | None:
        return next(self._it, None)

    def frame_index(self, t: float) -> int:
        """Index of the frame in force at time t (-1 before the first), reading on as needed."""
        while self._next is not None and self._next[0] <= t:
            self._current, self._next = self._next, self._pull()
            self._index += 1
        return self._index

    @property
    def frame_time(self) -> float | None:
        """Time of the frame in force, seconds (None before the first)."""
        return None if self._current is None else self._current[0]

    @property
    def next_time(self) -> float | None:
        """Time of the next frame not yet in force, seconds (the first one before any query
        reaches it); None when the file has no more."""
        return None if self._next is None else float(self._next[0])

    def at(self, t: float) -> NDArray[np.float64]:
        """(k, 2) robot positions at time ``t`` seconds, metres (empty before the first frame)."""
        self.frame_index(t)
        return self._current[1] if self._current is not None else np.zeros((0, 2))

    def ids_at(self, t: float) -> tuple[str, ...]:
        """The ids of the robots of :meth:`at`."""
        self.frame_index(t)
        return self._current[2] if self._current is not None else ()

    def close(self) -> None:
        self._it.close()

    def __enter__(self) -> RobotStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of each line, read in pieces of at most :data:`MAX_LINE` bytes;
    the text is the marker ``_TOO_LONG`` or ``_NOT_UTF8`` for a line that cannot be read."""
    with open_input(path, "robots file") as fh:
        lineno = 0
        try:
            while True:
                raw = fh.readline(MAX_LINE + 1)
                if not raw:
                    return
                lineno += 1
                if len(raw) > MAX_LINE and not raw.endswith(b"\n"):
                    while raw and not raw.endswith(b"\n"):  # skip the rest unread, in bounded pieces
                        raw = fh.readline(MAX_LINE)
                    yield lineno, _TOO_LONG
                    continue
                if lineno == 1 and raw.startswith(b"\xef\xbb\xbf"):
                    raw = raw[3:]
                try:
                    yield lineno, raw.decode("utf-8")
                except UnicodeDecodeError:
                    yield lineno, _NOT_UTF8
        except OSError as exc:
            raise InputError(f"{path}: cannot read robots file ({exc.strerror or exc})") from None


_TOO_LONG = "\x00too long"
_NOT_UTF8 = "\x00not utf-8"


def _parsed(path: Path, report: SkipReport) -> Iterator[tuple[float, tuple[int, NDArray[np.float64], tuple[str, ...]]]]:
    for lineno, line in _lines(path):
        if line is _TOO_LONG:
            report.add(f"line longer than {MAX_LINE} bytes (not read)", lineno)
            continue
        if line is _NOT_UTF8:
            report.add("line that is not UTF-8 text", lineno)
            continue
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        try:
            obj = json.loads(s)
        except json.JSONDecodeError:
            report.add("line that is not JSON", lineno)
            continue
        except (ValueError, RecursionError):
            report.add("line with a number too long or nesting too deep for JSON", lineno)
            continue
        if not isinstance(obj, dict) or "t" not in obj or not isinstance(obj.get("robots", []), list):
            report.add("line without 't' or with 'robots' not a list", lineno)
            continue
        t = _num(obj["t"])
        if t is None:
            report.add("line with a non-numeric or non-finite 't'", lineno)
            continue
        pts: list[tuple[float, float]] = []
        names: list[str] = []
        for k, r in enumerate(obj.get("robots", [])):
            x = _num(r.get("x")) if isinstance(r, dict) else None
            y = _num(r.get("y")) if isinstance(r, dict) else None
            if x is None or y is None:
                report.add("robot entry with bad x/y (dropped from its line)", lineno)
                continue
            pts.append((x, y))
            names.append(str(r.get("id", f"robot{k}")))
        if len(set(names)) < len(names):  # two positions for one robot: both kept (each may be where it is)
            report.add("line naming a robot id twice (both positions kept)", lineno)
        frame = np.array(pts, dtype=float).reshape(-1, 2)
        frame.setflags(write=False)
        yield t, (lineno, frame, tuple(names))


def _frames(path: Path, report: SkipReport) -> Generator[tuple[float, NDArray[np.float64], tuple[str, ...]], None, None]:
    """The good frames of a robots file, lazily: (t, (k, 2) positions, ids)."""
    last = -math.inf
    for t, (lineno, frame, names) in skip_time_outliers(
        _parsed(path, report), report, "line whose time is far ahead of the lines after it (an outlier)"
    ):
        if t <= last:
            report.add("line whose time does not advance", lineno)
            continue
        last = t
        yield t, frame, names


def write_robots(path: str | Path, track: RobotTrack) -> None:
    """Write a :class:`RobotTrack` as JSON Lines (inverse of :func:`read_robots`)."""
    with Path(path).open("w") as fh:
        for t, pts, names in zip(track.times, track.frames, track.ids):
            robots = [{"id": n, "x": round(float(x), 4), "y": round(float(y), 4)} for n, (x, y) in zip(names, pts)]
            fh.write(json.dumps({"t": round(float(t), 4), "robots": robots}) + "\n")


def _num(v: object) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        f = float(v)
    except OverflowError:  # an integer beyond float
        return None
    return f if math.isfinite(f) else None
