"""Metrics on tiny hand-made estimate sequences with hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aislemind.estimation import IRRATIONAL, UNKNOWN, Estimate
from aislemind.evaluation import (
    accuracy_at_fractions,
    answer_at,
    convergence_fraction,
    detection_delays,
    false_alarms_per_hour,
    state_share,
    top1_credit,
    truth_at,
)

IDS = ("A", "B", "C")


def est(
    t: float, p: tuple[float, float, float], state: str | None = None, pu: float = 0.0, pi: float = 0.0
) -> Estimate:
    arr = np.array(p, float)
    if state is None:
        state = IDS[int(np.argmax(arr))]
    return Estimate(t=t, goal_ids=IDS, p_goals=arr, p_unknown=pu, p_irrational=pi, state=state, v=np.zeros(3))


A = (0.8, 0.1, 0.1)
B = (0.1, 0.8, 0.1)
TIE = (0.4, 0.4, 0.2)


def test_accuracy_uses_the_last_estimate_at_or_before_each_fraction() -> None:
    # walk from t=0 to t=10; estimates: B at 2, A at 5 (exactly the 50 % mark), B at 8
    seq = [est(2.0, B), est(5.0, A), est(8.0, B)]
    got = accuracy_at_fractions(seq, "A", 0.0, 10.0, fractions=(0.1, 0.2, 0.5, 0.7, 0.8, 0.9))
    # 10 %: no estimate yet -> 0; 20 %: B; 50 %: A (at or before); 70 %: A; 80 %: B; 90 %: B
    assert_allclose(got, [0, 0, 1, 1, 0, 0], rtol=0, atol=0)


def test_accuracy_shares_the_credit_of_a_tie() -> None:
    seq = [est(0.0, TIE), est(1.0, (1 / 3, 1 / 3, 1 / 3), state=UNKNOWN)]
    assert_allclose(accuracy_at_fractions(seq, "A", 0.0, 2.0, fractions=(0.25, 0.75)), [0.5, 1 / 3], rtol=1e-12)
    assert accuracy_at_fractions(seq, "C", 0.0, 2.0, fractions=(0.25,))[0] == 0.0
    assert top1_credit(None, "A") == 0.0


def test_accuracy_ignores_unknown_and_irrational_mass() -> None:
    seq = [est(0.0, (0.2, 0.1, 0.0), state=IRRATIONAL, pi=0.7)]
    assert accuracy_at_fractions(seq, "A", 0.0, 1.0, fractions=(0.5,))[0] == 1.0


def test_convergence_is_the_first_estimate_after_the_last_wrong_one() -> None:
    seq = [est(0.0, A), est(2.0, B), est(4.0, A), est(6.0, TIE), est(7.0, A), est(9.0, A)]
    # the last wrong answer is the tie at t=6; right from t=7 on: 7/10 of the walk
    assert convergence_fraction(seq, "A", 0.0, 10.0) == pytest.approx(0.7, rel=1e-12)
    assert convergence_fraction(seq[:1], "A", 0.0, 10.0) == 0.0
    assert math.isnan(convergence_fraction(seq[:2], "A", 0.0, 10.0))
    assert math.isnan(convergence_fraction([], "A", 0.0, 10.0))


def test_convergence_on_state_counts_unknown_as_wrong() -> None:
    seq = [est(0.0, A), est(5.0, A, state=UNKNOWN), est(6.0, A)]
    assert convergence_fraction(seq, "A", 0.0, 10.0, use="best") == 0.0
    assert convergence_fraction(seq, "A", 0.0, 10.0, use="state") == pytest.approx(0.6, rel=1e-12)
    with pytest.raises(ValueError, match="use must be"):
        convergence_fraction(seq, "A", 0.0, 10.0, use="nope")


def test_truth_and_answer_lookups() -> None:
    truth = [(0.0, "A"), (5.0, "B")]
    assert truth_at(truth, -1.0) is None
    assert truth_at(truth, 4.99) == "A"
    assert truth_at(truth, 5.0) == "B"
    seq = [est(1.0, A), est(3.0, B)]
    assert answer_at(seq, 0.5) is None
    assert answer_at(seq, 3.0) is seq[1]


def test_detection_delay_after_a_change_of_mind_and_wandering() -> None:
    truth = [(0.0, "A"), (4.0, "B"), (10.0, IRRATIONAL)]
    seq = [
        est(1.0, A),
        est(3.5, B),  # before the change: does not count
        est(5.0, A),
        est(6.5, B),  # first B after t=4: 2.5 s
        est(11.0, B),
        est(12.5, (0.0, 0.0, 0.0), state=IRRATIONAL, pi=1.0),  # 2.5 s after t=10
    ]
    assert_allclose(detection_delays(seq, truth), [2.5, 2.5], rtol=1e-12)
    # never detected before the next change -> NaN
    got = detection_delays(seq[:3] + seq[4:5], truth)
    assert math.isnan(got[0]) and math.isnan(got[1])
    # a repeated state is no change
    assert detection_delays(seq, [(0.0, "A"), (2.0, "A")]) == []


def test_false_alarms_count_entries_into_irrational_during_rational_walking() -> None:
    irr = (0.0, 0.0, 0.0)
    seq = [
        est(0.0, A),
        est(600.0, irr, state=IRRATIONAL, pi=1.0),  # alarm 1 (truth A)
        est(700.0, irr, state=IRRATIONAL, pi=1.0),  # same stay: not a new entry
        est(800.0, A),
        est(1200.0, irr, state=IRRATIONAL, pi=1.0),  # alarm 2 (truth A)
        est(1900.0, A),
        est(2000.0, irr, state=IRRATIONAL, pi=1.0),  # truth irrational since 1800: not false
    ]
    truth = [(0.0, "A"), (1800.0, IRRATIONAL)]
    alarms, hours = false_alarms_per_hour(seq, truth, t_end=3600.0)
    assert alarms == 2
    assert hours == pytest.approx(0.5, rel=1e-12)  # rational from 0 to 1800 s
    assert false_alarms_per_hour([], truth) == (0, 0.0)


def test_share_of_time_in_unknown_weights_each_estimate_by_how_long_it_holds() -> None:
    seq = [est(0.0, TIE, state=UNKNOWN), est(1.0, A), est(4.0, TIE, state=UNKNOWN)]
    # unknown 0-1 s and 4-5 s of 5 s
    assert state_share(seq, UNKNOWN, t_end=5.0) == pytest.approx(0.4, rel=1e-12)
    # without t_end the last estimate holds for no time: 1 of 4 s
    assert state_share(seq, UNKNOWN) == pytest.approx(0.25, rel=1e-12)
    assert state_share([est(2.0, TIE, state=UNKNOWN), est(2.0, A)], UNKNOWN) == 0.5
    assert math.isnan(state_share([], UNKNOWN))


def test_estimates_out_of_order_are_rejected() -> None:
    with pytest.raises(ValueError, match="time order"):
        accuracy_at_fractions([est(2.0, A), est(1.0, A)], "A", 0.0, 2.0)
