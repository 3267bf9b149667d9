"""Shared fixtures: small hand-built floorplans at coarse resolution (0.1 m)."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest

from aislemind.maps import OccupancyGrid, rasterize
from aislemind.twin import generate_warehouse

RES = 0.1


def _override_the_default() -> str | None:
    """``AISLEMIND_TEST_DEFAULT='{"evidence_length": 0.5}'`` runs the tests with the default
    preset changed so (``Params()`` and ``PRESETS['default']``; the other presets keep their
    values): ``benchmarks/behaviour_gate.py`` puts a selection candidate through the hand-built
    behaviour tests this way. Returns the overrides as given, for the summary line."""
    raw = os.environ.get("AISLEMIND_TEST_DEFAULT")
    if not raw:
        return None
    from aislemind.estimation import PRESETS, Params

    over = json.loads(raw)
    new = PRESETS["default"].replace(**over)
    names = [f.name for f in dataclasses.fields(Params) if f.init and not f.kw_only]
    defaults = list(Params.__init__.__defaults__ or ())
    offset = len(names) - len(defaults)
    for name in over:
        defaults[names.index(name) - offset] = getattr(new, name)
    Params.__init__.__defaults__ = tuple(defaults)
    PRESETS["default"] = new
    if Params() != new:
        raise RuntimeError(f"AISLEMIND_TEST_DEFAULT={raw}: Params() did not take the overrides")
    return raw


DEFAULT_OVERRIDES = _override_the_default()


def corridor_grid(length: float = 10.0, width: float = 2.0, res: float = RES) -> OccupancyGrid:
    """A straight corridor along x, walls one cell thick around it; free x in [0, length], y in [0, width]."""
    rows, cols = round(width / res), round(length / res)
    free = np.zeros((rows + 2, cols + 2), dtype=bool)
    free[1:-1, 1:-1] = True
    return OccupancyGrid(free=free, resolution=res, origin=(-res, -res, 0.0), source="corridor")


@pytest.fixture(scope="session")
def hall3x3():
    """generate_warehouse(3, 3) at 0.1 m: 38 m x 19.2 m, blocks 8 x 2.4 m, aisles 3 m, cross aisles 4 m."""
    layout = generate_warehouse(3, 3, resolution=RES)
    return layout, rasterize(layout)


@pytest.fixture(scope="module")
def broker():
    """The test broker (the real Mosquitto of ``AISLEMIND_TEST_MQTT``, else an embedded one),
    per module; test_service_mqtt.py keeps its own, which also reports which one it is."""
    from _service import discover_broker

    info, emb = discover_broker()
    yield info
    if emb is not None:
        emb.stop()


def pytest_terminal_summary(terminalreporter):
    """Say in the summary when the service tests ran on the embedded broker, not a Mosquitto.
    A hook here, not a plugin a fixture registers: under pytest-xdist the fixtures run in the
    workers, and only the controller writes the summary."""
    from _service import embedded_note

    ran = any(
        "test_service_mqtt.py" in getattr(r, "nodeid", "") for key in ("passed", "failed", "error") for r in terminalreporter.stats.get(key, [])
    )
    note = embedded_note()
    if ran and note:
        terminalreporter.write_line(f"aislemind service tests: {note}")
    if DEFAULT_OVERRIDES:
        terminalreporter.write_line(f"aislemind: the default preset was overridden for this run: {DEFAULT_OVERRIDES}")
