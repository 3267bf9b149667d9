"""The intention HMM against the paper's definitions and brute force."""

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose

import aislemind as am
from _reference import emission, forward_step, transition_matrix, viterbi_step
from aislemind import GoalError
from aislemind.estimation import IntentionHMM, Params


def test_transition_matrix_is_the_papers():
    t = transition_matrix(3, 0.5, 0.1, 0.05, 0.1)
    ref = np.array(
        [
            [0.5, 0, 0, 0.5, 0],
            [0, 0.5, 0, 0.5, 0],
            [0, 0, 0.5, 0.5, 0],
            [0.1, 0.1, 0.1, 1 - 3 * 0.1 - 0.05, 0.05],
            [0, 0, 0, 0.1, 0.9],
        ]
    )
    assert_allclose(t, ref, atol=1e-15)
    assert_allclose(t.sum(axis=1), 1.0, atol=1e-12)


def test_g_max_bound():
    assert Params.preset("paper").max_goals == 9  # floor((1 - 0.05) / 0.1)
    transition_matrix(9, 0.5, 0.1, 0.05, 0.1)
    with pytest.raises(ValueError, match="10 goals"):
        transition_matrix(10, 0.5, 0.1, 0.05, 0.1)
    hmm = IntentionHMM([f"G{i}" for i in range(10)])
    with pytest.raises(am.ParameterError, match="10 goals"):
        hmm.step(np.full(12, 1 / 12), 0.5, 0.1, 0.05, 0.1)


def _random_problem(rng, g, steps):
    t = transition_matrix(g, *rng.uniform([0.05, 0.01, 0.01, 0.05], [0.9, 0.9 / (g + 1), 0.1, 0.9]))
    b = rng.uniform(0.01, 1.0, (steps, g + 2))
    return t, b


@pytest.mark.parametrize("seed", range(8))
def test_online_viterbi_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    g, steps = int(rng.integers(1, 4)), int(rng.integers(1, 6))
    t, b = _random_problem(rng, g, steps)
    n = g + 2
    pi = np.zeros(n)
    pi[g] = 1.0  # start in unknown
    # brute force: score of every state path
    best, best_path = -np.inf, None
    with np.errstate(divide="ignore"):  # impossible transitions score log 0 = -inf
        for path in itertools.product(range(n), repeat=steps):
            s = np.log(pi[g]) + sum(
                np.log(t[path[k - 1] if k else g, path[k]]) + np.log(b[k, path[k]]) for k in range(steps)
            )
            if s > best:
                best, best_path = s, path
    with np.errstate(divide="ignore"):
        log_delta, log_t = np.log(pi), np.log(t)
    for k in range(steps):
        log_delta, _ = viterbi_step(log_delta, log_t, np.log(b[k]))
    assert np.max(log_delta) == pytest.approx(best, rel=1e-12)
    # the belief object finds the same most likely path
    hmm = IntentionHMM([f"g{i}" for i in range(g)], "viterbi", floor=0.0)
    for k in range(steps):
        hmm.step(b[k], *_params_of(t, g))
    labels = hmm.labels
    assert hmm.path() == [labels[s] for s in best_path]


def _params_of(t, g):
    # recover alpha, beta, gamma, delta from a paper-shaped T
    return t[0, g] if g else 0.5, t[g, 0] if g else 0.1, t[g, g + 1], t[g + 1, g]


@pytest.mark.parametrize("seed", range(5))
def test_forward_mode_equals_a_batch_forward_pass(seed):
    rng = np.random.default_rng(100 + seed)
    g, steps = 3, 12
    t, b = _random_problem(rng, g, steps)
    hmm = IntentionHMM(["a", "b", "c"], "forward", floor=0.0)
    alpha = np.zeros(g + 2)
    alpha[g] = 1.0
    batch = []
    for k in range(steps):
        alpha = forward_step(alpha, t, b[k])
        batch.append(alpha / alpha.sum())
    for k in range(steps):
        hmm.step(b[k], *_params_of(t, g))
        assert_allclose(hmm.probabilities, batch[k], rtol=1e-10)


def test_viterbi_probabilities_are_normalised_max_product():
    hmm = IntentionHMM(["a", "b"], "viterbi", floor=0.0)
    t = transition_matrix(2, 0.5, 0.1, 0.05, 0.1)
    b = np.array([0.6, 0.1, 0.3, 0.0])
    hmm.step(b, 0.5, 0.1, 0.05, 0.1)
    # from unknown (one-hot): delta_1(j) = T[unknown, j] * b_j
    ref = t[2] * b
    assert_allclose(hmm.probabilities, ref / ref.sum(), rtol=1e-12)
    assert hmm.most_likely() == "unknown"  # 0.75 * 0.3 beats 0.1 * 0.6


def test_adding_a_goal_follows_guide_step_14():
    hmm = IntentionHMM(["a", "b"], "forward", floor=0.0)
    hmm.step(np.array([0.5, 0.2, 0.3, 0.01]), 0.5, 0.1, 0.05, 0.1)
    before = hmm.probabilities
    p_new = max(before[:2].min(), 0.1)
    hmm.add_goal("c", max_goals=9)
    ref = np.concatenate([before[:2], [p_new], before[2:]])
    assert hmm.labels == ("a", "b", "c", "unknown", "irrational")
    assert_allclose(hmm.probabilities, ref / ref.sum(), rtol=1e-12)


def test_adding_the_first_goal_starts_at_one_tenth():
    hmm = IntentionHMM([], "viterbi")
    hmm.add_goal("a", max_goals=9)
    assert_allclose(hmm.probabilities, np.array([0.1, 1.0, 0.0]) / 1.1, atol=1e-12)


def test_removing_a_goal_moves_its_probability_to_unknown():
    hmm = IntentionHMM(["a", "b"], "forward", floor=0.0)
    hmm.step(np.array([0.5, 0.2, 0.3, 0.01]), 0.5, 0.1, 0.05, 0.1)
    before = hmm.probabilities
    hmm.remove_goal("a")
    assert hmm.labels == ("b", "unknown", "irrational")
    assert_allclose(hmm.probabilities, [before[1], before[2] + before[0], before[3]], rtol=1e-12)


def test_goal_count_limits():
    hmm = IntentionHMM([f"g{i}" for i in range(9)], "viterbi")
    with pytest.raises(GoalError, match="at most 9 goals"):
        hmm.add_goal("extra", max_goals=9)
    with pytest.raises(GoalError, match="already active"):
        hmm.add_goal("g0", max_goals=20)
    with pytest.raises(GoalError, match="not active"):
        hmm.remove_goal("nope")


def test_emission_cases():
    v = np.array([0.9, 0.3, 0.1])
    b = emission(v, phi=0.8)
    ref = np.array([np.tanh(0.9), np.tanh(0.3), np.tanh(0.1), np.tanh(1 - 0.6), 0.0])
    assert_allclose(b, ref / ref.sum(), rtol=1e-12)
    b = emission(v, phi=0.4)
    ref = np.array([0, 0, 0, np.tanh(0.1), np.tanh(0.6)])
    assert_allclose(b, ref / ref.sum(), rtol=1e-12)
    # one goal: Delta is v itself
    b = emission(np.array([0.7]), phi=0.9)
    ref = np.array([np.tanh(0.7), np.tanh(0.3), 0.0])
    assert_allclose(b, ref / ref.sum(), rtol=1e-12)


def test_compact_history_backtracks_as_a_plain_list_of_steps():
    # the history stores int16 rows and shared labels; follow the same pointers in plain lists
    from aislemind.estimation._hmm import _History

    rng = np.random.default_rng(12)
    hist, plain = _History(), []
    labels = ("g0", "unknown", "irrational")
    for _ in range(3000):  # grows past its first 256 rows and 8 columns
        if rng.random() < 0.01:
            labels = (*(f"g{j}" for j in range(int(rng.integers(0, 10)))), "unknown", "irrational")
        prev = plain[-1][0] if plain else labels
        psi = rng.integers(0, len(prev), len(labels))
        real = bool(rng.random() < 0.9)
        hist.append(labels, psi, real)
        plain.append((labels, psi, real))
    state = int(rng.integers(0, len(labels)))
    ref, s = [], state
    for lab, psi, real in reversed(plain):
        if real:
            ref.append(lab[s])
        s = int(psi[s])
    assert hist.backtrack(state) == ref[::-1]
    assert hist._psi.nbytes < 3000 * 12 * 2 * 2  # int16 rows, at most doubled capacity


def test_path_runs_through_goals_added_and_removed():
    hmm = IntentionHMM(["a"], "viterbi", floor=0.0)
    hmm.step(np.array([0.9, 0.05, 0.05]), 0.1, 0.2, 0.05, 0.1)  # from unknown, 'a' is likely (0.2 * 0.9)
    hmm.step(np.array([0.9, 0.05, 0.05]), 0.1, 0.2, 0.05, 0.1)
    hmm.add_goal("b", max_goals=4)
    hmm.step(np.array([0.01, 0.98, 0.005, 0.005]), 0.1, 0.2, 0.05, 0.1)
    hmm.step(np.array([0.01, 0.98, 0.005, 0.005]), 0.1, 0.2, 0.05, 0.1)
    hmm.remove_goal("a")
    hmm.step(np.array([0.98, 0.01, 0.01]), 0.1, 0.2, 0.05, 0.1)
    # one label per observation step; the newcomer 'b' comes from unknown (GUIDE step 14), so
    # a path in 'b' after the addition was in unknown before it, not in 'a'
    assert hmm.path() == ["unknown", "unknown", "b", "b", "b"]


@pytest.mark.parametrize("mode", ["viterbi", "forward"])
def test_an_emission_of_zeros_without_a_floor_is_a_numerical_error(mode):
    hmm = IntentionHMM(["A", "B"], mode, floor=0.0)
    with pytest.raises(am.NumericalError, match="underflowed"):
        hmm.step(np.zeros(4), 0.1, 0.1, 0.05, 0.1)
    assert issubclass(am.NumericalError, FloatingPointError)  # callers catching the built-in still do


def test_mode_errors_are_parameter_errors():
    with pytest.raises(am.ParameterError, match="mode must be"):
        IntentionHMM(["A"], "beam")
    with pytest.raises(am.ParameterError, match="needs inference='viterbi'"):
        IntentionHMM(["A"], "forward").path()
