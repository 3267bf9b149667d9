"""Worker poses in, estimates out: CSV and JSON Lines."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError
from ._report import SkipReport

if TYPE_CHECKING:
    from ..estimation import Estimate

__all__ = ["Poses", "read_poses", "write_poses", "EstimateWriter"]


@dataclass(frozen=True, eq=False)
class Poses:
    """A worker's poses: t (s), x, y (m), theta (rad; NaN where the file had none)."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    theta: NDArray[np.float64]
    has_theta: bool

    def __len__(self) -> int:
        return len(self.t)

    def rows(self):
        """Iterate ``(t, x, y, theta or None)``."""
        for t, x, y, th in zip(self.t, self.x, self.y, self.theta):
            yield float(t), float(x), float(y), (float(th) if self.has_theta else None)


def read_poses(path: str | Path) -> tuple[Poses, SkipReport]:
    """Read a poses CSV with header ``t,x,y[,theta]`` (seconds, metres, radians).

    Rows that cannot be parsed (wrong number of fields, a non-numeric value) are
    skipped and counted. NaN and infinite values are kept: the estimator skips
    and counts them, as it does time going backwards and poses off the floor.

    Raises
    ------
    InputError
        When the file cannot be read or the header lacks ``t``, ``x`` or ``y``.
    """
    path = Path(path)
    report = SkipReport(path.name)
    try:
        fh = path.open(newline="")
    except OSError as exc:
        raise InputError(f"{path}: cannot read poses file ({exc.strerror or exc})") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(f"{path}: empty poses file (expected a header t,x,y[,theta])") from None
        except (csv.Error, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: not a CSV file ({exc})") from None
        names = [h.strip().lower() for h in header]
        missing = [c for c in ("t", "x", "y") if c not in names]
        if missing:
            raise InputError(f"{path}: missing column {', '.join(repr(m) for m in missing)} (header is {','.join(header)})")
        it, ix, iy = names.index("t"), names.index("x"), names.index("y")
        ith = names.index("theta") if "theta" in names else None
        cols: list[list[float]] = [[], [], [], []]
        try:
            for lineno, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                if len(row) != len(names):
                    report.add("row with the wrong number of fields", lineno)
                    continue
                try:
                    vals = [float(row[i]) for i in (it, ix, iy)]
                    th = float(row[ith]) if ith is not None and row[ith].strip() else math.nan
                except ValueError:
                    report.add("row with a non-numeric value", lineno)
                    continue
                for c, v in zip(cols, [*vals, th]):
                    c.append(v)
        except (csv.Error, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: unreadable CSV ({exc})") from None
    arr = [np.array(c, dtype=float) for c in cols]
    return Poses(arr[0], arr[1], arr[2], arr[3], ith is not None), report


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
        self._fh: IO[str] = self.path.open("w", newline="")
        if not self.jsonl:
            self._csv = csv.writer(self._fh)
            self._csv.writerow(["t", "state", *(f"p_{g}" for g in self.goal_ids), "p_unknown", "p_irrational"])
        self.count = 0

    def write(self, e: Estimate) -> None:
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
        self._fh.close()

    def __enter__(self) -> EstimateWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
