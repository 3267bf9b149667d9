"""Runnable examples in docstrings stay true."""

import doctest

import aislemind.estimation._estimator as estimator_module


def test_estimator_docstring_example():
    result = doctest.testmod(estimator_module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
