"""`aislemind graph` run as a user would: a subprocess, exit codes, files written."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from PIL import Image

from _cli import assert_one_line_error, run


def ros_map(tmp_path, pixels=None, **fields):
    Image.fromarray(np.full((20, 30), 254, dtype=np.uint8) if pixels is None else pixels).save(tmp_path / "bad.pgm")
    doc = {"image": "bad.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], **fields}
    doc = {k: v for k, v in doc.items() if v is not None}
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(doc))
    return tmp_path / "bad.yaml"


@pytest.mark.parametrize(
    ("fields", "pattern"),
    [
        ({"resolution": None}, r"bad\.yaml: missing field 'resolution'"),
        ({"resolution": -1}, r"bad\.yaml: field 'resolution' must be positive"),
        ({"origin": None}, r"bad\.yaml: missing field 'origin' \(the world pose \[x, y, yaw\] of the lower-left pixel"),
        ({"mode": "fancy"}, r"bad\.yaml: field 'mode' must be one of"),
        ({"image": "gone.pgm"}, r"bad\.yaml: field 'image': file .*gone\.pgm not found"),
    ],
)
def test_bad_map_one_line_error(tmp_path, fields, pattern):
    path = ros_map(tmp_path, **fields)
    proc = run("graph", "--map", path, "-o", "x.json", cwd=tmp_path)
    assert_one_line_error(proc, pattern)
    assert not (tmp_path / "x.json").exists()


def test_map_without_free_cell(tmp_path):
    path = ros_map(tmp_path, pixels=np.zeros((5, 5), dtype=np.uint8))
    assert_one_line_error(run("graph", "--map", path, "-o", "x.json", cwd=tmp_path), r"bad\.yaml: the map has no free cell")


def test_unreadable_image(tmp_path):
    path = ros_map(tmp_path)
    (tmp_path / "bad.pgm").write_bytes(b"garbage")
    assert_one_line_error(run("graph", "--map", path, "-o", "x.json", cwd=tmp_path), r"field 'image': cannot read")


def test_unknown_map_name(tmp_path):
    assert_one_line_error(run("graph", "--map", "nowhere", "-o", "x.json", cwd=tmp_path), r"nowhere: no such map file")


def test_goal_error_through_cli(tmp_path):
    (tmp_path / "goals.yaml").write_text("goals:\n  - {id: inrack, x: 15.0, y: 5.0}\n")
    proc = run("graph", "--map", "example", "--resolution", 0.1, "--goals", "goals.yaml", "-o", "x.json", cwd=tmp_path)
    assert_one_line_error(proc, r"goal 'inrack' at \(15\.000, 5\.000\) lies inside an obstacle")


def test_happy_path(tmp_path):
    proc = run("graph", "--map", "example", "--resolution", 0.1, "-o", "g.json", "--png", "g.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "g.json").read_text())
    # format, map, goals and exact: what estimate --graph needs to rebuild the very graph
    assert set(doc) == {"format", "map", "node_spacing", "nodes", "edges", "goals", "exact", "goal_distances"}
    assert doc["node_spacing"] == 1.0  # the default parameters', as estimate builds its graph
    ids = [n["id"] for n in doc["nodes"]]
    assert all(set(n) == {"id", "x", "y", "kind"} for n in doc["nodes"])
    assert all(set(e) >= {"u", "v", "length", "blocked"} for e in doc["edges"])
    assert not any(e["blocked"] for e in doc["edges"])
    assert set(doc["goal_distances"]) == {"north", "east", "south", "station"}
    for gid, col in doc["goal_distances"].items():
        assert set(col) == {str(i) for i in ids}
        assert col[gid] == 0.0
        assert all(v is not None and v >= 0 for v in col.values())
    # station is the layout node P1 at (1.5, 18.75)
    (station,) = [n for n in doc["nodes"] if n["id"] == "station"]
    assert (station["x"], station["y"]) == (1.5, 18.75)
    assert (tmp_path / "g.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "graph:" in proc.stdout


def test_robots_cut_edges(tmp_path):
    # a robot in the middle aisle (y 7..11) of the example warehouse from t = 5 s; it leaves
    # 1 m beside it, so it cuts only for a worker wider than that
    (tmp_path / "robots.jsonl").write_text(
        '{"t": 0, "robots": []}\nnot json\n{"t": 5, "robots": [{"id": "r1", "x": 15.0, "y": 9.0}]}\n'
    )
    base = ("graph", "--map", "example", "--resolution", 0.1, "--robots", "robots.jsonl", "--worker-width", 1.5)
    proc = run(*base, "--at", 6, "-o", "late.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "aislemind: warning: robots.jsonl: 1 record skipped" in proc.stderr
    late = json.loads((tmp_path / "late.json").read_text())
    cut = [e for e in late["edges"] if e["blocked"]]
    assert cut
    node = {n["id"]: n for n in late["nodes"]}
    for e in cut:  # every cut edge has an end near the robot's aisle
        ys = [node[e["u"]]["y"], node[e["v"]]["y"]]
        assert min(abs(y - 9.0) for y in ys) < 4.0
    proc = run(*base, "--at", 1, "-o", "early.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    early = json.loads((tmp_path / "early.json").read_text())
    assert not any(e["blocked"] for e in early["edges"])
    assert "before its first frame" not in proc.stderr
    # before the file's first frame: no robots, and a warning says why
    proc = run(*base, "--at", -3, "-o", "before.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "aislemind: warning: robots.jsonl: --at -3 s is before its first frame (t = 0 s): no robots" in proc.stderr
    assert not any(e["blocked"] for e in json.loads((tmp_path / "before.json").read_text())["edges"])
    # the cut aisle can only make paths longer
    for gid in early["goal_distances"]:
        for nid, d in early["goal_distances"][gid].items():
            d2 = late["goal_distances"][gid][nid]
            assert d2 is None or d2 >= d - 1e-9


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["estimate", "--bogus"], r"No such option: --bogus .*see 'aislemind estimate --help'"),
        (["estimate", "--map", "lab", "-o", "e.csv"], r"give --poses POSES.csv or --bag BAG --pose-topic TOPIC"),
        (["graph", "--map", "lab", "-o"], r"Option '-o' requires an argument"),
        (["fly"], r"No such command 'fly'"),
        (["graph", "--map", "lab", "--node-spacing", "wide", "-o", "g.json"], r"Invalid value for '--node-spacing'"),
    ],
)
def test_usage_errors_are_one_line(tmp_path, args, pattern):
    assert_one_line_error(run(*args, cwd=tmp_path), pattern)


def test_no_arguments_print_the_help():
    proc = run()
    assert proc.returncode == 2
    assert "estimate" in proc.stdout + proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("goals_text", "pattern"),
    [
        ("", r"g\.yaml: expected a mapping of names to values, got nothing \(an empty document\)$"),
        ("just text\n", r"g\.yaml: expected a mapping of names to values, got a string$"),
        ("goals:\n - {id: A, x: 1, y: 1}\n - {id: A, x: 2, y: 2}\n", r"g\.yaml: duplicate goal id 'A'$"),
    ],
)
def test_goal_files_wrong_as_a_whole_say_so_in_plain_words(tmp_path, goals_text, pattern):
    """No validator internals ('(top level)', 'Value error', a model's class name) in the message."""
    (tmp_path / "g.yaml").write_text(goals_text)
    assert_one_line_error(run("graph", "--map", "lab", "--goals", tmp_path / "g.yaml", "-o", "x.json", cwd=tmp_path), pattern)


def test_a_bad_prune_mode_and_a_bad_pose_file_are_refused_before_the_map_is_read(tmp_path):
    missing = ros_map(tmp_path, image="gone.pgm")  # reading this map would fail
    for cmd in (["graph", "--map", missing, "-o", "x.json"], ["estimate", "--map", missing, "--poses", "p.csv", "-o", "e.csv"]):
        assert_one_line_error(run(*cmd, "--prune", "bogus", cwd=tmp_path), r"--prune must be spurs, dead-ends or none \(got 'bogus'\)")
    (tmp_path / "p.csv").write_text("1,2,3\n4,5,6\n")
    assert_one_line_error(
        run("estimate", "--map", missing, "--poses", "p.csv", "-o", "e.csv", cwd=tmp_path), r"p\.csv: missing column 't', 'x', 'y'"
    )
