"""The runner: the same scores in one process, in several, and on a Dask cluster."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from numpy.testing import assert_allclose

import aislemind as am
from aislemind.estimation import IRRATIONAL, UNKNOWN, Estimate
from aislemind.evaluation import FRACTIONS, CostDifference, EvaluationTable, Leg, LegResult, evaluate_legs, replay_leg
from aislemind.evaluation._metrics import Commitment
from aislemind.evaluation._run import markdown_table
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
    assert acc.shape == (len(FRACTIONS),)
    # the first pose is a tie (credit 1/2 at most); by 25 % every walk is recognised
    assert_allclose(acc[FRACTIONS.index(0.25) :], 1.0, rtol=0, atol=0)
    # the truth is the label throughout: against the goal of the moment it is the same
    assert_allclose(tab.accuracy_now, acc, rtol=0, atol=0)
    assert tab.converged == 1.0
    # a baseline has no irrational state: no alarm rate (it could not raise one), no irrational share
    assert not tab.has_irrational
    assert np.isnan(tab.false_alarms_per_hour)
    assert np.isnan(tab.commitment.irrational) and np.isnan(tab.summary()["commit_irrational"])
    assert tab.commitment.wrong_goal == 0.0 and tab.commitment_late.true_goal == 1.0
    assert tab.committed == 1.0 and tab.median_commit_fraction < 0.25
    assert np.isfinite(tab.ms_per_update) and all(r.n_timed == 10 for r in tab.legs)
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


class _Scripted:
    """A recogniser replaying fixed states: one estimate per pose (None where the script says None)."""

    has_irrational_state = True

    def __init__(self, graph: am.VoronoiGraph, script=()) -> None:
        self.script = list(script)
        self.n = 0

    def update(self, t, x, y, theta=None, robots=None):
        state = self.script[self.n]
        self.n += 1
        if state is None:
            return None
        p = {"A": (0.9, 0.1), "B": (0.1, 0.9)}.get(state, (0.5, 0.5))
        return Estimate(
            t=t, goal_ids=("A", "B"), p_goals=np.array(p), p_unknown=0.0, p_irrational=0.0, state=state, v=np.zeros(2)
        )


def _leg(truth, n=11, dt=1.0) -> Leg:
    t = np.arange(n) * dt
    poses = np.column_stack([t, np.linspace(2.0, 12.0, n), np.ones(n), np.zeros(n)])
    return Leg(poses=poses, start=None, label=truth[-1][1], truth=tuple(truth), source="scripted")


def test_replay_scores_commitment_and_the_goal_of_the_moment_by_hand() -> None:
    # 0..10 s, one estimate a second; the worker heads for A until 4 s, then changes its mind to B
    leg = _leg([(0.0, "A"), (4.0, "B")])
    script = [None, "A", "A", "A", "A", UNKNOWN, IRRATIONAL, "B", "A", "B", "B"]
    r = replay_leg(functools.partial(_Scripted, script=script), _hall(), leg, fractions=(0.25, 0.5, 0.75, 0.9))
    assert r.n_estimates == 10 and r.n_timed == 10 and r.has_irrational
    # final label B: 2.5 s says A, 5 s unknown (tie, half credit), 7.5 s B, 9 s B
    assert_allclose(r.correct, [0.0, 0.5, 1.0, 1.0], rtol=0, atol=0)
    # goal of the moment: A at 2.5 s is right
    assert_allclose(r.correct_now, [1.0, 0.5, 1.0, 1.0], rtol=0, atol=0)
    # from 1 s (first estimate) to 10 s: A 1-4 true (3), A 4-5 wrong (1), unknown 5-6, irrational 6-7,
    # B 7-8 true, A 8-9 wrong, B 9-10 true
    assert_allclose(r.commitment.as_tuple(), [5 / 9, 2 / 9, 1 / 9, 1 / 9], rtol=1e-12)
    # second half, 5-10 s
    assert_allclose(r.commitment_late.as_tuple(), [2 / 5, 1 / 5, 1 / 5, 1 / 5], rtol=1e-12)
    assert r.time_to_commit == 9.0 and r.commit_fraction == pytest.approx(0.9)
    assert r.unknown_share == pytest.approx(r.commitment.unknown, rel=1e-12)


def test_table_aggregates_commitment_over_legs() -> None:
    hall = _hall()
    legs = [_leg([(0.0, "A")]), _leg([(0.0, "A")]), _leg([(0.0, "B")])]
    scripts = [["A"] * 11, [UNKNOWN] * 5 + ["A"] * 6, ["A"] * 11]  # commit at 0 s, at 5 s, never
    results = [
        replay_leg(functools.partial(_Scripted, script=s), hall, leg, fractions=(0.5,))
        for s, leg in zip(scripts, legs, strict=True)
    ]
    tab = EvaluationTable("scripted", (0.5,), tuple(results))
    assert [r.time_to_commit for r in results][:2] == [0.0, 5.0] and np.isnan(results[2].time_to_commit)
    assert tab.committed == pytest.approx(2 / 3)
    # the never-committing leg counts as infinitely late: the median is the middle one
    assert tab.median_time_to_commit == 5.0 and tab.median_commit_fraction == 0.5
    assert_allclose(tab.commitment.as_tuple(), [(1 + 0.5 + 0) / 3, 1 / 3, 0.5 / 3, 0.0], rtol=1e-12)
    assert tab.false_alarms_per_hour == 0.0  # it has the state and never raised an alarm
    half = EvaluationTable("x", (0.5,), tuple(results[1:]))
    assert half.median_time_to_commit == np.inf  # half of the legs never commit
    s = tab.summary()
    assert s["commit_true"] == pytest.approx(0.5) and s["committed"] == pytest.approx(2 / 3)
    assert s["now@50"] == pytest.approx(2 / 3)  # at 5 s the second leg already says A


def test_an_all_nan_column_of_the_goal_of_the_moment_is_nan_without_warnings() -> None:
    nan_now = np.array([np.nan, 1.0])
    legs = tuple(
        LegResult(
            source="x",
            label="A",
            n_poses=2,
            n_estimates=2,
            correct=np.array([0.0, 1.0]),
            convergence=0.5,
            unknown_share=0.0,
            irrational_share=0.0,
            alarms=0,
            rational_hours=0.0,
            delays=(),
            seconds_per_update=float("nan"),
            correct_now=nan_now,
            commitment=Commitment(1.0, 0.0, 0.0, float("nan")),
            has_irrational=False,
        )
        for _ in range(2)
    )
    tab = EvaluationTable("x", (0.5, 1.0), legs)
    with np.errstate(all="raise"):
        assert_allclose(tab.accuracy_now, [np.nan, 1.0], rtol=0, atol=0)
    assert np.isnan(tab.ms_per_update)  # nothing timed
    assert np.isnan(tab.commitment.irrational) and tab.commitment.true_goal == 1.0


def test_an_update_that_compiles_a_kernel_is_not_timed(monkeypatch) -> None:
    # the kernel count grows during the 4th update (as when numba compiles on first use)
    from aislemind.evaluation import _run

    calls = iter(range(100))
    monkeypatch.setattr(_run, "_compiled_kernels", lambda: 7 if next(calls) < 4 else 8)
    r = replay_leg(functools.partial(CostDifference, distance="euclidean"), _hall(), _legs()[0])
    assert r.n_timed == 9  # 11 poses: the first is never timed, the compiling one neither
    assert np.isfinite(r.seconds_per_update)


def test_the_kernel_count_grows_when_a_kernel_is_compiled() -> None:
    from aislemind.estimation import _jit
    from aislemind.evaluation._run import _compiled_kernels

    before = _compiled_kernels()
    _jit.softmax(np.zeros(3, dtype=np.float32))  # a float32 specialisation nothing else uses
    after = _compiled_kernels()
    _jit.softmax(np.zeros(3, dtype=np.float32))
    # compiled (with its helper, the first time on a machine) or loaded from numba's cache
    assert after > before and _compiled_kernels() == after
