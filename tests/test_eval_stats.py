"""Bootstrap intervals over legs against exact enumeration and cases with known answers."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import aislemind as am
from aislemind.evaluation._stats import bootstrap_band, paired_bootstrap, verdict


def _exact_distribution(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every resample of the legs (m^m ordered draws, equally likely): sorted means and their CDF."""
    means = np.sort([np.mean(d[list(idx)]) for idx in itertools.product(range(len(d)), repeat=len(d))])
    return means, np.arange(1, means.size + 1) / means.size


def test_identical_scores_give_zero_with_a_zero_width_interval() -> None:
    a = np.array([1.0, 0.5, 0.0, 1.0, 0.25])
    assert paired_bootstrap(a, a.copy()) == (0.0, 0.0, 0.0)
    assert verdict(0.0, 0.0) == "not distinguishable"


def test_a_constant_shift_gives_that_shift() -> None:
    rng = np.random.default_rng(3)
    b = rng.uniform(0, 0.5, 40)
    mean, lo, hi = paired_bootstrap(b + 0.25, b)
    assert_allclose([mean, lo, hi], 0.25, rtol=1e-12)
    assert verdict(lo, hi) == "ahead"
    mean, lo, hi = paired_bootstrap(b, b + 0.25)
    assert_allclose([mean, lo, hi], -0.25, rtol=1e-12)
    assert verdict(lo, hi) == "behind"


def test_the_interval_matches_the_exact_bootstrap_distribution() -> None:
    d = np.array([0.0, 1.0, 0.5, 1.0, 0.0, 1.0])  # 6^6 = 46656 resamples
    means, cdf = _exact_distribution(d)
    mean, lo, hi = paired_bootstrap(d, np.zeros_like(d), n=40_000, seed=1)
    assert mean == pytest.approx(d.mean(), rel=1e-12)
    # the exact probability below lo is about 2.5 %, above hi about 2.5 % (Monte-Carlo error ~0.1 %)
    below = cdf[np.searchsorted(means, lo, side="left") - 1] if lo > means[0] else 0.0
    above = 1 - cdf[np.searchsorted(means, hi, side="right") - 1]
    at_lo = np.mean(np.isclose(means, lo))
    at_hi = np.mean(np.isclose(means, hi))
    assert below <= 0.025 + 0.003 and below + at_lo >= 0.025 - 0.003
    assert above <= 0.025 + 0.003 and above + at_hi >= 0.025 - 0.003


def test_two_legs_by_hand() -> None:
    # differences 0 and 1: resampled means 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4
    mean, lo, hi = paired_bootstrap([0.0, 1.0], [0.0, 0.0], n=4000)
    assert (mean, lo, hi) == (0.5, 0.0, 1.0)
    assert verdict(lo, hi) == "not distinguishable"  # touches 0: no evidence


def test_differences_of_both_signs_span_zero() -> None:
    a = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.5, 0.5])
    b = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.5, 0.5])
    mean, lo, hi = paired_bootstrap(a, b)
    assert mean == 0.0 and lo < 0 < hi
    assert verdict(lo, hi) == "not distinguishable"


def test_pairing_matters_and_nan_pairs_are_dropped() -> None:
    # both methods vary a lot across legs but a is always 0.1 better: paired, that is clear
    base = np.linspace(0.0, 0.8, 30)
    mean, lo, hi = paired_bootstrap(base + 0.1, base)
    assert verdict(lo, hi) == "ahead" and lo == pytest.approx(0.1)
    a = np.array([1.0, np.nan, 0.5, 1.0])
    b = np.array([0.0, 0.0, np.nan, 0.5])
    assert paired_bootstrap(a, b)[0] == pytest.approx(0.75)  # legs 0 and 3 only
    assert all(math.isnan(v) for v in paired_bootstrap([np.nan], [1.0]))
    assert verdict(float("nan"), 1.0) == "n/a"


def test_the_result_depends_only_on_inputs_and_seed() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.uniform(size=25), rng.uniform(size=25)
    assert paired_bootstrap(a, b, seed=7) == paired_bootstrap(a, b, seed=7)
    assert paired_bootstrap(a, b, seed=7) != paired_bootstrap(a, b, seed=8)
    # a wider coverage gives a wider interval around the same mean
    m95, lo95, hi95 = paired_bootstrap(a, b, ci=0.95)
    m50, lo50, hi50 = paired_bootstrap(a, b, ci=0.5)
    assert m95 == m50 and lo95 < lo50 <= hi50 < hi95


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(am.InputError, match="one score per leg"):
        paired_bootstrap([1.0, 2.0], [1.0])
    with pytest.raises(am.ParameterError, match="ci must be"):
        paired_bootstrap([1.0], [1.0], ci=95)
    with pytest.raises(am.ParameterError, match="n must be"):
        bootstrap_band([[1.0]], n=0)


def test_band_by_hand_and_with_missing_scores() -> None:
    # two legs, two points: point 0 scores 0 and 1 (means 0, .5, 1 w.p. 1/4, 1/2, 1/4), point 1 is always 1
    mean, lo, hi = bootstrap_band([[0.0, 1.0], [1.0, 1.0]], n=4000)
    assert_allclose(mean, [0.5, 1.0], rtol=0, atol=0)
    assert_allclose(lo, [0.0, 1.0], rtol=0, atol=0)
    assert_allclose(hi, [1.0, 1.0], rtol=0, atol=0)
    # NaN scores are left out of each resample's mean; a column without scores is NaN
    mean, lo, hi = bootstrap_band([[1.0, np.nan, np.nan], [1.0, 0.0, np.nan], [1.0, 0.0, np.nan]], n=500)
    assert_allclose(mean[:2], [1.0, 0.0], rtol=0, atol=0)
    assert_allclose(lo[:2], [1.0, 0.0], rtol=0, atol=0)
    assert_allclose(hi[:2], [1.0, 0.0], rtol=0, atol=0)
    assert np.isnan(mean[2]) and np.isnan(lo[2]) and np.isnan(hi[2])
    assert all(np.isnan(x).all() for x in bootstrap_band(np.zeros((0, 3))))


def test_band_matches_the_exact_distribution_of_one_column() -> None:
    x = np.array([0.0, 1.0, 1.0, 0.5, 0.0])
    means, cdf = _exact_distribution(x)
    _, lo, hi = bootstrap_band(x[:, None], n=40_000, seed=2)
    q = np.interp([0.025, 0.975], cdf, means)
    assert_allclose([lo[0], hi[0]], q, atol=0.1 + 1e-9)  # the atoms are 0.1 apart


def test_docstring_examples() -> None:
    import doctest

    import aislemind.evaluation._stats as stats

    result = doctest.testmod(stats)
    assert result.attempted > 0 and result.failed == 0
