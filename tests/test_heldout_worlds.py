"""Held-out warehouses: they load, their goals connect, their legs are deterministic, and
they stay out of the training worlds."""

from __future__ import annotations

import numpy as np
import pytest

from aislemind._errors import ParameterError
from aislemind.evaluation._suite import BEHAVIOURS, HELDOUT_WORLDS, SUITE_WORLDS, make_leg, suite_graph, suite_world
from aislemind.evaluation._worlds import heldout_legs
from aislemind.graph import PathDistances
from aislemind.twin import generate_warehouse


def test_heldout_names_are_not_training_worlds():
    assert len(HELDOUT_WORLDS) >= 3
    assert not set(HELDOUT_WORLDS) & set(SUITE_WORLDS)
    assert SUITE_WORLDS == ("lab", "large", "gen-4x5")


@pytest.mark.parametrize("name", HELDOUT_WORLDS)
def test_world_loads_and_goals_reach_each_other(name):
    w = suite_world(name)
    assert w.name == name and len(w.goals) >= 5
    xy = np.array([[g.x, g.y] for g in w.goals])
    assert w.grid.is_free(xy).all()
    # goals at least 2.5 m apart (two of them in line in one aisle, the closest pair)
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(len(xy), 1)].min() >= 2.5
    g = suite_graph(name)
    dist = PathDistances(g).matrix[np.asarray(g.goal_nodes)]
    assert np.isfinite(dist).all(), f"{name}: some goal cannot be reached from another"
    assert w.floorplan.layout is not None and w.floorplan.layout.name == name


def test_unknown_world_names_both_lists():
    with pytest.raises(ParameterError, match="narrow-9x4"):
        suite_world("mars")
    with pytest.raises(ParameterError, match="unknown held-out world"):
        heldout_legs(worlds=["gen-4x5"])


@pytest.mark.parametrize("name", HELDOUT_WORLDS)
def test_legs_are_deterministic(name):
    for behaviour in ("change-of-mind", "detour"):
        a = make_leg(name, behaviour, 0)
        b = make_leg(name, behaviour, 0)
        np.testing.assert_array_equal(a.poses, b.poses)
        assert a.truth == b.truth and a.label == b.label and a.meta["world"] == name
    c = make_leg(name, "plain", 1)
    assert not np.array_equal(c.poses, make_leg(name, "plain", 0).poses)


def test_heldout_legs_cover_worlds_and_behaviours():
    legs = heldout_legs(seeds=[0], behaviours=BEHAVIOURS[:2], worlds=HELDOUT_WORLDS[-1:])
    assert [(leg.meta["world"], leg.meta["behaviour"]) for leg in legs] == [
        (HELDOUT_WORLDS[-1], b) for b in BEHAVIOURS[:2]
    ]
    assert all(leg.meta["split"] == "heldout" and 10.0 <= leg.duration <= 40.0 for leg in legs)
    again = heldout_legs(seeds=[0], behaviours=BEHAVIOURS[:2], worlds=HELDOUT_WORLDS[-1:])
    assert all(np.array_equal(x.poses, y.poses) for x, y in zip(legs, again, strict=True))


def test_generate_warehouse_omit_and_pallets():
    plain = generate_warehouse(2, 3, block_width=5.0)
    assert generate_warehouse(2, 3, block_width=5.0, omit=(), pallets=()) == plain
    open_area = generate_warehouse(2, 3, block_width=5.0, omit=[(0, 0)], pallets=[(4.0, 1.0)])
    ids = {r.id for r in open_area.racks}
    assert "B0_0" not in ids and "P0" in ids and len(ids) == len(plain.racks)
    assert {n.id for n in open_area.network.nodes} == {n.id for n in plain.network.nodes} - {"S0_0"}
