"""Goal-recognition scores on a sequence of estimates and the ground truth.

All functions are pure. ``estimates`` is a sequence of :class:`Estimate` in time order
(the non-None results of a recogniser's updates). A recogniser's answer at time t is its
last estimate at or before t; before its first estimate it has no answer (wrong).
``truth`` is a timeline: ``(t_from, state)`` pairs in time order, each state (a goal id,
``'unknown'`` or ``'irrational'``) holding until the next entry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError, ParameterError
from ..estimation import IRRATIONAL, UNKNOWN, Estimate

__all__ = [
    "FRACTIONS",
    "Commitment",
    "accuracy_at_fractions",
    "accuracy_now_at_fractions",
    "answer_at",
    "commitment_shares",
    "convergence_fraction",
    "detection_delays",
    "false_alarms_per_hour",
    "settle_delays",
    "state_share",
    "time_to_commit",
    "top1_credit",
    "top_goals",
    "truth_at",
]

#: Fractions of a walk observed at which top-1 accuracy is reported (tenths, and quarters).
FRACTIONS: tuple[float, ...] = (0.1, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.9)

Timeline = Sequence[tuple[float, str]]


def _times(estimates: Sequence[Estimate]) -> NDArray[np.float64]:
    t = np.array([e.t for e in estimates], dtype=float)
    if np.any(np.diff(t) < 0):
        raise InputError("estimates must be in time order")
    return t


def truth_at(truth: Timeline, t: float) -> str | None:
    """The true state at time t (None before the timeline starts)."""
    state = None
    for t_from, s in truth:
        if t_from <= t:
            state = s
        else:
            break
    return state


def answer_at(estimates: Sequence[Estimate], t: float) -> Estimate | None:
    """The last estimate at or before time t (None if there is none yet)."""
    times = _times(estimates)
    i = int(np.searchsorted(times, t, side="right")) - 1
    return estimates[i] if i >= 0 else None


def top_goals(estimate: Estimate, *, tie: float = 1e-9) -> tuple[str, ...]:
    """The goals whose probability is within ``tie`` of the largest (all goals on a uniform belief)."""
    p = np.asarray(estimate.p_goals, float)
    if p.size == 0:
        return ()
    top = np.flatnonzero(p >= p.max() - tie)
    return tuple(estimate.goal_ids[i] for i in top)


def top1_credit(estimate: Estimate | None, label: str, *, tie: float = 1e-9) -> float:
    """1/k when the label is among the k goals tied for the largest probability, else 0 (0 for None)."""
    if estimate is None:
        return 0.0
    top = top_goals(estimate, tie=tie)
    return 1.0 / len(top) if label in top else 0.0


def accuracy_at_fractions(
    estimates: Sequence[Estimate],
    label: str,
    t0: float,
    t1: float,
    fractions: Sequence[float] = FRACTIONS,
) -> NDArray[np.float64]:
    """Top-1 credit of one walk at each fraction of it observed.

    At fraction f the answer is the last estimate with ``t <= t0 + f (t1 - t0)``; it
    scores 1 when ``label`` alone has the largest ``p_goals`` (whatever the unknown and
    irrational mass), 1/k when it is one of k goals tied within 1e-9 (a uniform belief
    does not count as knowing), 0 otherwise; no estimate yet scores 0. Averaging over
    walks gives the usual accuracy-vs-observed curve (Ramirez & Geffner 2010; Masters &
    Sardina 2017).

    Parameters
    ----------
    estimates : sequence of Estimate
    label : str
        The goal the walk ends at.
    t0, t1 : float
        Start and end of the walk, seconds.
    fractions : sequence of float in [0, 1]

    Returns
    -------
    (len(fractions),) ndarray of float in [0, 1]
    """
    times = _times(estimates)
    out = np.zeros(len(fractions))
    for k, f in enumerate(fractions):
        i = int(np.searchsorted(times, t0 + f * (t1 - t0), side="right")) - 1
        out[k] = top1_credit(estimates[i] if i >= 0 else None, label)
    return out


def convergence_fraction(
    estimates: Sequence[Estimate], label: str, t0: float, t1: float, *, use: str = "best"
) -> float:
    """Fraction of the walk after which the answer stays right.

    The answer is right when ``label`` alone has the largest ``p_goals``
    (``use='best'``; a tie is wrong) or when ``state == label`` (``use='state'``: also
    wrong while 'unknown' or 'irrational'). The result is ``(t_k - t0) / (t1 - t0)`` for
    the estimate k that follows the last wrong one (0 when every estimate is right), or
    NaN when the last estimate is wrong or there is none. A zero-length walk gives 0 or NaN.
    """
    if use not in ("best", "state"):
        raise ParameterError(f"use must be 'best' or 'state' (got {use!r})")
    if not estimates:
        return float("nan")
    right = np.array([(top_goals(e) == (label,)) if use == "best" else e.state == label for e in estimates])
    if not right[-1]:
        return float("nan")
    wrong = np.flatnonzero(~right)
    k = 0 if wrong.size == 0 else int(wrong[-1]) + 1
    span = t1 - t0
    if span <= 0:
        return 0.0
    return float(np.clip((estimates[k].t - t0) / span, 0.0, 1.0))


def detection_delays(estimates: Sequence[Estimate], truth: Timeline, *, t_end: float | None = None) -> list[float]:
    """Seconds from every change of the true state to the first estimate whose state equals it.

    One value per change (every truth entry after the first whose state differs from the
    one before): the first estimate with ``t >= t_change`` and ``state == new truth`` and
    before the next change (or ``t_end``) counts; NaN when there is none. Use it for a
    change of mind (the new goal) and for wandering (truth 'irrational').
    """
    times = _times(estimates)
    out = []
    for t_change, new, idx in _changes(times, truth, t_end):
        delay = float("nan")
        for i in idx:
            if estimates[i].state == new:
                delay = float(times[i] - t_change)
                break
        out.append(delay)
    return out


def _changes(times: NDArray[np.float64], truth: Timeline, t_end: float | None) -> list[tuple[float, str, list[int]]]:
    """Every change of the true state (an entry whose state differs from the one before): its
    time, the new state, and the indices of the estimates from then until the next change (or
    ``t_end``; no end without one)."""
    out = []
    for k in range(1, len(truth)):
        t_change, new = truth[k]
        if new == truth[k - 1][1]:
            continue
        stop = truth[k + 1][0] if k + 1 < len(truth) else (np.inf if t_end is None else t_end)
        out.append((t_change, new, np.flatnonzero((times >= t_change) & (times < stop)).tolist()))
    return out


def settle_delays(estimates: Sequence[Estimate], truth: Timeline, *, t_end: float | None = None) -> list[float]:
    """Seconds from every change of the true state until the state settles on it.

    Aligned with :func:`detection_delays` (one value per change): the first estimate with
    ``t >= t_change`` from which every estimate before the next change (or ``t_end``) has
    ``state == new truth``. ``inf`` when none does (the last estimate before the next change
    is another state, or there is none): a change that is never settled on is infinitely
    late. A recogniser that flickers among goals is noticed early by
    :func:`detection_delays` but settles only once it stops.
    """
    times = _times(estimates)
    out = []
    for t_change, new, idx in _changes(times, truth, t_end):
        delay = float("inf")
        for i in reversed(idx):  # back from the last estimate of the stretch while it is the new state
            if estimates[i].state != new:
                break
            delay = float(times[i] - t_change)
        out.append(delay)
    return out


def _held(times: NDArray[np.float64], t_end: float | None) -> NDArray[np.float64]:
    """How long each estimate holds: until the next one, the last until t_end."""
    end = times[-1] if t_end is None else max(float(t_end), times[-1])
    return np.diff(np.append(times, end))


def _is_goal(state: str | None) -> bool:
    return state is not None and state not in (UNKNOWN, IRRATIONAL)


def false_alarms_per_hour(
    estimates: Sequence[Estimate], truth: Timeline, *, t_end: float | None = None
) -> tuple[int, float]:
    """False irrational alarms and the hours of rational walking they happened in.

    An alarm is an entry into the 'irrational' state (an estimate in that state whose
    predecessor was not; the first estimate counts if it is irrational); it is false when
    the truth at that moment is a goal. Rational time is the time from the first estimate
    to ``t_end`` (default: the last estimate) during which the truth is a goal; each
    estimate holds until the next. Divide the two summed over walks for the rate
    (per-walk rates of short walks would weigh them wrongly).

    Returns
    -------
    alarms : int
    hours : float
    """
    if not estimates:
        return 0, 0.0
    times = _times(estimates)
    alarms = 0
    prev = None
    for e in estimates:
        if e.state == IRRATIONAL and prev != IRRATIONAL and _is_goal(truth_at(truth, e.t)):
            alarms += 1
        prev = e.state
    # rational time: integrate the truth timeline over [first estimate, end]
    end = times[-1] if t_end is None else max(float(t_end), times[-1])
    bounds = sorted({times[0], end, *(t for t, _ in truth if times[0] < t < end)})
    seconds = sum(b - a for a, b in zip(bounds[:-1], bounds[1:], strict=True) if _is_goal(truth_at(truth, a)))
    return alarms, seconds / 3600.0


def state_share(estimates: Sequence[Estimate], state: str = UNKNOWN, *, t_end: float | None = None) -> float:
    """Share of the time the recogniser's state is ``state`` (default 'unknown').

    Each estimate holds until the next, the last until ``t_end`` (default: itself, so it
    weighs nothing). When the estimates span no time, the share of estimates is returned;
    NaN without estimates.
    """
    if not estimates:
        return float("nan")
    times = _times(estimates)
    held = _held(times, t_end)
    hit = np.array([e.state == state for e in estimates])
    total = held.sum()
    if total <= 0:
        return float(hit.mean())
    return float(held[hit].sum() / total)


def accuracy_now_at_fractions(
    estimates: Sequence[Estimate],
    truth: Timeline,
    t0: float,
    t1: float,
    fractions: Sequence[float] = FRACTIONS,
) -> NDArray[np.float64]:
    """Top-1 credit against the goal the walker heads to at each fraction observed.

    As :func:`accuracy_at_fractions`, but at fraction f the answer is scored against
    ``truth_at(truth, t0 + f (t1 - t0))`` instead of the final label; NaN where the
    truth then is not a goal ('unknown', 'irrational' or before the timeline starts).
    Average over walks with ``nanmean``.

    Parameters
    ----------
    estimates : sequence of Estimate
    truth : sequence of (float, str)
        The truth timeline.
    t0, t1 : float
        Start and end of the walk, seconds.
    fractions : sequence of float in [0, 1]

    Returns
    -------
    (len(fractions),) ndarray of float in [0, 1] or NaN
    """
    times = _times(estimates)
    out = np.full(len(fractions), np.nan)
    for k, f in enumerate(fractions):
        t = t0 + f * (t1 - t0)
        goal = truth_at(truth, t)
        if not _is_goal(goal):
            continue
        i = int(np.searchsorted(times, t, side="right")) - 1
        out[k] = top1_credit(estimates[i] if i >= 0 else None, str(goal))
    return out


@dataclass(frozen=True)
class Commitment:
    """Shares of time by what the recogniser's most likely state says (they sum to 1).

    Attributes
    ----------
    true_goal : float
        The state is the goal the truth timeline names at that moment.
    wrong_goal : float
        The state is another goal -- also any goal while the truth is 'unknown' or
        'irrational'.
    unknown : float
        The state is 'unknown'.
    irrational : float
        The state is 'irrational' (NaN for a recogniser without that state).
    """

    true_goal: float
    wrong_goal: float
    unknown: float
    irrational: float

    @classmethod
    def nan(cls) -> Commitment:
        return cls(float("nan"), float("nan"), float("nan"), float("nan"))

    def as_tuple(self) -> tuple[float, float, float, float]:
        """``(true_goal, wrong_goal, unknown, irrational)``."""
        return (self.true_goal, self.wrong_goal, self.unknown, self.irrational)


def commitment_shares(
    estimates: Sequence[Estimate],
    truth: Timeline,
    t_end: float,
    *,
    t_from: float | None = None,
    irrational: bool = True,
) -> Commitment:
    """Shares of time in which the most likely state is the true goal, a wrong goal, unknown, irrational.

    Time-weighted like :func:`state_share`: each estimate holds from its time until the
    next one, the last until ``t_end``. The window runs from ``t_from`` (default: the
    first estimate) to ``t_end``; time in it before the first estimate (no answer yet)
    belongs to no category and is left out, so the four shares sum to 1. Estimate times
    and truth changes are both break points, so an estimate that holds across a change
    of the truth counts on each side of it. When the window spans no time the share of
    estimates at ``t_from`` ... ``t_end`` is used; NaN without any estimate in it.

    Parameters
    ----------
    estimates : sequence of Estimate
    truth : sequence of (float, str)
        The truth timeline (:func:`truth_at` gives the true state at each moment).
    t_end : float
        End of the walk, seconds.
    t_from : float, optional
        Start of the window, e.g. half-way through the walk for its second half.
    irrational : bool
        Whether the recogniser has an irrational state; False makes that share NaN
        (such a recogniser never says it, so a 0 would be no achievement).

    Returns
    -------
    Commitment
    """
    if not estimates:
        return Commitment.nan()
    times = _times(estimates)
    start = max(float(times[0]), float(times[0] if t_from is None else t_from))
    end = max(float(t_end), start)
    shares = np.zeros(4)  # true goal, wrong goal, unknown, irrational

    def category(state: str, true: str | None) -> int:
        if state == UNKNOWN:
            return 2
        if state == IRRATIONAL:
            return 3
        return 0 if state == true else 1

    if end > start:
        inner = {float(t) for t in times if start < t < end} | {float(t) for t, _ in truth if start < t < end}
        bounds = sorted({start, end, *inner})
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            e = estimates[int(np.searchsorted(times, a, side="right")) - 1]  # a >= the first estimate
            shares[category(e.state, truth_at(truth, a))] += b - a
        shares /= end - start
    else:
        inside = [e for e in estimates if start <= e.t <= end]
        if not inside:
            inside = [answer_at(estimates, start)]  # type: ignore[list-item]
        for e in inside:
            shares[category(e.state, truth_at(truth, e.t))] += 1.0 / len(inside)
    return Commitment(
        float(shares[0]), float(shares[1]), float(shares[2]), float(shares[3]) if irrational else float("nan")
    )


def time_to_commit(estimates: Sequence[Estimate], label: str, t0: float) -> float:
    """Seconds from the start of the walk until the state is ``label`` for good.

    The result is ``t_k - t0`` for the estimate k that follows the last estimate whose
    state is not ``label`` (the first estimate when every state is ``label``); NaN when
    the last estimate's state is not ``label`` or there is none. Divide by the walk's
    duration for the fraction. Unlike :func:`convergence_fraction` (``use='state'``) an
    answer that is right from the first estimate on still takes the time until that
    estimate.
    """
    if not estimates:
        return float("nan")
    times = _times(estimates)
    right = np.array([e.state == label for e in estimates])
    if not right[-1]:
        return float("nan")
    wrong = np.flatnonzero(~right)
    k = 0 if wrong.size == 0 else int(wrong[-1]) + 1
    return float(max(times[k] - t0, 0.0))
