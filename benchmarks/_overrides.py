"""``--param NAME=VALUE`` overrides of the default preset, shared by the training-data scripts
(``select_default.py``, ``jps_training_check.py``, ``thor_wrong_goal.py``)."""

from __future__ import annotations

from collections.abc import Sequence

from aislemind.estimation import PRESETS, Params


def parse_value(text: str) -> object:
    """A ``--param`` value: true / false / null, a number when it reads as one, else the text."""
    words = {"true": True, "false": False, "null": None, "none": None}
    if text.lower() in words:
        return words[text.lower()]
    try:
        return float(text)
    except ValueError:
        return text


def overrides(args: Sequence[str]) -> dict[str, object]:
    """``["alpha=0.4", "wide_berth=null"]`` -> ``{"alpha": 0.4, "wide_berth": None}``."""
    return {k: parse_value(v) for k, v in (a.split("=", 1) for a in args)}


def default_with(args: Sequence[str]) -> Params:
    """The default preset with the ``--param`` overrides (validated by ``Params``)."""
    return PRESETS["default"].replace(**overrides(args))
