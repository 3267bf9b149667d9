"""Runnable examples in docstrings stay true."""

import doctest

import aislemind.estimation._estimator as estimator_module


def test_estimator_docstring_example():
    result = doctest.testmod(estimator_module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0


def test_readme_python_examples_run():
    """The README's Python blocks, run in order in one namespace, as a reader would."""
    import re
    from pathlib import Path

    import pytest

    readme = Path(__file__).resolve().parents[1] / "README.md"
    blocks = re.findall(r"```python\n(.*?)```", readme.read_text(), flags=re.S)
    assert len(blocks) >= 2
    ns: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), ns)  # noqa: S102
    assert set(ns["e"].probabilities) == {"north", "south", "unknown", "irrational"}
    assert sum(ns["e"].probabilities.values()) == pytest.approx(1.0)
    assert ns["est"].active_goals == ("south", "dock")
    assert ns["dist"].blocked.any()  # the robot at (10.5, 5.0) leaves 0.5 m each side in a 3 m aisle
