"""Robots JSON Lines: malformed lines skipped and counted, positions piecewise constant in time."""

from __future__ import annotations

import pytest
from numpy.testing import assert_allclose, assert_array_equal

from aislemind import InputError
from aislemind.io import read_robots, write_robots

GOOD_AND_BAD = """\
# fleet log
{"t": 0.0, "robots": [{"id": "r1", "x": 1.0, "y": 2.0}, {"id": "r2", "x": 3.0, "y": 4.0}]}
not json at all

{"robots": []}
{"t": "soon", "robots": []}
{"t": 1.0, "robots": [{"id": "r1", "x": 1.5, "y": 2.0}, {"id": "r2", "x": "NaN?", "y": 4.0}]}
{"t": 0.5, "robots": []}
{"t": 2.5, "robots": []}
{"t": 3.0, "robots": "r1"}
"""


@pytest.fixture
def track_and_report(tmp_path):
    path = tmp_path / "robots.jsonl"
    path.write_text(GOOD_AND_BAD)
    return read_robots(path)


def test_good_lines_kept(track_and_report):
    track, _ = track_and_report
    assert_array_equal(track.times, [0.0, 1.0, 2.5])
    assert_allclose(track.frames[0], [[1.0, 2.0], [3.0, 4.0]], atol=0)
    assert_allclose(track.frames[1], [[1.5, 2.0]], atol=0)
    assert track.ids[1] == ("r1",)
    assert track.frames[2].shape == (0, 2)


def test_bad_lines_counted(track_and_report):
    _, report = track_and_report
    assert report.counts == {
        "line that is not JSON": 1,
        "line without 't' or with 'robots' not a list": 2,
        "line with a non-numeric or non-finite 't'": 1,
        "robot entry with bad x/y (dropped from its line)": 1,
        "line whose time does not advance": 1,
    }
    assert report.total == 6
    assert report.examples["line that is not JSON"] == [3]
    assert report.examples["line without 't' or with 'robots' not a list"] == [5, 10]
    assert report.summary().startswith("robots.jsonl: 6 records skipped or repaired")


def test_at_is_piecewise_constant(track_and_report):
    track, _ = track_and_report
    assert track.at(-0.1).shape == (0, 2)
    assert_allclose(track.at(0.0), [[1.0, 2.0], [3.0, 4.0]], atol=0)
    assert_allclose(track.at(0.999), [[1.0, 2.0], [3.0, 4.0]], atol=0)
    assert_allclose(track.at(1.0), [[1.5, 2.0]], atol=0)
    assert_allclose(track.at(2.4), [[1.5, 2.0]], atol=0)
    assert track.at(2.5).shape == (0, 2)
    assert track.at(1e9).shape == (0, 2)
    assert [track.frame_index(t) for t in (-1, 0, 0.5, 1, 3)] == [-1, 0, 0, 1, 2]


def test_round_trip(tmp_path, track_and_report):
    track, _ = track_and_report
    write_robots(tmp_path / "out.jsonl", track)
    again, report = read_robots(tmp_path / "out.jsonl")
    assert not report
    assert_array_equal(again.times, track.times)
    for a, b in zip(again.frames, track.frames, strict=False):
        assert_allclose(a, b, atol=1e-4)


def test_clean_file_has_empty_report(tmp_path):
    path = tmp_path / "ok.jsonl"
    path.write_text('{"t": 0, "robots": [{"x": 1, "y": 1}]}\n')
    track, report = read_robots(path)
    assert not report and report.total == 0
    assert track.ids == (("robot0",),)


def test_unreadable_file(tmp_path):
    with pytest.raises(InputError, match=r"missing\.jsonl: cannot read robots file"):
        read_robots(tmp_path / "missing.jsonl")
