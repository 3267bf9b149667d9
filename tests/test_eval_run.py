"""The runner: the same scores in one process, in several, and on a Dask cluster."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from numpy.testing import assert_allclose

import aislemind as am
from aislemind.evaluation import CostDifference, EvaluationTable, Leg, evaluate_legs, markdown_table
from aislemind.twin import generate_warehouse


@functools.cache
def _hall() -> am.VoronoiGraph:
    layout = generate_warehouse(1, 2, block_width=4, block_depth=2, aisle=2, cross_aisle=2, border=2, resolution=0.1)
    return am.build_graph(am.rasterize(layout), [am.Goal("A", 1.0, 5.0), am.Goal("B", 13.0, 5.0)])


def _legs() -> list[Leg]:
    legs = []
    for x1, label in ((11.0, "B"), (3.0, "A"), (12.0, "B")):
        x = np.linspace(7.0, x1, 11)
        t = np.arange(11) * 0.4
        theta = np.full(11, 0.0 if x1 > 7 else np.pi)
        legs.append(
            Leg(poses=np.column_stack([t, x, np.ones(11), theta]), start=None, label=label, source=f"to-{label}")
        )
    return legs


def _check(tab: EvaluationTable) -> None:
    assert [r.source for r in tab.legs] == ["to-B", "to-A", "to-B"]
    acc = tab.accuracy
    assert acc.shape == (9,)
    # the first pose is a tie (credit 1/2 at most); by 30 % every walk is recognised
    assert_allclose(acc[2:], 1.0, rtol=0, atol=0)
    assert tab.converged == 1.0
    assert tab.false_alarms_per_hour == 0.0
    assert "| euclid | 3 |" in markdown_table([tab])


def test_evaluate_legs_in_process_and_over_processes_agree() -> None:
    factory = functools.partial(CostDifference, distance="euclidean")
    one = evaluate_legs(factory, _legs(), _hall(), name="euclid", workers=1, progress=False)
    two = evaluate_legs(factory, _legs(), _hall(), name="euclid", workers=2, progress=False)
    _check(one)
    _check(two)
    for a, b in zip(one.legs, two.legs, strict=True):
        assert_allclose(a.correct, b.correct, rtol=0, atol=0)
        assert a.convergence == b.convergence and a.unknown_share == b.unknown_share


def test_evaluate_legs_on_a_dask_cluster() -> None:
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed not installed (pip install 'aislemind[eval]')"
    )
    factory = functools.partial(CostDifference, distance="euclidean")
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        tab = evaluate_legs(factory, _legs(), _hall(), name="euclid", cluster=cluster.scheduler_address, progress=False)
    _check(tab)


class _Fails:
    """A recogniser whose third update raises."""

    def __init__(self, graph: am.VoronoiGraph) -> None:
        self.inner = CostDifference(graph, distance="euclidean")
        self.n = 0

    def update(self, t, x, y, theta=None, robots=None):
        self.n += 1
        if self.n == 3:
            raise RuntimeError("boom")
        return self.inner.update(t, x, y, theta, robots)


def test_a_failing_update_raises_or_is_recorded() -> None:
    with pytest.raises(RuntimeError, match="boom"):
        evaluate_legs(_Fails, _legs()[:1], _hall(), workers=1, progress=False)
    tab = evaluate_legs(_Fails, _legs()[:1], _hall(), workers=1, progress=False, on_error="record")
    assert tab.failed == 1
    assert tab.legs[0].error == "pose 2 (t=0.80 s): RuntimeError: boom"
    assert tab.legs[0].n_estimates == 2
