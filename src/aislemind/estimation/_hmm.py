"""The intention HMM's running belief: goals, unknown, irrational; goals that come and go."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._errors import GoalError, NumericalError, ParameterError
from . import _jit
from ._estimate import IRRATIONAL, UNKNOWN

__all__ = ["IntentionHMM"]


class _History:
    """Every step's back-pointers, compactly: one int16 row of ``psi`` per step (for each
    state, its predecessor's index in the previous step), whether the step was an
    observation (not a goal added or removed), and its state labels by reference (a new
    labels entry only when the goal set changes). About (g + 2) * 2 + 5 bytes per step,
    so a worker tracked for a shift at 10 Hz costs a few MB, not hundreds."""

    def __init__(self) -> None:
        self.n = 0
        self._psi = np.zeros((256, 8), dtype=np.int16)
        self._real = np.zeros(256, dtype=bool)
        self._which = np.zeros(256, dtype=np.int32)
        self._labels: list[tuple[str, ...]] = []

    def append(self, labels: tuple[str, ...], psi: NDArray[np.intp], real: bool) -> None:
        if not self._labels or self._labels[-1] is not labels:
            self._labels.append(labels)
        rows, width = self._psi.shape
        if self.n == rows or len(psi) > width:
            grown = np.zeros((2 * rows if self.n == rows else rows, max(width, len(psi))), dtype=np.int16)
            grown[: self.n, :width] = self._psi[: self.n]
            self._psi = grown
            self._real = np.resize(self._real, grown.shape[0])
            self._which = np.resize(self._which, grown.shape[0])
        self._psi[self.n, : len(psi)] = psi
        self._real[self.n] = real
        self._which[self.n] = len(self._labels) - 1
        self.n += 1

    def backtrack(self, state: int) -> list[str]:
        """Labels of the observation steps on the path that ends in ``state``, oldest first."""
        states = _jit.backtrack(self._psi, self.n, state)
        real = np.flatnonzero(self._real[: self.n])
        return [self._labels[w][s] for w, s in zip(self._which[real].tolist(), states[real].tolist())]


class IntentionHMM:
    """Belief over ``[goal_1 … goal_g, unknown, irrational]``, starting in unknown.

    ``mode='viterbi'`` keeps the normalised max-product message δ (the paper's
    online Viterbi, in log space) with back-pointers; ``mode='forward'`` keeps the
    filtered posterior (sum-product). Both report normalised probabilities.
    """

    def __init__(self, goal_ids: tuple[str, ...] | list[str] = (), mode: str = "viterbi", *, floor: float = 1e-9) -> None:
        if mode not in ("viterbi", "forward"):
            raise ParameterError(f"mode must be 'viterbi' or 'forward' (got {mode!r})")
        self.mode = mode
        self.floor = floor
        self.goal_ids: list[str] = list(goal_ids)
        g = len(self.goal_ids)
        self._log = np.full(g + 2, -np.inf)
        self._log[g] = 0.0
        self._labels = (*self.goal_ids, UNKNOWN, IRRATIONAL)
        self._history = _History()

    # -- reading -------------------------------------------------------------------
    @property
    def labels(self) -> tuple[str, ...]:
        """State names, in the order of :attr:`probabilities`."""
        return self._labels

    @property
    def probabilities(self) -> NDArray[np.float64]:
        """(g + 2,) normalised belief."""
        return _jit.softmax(self._log)

    def most_likely(self) -> str:
        return self.labels[int(np.argmax(self._log))]

    def path(self) -> list[str]:
        """The most likely state sequence, one label per observation step (Viterbi mode)."""
        if self.mode != "viterbi":
            raise ParameterError("the most likely state sequence needs inference='viterbi'")
        return self._history.backtrack(int(np.argmax(self._log)))

    # -- updating ------------------------------------------------------------------
    def step(self, emission: NDArray[np.float64], alpha: float, beta: float, gamma: float, delta: float) -> None:
        """Advance one observation with emission row B' and per-update transition probabilities."""
        g = len(self.goal_ids)
        if 1.0 - g * beta - gamma < -1e-12:  # T would not be stochastic (transition_matrix raises the same)
            raise ParameterError(f"{g} goals need 1 - g*beta - gamma >= 0 (got {1.0 - g * beta - gamma:.3g})")
        b = np.asarray(emission, dtype=float)
        new, psi = _jit.hmm_step(self._log, b, alpha, beta, gamma, delta, self.floor, self.mode == "viterbi")
        if not math.isfinite(new[0]) and not np.isfinite(new).any():  # underflow leaves every entry -inf
            raise NumericalError("the HMM belief underflowed to zero; raise emission_floor")
        self._log = new
        self._history.append(self._labels, psi, True)

    def hold(self) -> None:
        """Record an observation step that carries no evidence: the belief stays as it is."""
        self._history.append(self._labels, np.arange(len(self._labels)), True)

    def add_goal(self, goal_id: str, max_goals: int) -> None:
        """A goal added live (the paper's goal management): it starts at max(min_i P(G_i), 0.1), then the belief is renormalised."""
        if goal_id in self.goal_ids:
            raise GoalError(f"goal {goal_id!r} is already active")
        if len(self.goal_ids) + 1 > max_goals:
            raise GoalError(
                f"cannot add goal {goal_id!r}: the model holds at most {max_goals} goals "
                "(g_max = floor((1 - gamma) / beta))"
            )
        p = self.probabilities
        g = len(self.goal_ids)
        p_new = max(float(p[:g].min()) if g else 0.0, 0.1)
        q = np.concatenate([p[:g], [p_new], p[g:]])
        q /= q.sum()
        psi = np.concatenate([np.arange(g), [g], [g, g + 1]])  # the newcomer comes from 'unknown'
        self.goal_ids.append(goal_id)
        self._labels = (*self.goal_ids, UNKNOWN, IRRATIONAL)
        with np.errstate(divide="ignore"):
            self._log = np.log(q)
        self._history.append(self._labels, psi, False)

    def remove_goal(self, goal_id: str) -> None:
        """A goal removed live (the paper's goal management): its probability moves to unknown."""
        if goal_id not in self.goal_ids:
            raise GoalError(f"goal {goal_id!r} is not active")
        k = self.goal_ids.index(goal_id)
        p = self.probabilities
        g = len(self.goal_ids)
        p[g] += p[k]
        q = np.delete(p, k)
        psi = np.delete(np.arange(g + 2), k)
        self.goal_ids.pop(k)
        self._labels = (*self.goal_ids, UNKNOWN, IRRATIONAL)
        with np.errstate(divide="ignore"):
            self._log = np.log(q)
        self._history.append(self._labels, psi, False)
