"""Robot fleet positions over time, as JSON Lines."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError
from ._report import SkipReport

__all__ = ["RobotTrack", "read_robots", "write_robots"]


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


def read_robots(path: str | Path) -> tuple[RobotTrack, SkipReport]:
    """Read a robots file: one JSON object per line, ``{"t": s, "robots": [{"id", "x", "y"}]}``.

    Blank lines and lines starting with ``#`` are ignored. A malformed line (bad
    JSON, missing or non-finite ``t``/``x``/``y``, time not after the previous
    line) is skipped and counted in the returned report; a robot entry with bad
    coordinates is dropped from its frame and counted.

    Raises
    ------
    InputError
        When the file cannot be read.
    """
    path = Path(path)
    report = SkipReport(path.name)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read robots file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: robots file is not UTF-8 text") from None
    times: list[float] = []
    frames: list[NDArray[np.float64]] = []
    ids: list[tuple[str, ...]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        try:
            obj = json.loads(s)
        except json.JSONDecodeError:
            report.add("line that is not JSON", lineno)
            continue
        if not isinstance(obj, dict) or "t" not in obj or not isinstance(obj.get("robots", []), list):
            report.add("line without 't' or with 'robots' not a list", lineno)
            continue
        t = _num(obj["t"])
        if t is None:
            report.add("line with a non-numeric or non-finite 't'", lineno)
            continue
        if times and t <= times[-1]:
            report.add("line whose time does not advance", lineno)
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
        times.append(t)
        frames.append(np.array(pts, dtype=float).reshape(-1, 2))
        ids.append(tuple(names))
    for f in frames:
        f.setflags(write=False)
    return RobotTrack(np.array(times, dtype=float), tuple(frames), tuple(ids)), report


def write_robots(path: str | Path, track: RobotTrack) -> None:
    """Write a :class:`RobotTrack` as JSON Lines (inverse of :func:`read_robots`)."""
    with Path(path).open("w") as fh:
        for t, pts, names in zip(track.times, track.frames, track.ids):
            robots = [{"id": n, "x": round(float(x), 4), "y": round(float(y), 4)} for n, (x, y) in zip(names, pts)]
            fh.write(json.dumps({"t": round(float(t), 4), "robots": robots}) + "\n")


def _num(v: object) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    f = float(v)
    return f if math.isfinite(f) else None
