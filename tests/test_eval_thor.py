"""THÖR loader and goal-to-goal legs (skipped without the data), plus hand-made tracklets."""

from __future__ import annotations

import collections
import math
import os
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from aislemind import InputError
from aislemind.evaluation import Leg, load_thor, thor_legs
from aislemind.evaluation._thor import headings, join_tracklets

THOR = Path(os.environ.get("AISLEMIND_THOR", Path(__file__).resolve().parents[2] / "shared" / "data" / "thor"))
needs_thor = pytest.mark.skipif(
    not (THOR / "map.yaml").is_file(),
    reason=f"THÖR sample not found at {THOR} (set AISLEMIND_THOR to its folder)",
)


@pytest.fixture(scope="module")
def thor():
    return load_thor(THOR)


@needs_thor
def test_load_thor_reads_every_row_and_moves_the_goals_in_walls(thor) -> None:
    csv = next(THOR.glob("*.csv"))
    n_lines = sum(1 for line in csv.read_text().splitlines() if line.strip())
    assert thor.tracks.shape == (n_lines, 6)
    assert len(np.unique(thor.tracks[:, 1])) == 87  # README: 87 tracklets
    assert [g.id for g in thor.goals] == ["G1", "G2", "G3", "G4", "G5"]
    moved = [n for n in thor.notes if "moved" in n]
    assert len(moved) == 2 and "'G2'" in moved[0] and "'G4'" in moved[1]
    assert thor.grid.is_free(np.array([[g.x, g.y] for g in thor.goals])).all()
    # every tracked point lies on a free cell (README)
    assert thor.grid.is_free(thor.tracks[:, 2:4]).all()


@needs_thor
def test_thor_legs_go_from_one_goal_to_another(thor) -> None:
    legs = thor_legs(thor)
    labels = collections.Counter(leg.label for leg in legs)
    assert len(legs) == 43
    assert set(labels) == {"G1", "G2", "G3", "G4", "G5"}
    assert labels["G4"] == 14 and labels["G5"] == 1
    goals = {g.id: np.array([g.x, g.y]) for g in thor.goals}
    for leg in legs:
        assert leg.start != leg.label
        assert leg.length >= 2.0
        assert np.isfinite(leg.poses).all()
        end = leg.poses[-1, 1:3]
        if leg.label == "G2":
            assert end[0] >= 5.5
        else:
            assert np.hypot(*(end - goals[leg.label])) <= (2.2 if leg.label == "G4" else 1.5)
    # a larger zone finds more legs
    assert len(thor_legs(thor, 2.0)) > len(legs)


def test_load_thor_names_a_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such THÖR directory"):
        load_thor(tmp_path / "absent")
    with pytest.raises(InputError, match=r"no THÖR track file"):
        load_thor(tmp_path)


def _tracks(*tracklets: tuple[int, float, list[tuple[float, float]]]) -> np.ndarray:
    rows = []
    for tid, t0, pts in tracklets:
        for k, (x, y) in enumerate(pts):
            rows.append((t0 + 0.4 * k, tid, x, y, 1.0, 0.0))
    return np.array(rows)


def test_join_tracklets_links_a_break_within_a_metre_and_a_few_seconds() -> None:
    tr = _tracks(
        (1, 0.0, [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0)]),  # ends at t=0.8, (1, 0)
        (2, 2.0, [(1.5, 0.0), (2.0, 0.0)]),  # 1.2 s and 0.5 m later: same person
        (3, 2.0, [(5.0, 5.0)]),  # same time, far away: someone else
        (4, 9.0, [(2.2, 0.0)]),  # 6.6 s after track 2 ended: too late
    )
    walks = join_tracklets(tr)
    assert [list(w) for w in walks] == [[1, 2], [3], [4]]


def test_headings_fill_standing_still_from_the_motion() -> None:
    xy = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 1.0], [1.0, 1.0]])
    angle = np.array([0.0, 0.0, 0.0, 0.0])
    theta = headings(xy, angle)
    # first pose: the next step's direction (up); then up; standing: keep; then right
    assert_allclose(theta, [math.pi / 2, math.pi / 2, math.pi / 2, 0.0], atol=1e-12)
    assert_allclose(headings(xy, np.array([1.0, 2.0, 0.0, 3.0])), [1.0, 2.0, 2.0, 3.0], atol=1e-12)


def test_leg_validates_its_poses() -> None:
    with pytest.raises(InputError, match="must not decrease"):
        Leg(poses=np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 0]]), start="A", label="B")
    leg = Leg(poses=np.array([[1.0, 0, 0, 0], [3.0, 3, 4, 0]]), start="A", label="B")
    assert leg.truth == ((1.0, "B"),)
    assert leg.duration == 2.0 and leg.length == 5.0
