"""Metrics on tiny hand-made estimate sequences with hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import aislemind as am
from aislemind.estimation import IRRATIONAL, UNKNOWN, Estimate
from aislemind.evaluation import FRACTIONS
from aislemind.evaluation._metrics import (
    Commitment,
    accuracy_at_fractions,
    accuracy_now_at_fractions,
    answer_at,
    commitment_shares,
    convergence_fraction,
    detection_delays,
    false_alarms_per_hour,
    settle_delays,
    state_share,
    time_to_commit,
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
    with pytest.raises(am.ParameterError, match="use must be"):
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


def test_settling_waits_until_the_state_stays_on_the_new_truth() -> None:
    truth = [(0.0, "A"), (4.0, "B"), (10.0, IRRATIONAL)]
    flicker = [
        est(1.0, A),
        est(3.5, B),  # before the change: does not count
        est(5.0, B),  # noticed 1 s after the change ...
        est(6.0, A),  # ... but not settled: back to A
        est(7.5, B),  # settled from here, 3.5 s after the change, to the next change
        est(9.0, B),
        est(11.0, B),  # wandering since 10: B is wrong
        est(12.5, (0.0, 0.0, 0.0), state=IRRATIONAL, pi=1.0),  # settled 2.5 s after 10, to the end
    ]
    assert_allclose(detection_delays(flicker, truth), [1.0, 2.5], rtol=1e-12)
    assert_allclose(settle_delays(flicker, truth), [3.5, 2.5], rtol=1e-12)
    # the last estimate before the next change is another state: never settled (inf)
    got = settle_delays(flicker[:4] + flicker[6:], truth)
    assert got[0] == math.inf and got[1] == 2.5
    # no estimate in a stretch: never settled; a repeated state is no change
    assert settle_delays(flicker[:2], truth) == [math.inf, math.inf]
    assert settle_delays(flicker, [(0.0, "A"), (2.0, "A")]) == []
    # brute force: the earliest estimate of the stretch from which every one is the new state
    rng = np.random.default_rng(3)
    for _ in range(200):
        times = np.sort(rng.uniform(0, 20, 12))
        states = rng.choice(["A", "B"], 12)
        seq = [est(float(t), A if s == "A" else B, state=str(s)) for t, s in zip(times, states)]
        tr = [(0.0, "A"), (float(rng.uniform(2, 9)), "B"), (float(rng.uniform(11, 18)), "A")]
        got = settle_delays(seq, tr, t_end=20.0)
        for k, (t_change, new) in enumerate(tr[1:], start=1):
            stop = tr[k + 1][0] if k + 1 < len(tr) else 20.0
            stretch = [(e.t, e.state) for e in seq if t_change <= e.t < stop]
            want = math.inf
            for i in range(len(stretch)):
                if all(s == new for _, s in stretch[i:]):
                    want = stretch[i][0] - t_change
                    break
            assert got[k - 1] == want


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
    with pytest.raises(am.InputError, match="time order"):
        accuracy_at_fractions([est(2.0, A), est(1.0, A)], "A", 0.0, 2.0)


def test_the_fraction_grid_has_the_old_tenths_and_the_quarters() -> None:
    assert FRACTIONS == (0.1, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.9)


def test_accuracy_now_scores_against_the_goal_of_the_moment() -> None:
    # walk 0..10 s: heads for A until 4, stands 4..6 (unknown), then heads for B; final label B
    truth = [(0.0, "A"), (4.0, UNKNOWN), (6.0, "B")]
    seq = [est(1.0, A), est(5.0, TIE, state=UNKNOWN), est(7.0, B)]
    fr = (0.05, 0.2, 0.5, 0.7, 0.9)
    now = accuracy_now_at_fractions(seq, truth, 0.0, 10.0, fr)
    # 0.5 s: no estimate yet, truth A -> 0; 2 s: A right; 5 s: standing -> NaN; 7 s, 9 s: B right
    assert_allclose(now, [0.0, 1.0, np.nan, 1.0, 1.0], rtol=0, atol=0)
    # against the final label the early A is wrong
    assert_allclose(accuracy_at_fractions(seq, "B", 0.0, 10.0, fr), [0, 0, 0.5, 1, 1], rtol=0, atol=0)
    # a tie of the moment's goal shares the credit; irrational truth is skipped too
    now = accuracy_now_at_fractions([est(0.0, TIE)], [(0.0, "B"), (5.0, IRRATIONAL)], 0.0, 10.0, (0.1, 0.6))
    assert_allclose(now, [0.5, np.nan], rtol=0, atol=0)


def _brute_shares(seq, truth, t_from, t_end, step=1e-3):
    """Sample the window on a fine grid of midpoints: the answer then and the truth then."""
    n = round((t_end - t_from) / step)
    counts = dict.fromkeys(("true", "wrong", UNKNOWN, IRRATIONAL), 0)
    for i in range(n):
        t = t_from + (i + 0.5) * step
        e = answer_at(seq, t)
        if e.state in (UNKNOWN, IRRATIONAL):
            counts[e.state] += 1
        else:
            counts["true" if e.state == truth_at(truth, t) else "wrong"] += 1
    return [counts[k] / n for k in ("true", "wrong", UNKNOWN, IRRATIONAL)]


def test_commitment_shares_by_hand_and_against_sampling() -> None:
    irr = (0.0, 0.0, 0.0)
    truth = [(0.0, "A"), (3.0, IRRATIONAL), (5.0, "B")]
    seq = [
        est(1.0, A),  # 1-4: A; truth A 1-3 (true), irrational 3-4 (a goal then: wrong)
        est(4.0, irr, state=IRRATIONAL, pi=1.0),  # 4-6 irrational
        est(6.0, TIE, state=UNKNOWN),  # 6-7 unknown
        est(7.0, A),  # 7-8 A while truth B: wrong
        est(8.0, B),  # 8-10 B: true
    ]
    got = commitment_shares(seq, truth, 10.0)
    # the window starts at the first estimate (1 s): 9 s; before it there is no answer
    assert_allclose(got.as_tuple(), [4 / 9, 2 / 9, 1 / 9, 2 / 9], rtol=1e-12)
    assert sum(got.as_tuple()) == pytest.approx(1.0, rel=1e-12)
    assert_allclose(got.as_tuple(), _brute_shares(seq, truth, 1.0, 10.0), atol=2e-3)
    late = commitment_shares(seq, truth, 10.0, t_from=5.0)
    # 5-6 irrational, 6-7 unknown, 7-8 wrong, 8-10 true, of 5 s
    assert_allclose(late.as_tuple(), [2 / 5, 1 / 5, 1 / 5, 1 / 5], rtol=1e-12)
    assert_allclose(late.as_tuple(), _brute_shares(seq, truth, 5.0, 10.0), atol=2e-3)
    # a recogniser without the state: the same shares, irrational not applicable
    base = commitment_shares(seq[:1] + seq[2:], truth, 10.0, irrational=False)
    assert base.true_goal == pytest.approx(4 / 9) and base.wrong_goal == pytest.approx(4 / 9)
    assert math.isnan(base.irrational)
    assert all(math.isnan(v) for v in commitment_shares([], truth, 10.0).as_tuple())
    assert isinstance(got, Commitment)


def test_commitment_shares_of_a_window_without_duration_count_estimates() -> None:
    seq = [est(2.0, A), est(2.0, TIE, state=UNKNOWN)]
    got = commitment_shares(seq, [(0.0, "A")], 2.0)
    assert_allclose(got.as_tuple(), [0.5, 0.0, 0.5, 0.0], rtol=0, atol=0)


def test_time_to_commit_is_the_first_estimate_of_the_final_run_of_the_label() -> None:
    seq = [est(1.0, A), est(2.0, B), est(3.0, TIE, state=UNKNOWN), est(4.5, B), est(6.0, B)]
    assert time_to_commit(seq, "B", 0.5) == pytest.approx(4.0, rel=1e-12)
    # right from the first estimate on: the time until that estimate, not 0
    assert time_to_commit(seq[3:], "B", 0.5) == pytest.approx(4.0, rel=1e-12)
    assert time_to_commit([est(0.5, B)], "B", 0.5) == 0.0
    # ends wrong, or no estimate: never
    assert math.isnan(time_to_commit(seq, "A", 0.0))
    assert math.isnan(time_to_commit([], "A", 0.0))
    # the state counts, not the best goal: unknown with B on top is no commitment
    assert math.isnan(time_to_commit([est(1.0, B, state=UNKNOWN)], "B", 0.0))
