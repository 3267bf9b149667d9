"""Replay legs through any recogniser and aggregate the scores.

A recogniser is made by ``factory(graph)`` and has ``update(t, x, y, theta, robots)``
returning an :class:`Estimate` or None -- the main
:class:`~aislemind.estimation.Estimator` and every baseline of
:mod:`aislemind.evaluation` qualify. Legs run in parallel over processes (the graph is
sent to each worker process once) or, given ``cluster``, on a Dask cluster.
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .._errors import ParameterError
from ..estimation import IRRATIONAL, UNKNOWN, Estimate
from ..graph import VoronoiGraph
from ._leg import Leg
from ._metrics import (
    FRACTIONS,
    Commitment,
    accuracy_at_fractions,
    accuracy_now_at_fractions,
    commitment_shares,
    convergence_fraction,
    detection_delays,
    false_alarms_per_hour,
    settle_delays,
    state_share,
    time_to_commit,
)

__all__ = ["EvaluationTable", "LegResult", "evaluate_legs", "has_irrational_state", "markdown_table", "replay_leg"]


class Recognizer(Protocol):
    def update(
        self, t: float, x: float, y: float, theta: float | None = None, robots: Any = None
    ) -> Estimate | None: ...


Factory = Callable[[VoronoiGraph], Recognizer]


def has_irrational_state(recognizer: object) -> bool:
    """Whether a recogniser can say 'irrational'.

    Its ``has_irrational_state`` attribute when it has one; else False for the
    baselines of :mod:`aislemind.evaluation._baselines` (they have no such state) and
    True for anything else (the estimator).
    """
    flag = getattr(recognizer, "has_irrational_state", None)
    if flag is not None:
        return bool(flag)
    from ._baselines import CostDifference, GridValueIteration, ProgressRule

    return not isinstance(recognizer, (CostDifference, GridValueIteration, ProgressRule))


@dataclass(frozen=True)
class LegResult:
    """Scores of one leg (see :mod:`aislemind.evaluation._metrics` for the definitions).

    Attributes
    ----------
    correct : (len(fractions),) ndarray
        Top-1 credit against the final label at each fraction observed
        (:func:`accuracy_at_fractions`).
    correct_now : (len(fractions),) ndarray
        Top-1 credit against the goal the truth names at that moment, NaN where it names
        none (:func:`accuracy_now_at_fractions`).
    commitment, commitment_late : Commitment
        Shares of time the most likely state is the true goal (of the moment), a wrong
        goal, unknown, irrational (:func:`commitment_shares`), over the whole leg and
        over its second half (from ``t0 + (t1 - t0) / 2``); irrational is NaN when
        ``has_irrational`` is False.
    time_to_commit : float
        Seconds from the leg's start until the state is the final label for good
        (:func:`time_to_commit`); NaN if never.
    commit_fraction : float
        ``time_to_commit`` over the leg's duration (NaN if never; 0 for a zero-length leg
        that commits).
    has_irrational : bool
        Whether the recogniser has an irrational state (:func:`has_irrational_state`).
    seconds_per_update : float
        Mean wall time of the warm updates: every update but the leg's first, which
        carries one-off work (compilation, caches); NaN when there is no second update.
    n_timed : int
        Updates in ``seconds_per_update``.
    settled : tuple of float
        Per change of the truth (aligned with ``delays``, :func:`detection_delays`), seconds
        until the state settles on the new truth for the rest of that stretch
        (:func:`settle_delays`); ``inf`` if it never does.
    """

    source: str
    label: str
    n_poses: int
    n_estimates: int
    correct: NDArray[np.float64]
    convergence: float
    unknown_share: float
    irrational_share: float
    alarms: int
    rational_hours: float
    delays: tuple[float, ...]
    seconds_per_update: float
    error: str | None = None
    correct_now: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    commitment: Commitment = field(default_factory=Commitment.nan)
    commitment_late: Commitment = field(default_factory=Commitment.nan)
    time_to_commit: float = float("nan")
    commit_fraction: float = float("nan")
    has_irrational: bool = True
    n_timed: int = 0
    settled: tuple[float, ...] = ()


@functools.cache
def _kernel_dispatchers() -> tuple[Any, ...]:
    """The package's numba kernels (each a dispatcher with its compiled ``signatures``)."""
    # the kernel modules themselves: an allowed private cross-import (ALLOWED in tests/test_api.py)
    from ..estimation import _jit as est_jit
    from ..graph import _jit as graph_jit
    from ..maps import _sight_jit

    return tuple(f for m in (est_jit, graph_jit, _sight_jit) for f in vars(m).values() if hasattr(f, "py_func"))


def _compiled_kernels() -> int:
    """How many compiled specialisations the package's numba kernels hold (it grows when
    a kernel is compiled, or loaded from the disk cache, on first use)."""
    return sum(len(f.signatures) for f in _kernel_dispatchers())


def replay_leg(
    factory: Factory, graph: VoronoiGraph, leg: Leg, fractions: Sequence[float] = FRACTIONS, *, on_error: str = "raise"
) -> LegResult:
    """Run one leg through a fresh recogniser and score it.

    With ``on_error='record'`` an exception in ``update`` ends the leg there: the error
    is kept in ``LegResult.error`` and the leg is scored on the estimates made before it
    (the last one holds to the end). The default re-raises: a failing update is a bug.
    The first update of the leg is not timed, nor any update that compiled one of the
    numba kernels (``LegResult.seconds_per_update`` is warm).
    """
    if on_error not in ("raise", "record"):
        raise ParameterError(f"on_error must be 'raise' or 'record' (got {on_error!r})")
    rec = factory(graph)
    estimates: list[Estimate] = []
    spent = 0.0
    n_timed = 0
    error = None
    compiled = _compiled_kernels()
    for k, (t, x, y, theta) in enumerate(leg.poses):
        robots = None if leg.robots is None else leg.robots[k]
        t_start = time.perf_counter()
        try:
            e = rec.update(float(t), float(x), float(y), float(theta), robots)
        except Exception as exc:
            if on_error == "raise":
                raise
            error = f"pose {k} (t={t:.2f} s): {type(exc).__name__}: {exc}"
            break
        finally:
            took = time.perf_counter() - t_start
            now = _compiled_kernels()
            # the first call of a leg does one-off work (caches), and a call that compiled
            # a kernel (or loaded it from numba's disk cache) is not an update's cost
            if k > 0 and now == compiled:
                spent += took
                n_timed += 1
            compiled = now
        if e is not None:
            estimates.append(e)
    t0, t1 = leg.t0, leg.t1
    alarms, hours = false_alarms_per_hour(estimates, leg.truth, t_end=t1)
    irrational = has_irrational_state(rec)
    commit = time_to_commit(estimates, leg.label, t0)
    span = t1 - t0
    return LegResult(
        source=leg.source,
        label=leg.label,
        n_poses=len(leg.poses),
        n_estimates=len(estimates),
        correct=accuracy_at_fractions(estimates, leg.label, t0, t1, fractions),
        convergence=convergence_fraction(estimates, leg.label, t0, t1),
        unknown_share=state_share(estimates, UNKNOWN, t_end=t1),
        irrational_share=state_share(estimates, IRRATIONAL, t_end=t1),
        alarms=alarms,
        rational_hours=hours,
        delays=tuple(detection_delays(estimates, leg.truth, t_end=t1)),
        settled=tuple(settle_delays(estimates, leg.truth, t_end=t1)),
        seconds_per_update=spent / n_timed if n_timed else float("nan"),
        error=error,
        correct_now=accuracy_now_at_fractions(estimates, leg.truth, t0, t1, fractions),
        commitment=commitment_shares(estimates, leg.truth, t1, irrational=irrational),
        commitment_late=commitment_shares(estimates, leg.truth, t1, t_from=t0 + 0.5 * span, irrational=irrational),
        time_to_commit=commit,
        commit_fraction=(commit / span if span > 0 else 0.0) if np.isfinite(commit) else float("nan"),
        has_irrational=irrational,
        n_timed=n_timed,
    )


@dataclass(frozen=True)
class EvaluationTable:
    """Per-leg results and their aggregates for one recogniser.

    Attributes
    ----------
    name : str
    fractions : tuple of float
    legs : tuple of LegResult
    """

    name: str
    fractions: tuple[float, ...]
    legs: tuple[LegResult, ...] = field(repr=False)

    @property
    def accuracy(self) -> NDArray[np.float64]:
        """(len(fractions),) mean top-1 credit over legs at each fraction observed (ties share the credit)."""
        if not self.legs:
            return np.full(len(self.fractions), np.nan)
        return np.mean([r.correct for r in self.legs], axis=0)

    @property
    def accuracy_now(self) -> NDArray[np.float64]:
        """(len(fractions),) mean over legs of the top-1 credit against the goal of the moment.

        Legs whose truth names no goal at a fraction are left out there (``nanmean``); NaN
        where no leg counts.
        """
        if not self.legs:
            return np.full(len(self.fractions), np.nan)
        return _nanmean(np.array([r.correct_now for r in self.legs], float), axis=0)

    @property
    def has_irrational(self) -> bool:
        """Whether the recogniser can say 'irrational' (any leg says so; False without legs)."""
        return any(r.has_irrational for r in self.legs)

    @property
    def commitment(self) -> Commitment:
        """Mean over legs of :attr:`LegResult.commitment` (irrational NaN without that state)."""
        return self._mean_commitment([r.commitment for r in self.legs])

    @property
    def commitment_late(self) -> Commitment:
        """Mean over legs of :attr:`LegResult.commitment_late` (the legs' second halves)."""
        return self._mean_commitment([r.commitment_late for r in self.legs])

    def _mean_commitment(self, items: Sequence[Commitment]) -> Commitment:
        if not items:
            return Commitment.nan()
        m = _nanmean(np.array([c.as_tuple() for c in items], float), axis=0)
        return Commitment(*(float(v) for v in m))

    @property
    def committed(self) -> float:
        """Share of legs whose state ends at the final label and stays there from some estimate on."""
        return float(np.mean([np.isfinite(r.time_to_commit) for r in self.legs])) if self.legs else float("nan")

    @property
    def median_time_to_commit(self) -> float:
        """Median over all legs of the seconds until the state is the final label for good.

        Legs that never commit count as infinitely late, so the median is ``inf`` when
        at least half of the legs never commit (NaN without legs).
        """
        return self._median_late([r.time_to_commit for r in self.legs])

    @property
    def median_commit_fraction(self) -> float:
        """As :attr:`median_time_to_commit`, as a fraction of each leg's duration."""
        return self._median_late([r.commit_fraction for r in self.legs])

    @staticmethod
    def _median_late(values: Sequence[float]) -> float:
        if not values:
            return float("nan")
        v = np.array(values, float)
        return float(np.median(np.where(np.isfinite(v), v, np.inf)))

    @property
    def converged(self) -> float:
        """Share of legs whose answer is right at the end and stays right from some point on."""
        return float(np.mean([np.isfinite(r.convergence) for r in self.legs])) if self.legs else float("nan")

    @property
    def median_convergence(self) -> float:
        """Median over converged legs of the fraction after which the answer stays right."""
        c = [r.convergence for r in self.legs if np.isfinite(r.convergence)]
        return float(np.median(c)) if c else float("nan")

    @property
    def unknown_share(self) -> float:
        """Mean over legs of the share of time in 'unknown'."""
        v = [r.unknown_share for r in self.legs if np.isfinite(r.unknown_share)]
        return float(np.mean(v)) if v else float("nan")

    @property
    def false_alarms_per_hour(self) -> float:
        """Entries into 'irrational' while the truth is a goal, per hour of such time, over all legs.

        NaN for a recogniser without an irrational state (it cannot raise an alarm) and
        when there is no such time.
        """
        if not self.has_irrational:
            return float("nan")
        hours = sum(r.rational_hours for r in self.legs)
        return sum(r.alarms for r in self.legs) / hours if hours > 0 else float("nan")

    @property
    def failed(self) -> int:
        """Legs cut short by an error in the recogniser (``on_error='record'``)."""
        return sum(r.error is not None for r in self.legs)

    @property
    def ms_per_update(self) -> float:
        """Mean wall time of one warm update call, milliseconds (all timed updates of all legs).

        The first update of each leg is not timed (see :attr:`LegResult.seconds_per_update`).
        """
        timed = [r for r in self.legs if r.n_timed > 0]
        n = sum(r.n_timed for r in timed)
        return 1e3 * sum(r.seconds_per_update * r.n_timed for r in timed) / n if n else float("nan")

    def summary(self) -> dict[str, float]:
        """The aggregates as one flat dict.

        Keys ``acc@10`` ... ``acc@90`` (top-1 against the final label), ``now@10`` ...
        (against the goal of the moment), ``commit_true`` / ``commit_wrong`` /
        ``commit_unknown`` / ``commit_irrational`` and the same with ``late_`` for the
        second halves, ``committed``, ``commit_s``, ``commit_at``, and the other properties.
        """
        out: dict[str, float] = {
            f"acc@{round(100 * f)}": float(a) for f, a in zip(self.fractions, self.accuracy, strict=True)
        }
        out.update({f"now@{round(100 * f)}": float(a) for f, a in zip(self.fractions, self.accuracy_now, strict=True)})
        out.update(
            converged=self.converged,
            median_convergence=self.median_convergence,
            unknown_share=self.unknown_share,
            false_alarms_per_hour=self.false_alarms_per_hour,
            ms_per_update=self.ms_per_update,
        )
        for prefix, c in (("commit_", self.commitment), ("late_commit_", self.commitment_late)):
            out.update({prefix + k: v for k, v in zip(_COMMIT_KEYS, c.as_tuple(), strict=True)})
        out.update(committed=self.committed, commit_s=self.median_time_to_commit, commit_at=self.median_commit_fraction)
        return out


def markdown_table(tables: Sequence[EvaluationTable], *, digits: int = 2) -> str:
    """Top-1 accuracy at each fraction observed, one row per recogniser, plus convergence and unknown share."""
    if not tables:
        return ""
    fr = tables[0].fractions
    head = [
        "method",
        "legs",
        *(f"{round(100 * f)} %" for f in fr),
        "converged",
        "conv. at",
        "unknown",
        "ms/update",
        "failed",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for tab in tables:
        cells = [tab.name, str(len(tab.legs))]
        cells += [f"{a:.{digits}f}" for a in tab.accuracy]
        cells += [
            f"{tab.converged:.{digits}f}",
            f"{tab.median_convergence:.{digits}f}",
            f"{tab.unknown_share:.{digits}f}",
            f"{tab.ms_per_update:.2f}",
            str(tab.failed),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


_COMMIT_KEYS = ("true", "wrong", "unknown", "irrational")


def _nanmean(x: NDArray[np.float64], axis: int) -> NDArray[np.float64]:
    """``np.nanmean`` without the warning on all-NaN slices (they give NaN)."""
    finite = np.isfinite(x)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(finite.any(axis=axis), np.where(finite, x, 0.0).sum(axis=axis) / finite.sum(axis=axis), np.nan)


# -- parallel plumbing --------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _init_worker(factory: Factory, graph: VoronoiGraph, fractions: tuple[float, ...], on_error: str) -> None:
    _WORKER.update(factory=factory, graph=graph, fractions=fractions, on_error=on_error)


def _run_in_worker(leg: Leg) -> LegResult:
    return replay_leg(_WORKER["factory"], _WORKER["graph"], leg, _WORKER["fractions"], on_error=_WORKER["on_error"])


def _progress(enabled: bool | None, total: int, name: str) -> Any:
    from contextlib import nullcontext

    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return nullcontext(None)
    from rich.progress import Progress

    class _Bar:
        def __enter__(self) -> Callable[[], None]:
            self.p = Progress(transient=True)
            self.p.__enter__()
            task = self.p.add_task(name, total=total)
            return lambda: self.p.advance(task)

        def __exit__(self, *exc: Any) -> None:
            self.p.__exit__(*exc)

    return _Bar()


def evaluate_legs(
    recognizer_factory: Factory,
    legs: Sequence[Leg],
    graph: VoronoiGraph,
    *,
    name: str | None = None,
    fractions: Sequence[float] = FRACTIONS,
    workers: int | None = None,
    cluster: str | Any | None = None,
    progress: bool | None = None,
    on_error: str = "raise",
) -> EvaluationTable:
    """Replay every leg through a fresh recogniser and collect the scores.

    Parameters
    ----------
    recognizer_factory : callable
        ``factory(graph) -> recogniser``; must be picklable for parallel runs (a class
        or a ``functools.partial``, not a lambda).
    legs : sequence of Leg
    graph : VoronoiGraph
    name : str, optional
        Row name in tables (default: the factory's name).
    fractions : sequence of float
    workers : int, optional
        Processes (default: ``os.cpu_count()``, at most one per leg); 1 runs in this
        process, which is also what happens for a single leg.
    cluster : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://host:8786"``) or a client: run the legs there
        instead (needs the ``eval`` extra: dask and distributed).
    progress : bool, optional
        Show a rich progress bar (default: when stderr is a terminal).
    on_error : {'raise', 'record'}
        What an exception in a recogniser's update does (see :func:`replay_leg`).

    Returns
    -------
    EvaluationTable
        Legs in the order given.
    """
    import os

    fractions = tuple(float(f) for f in fractions)
    if name is None:
        base = getattr(recognizer_factory, "func", recognizer_factory)
        name = getattr(base, "__name__", type(base).__name__)
    legs = list(legs)
    results: list[LegResult]
    with _progress(progress, len(legs), name) as advance:
        tick = advance or (lambda: None)
        if cluster is not None:
            results = _run_dask(recognizer_factory, legs, graph, fractions, cluster, tick, on_error)
        else:
            n = workers if workers is not None else (os.cpu_count() or 1)
            n = max(1, min(int(n), len(legs)))
            if n == 1:
                results = []
                for leg in legs:
                    results.append(replay_leg(recognizer_factory, graph, leg, fractions, on_error=on_error))
                    tick()
            else:
                with ProcessPoolExecutor(
                    n, initializer=_init_worker, initargs=(recognizer_factory, graph, fractions, on_error)
                ) as ex:
                    results = []
                    for r in ex.map(_run_in_worker, legs):
                        results.append(r)
                        tick()
    return EvaluationTable(name=name, fractions=fractions, legs=tuple(results))


def _run_dask(
    factory: Factory,
    legs: list[Leg],
    graph: VoronoiGraph,
    fractions: tuple[float, ...],
    cluster: Any,
    tick: Callable[[], None],
    on_error: str,
) -> list[LegResult]:
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the environment
        raise ImportError("cluster= needs dask.distributed: pip install 'aislemind[eval]'") from None
    own = isinstance(cluster, str)
    client = Client(cluster) if own else cluster
    try:
        g = client.scatter(graph, broadcast=True)
        futures = [client.submit(replay_leg, factory, g, leg, fractions, on_error=on_error, pure=False) for leg in legs]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[LegResult | None] = [None] * len(legs)
        for fut in as_completed(futures):
            out[index[fut.key]] = fut.result()
            tick()
        return [r for r in out if r is not None]
    finally:
        if own:
            client.close()
