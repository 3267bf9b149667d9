"""The result of one estimator update, shared by the estimator and every baseline."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Estimate", "UNKNOWN", "IRRATIONAL"]

UNKNOWN = "unknown"
IRRATIONAL = "irrational"


@dataclass(frozen=True)
class Estimate:
    """Intention probabilities after one update.

    Attributes
    ----------
    t : float
        Time of the pose, seconds.
    goal_ids : tuple of str
        The goals active at this update, in the order of ``p_goals``.
    p_goals : (g,) ndarray of float
        Probability of each active goal.
    p_unknown, p_irrational : float
        Probability of the unknown and irrational states. With ``p_goals`` they sum to 1.
    state : str
        The most likely state: a goal id, ``'unknown'`` or ``'irrational'``.
    v : (g,) ndarray of float
        Motion validation of each active goal in [0, 1], NaN-free: low-pass filtered with
        the paper's emission, this update's value with the rational one.
    """

    t: float
    goal_ids: tuple[str, ...]
    p_goals: NDArray[np.float64]
    p_unknown: float
    p_irrational: float
    state: str
    v: NDArray[np.float64]

    @property
    def probabilities(self) -> dict[str, float]:
        """``{goal_id: p, ..., 'unknown': p, 'irrational': p}``."""
        out = {gid: float(p) for gid, p in zip(self.goal_ids, self.p_goals)}
        out[UNKNOWN] = float(self.p_unknown)
        out[IRRATIONAL] = float(self.p_irrational)
        return out

    @property
    def best_goal(self) -> str | None:
        """The most probable goal (ignoring unknown/irrational), or None without goals."""
        if len(self.goal_ids) == 0:
            return None
        return self.goal_ids[int(np.argmax(self.p_goals))]
