"""`aislemind estimate` run as a user runs it."""

import csv

import pytest

from _cli import assert_one_line_error, run


@pytest.fixture()
def poses(tmp_path):
    # up the west aisle of the built-in example, then a handful of bad rows
    rows = ["t,x,y,theta"]
    rows += [f"{0.1 * k:.1f},1.5,{1.5 + 0.14 * k:.3f},1.5708" for k in range(60)]
    rows += ["6.1,nan,3,0", "5.9,1.5,9.9,1.57", "6.2,abc,1,0", "6.3,-50,3,0", "6.4,6,5,0", "6.5,1.5,10.0"]
    p = tmp_path / "poses.csv"
    p.write_text("\n".join(rows) + "\n")
    return p


def test_estimate_writes_one_row_per_update_and_reports_bad_rows(tmp_path, poses):
    out = tmp_path / "est.csv"
    r = run("estimate", "--map", "example", "--poses", str(poses), "-o", str(out))
    assert r.returncode == 0, r.stderr
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["t", "state", "p_north", "p_east", "p_south", "p_station", "p_unknown", "p_irrational"]
    # 60 good poses 0.14 m apart: an update every 0.2 m walked (min_step), i.e. every second pose
    assert 27 <= len(rows) <= 31
    assert f"{len(rows)} updates" in r.stdout and "moved under 0.2 m, no turn" in r.stdout
    for row in rows:
        total = sum(float(row[k]) for k in row if k.startswith("p_"))
        assert total == pytest.approx(1.0, abs=1e-5)
    assert "Traceback" not in r.stderr
    assert "non-numeric" in r.stderr and "NaN" in r.stderr and "outside the map" in r.stderr
    assert "time does not advance" in r.stderr and "inside an obstacle" in r.stderr


def test_estimate_jsonl(tmp_path, poses):
    out = tmp_path / "est.jsonl"
    r = run("estimate", "--map", "example", "--poses", str(poses), "-o", str(out), "--preset", "paper")
    assert r.returncode == 0, r.stderr
    import json

    recs = [json.loads(line) for line in out.read_text().splitlines()]
    assert recs and set(recs[0]) == {"t", "state", "p", "v"}
    assert set(recs[0]["p"]) == {"north", "east", "south", "station", "unknown", "irrational"}


@pytest.mark.parametrize(
    "content, message",
    [
        ("t,x\n0,1\n", "missing column 'y'"),
        ("", "empty poses file"),
    ],
)
def test_bad_pose_files_are_one_line_errors(tmp_path, content, message):
    p = tmp_path / "poses.csv"
    p.write_text(content)
    r = run("estimate", "--map", "example", "--poses", str(p), "-o", str(tmp_path / "o.csv"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aislemind: error:") and message in lines[0]


def test_missing_poses_file_and_bad_params(tmp_path, poses):
    r = run("estimate", "--map", "example", "--poses", str(tmp_path / "none.csv"), "-o", str(tmp_path / "o.csv"))
    assert r.returncode == 2 and "cannot read poses file" in r.stderr
    bad = tmp_path / "p.yaml"
    bad.write_text("sigma: -1\n")
    r = run("estimate", "--map", "example", "--poses", str(poses), "-o", str(tmp_path / "o.csv"), "--params", str(bad))
    assert r.returncode == 2 and "'sigma' must be positive" in r.stderr and "Traceback" not in r.stderr
    bad.write_text("sigmaa: 1\n")
    r = run("estimate", "--map", "example", "--poses", str(poses), "-o", str(tmp_path / "o.csv"), "--params", str(bad))
    assert r.returncode == 2 and "unknown parameter 'sigmaa'" in r.stderr


def test_poses_without_theta_take_the_heading_from_motion(tmp_path):
    # a straight walk north: the heading from motion is pi/2, so the estimates must be
    # those of the same walk with theta = pi/2 given
    import math

    walk = [(0.1 * k, 1.5, 1.5 + 0.14 * k) for k in range(60)]
    bare, headed = tmp_path / "bare.csv", tmp_path / "headed.csv"
    bare.write_text("t,x,y\n" + "".join(f"{t:.1f},{x},{y:.3f}\n" for t, x, y in walk))
    headed.write_text("t,x,y,theta\n" + "".join(f"{t:.1f},{x},{y:.3f},{math.pi / 2!r}\n" for t, x, y in walk))
    outs = []
    for poses in (bare, headed):
        out = tmp_path / f"{poses.stem}-est.csv"
        r = run("estimate", "--map", "example", "--poses", str(poses), "-o", str(out))
        assert r.returncode == 0, r.stderr
        outs.append(out.read_text().splitlines())
    assert len(outs[0]) > 25  # a header and an update every 0.2 m walked
    assert outs[0] == outs[1]


def test_node_spacing_option_is_the_parameters_node_spacing(tmp_path):
    """``--node-spacing`` sets the graph's node spacing as ``node_spacing`` in ``--params``
    does (the paper preset has none, and skips poses where no node is in sight), and is
    refused beside ``--graph``, whose nodes are fixed."""
    poses = tmp_path / "p.csv"
    poses.write_text("t,x,y\n" + "".join(f"{0.1 * k:.1f},1.5,{2 + 0.14 * k:.3f}\n" for k in range(80)))
    (tmp_path / "prm.yaml").write_text("preset: paper\nnode_spacing: 0.5\n")
    a = run("estimate", "--map", "example", "--poses", poses, "--preset", "paper", "--node-spacing", "0.5", "-o", tmp_path / "a.csv")
    b = run("estimate", "--map", "example", "--poses", poses, "--params", tmp_path / "prm.yaml", "-o", tmp_path / "b.csv")
    c = run("estimate", "--map", "example", "--poses", poses, "--preset", "paper", "-o", tmp_path / "c.csv")
    assert a.returncode == b.returncode == c.returncode == 0, a.stderr + b.stderr + c.stderr
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    assert (tmp_path / "a.csv").read_text() != (tmp_path / "c.csv").read_text()
    assert run("graph", "--map", "example", "-o", tmp_path / "g.json").returncode == 0
    r = run("estimate", "--map", "example", "--graph", tmp_path / "g.json", "--poses", poses, "--node-spacing", "1", "-o", tmp_path / "d.csv")
    assert_one_line_error(r, "--graph holds its nodes: give --node-spacing or --graph, not both")


def test_yaw_is_read_as_theta_and_unread_columns_are_warned_about(tmp_path):
    """ROS's ``yaw`` is the heading (radians), read as ``theta``; a heading under another name
    (``heading``, ``theta_deg``) is not dropped without a word: a warning names it."""
    import warnings

    from aislemind.io import read_poses

    rows = "0,1.0,2.0,0.5\n0.1,1.1,2.0,0.6\n"
    (tmp_path / "yaw.csv").write_text("t,x,y,yaw\n" + rows)
    (tmp_path / "theta.csv").write_text("t,x,y,theta\n" + rows)
    a, _ = read_poses(tmp_path / "yaw.csv")
    b, _ = read_poses(tmp_path / "theta.csv")
    assert a.has_theta and list(a.rows()) == list(b.rows())
    (tmp_path / "heading.csv").write_text("t,x,y,heading,speed\n0,1.0,2.0,0.5,1.2\n")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        c, _ = read_poses(tmp_path / "heading.csv")
    msgs = [str(m.message) for m in w]
    assert len(msgs) == 1 and "columns 'heading', 'speed' not read" in msgs[0] and "'theta' or 'yaw'" in msgs[0], msgs
    assert not c.has_theta
    (tmp_path / "both.csv").write_text("t,x,y,theta,yaw\n0,1,2,0.5,0.5\n")
    from aislemind import InputError

    with pytest.raises(InputError, match="columns .theta. and .yaw. both give the heading"):
        read_poses(tmp_path / "both.csv")
