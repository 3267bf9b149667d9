"""Probability timelines and animations: the files are written and the readers check their input."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from PIL import Image

from aislemind import InputError
from aislemind.estimation import Estimate
from aislemind.graph import Goal, build_graph
from aislemind.maps import load_map
from aislemind.twin import parked_track
from aislemind.viz import read_estimates_csv, read_truth_csv, save_animation, save_timeline_png, series_from_estimates
from aislemind.viz._timeline import _truth_spans


def estimates():
    out = []
    for k in range(20):
        ids = ("A", "B") if k >= 10 else ("A",)
        pg = np.array([0.6, 0.2]) if k >= 10 else np.array([0.7])
        out.append(Estimate(0.5 * k, ids, pg, 0.1, 1 - 0.1 - pg.sum(), "A", np.zeros(len(ids))))
    return out


def test_series_from_estimates_marks_inactive_goals_nan():
    s = series_from_estimates(estimates())
    assert s.goal_ids == ("A", "B")
    assert np.isnan(s.p_goals[:10, 1]).all()
    assert_allclose(s.p_goals[10:, 1], 0.2)
    assert s.at(4.9) == 9 and s.at(-1.0) == -1


def test_estimates_csv_round_trip(tmp_path):
    from aislemind.io import EstimateWriter

    f = tmp_path / "est.csv"
    with EstimateWriter(f, ["A", "B"]) as w:
        for e in estimates():
            w.write(e)
    s = read_estimates_csv(f)
    ref = series_from_estimates(estimates(), ["A", "B"])
    assert s.goal_ids == ("A", "B")
    assert_allclose(s.t, ref.t)
    assert_allclose(s.p_goals, ref.p_goals, atol=1e-6)
    assert_allclose(s.p_irrational, ref.p_irrational, atol=1e-6)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("t,p_A\n0,1\n", r"lacks column\(s\) state, p_unknown, p_irrational"),
        ("t,state,p_A,p_unknown,p_irrational\n0,A,x,0,0\n", "line 2: p_A is not a number"),
        ("t,state,p_A,p_unknown,p_irrational\n0,A\n", "line 2: 2 fields, expected 5"),
        ("", "empty"),
    ],
)
def test_estimates_csv_errors(tmp_path, text, match):
    f = tmp_path / "est.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=match):
        read_estimates_csv(f)


def test_truth_csv(tmp_path):
    f = tmp_path / "truth.csv"
    f.write_text("t,truth\n0,A\n0.1,A\n0.2,wandering\n")
    t, lab = read_truth_csv(f)
    assert lab == ("A", "A", "wandering")
    assert _truth_spans(t, lab) == [(0.0, 0.2, "A"), (0.2, 0.2, "wandering")]
    f.write_text("time,label\n")
    with pytest.raises(InputError, match="header t,truth"):
        read_truth_csv(f)


def test_timeline_png_is_written(tmp_path):
    truth = (np.arange(20) * 0.5, ("A",) * 12 + ("wandering",) * 4 + ("standing",) * 4)
    p = save_timeline_png(series_from_estimates(estimates()), tmp_path / "t.png", truth=truth, title="test")
    with Image.open(p) as im:
        assert im.size[0] > 800 and im.size[1] > 300


def test_animation_gif_has_one_frame_per_step(tmp_path):
    fp = load_map("lab", resolution=0.2)
    g = build_graph(fp.grid, [Goal("A", 18.5, 11.2)])
    t = np.arange(0, 4.01, 0.1)
    xy = np.column_stack([1.5 + t, np.full_like(t, 13.7)])
    robots = parked_track([(12.8, 4.4)], ["p"], duration=4.0, rate=10.0)
    s = series_from_estimates(
        [Estimate(float(x), ("A",), np.array([0.5]), 0.3, 0.2, "A", np.zeros(1)) for x in t[1::5]]
    )
    p = save_animation(
        g,
        tmp_path / "a.gif",
        t=t,
        xy=xy,
        theta=np.zeros_like(t),
        robots=robots,
        estimates=s,
        truth=("A",) * len(t),
        fps=5,
        speedup=2.0,
        dpi=40,
    )
    with Image.open(p) as im:
        assert im.n_frames == 11  # 0, 0.4, ..., 4.0 s
