"""Paper-style probability plots: one line per goal over time, unknown black, irrational red.

The worker's true intention, when known, is shaded behind the lines: a band in
the goal's colour while it walks to that goal, red hatching while it wanders
or heads somewhere that is no known goal, grey while it stands.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError
from ._graph_plot import goal_color

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..estimation import Estimate

__all__ = [
    "IRRATIONAL_COLOR",
    "UNKNOWN_COLOR",
    "EstimateSeries",
    "draw_timeline",
    "read_estimates_csv",
    "read_truth_csv",
    "save_timeline_png",
    "series_from_estimates",
]

UNKNOWN_COLOR = "black"
IRRATIONAL_COLOR = "#d62728"


@dataclass(frozen=True, eq=False)
class EstimateSeries:
    """Estimates as arrays, for plotting.

    Attributes
    ----------
    t : (n,) ndarray of float, seconds
    state : tuple of str
    goal_ids : tuple of str
        Every goal that was ever active, in the order of the map's goal colours.
    p_goals : (n, g) ndarray of float
        NaN while a goal is not active.
    p_unknown, p_irrational : (n,) ndarray of float
    """

    t: NDArray[np.float64]
    state: tuple[str, ...]
    goal_ids: tuple[str, ...]
    p_goals: NDArray[np.float64]
    p_unknown: NDArray[np.float64]
    p_irrational: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.t)

    def at(self, t: float) -> int:
        """Index of the last estimate at or before ``t`` (-1 before the first)."""
        return int(np.searchsorted(self.t, t, side="right")) - 1


def series_from_estimates(estimates: Sequence[Estimate], goal_ids: Sequence[str] | None = None) -> EstimateSeries:
    """Collect :class:`~aislemind.estimation.Estimate` objects into an :class:`EstimateSeries`."""
    ids = list(goal_ids) if goal_ids is not None else list(dict.fromkeys(g for e in estimates for g in e.goal_ids))
    col = {g: j for j, g in enumerate(ids)}
    p = np.full((len(estimates), len(ids)), np.nan)
    for i, e in enumerate(estimates):
        for g, v in zip(e.goal_ids, e.p_goals, strict=True):
            if g in col:
                p[i, col[g]] = v
    return EstimateSeries(
        t=np.array([e.t for e in estimates], float),
        state=tuple(e.state for e in estimates),
        goal_ids=tuple(ids),
        p_goals=p,
        p_unknown=np.array([e.p_unknown for e in estimates], float),
        p_irrational=np.array([e.p_irrational for e in estimates], float),
    )


def read_estimates_csv(path: str | Path) -> EstimateSeries:
    """Read an estimates file as written by ``aislemind estimate``: CSV
    (``t,state,p_<goal>...,p_unknown,p_irrational``; an empty cell is a goal not active at
    that time) or, for a ``.jsonl`` / ``.json`` / ``.ndjson`` file, JSON Lines (a goal
    missing from a record's ``p`` is not active then).

    Raises
    ------
    InputError
        Unreadable file, missing columns, or a bad number (naming the line).
    """
    path = Path(path)
    if path.suffix.lower() in (".jsonl", ".json", ".ndjson"):
        return _read_estimates_jsonl(path)
    try:
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    except OSError as exc:
        raise InputError(f"{path}: cannot read estimates file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None
    if not rows:
        raise InputError(f"{path}: the estimates file is empty")
    head = [h.strip() for h in rows[0]]
    need = ["t", "state", "p_unknown", "p_irrational"]
    missing = [c for c in need if c not in head]
    if missing:
        raise InputError(f"{path}: the estimates CSV lacks column(s) {', '.join(missing)} (header: {','.join(head)})")
    goal_cols = [i for i, h in enumerate(head) if h.startswith("p_") and h not in ("p_unknown", "p_irrational")]
    goal_ids = tuple(head[i][2:] for i in goal_cols)
    it, ist, iu, ii = (head.index(c) for c in need)
    t, st, pg, pu, pi = [], [], [], [], []

    def num(cell: str, lineno: int, name: str) -> float:
        if cell.strip() == "":
            return math.nan
        try:
            return float(cell)
        except ValueError:
            raise InputError(f"{path}: line {lineno}: {name} is not a number ({cell!r})") from None

    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < len(head):
            raise InputError(f"{path}: line {lineno}: {len(row)} fields, expected {len(head)}")
        t.append(num(row[it], lineno, "t"))
        st.append(row[ist].strip())
        pg.append([num(row[i], lineno, head[i]) for i in goal_cols])
        pu.append(num(row[iu], lineno, "p_unknown"))
        pi.append(num(row[ii], lineno, "p_irrational"))
    return EstimateSeries(
        t=np.array(t, float),
        state=tuple(st),
        goal_ids=goal_ids,
        p_goals=np.array(pg, float).reshape(len(t), len(goal_ids)),
        p_unknown=np.array(pu, float),
        p_irrational=np.array(pi, float),
    )


def _read_estimates_jsonl(path: Path) -> EstimateSeries:
    import json

    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read estimates file ({getattr(exc, 'strerror', None) or exc})") from None
    recs = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except (ValueError, RecursionError):
            raise InputError(f"{path}: line {lineno}: not JSON") from None
        p = rec.get("p") if isinstance(rec, dict) else None
        if not isinstance(p, dict) or not all(k in rec for k in ("t", "state")):
            raise InputError(f"{path}: line {lineno}: a record needs 't', 'state' and 'p'")
        try:
            probs = {str(k): float(v) for k, v in p.items()}
            t = float(rec["t"])
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{path}: line {lineno}: a value is not a number") from None
        if "unknown" not in probs or "irrational" not in probs:
            raise InputError(f"{path}: line {lineno}: 'p' lacks 'unknown' or 'irrational'")
        recs.append((t, str(rec["state"]), probs))
    if not recs:
        raise InputError(f"{path}: the estimates file is empty")
    goal_ids = tuple(dict.fromkeys(g for _, _, pr in recs for g in pr if g not in ("unknown", "irrational")))
    return EstimateSeries(
        t=np.array([r[0] for r in recs], float),
        state=tuple(r[1] for r in recs),
        goal_ids=goal_ids,
        p_goals=np.array([[pr.get(g, math.nan) for g in goal_ids] for _, _, pr in recs], float).reshape(len(recs), len(goal_ids)),
        p_unknown=np.array([r[2]["unknown"] for r in recs], float),
        p_irrational=np.array([r[2]["irrational"] for r in recs], float),
    )


def read_truth_csv(path: str | Path) -> tuple[NDArray[np.float64], tuple[str, ...]]:
    """Read a truth CSV (``t,truth``, as written by ``aislemind simulate``): times (s) and labels."""
    path = Path(path)
    try:
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    except OSError as exc:
        raise InputError(f"{path}: cannot read truth file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None
    if not rows or [h.strip() for h in rows[0]][:2] != ["t", "truth"]:
        raise InputError(f"{path}: a truth CSV needs the header t,truth")
    t, lab = [], []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            t.append(float(row[0]))
        except (ValueError, IndexError):
            raise InputError(f"{path}: line {lineno}: t is not a number") from None
        lab.append(row[1].strip() if len(row) > 1 else "")
    return np.array(t, float), tuple(lab)


def _truth_spans(t: NDArray[np.float64], labels: Sequence[str]) -> list[tuple[float, float, str]]:
    spans: list[tuple[float, float, str]] = []
    for i, lab in enumerate(labels):
        end = float(t[i + 1]) if i + 1 < len(t) else float(t[i])
        if spans and spans[-1][2] == lab:
            spans[-1] = (spans[-1][0], end, lab)
        else:
            spans.append((float(t[i]), end, lab))
    return spans


def draw_timeline(
    ax: Axes,
    series: EstimateSeries,
    *,
    truth: tuple[NDArray[np.float64], Sequence[str]] | None = None,
    colors: dict[str, str] | None = None,
    legend: bool = True,
) -> None:
    """Draw probabilities over time (s) on ``ax``; ``truth`` = (times, labels) shades the true intention.

    ``colors`` maps goal ids to colours (default: the map's goal colours, in the
    order of ``series.goal_ids``).
    """
    from matplotlib.artist import Artist
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    colors = colors or {g: goal_color(i) for i, g in enumerate(series.goal_ids)}
    handles: list[Artist] = []
    if truth is not None and len(truth[0]):
        shown: set[str] = set()
        for a, b, lab in _truth_spans(np.asarray(truth[0], float), truth[1]):
            if lab in colors:
                ax.axvspan(a, b, color=colors[lab], alpha=0.16, lw=0, zorder=0)
                key = "goal"
            elif lab == "standing":
                ax.axvspan(a, b, color="#999999", alpha=0.18, lw=0, zorder=0)
                key = "standing"
            else:  # wandering, or heading for a place that is no known goal
                ax.axvspan(a, b, facecolor="none", edgecolor=IRRATIONAL_COLOR, alpha=0.35, hatch="///", lw=0, zorder=0)
                key = "irrational"
            if b - a > 0.06 * max(float(truth[0][-1] - truth[0][0]), 1e-9):
                text = (
                    f"to {lab}"
                    if lab in colors
                    else lab
                    if lab in ("standing", "wandering")
                    else f"to {lab} (no known goal)"
                )
                ax.text(
                    (a + b) / 2,
                    1.035,
                    text,
                    ha="center",
                    va="bottom",
                    fontsize=8,
                    transform=ax.get_xaxis_transform(),
                    color=colors.get(lab, IRRATIONAL_COLOR if key == "irrational" else "#555555"),
                    clip_on=False,
                )
            shown.add(key)
        if "goal" in shown:
            handles.append(Patch(facecolor="#bbbbbb", alpha=0.5, label="true goal (band in its colour)"))
        if "irrational" in shown:
            handles.append(
                Patch(
                    facecolor="none", edgecolor=IRRATIONAL_COLOR, hatch="///", label="truly wandering / no known goal"
                )
            )
        if "standing" in shown:
            handles.append(Patch(facecolor="#999999", alpha=0.35, label="truly standing"))
    for j, g in enumerate(series.goal_ids):
        ax.plot(series.t, series.p_goals[:, j], color=colors.get(g, goal_color(j)), lw=1.8, zorder=3)
        handles.insert(j, Line2D([], [], color=colors.get(g, goal_color(j)), lw=1.8, label=f"goal {g}"))
    ax.plot(series.t, series.p_unknown, color=UNKNOWN_COLOR, lw=1.5, zorder=2)
    ax.plot(series.t, series.p_irrational, color=IRRATIONAL_COLOR, lw=1.5, zorder=2)
    k = len(series.goal_ids)
    handles.insert(k, Line2D([], [], color=UNKNOWN_COLOR, lw=1.5, label="unknown"))
    handles.insert(k + 1, Line2D([], [], color=IRRATIONAL_COLOR, lw=1.5, label="irrational"))
    ax.set_ylim(-0.02, 1.02)
    if len(series.t):
        lo = float(series.t[0]) if truth is None or not len(truth[0]) else min(float(series.t[0]), float(truth[0][0]))
        hi = (
            float(series.t[-1]) if truth is None or not len(truth[0]) else max(float(series.t[-1]), float(truth[0][-1]))
        )
        ax.set_xlim(lo, hi if hi > lo else lo + 1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("probability")
    ax.grid(True, alpha=0.3, zorder=1)
    if legend:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def save_timeline_png(
    series: EstimateSeries,
    path: str | Path,
    *,
    truth: tuple[NDArray[np.float64], Sequence[str]] | None = None,
    title: str | None = None,
    colors: dict[str, str] | None = None,
) -> Path:
    """Write the probability plot (see :func:`draw_timeline`) to a PNG file."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 4.2), dpi=110)
    draw_timeline(ax, series, truth=truth, colors=colors)
    ax.set_title(title or "Estimated intention over time", pad=22 if truth is not None else 6)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
