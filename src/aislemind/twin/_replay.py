"""Running the estimator on a simulated run, and the truth in the estimator's vocabulary."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..graph import build_graph
from ._worker import STANDING, WANDERING

if TYPE_CHECKING:
    from ..estimation import Estimate, Params
    from ..graph import Goal, VoronoiGraph
    from ._scenario import SimulationResult

__all__ = ["estimator_graph", "replay_estimator", "truth_changes", "truth_timeline"]


def estimator_graph(result: SimulationResult, params: Params | None = None) -> VoronoiGraph:
    """The graph an estimator uses for this run: the map with the scenario's goals only
    (not the worker's private targets), with the parameters' node spacing."""
    from ..estimation import Params

    p = params or Params()
    return build_graph(result.scenario.floorplan.grid, result.goals, node_spacing=p.node_spacing)


def replay_estimator(
    result: SimulationResult,
    params: Params | None = None,
    graph: VoronoiGraph | None = None,
    poses: Iterable[tuple[float, float, float, float]] | None = None,
) -> list[Estimate]:
    """Feed a run's tracked poses and robot frames to a fresh :class:`~aislemind.estimation.Estimator`.

    Robots are passed whenever their frame changes, as ``aislemind estimate`` does.
    ``poses`` ((t s, x m, y m, theta rad) rows) replaces the run's own poses, e.g. the
    poses a service received. Returns the estimates of the updates that the trigger let
    through.
    """
    from ..estimation import Estimator

    est = Estimator(graph if graph is not None else estimator_graph(result, params), params)
    track = result.robots
    rows = np.column_stack([result.t, result.xy, result.theta]) if poses is None else np.asarray(list(poses), float).reshape(-1, 4)
    if not len(track):
        return est.run(rows)
    frames: list[NDArray[np.float64] | None] = []
    frame = -2
    for t in rows[:, 0]:
        k = track.frame_index(float(t))
        frames.append(track.at(float(t)) if k != frame else None)
        frame = k
    return est.run(rows, frames)


def truth_changes(
    t: Iterable[float], labels: Iterable[str], goals: Iterable[Goal]
) -> list[tuple[float, str]]:
    """A worker's per-sample truth labels as ``(t_from, state)`` changes in the estimator's
    states: a goal id while the worker walks to that goal and it is active then;
    ``'irrational'`` while it wanders or heads for a place that is no active goal;
    ``'unknown'`` while it stands."""
    active = {g.id: g for g in goals}
    out: list[tuple[float, str]] = []
    for ti, lab in zip(t, labels, strict=True):
        if lab == STANDING:
            state = "unknown"
        elif lab == WANDERING or lab not in active or not active[lab].active(float(ti)):
            state = "irrational"
        else:
            state = lab
        if not out or out[-1][1] != state:
            out.append((float(ti), state))
    return out


def truth_timeline(result: SimulationResult) -> list[tuple[float, str]]:
    """A run's truth as ``(t_from, state)`` changes in the estimator's states (see
    :func:`truth_changes`)."""
    return truth_changes(result.t, result.truth, result.goals)
