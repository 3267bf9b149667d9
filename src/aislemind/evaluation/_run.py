"""Replay legs through any recogniser and aggregate the scores.

A recogniser is made by ``factory(graph)`` and has ``update(t, x, y, theta, robots)``
returning an :class:`Estimate` or None -- the main
:class:`~aislemind.estimation.Estimator` and every baseline of
:mod:`aislemind.evaluation` qualify. Legs run in parallel over processes (the graph is
sent to each worker process once) or, given ``cluster``, on a Dask cluster.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..estimation._estimate import IRRATIONAL, UNKNOWN, Estimate
from ..graph import VoronoiGraph
from ._metrics import (
    FRACTIONS,
    accuracy_at_fractions,
    convergence_fraction,
    detection_delays,
    false_alarms_per_hour,
    state_share,
)
from ._thor import Leg

__all__ = ["EvaluationTable", "LegResult", "evaluate_legs", "markdown_table", "replay_leg"]


class Recognizer(Protocol):
    def update(
        self, t: float, x: float, y: float, theta: float | None = None, robots: Any = None
    ) -> Estimate | None: ...


Factory = Callable[[VoronoiGraph], Recognizer]


@dataclass(frozen=True)
class LegResult:
    """Scores of one leg (see :mod:`aislemind.evaluation._metrics` for the definitions)."""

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


def replay_leg(
    factory: Factory, graph: VoronoiGraph, leg: Leg, fractions: Sequence[float] = FRACTIONS, *, on_error: str = "raise"
) -> LegResult:
    """Run one leg through a fresh recogniser and score it.

    With ``on_error='record'`` an exception in ``update`` ends the leg there: the error
    is kept in ``LegResult.error`` and the leg is scored on the estimates made before it
    (the last one holds to the end). The default re-raises: a failing update is a bug.
    """
    if on_error not in ("raise", "record"):
        raise ValueError(f"on_error must be 'raise' or 'record' (got {on_error!r})")
    rec = factory(graph)
    estimates: list[Estimate] = []
    spent = 0.0
    error = None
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
            spent += time.perf_counter() - t_start
        if e is not None:
            estimates.append(e)
    t0, t1 = leg.t0, leg.t1
    alarms, hours = false_alarms_per_hour(estimates, leg.truth, t_end=t1)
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
        seconds_per_update=spent / max(len(leg.poses), 1),
        error=error,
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
        """Entries into 'irrational' while the truth is a goal, per hour of such time, over all legs."""
        hours = sum(r.rational_hours for r in self.legs)
        return sum(r.alarms for r in self.legs) / hours if hours > 0 else float("nan")

    @property
    def median_delay(self) -> float:
        """Median detection delay over all truth changes (NaN: none detected or none at all)."""
        d = [x for r in self.legs for x in r.delays if np.isfinite(x)]
        return float(np.median(d)) if d else float("nan")

    @property
    def failed(self) -> int:
        """Legs cut short by an error in the recogniser (``on_error='record'``)."""
        return sum(r.error is not None for r in self.legs)

    @property
    def ms_per_update(self) -> float:
        """Mean wall time of one update call, milliseconds (all legs, weighted by poses)."""
        n = sum(r.n_poses for r in self.legs)
        return 1e3 * sum(r.seconds_per_update * r.n_poses for r in self.legs) / n if n else float("nan")

    def summary(self) -> dict[str, float]:
        """The aggregates as one flat dict (accuracy keys ``acc@10`` ... ``acc@90``)."""
        out: dict[str, float] = {
            f"acc@{round(100 * f)}": float(a) for f, a in zip(self.fractions, self.accuracy, strict=True)
        }
        out.update(
            converged=self.converged,
            median_convergence=self.median_convergence,
            unknown_share=self.unknown_share,
            false_alarms_per_hour=self.false_alarms_per_hour,
            ms_per_update=self.ms_per_update,
        )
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

        def __exit__(self, *exc: object) -> None:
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
