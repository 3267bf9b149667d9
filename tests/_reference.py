"""Plain numpy references of the compiled kernels, as the method states them.

The estimator runs compiled loops (``aislemind.estimation._jit``, ``aislemind.graph._jit``,
``aislemind.maps._sight_jit``); the tests compare each against its reference here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from aislemind.estimation._kernels import _TWO_LOG_PI, emission, wrap_angle  # noqa: F401


def association(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    node_xy: NDArray[np.float64],
    visible: NDArray[np.bool_],
    sigma: float,
    *,
    use_heading: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Association ``c`` of poses with nodes (the paper's Gaussian on distance times the triangular heading weight Φ), normalised, in log space.

    ``c_i ∝ G(d_i; σ) Φ(θ_i)`` with ``Φ(θ) = (π − |θ|)/π²`` over the visible nodes;
    computed as log-weights and normalised with log-sum-exp, so nodes many σ away
    do not underflow to an all-zero vector.

    Parameters
    ----------
    positions : (P, 2) ndarray, metres
    headings : (H,) ndarray, radians
    node_xy : (K, 2) ndarray, metres
    visible : (P, K) ndarray of bool
        Whether each node is in sight of each position.
    sigma : float
        Standard deviation of the Gaussian, metres.
    use_heading : bool
        Multiply by Φ (the paper's triangular heading function).

    Returns
    -------
    c : (P, H, K) ndarray
        Each (p, h) row sums to 1 where ``ok``; zeros elsewhere.
    ok : (P, H) ndarray of bool
        False where no node is visible from the position. Where every visible node
        lies exactly behind the heading (Φ = 0 for all), the heading term is dropped
        for that row rather than dividing by zero.
    """
    delta = node_xy[None, :, :] - positions[:, None, :]  # (P, K, 2)
    d2 = np.einsum("pki,pki->pk", delta, delta)
    logg = np.where(visible, -d2 / (2.0 * sigma * sigma), -np.inf)  # (P, K)
    logw = np.broadcast_to(logg[:, None, :], (positions.shape[0], headings.shape[0], node_xy.shape[0]))
    if use_heading:
        bearing = np.arctan2(delta[..., 1], delta[..., 0])  # (P, K)
        theta = np.abs(wrap_angle(bearing[:, None, :] - headings[None, :, None]))  # (P, H, K)
        with np.errstate(divide="ignore"):
            logphi = np.log(np.pi - theta) - _TWO_LOG_PI
        with_phi = logw + logphi
        # rows where Φ zeroes every visible node fall back to the distance term alone
        dead = ~np.isfinite(with_phi).any(axis=-1, keepdims=True)
        logw = np.where(dead, logw, with_phi)
    c, ok = log_normalize(logw)
    return c, ok


def log_normalize(logw: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Softmax along the last axis; all -inf rows give zeros and ``ok = False``."""
    top = np.max(logw, axis=-1, keepdims=True)
    ok = np.isfinite(top[..., 0])
    safe_top = np.where(np.isfinite(top), top, 0.0)
    w = np.exp(logw - safe_top)
    s = w.sum(axis=-1, keepdims=True)
    c = np.divide(w, s, out=np.zeros_like(w), where=s > 0)
    return c, ok


def modulated_distance(
    c: NDArray[np.float64],
    node_goal: NDArray[np.float64],
    approach: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Association-weighted path distance to each goal (the paper's modulated distance).

    ``d_j = Σ_i c_i (a_i + F_ij)`` with ``a_i`` the straight distance from the pose to
    node i (``approach``; the paper's ``d = c F I`` when None). Nodes from which goal j
    is cut off (``F_ij = inf``) are left out of goal j's sum and the remaining weights
    renormalised: the worker can still take any associated node that reaches j. The
    result is ``inf`` only when no associated node reaches j.

    Parameters
    ----------
    c : (..., K) ndarray, rows summing to 1
    node_goal : (K, g) ndarray, metres (may hold inf)
    approach : (..., K) ndarray, metres, optional

    Returns
    -------
    (..., g) ndarray, metres
    """
    finite = np.isfinite(node_goal)
    f0 = np.where(finite, node_goal, 0.0)
    mass = c @ finite.astype(float)  # (..., g) weight on nodes that reach each goal
    if approach is None:
        total = c @ f0
    else:
        total = c @ f0 + (c * approach) @ finite.astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(mass > 1e-300, total / np.where(mass > 1e-300, mass, 1.0), np.inf)
    return d


def validation(
    d: NDArray[np.float64], alternatives: NDArray[np.float64], *, tie: float = 1e-9
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The paper's motion validation over the alternatives,
    ``v_j = (max_i D_ij − d_j) / (max_i D_ij − min_i D_ij)``.

    Infinite alternatives stay out of the max and min; a goal the worker itself is
    cut off from gets 0. Where the alternatives tie (spread below ``tie`` metres, or
    no finite alternative), v is undefined: ``defined`` is False there and the value
    returned is 0 (callers keep their previous filtered value). Clipped to [0, 1]
    because the real pose is not one of the alternatives.

    Parameters
    ----------
    d : (g,) ndarray, metres
    alternatives : (A, g) ndarray, metres

    Returns
    -------
    v : (g,) ndarray in [0, 1]
    defined : (g,) ndarray of bool
    """
    alt = np.asarray(alternatives, float)
    fin = np.isfinite(alt)
    hi = np.max(np.where(fin, alt, -np.inf), axis=0, initial=-np.inf)
    lo = np.min(np.where(fin, alt, np.inf), axis=0, initial=np.inf)
    spread = hi - lo
    defined = np.isfinite(spread) & (spread > tie)
    unreachable = ~np.isfinite(d)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(defined & ~unreachable, (hi - d) / np.where(defined, spread, 1.0), 0.0)
    v = np.clip(np.nan_to_num(v, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    defined = defined | unreachable  # an unreachable goal has a definite v of 0
    return v, defined


def transition_matrix(g: int, alpha: float, beta: float, gamma: float, delta: float) -> NDArray[np.float64]:
    """The paper's (g + 2) x (g + 2) transition matrix T (the paper's goal / unknown / irrational transitions α, β, γ, δ).

    States are ordered goals 0..g-1, unknown (g), irrational (g+1). Rows sum to 1.
    Raises ValueError when ``1 − gβ − γ < 0`` (more than ``⌊(1 − γ)/β⌋`` goals).
    """
    stay_unknown = 1.0 - g * beta - gamma
    if stay_unknown < -1e-12:
        raise ValueError(f"{g} goals need 1 - g*beta - gamma >= 0 (got {stay_unknown:.3g})")
    t = np.zeros((g + 2, g + 2))
    idx = np.arange(g)
    t[idx, idx] = 1.0 - alpha
    t[idx, g] = alpha
    t[g, :g] = beta
    t[g, g] = max(stay_unknown, 0.0)
    t[g, g + 1] = gamma
    t[g + 1, g] = delta
    t[g + 1, g + 1] = 1.0 - delta
    return t


def viterbi_step(
    log_delta: NDArray[np.float64], log_t: NDArray[np.float64], log_b: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """One online Viterbi step in log space: ``δ_t(j) = max_i δ_{t−1}(i) T_ij B'_j``.

    Returns the new (unnormalised) log δ and the back-pointers ``ψ_t(j)``.
    """
    scores = log_delta[:, None] + log_t  # (i, j)
    psi = np.argmax(scores, axis=0)
    return scores[psi, np.arange(scores.shape[1])] + log_b, psi


def forward_step(p: NDArray[np.float64], t: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """One forward (sum-product) step ``α_t = (α_{t−1} T) ⊙ B'``, unnormalised."""
    return (p @ t) * b
