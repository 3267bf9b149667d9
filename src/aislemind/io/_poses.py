"""Worker poses in, estimates out: CSV and JSON Lines."""

from __future__ import annotations

import csv
import json
import math
import warnings
from array import array
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError
from .._validation import cut, open_input, parse_decimal, skip_time_outliers, text_lines
from .._warnings import AislemindWarning
from ._report import SkipReport

if TYPE_CHECKING:
    from ..estimation import Estimate

__all__ = ["Poses", "read_poses", "write_poses", "EstimateWriter"]


@dataclass(frozen=True, eq=False)
class Poses:
    """A worker's poses: t (s), x, y (m), theta (rad; NaN where the file had none).

    ``theta_blank`` marks the rows whose theta cell was empty: their heading is the
    direction of motion, as for a file without a theta column.
    """

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    theta: NDArray[np.float64]
    has_theta: bool
    theta_blank: NDArray[np.bool_] | None = None

    def __len__(self) -> int:
        return len(self.t)

    def rows(self):
        """Iterate ``(t, x, y, theta or None)``; None: the direction of motion."""
        blank = self.theta_blank if self.theta_blank is not None else np.zeros(len(self.t), bool)
        for t, x, y, th, b in zip(self.t, self.x, self.y, self.theta, blank):
            yield float(t), float(x), float(y), (float(th) if self.has_theta and not b else None)


def read_poses(path: str | Path) -> tuple[Poses, SkipReport]:
    """Read a poses CSV with header ``t,x,y[,theta]`` (seconds, metres, radians; ``yaw``,
    ROS's name, is read as ``theta``). Columns in any order; a column it does not read
    is warned about (:class:`AislemindWarning`): a heading under another name would
    otherwise be dropped without a word.

    UTF-8, with or without a byte order mark. Values must be plain decimal numbers
    (``12``, ``-0.5``, ``1e3``; ``nan`` and ``inf`` too): rows that cannot be parsed
    (wrong number of fields, anything else such as ``1_000``) are skipped and
    counted. An empty theta cell means "the direction of motion". A row whose time
    runs ahead of the rows after it (a glitched stamp such as t = 1e9) is skipped
    and counted, so that it does not become the clock that every later row is
    behind. NaN and infinite values are kept: the estimator skips and counts them,
    as it does time going backwards and poses off the floor. Headings that look
    like degrees (beyond 2 pi in more than 5 % of the rows) raise an
    :class:`AislemindWarning`.

    Raises
    ------
    InputError
        When the file cannot be read or the header lacks ``t``, ``x`` or ``y``.
    """
    path = Path(path)
    report = SkipReport(path.name)
    with open_input(path, "poses file") as fh:
        reader = csv.reader(text_lines(fh, path, "poses file"))
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(f"{path}: empty poses file (expected a header t,x,y[,theta])") from None
        except (csv.Error, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: not a CSV file ({cut(str(exc), 120)})") from None
        except OSError as exc:
            raise InputError(f"{path}: cannot read poses file ({exc.strerror or exc})") from None
        names = [h.strip().lower() for h in header]
        missing = [c for c in ("t", "x", "y") if c not in names]
        if missing:
            raise InputError(
                f"{path}: missing column {', '.join(repr(m) for m in missing)} (header is {cut(','.join(header), 120)})"
            )
        twice = [c for c in ("t", "x", "y", "theta", "yaw") if names.count(c) > 1]
        if twice:
            raise InputError(f"{path}: column {twice[0]!r} appears {names.count(twice[0])} times in the header: which one is meant?")
        if "theta" in names and "yaw" in names:
            raise InputError(f"{path}: columns 'theta' and 'yaw' both give the heading: which one is meant?")
        it, ix, iy = names.index("t"), names.index("x"), names.index("y")
        heading = "theta" if "theta" in names else "yaw" if "yaw" in names else None  # yaw: ROS's name, radians
        ith = None if heading is None else names.index(heading)
        people = [h for h, n in zip(header, names) if n in _PERSON_COLUMNS]
        if people:
            warnings.warn(
                f"{path}: column {people[0].strip()!r} is not read: a poses file is one person's walk, so rows of "
                f"several people would read as one person jumping between them (split the file by {people[0].strip()!r})",
                AislemindWarning,
                stacklevel=2,
            )
        unread = [h.strip() for h, n in zip(header, names) if n not in ("t", "x", "y", heading) and n not in _PERSON_COLUMNS]
        if unread:
            more = f" and {len(unread) - 3} more" if len(unread) > 3 else ""
            hint = " (the heading is read from 'theta' or 'yaw', radians; without either it is the direction of motion)"
            warnings.warn(
                f"{path}: {'columns' if len(unread) > 1 else 'column'} {', '.join(cut(u, 40) for u in unread[:3])}{more} "
                f"not read{hint if heading is None else ''}",
                AislemindWarning,
                stacklevel=2,
            )

        def parsed():
            for lineno, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) != len(names):
                    report.add("row with the wrong number of fields", lineno)
                    continue
                try:
                    vals = [parse_decimal(row[i]) for i in (it, ix, iy)]
                    blank = ith is None or not row[ith].strip()
                    th = math.nan if blank else parse_decimal(row[ith])
                except ValueError:
                    report.add("row with a non-numeric value (only plain decimal numbers are read)", lineno)
                    continue
                yield vals[0], (lineno, vals[1], vals[2], th, blank)

        cols = [array("d") for _ in range(4)]  # 8 bytes a value, not a list of float objects
        blanks = array("b")
        try:
            for t, (_, x, y, th, blank) in skip_time_outliers(
                parsed(), report, "row whose time is far ahead of the rows after it (an outlier)"
            ):
                for c, v in zip(cols, (t, x, y, th)):
                    c.append(v)
                blanks.append(blank)
        except (csv.Error, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: unreadable CSV ({cut(str(exc), 120)})") from None
        except OSError as exc:
            raise InputError(f"{path}: cannot read poses file ({exc.strerror or exc})") from None
    arr = [np.frombuffer(c, dtype=float).copy() for c in cols]
    if ith is not None:
        _warn_if_degrees(path, arr[3])
    _warn_if_milliseconds(path, arr[0], arr[1], arr[2])
    return Poses(arr[0], arr[1], arr[2], arr[3], ith is not None, np.frombuffer(blanks, dtype=np.int8).astype(bool)), report


# header names that say a row belongs to one of several people
_PERSON_COLUMNS = frozenset(
    {"id", "track", "track_id", "trackid", "person", "person_id", "agent", "agent_id", "worker", "worker_id", "pedestrian", "ped_id"}
)


def _warn_if_degrees(path: Path, theta: NDArray[np.float64]) -> None:
    """Say so when the headings look like degrees (aislemind reads radians)."""
    th = np.abs(theta[np.isfinite(theta)])
    if len(th) and np.count_nonzero(th > 2 * math.pi + 0.01) > 0.05 * len(th) and th.max() <= 720:
        warnings.warn(
            f"{path}: theta goes up to {th.max():.4g} in {np.count_nonzero(th > 2 * math.pi + 0.01)} of {len(th)} rows: "
            "that looks like degrees, but theta is read in radians",
            AislemindWarning,
            stacklevel=3,
        )


def _warn_if_milliseconds(path: Path, t: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64]) -> None:
    """Say so when the walk is implausibly slow with long time steps: times in milliseconds
    (or finer) where aislemind reads seconds."""
    with np.errstate(invalid="ignore"):
        dt, step = np.diff(t), np.hypot(np.diff(x), np.diff(y))
        moving = np.isfinite(dt) & np.isfinite(step) & (dt > 0) & (step > 0.02)
    if np.count_nonzero(moving) < 10:
        return
    speed = float(np.median(step[moving] / dt[moving]))
    gap = float(np.median(dt[moving]))
    # a walk goes somewhere: over ten rows it gets most of the way its steps add up to (a
    # person standing, logged with jitter, gets about a third)
    n = len(x) - 10
    if n < 1:
        return
    with np.errstate(invalid="ignore", divide="ignore"):
        reach = np.hypot(x[10:] - x[:-10], y[10:] - y[:-10]) / np.convolve(np.nan_to_num(step), np.ones(10), "valid")[:n]
    reach = reach[np.isfinite(reach)]  # windows with a NaN row or no motion say nothing
    if not (len(reach) and np.median(reach) > 0.7):
        return
    # read in a finer unit the walk would be a walk (0.2-3 m/s) and the rows 1 ms to 10 s apart:
    # a person standing, logged every few seconds with some jitter, is not
    for unit, per_s in (("milliseconds", 1e3), ("microseconds", 1e6), ("nanoseconds", 1e9)):
        if gap >= 10.0 and 0.2 <= speed * per_s <= 3.0 and 1e-3 <= gap / per_s <= 10.0:
            warnings.warn(
                f"{path}: the walker moves at a median {speed:.2g} m/s, {gap:.4g} time units between rows: that looks "
                f"like {unit} ({speed * per_s:.2g} m/s), but t is read in seconds",
                AislemindWarning,
                stacklevel=3,
            )
            return


def write_poses(path: str | Path, t: Sequence[float], x: Sequence[float], y: Sequence[float], theta: Sequence[float]) -> None:
    """Write a poses CSV (header ``t,x,y,theta``)."""
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "x", "y", "theta"])
        for row in zip(t, x, y, theta):
            w.writerow([f"{row[0]:.4f}", f"{row[1]:.4f}", f"{row[2]:.4f}", f"{row[3]:.5f}"])


class EstimateWriter:
    """Write estimates as CSV (``t,state,p_<goal>…,p_unknown,p_irrational``) or JSON Lines.

    The CSV has a column for every goal in ``goal_ids``, left empty while that goal
    is not active. The format follows the file suffix (``.jsonl`` / ``.json`` for
    JSON Lines, anything else CSV).
    """

    def __init__(self, path: str | Path, goal_ids: Sequence[str]) -> None:
        self.path = Path(path)
        self.goal_ids = list(goal_ids)
        self.jsonl = self.path.suffix.lower() in (".jsonl", ".json", ".ndjson")
        try:
            self._fh: IO[str] = self.path.open("w", newline="")
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write the estimates ({exc.strerror or exc})") from None
        self.count = 0
        with self._os_errors():
            if not self.jsonl:
                self._csv = csv.writer(self._fh)
                self._csv.writerow(["t", "state", *(f"p_{g}" for g in self.goal_ids), "p_unknown", "p_irrational"])

    @contextmanager
    def _os_errors(self) -> Iterator[None]:
        try:
            yield
        except OSError as exc:
            try:
                self._fh.close()
            except OSError:
                pass
            raise InputError(f"{self.path}: cannot write the estimates ({exc.strerror or exc})") from None

    def write(self, e: Estimate) -> None:
        with self._os_errors():
            self._write(e)

    def _write(self, e: Estimate) -> None:
        if self.jsonl:
            rec = {
                "t": round(e.t, 6),
                "state": e.state,
                "p": {k: round(v, 6) for k, v in e.probabilities.items()},
                "v": {g: round(float(v), 6) for g, v in zip(e.goal_ids, e.v)},
            }
            self._fh.write(json.dumps(rec) + "\n")
        else:
            p = dict(zip(e.goal_ids, e.p_goals))
            self._csv.writerow(
                [f"{e.t:.4f}", e.state, *(f"{p[g]:.6f}" if g in p else "" for g in self.goal_ids),
                 f"{e.p_unknown:.6f}", f"{e.p_irrational:.6f}"]
            )
        self.count += 1

    def close(self) -> None:
        if not self._fh.closed:
            with self._os_errors():
                self._fh.close()

    def __enter__(self) -> EstimateWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
