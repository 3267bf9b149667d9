"""Pure numeric kernels the estimator uses directly: arrays in, arrays out, no state.

The per-update hot path runs compiled kernels (:mod:`aislemind.estimation._jit`); their
plain numpy references, written as the method states them (one array expression per
step), live with the tests that check the compiled kernels against them
(``tests/_reference.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["wrap_angle", "emission"]

_TWO_LOG_PI = 2.0 * np.log(np.pi)


def wrap_angle(a: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Wrap angles (radians) to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def emission(v: NDArray[np.float64], phi: float, threshold: float = 0.5) -> NDArray[np.float64]:
    """Emission row B' over [goals..., unknown, irrational] (the paper's [tanh(v), tanh(1 − Δ), 0], or the irrational row), normalised.

    If ``phi > threshold``: ``∝ [tanh(v), tanh(1 − Δ), 0]`` with Δ the largest minus
    the second largest v (v itself with one goal); else ``∝ [0, tanh(0.1), tanh(1 − φ)]``.
    """
    g = v.shape[0]
    out = np.zeros(g + 2)
    if phi > threshold and g > 0:
        top = np.sort(v)[::-1]
        gap = top[0] - (top[1] if g > 1 else 0.0)
        out[:g] = np.tanh(v)
        out[g] = np.tanh(1.0 - gap)
    else:
        out[g] = np.tanh(0.1)
        out[g + 1] = np.tanh(1.0 - min(max(phi, 0.0), 1.0))
    s = out.sum()
    if s <= 0:  # v = (1, 0): only tanh(1) > 0 for the goal, so s > 0 always; guard anyway
        out[g] = 1.0
        s = 1.0
    return out / s
