"""Bootstrap intervals over legs: is one method ahead of another, and how sure is the curve?

Legs are the unit of resampling: the estimates within a leg are strongly correlated,
the legs are independent draws. Percentile intervals (Efron & Tibshirani 1993, ch. 13)
from a seeded :class:`numpy.random.Generator`, so a report is reproducible.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._errors import InputError, ParameterError

__all__ = ["AHEAD", "BEHIND", "NOT_DISTINGUISHABLE", "bootstrap_band", "paired_bootstrap", "verdict"]

AHEAD = "ahead"
BEHIND = "behind"
NOT_DISTINGUISHABLE = "not distinguishable"

_CHUNK = 2_000_000  # resampled values drawn at once (bounds the memory: 16 MB of indices)


def _check(n: int, ci: float) -> None:
    if int(n) < 1:
        raise ParameterError(f"n must be at least 1 (got {n})")
    if not 0 < ci < 1:
        raise ParameterError(f"ci must be in (0, 1) (got {ci})")


def _resampled_means(x: NDArray[np.float64], n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """(n, ...) means over axis 0 of ``x`` resampled with replacement, ``n`` times."""
    m = x.shape[0]
    out = np.empty((n, *x.shape[1:]))
    step = max(1, _CHUNK // max(m * max(int(np.prod(x.shape[1:])), 1), 1))
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        idx = rng.integers(0, m, size=(hi - lo, m))
        out[lo:hi] = x[idx].mean(axis=1)
    return out


def paired_bootstrap(
    a: ArrayLike, b: ArrayLike, *, n: int = 2000, seed: int = 0, ci: float = 0.95
) -> tuple[float, float, float]:
    """Mean per-leg difference ``a - b`` with a paired percentile bootstrap interval.

    The legs (pairs) are resampled with replacement ``n`` times; the interval is the
    ``(1 - ci) / 2`` and ``(1 + ci) / 2`` percentiles of the resampled mean
    differences. Pairs where either score is NaN are dropped first.

    Parameters
    ----------
    a, b : (m,) array_like of float
        Per-leg scores of two methods on the same legs, in the same order.
    n : int
        Bootstrap resamples.
    seed : int
        Seed of the resampling (the result is a function of the inputs and the seed).
    ci : float in (0, 1)
        Coverage of the interval.

    Returns
    -------
    mean_diff, lo, hi : float
        NaN all three when no pair is left.

    Examples
    --------
    >>> paired_bootstrap([1.0, 0.5, 1.0], [0.5, 0.0, 0.5])
    (0.5, 0.5, 0.5)
    """
    _check(n, ci)
    a = np.asarray(a, float).ravel()
    b = np.asarray(b, float).ravel()
    if a.shape != b.shape:
        raise InputError(f"a and b need one score per leg each (got {a.size} and {b.size})")
    d = (a - b)[np.isfinite(a) & np.isfinite(b)]
    if d.size == 0:
        return float("nan"), float("nan"), float("nan")
    means = _resampled_means(d, int(n), np.random.default_rng(seed))
    lo, hi = np.percentile(means, [50 * (1 - ci), 50 * (1 + ci)])
    mean = float(d.mean())
    # a constant difference resamples to itself; keep rounding from widening the interval
    return mean, float(min(lo, mean)), float(max(hi, mean))


def verdict(lo: float, hi: float) -> str:
    """``'ahead'`` when the interval lies above 0, ``'behind'`` below, else ``'not distinguishable'``.

    An interval that touches 0 (``lo == 0`` or ``hi == 0``) spans it; NaN bounds give ``'n/a'``.
    """
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "n/a"
    if lo > 0:
        return AHEAD
    if hi < 0:
        return BEHIND
    return NOT_DISTINGUISHABLE


def bootstrap_band(
    scores: ArrayLike, *, n: int = 2000, seed: int = 0, ci: float = 0.95
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Mean over legs of each column with a percentile bootstrap band (legs resampled).

    Every resample draws whole legs (rows), so all columns of a resample use the same
    legs. NaN entries are left out of the means (``nanmean``); a column that is NaN in
    every leg of a resample is NaN there and ignored by the percentiles.

    Parameters
    ----------
    scores : (m, k) array_like of float
        One row per leg, one column per point of the curve (e.g. fractions observed).
    n, seed, ci
        As in :func:`paired_bootstrap`.

    Returns
    -------
    mean, lo, hi : (k,) ndarray of float
        NaN where a column has no finite score.
    """
    _check(n, ci)
    x = np.asarray(scores, float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise InputError(f"scores must be (legs, points) (got shape {x.shape})")
    k = x.shape[1]
    if x.shape[0] == 0:
        nan = np.full(k, np.nan)
        return nan, nan.copy(), nan.copy()
    finite = np.isfinite(x)
    rng = np.random.default_rng(seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(finite.any(axis=0), np.nansum(x, axis=0) / finite.sum(axis=0), np.nan)
        # resample sums and counts separately: a nanmean per resample without warnings
        filled = np.column_stack([np.where(finite, x, 0.0), finite.astype(float)])
        stats = _resampled_means(filled, int(n), rng)
        means = stats[:, :k] / stats[:, k:]
    lo = np.full(k, np.nan)
    hi = np.full(k, np.nan)
    for j in range(k):
        col = means[:, j][np.isfinite(means[:, j])]
        if col.size:
            lo[j], hi[j] = np.percentile(col, [50 * (1 - ci), 50 * (1 + ci)])
    return mean, lo, hi
