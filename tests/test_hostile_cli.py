"""Hostile input at the command line, second part (a new user's trial of 18 Dec): outputs that
would overwrite an input, options that cannot be honoured, files on another clock, YAML keys
given twice. A file of its own so that the test runner's per-file split keeps both halves of the
hostile-input tests on separate workers."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from _cli import assert_one_line_error, run
from aislemind.graph import build_graph
from aislemind.maps import load_map


class TestOutputsNeverOverwriteInputs:
    """An output path that is one of the files the command reads (the map YAML, the image it
    names, the goals, the parameters) is refused before any work, and the input is intact."""

    @pytest.fixture
    def files(self, tmp_path):
        from aislemind.maps import load_map as load

        fp = load("example")
        pgm = tmp_path / "m.pgm"
        rows, cols = fp.grid.shape
        img = np.where(fp.grid.free[::-1], 254, 0).astype(np.uint8)
        pgm.write_bytes(f"P5 {cols} {rows} 255\n".encode() + img.tobytes())
        (tmp_path / "m.yaml").write_text(
            f"image: m.pgm\nresolution: {fp.grid.resolution}\norigin: [{fp.grid.origin[0]}, {fp.grid.origin[1]}, 0.0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
        )
        (tmp_path / "goals.yaml").write_text("goals:\n  - {id: a, x: 15.0, y: 16.5}\n  - {id: b, x: 28.0, y: 10.0}\n")
        (tmp_path / "params.yaml").write_text("concentration: 2.0\n")
        (tmp_path / "p.csv").write_text("t,x,y\n0,15.0,12.0\n0.5,15.0,12.5\n")
        return tmp_path

    @pytest.mark.parametrize(
        ("command", "victim"),
        [("graph", "m.yaml"), ("graph", "goals.yaml"), ("graph-png", "m.pgm"), ("estimate", "m.yaml"), ("estimate", "params.yaml"),
         ("estimate", "goals.yaml")],
    )
    def test_refused_and_the_input_kept(self, files, command, victim):
        before = (files / victim).read_bytes()
        common = ["--map", files / "m.yaml", "--goals", files / "goals.yaml"]
        if command == "graph":
            args = ["graph", *common, "-o", files / victim]
        elif command == "graph-png":
            args = ["graph", *common, "-o", files / "g.json", "--png", files / victim]
        else:
            args = ["estimate", *common, "--params", files / "params.yaml", "--poses", files / "p.csv", "-o", files / victim]
        assert_one_line_error(run(*args), rf"{victim}: the \w+ would overwrite the input")
        assert (files / victim).read_bytes() == before


def test_a_node_spacing_below_the_cell_size_counts_as_the_cell_size():
    """1e-9 m asked for 63 GB of waypoints (a MemoryError traceback); the edges, traced cell by
    cell, have nothing finer to space. And the default's 1 m on a map coarser than that works."""
    grid = load_map("example").grid
    tiny = build_graph(grid, [], node_spacing=1e-9)
    cell = build_graph(grid, [], node_spacing=grid.resolution)
    assert tiny.n_nodes == cell.n_nodes and np.array_equal(tiny.node_xy, cell.node_xy)
    coarse = load_map("example", resolution=1.5).grid
    assert build_graph(coarse, [], node_spacing=1.0).n_nodes == build_graph(coarse, [], node_spacing=1.5).n_nodes


@pytest.mark.parametrize("command", ["serve", "publish"])
@pytest.mark.parametrize("value", ["0", "-1", "65536", "100000"])
def test_a_keepalive_mqtt_cannot_carry_is_refused_before_any_work(command, value, tmp_path):
    # before the map (serve) or the scenario (publish) is read: a missing one is not what is said
    where = ["--map", tmp_path / "missing.yaml"] if command == "serve" else [tmp_path / "missing.yaml"]
    assert_one_line_error(run(command, *where, "--keepalive", value), r"--keepalive must be 1 to 65535 seconds")


@pytest.mark.parametrize("folder", ["recs/", "."])
def test_serve_refuses_a_folder_to_record_to_before_any_work(folder, tmp_path):
    """Typer's Path drops a trailing slash: 'recs/' was recorded as recs-0001.mcap beside it."""
    proc = run("serve", "--map", tmp_path / "missing.yaml", "--record", folder, cwd=tmp_path)
    assert_one_line_error(proc, r"--record .*: is a folder \(give a file name in it, such as .*shift\.mcap\)")
    assert not list(tmp_path.glob("*.mcap"))


def test_replay_refuses_an_output_it_would_not_write_as_named_and_makes_no_folder(tmp_path):
    out = tmp_path / "newdir" / "out.csv"
    assert_one_line_error(run("replay", tmp_path / "r.mcap", "-o", out), r"out\.csv: replay writes JSON Lines")
    assert not out.parent.exists()


@pytest.mark.parametrize("command", ["graph", "estimate"])
def test_a_goal_the_map_refuses_names_its_goals_file(tmp_path, command):
    """A goal outside the map (or deep in an obstacle) is refused while the graph is built; the
    message names the goals file it came from, as the file's own errors do."""
    goals = tmp_path / "goals.yaml"
    goals.write_text("goals:\n  - {id: a, x: 500, y: 7}\n")
    (tmp_path / "p.csv").write_text("t,x,y\n0,1.5,2\n0.5,1.5,2.5\n")
    extra = ["-o", tmp_path / "g.json"] if command == "graph" else ["--poses", tmp_path / "p.csv", "-o", tmp_path / "e.csv"]
    r = run(command, "--map", "example", "--goals", goals, *extra)
    assert_one_line_error(r, re.escape(f"{goals}: goal 'a' at (500.000, 7.000) lies outside the map"))


def test_plot_of_a_binary_file_is_one_line(tmp_path):
    bad = tmp_path / "e.csv"
    bad.write_bytes(b"t,state\n\xff\xfe\x00binary")
    assert_one_line_error(run("plot", bad, "-o", tmp_path / "p.png"), r"e\.csv: not a text file \(byte \d+ is not UTF-8\)")


def test_robots_on_another_clock_are_warned_about(tmp_path):
    """A robots file in Unix time beside poses from 0 s gave the estimate without robots, unsaid."""
    p = tmp_path / "p.csv"
    p.write_text("t,x,y\n" + "".join(f"{0.2 * k:.1f},15.0,{12.0 + 0.2 * k:.2f}\n" for k in range(20)))
    r = tmp_path / "r.jsonl"
    r.write_text('{"t": 1700000000.0, "robots": [[15.0, 16.0]]}\n')
    proc = run("estimate", "--map", "example", "--poses", p, "--robots", r, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0, proc.stderr
    assert "r.jsonl: 20 of 20 poses come before its first frame (t = 1.7e+09 s): estimated without robots" in proc.stderr
    r.write_text('{"t": 0.0, "robots": [[15.0, 16.0]]}\n')
    proc = run("estimate", "--map", "example", "--poses", p, "--robots", r, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0 and "before its first frame" not in proc.stderr
    r.write_text('{"t": 0.6, "robots": [[15.0, 16.0]]}\n')  # a moment after the first pose: normal
    proc = run("estimate", "--map", "example", "--poses", p, "--robots", r, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0 and "before its first frame" not in proc.stderr


def test_robot_times_in_milliseconds_and_a_robot_named_twice_are_warned_about(tmp_path):
    """Robot times in ms beside poses in s: every pose fell in the first frame and the robots
    stood still for the whole walk, unsaid. A line naming one robot twice is counted (both
    positions kept). Robots moving at 10 Hz in seconds give no such warning."""
    p = tmp_path / "p.csv"
    p.write_text("t,x,y\n" + "".join(f"{0.2 * k:.1f},15.0,{12.0 + 0.1 * k:.2f}\n" for k in range(40)))
    r = tmp_path / "r.jsonl"
    frame = '{{"t": {t}, "robots": [{{"id": "a", "x": 20.0, "y": {y}}}]}}\n'
    r.write_text("".join(frame.format(t=1000 * 0.1 * k, y=10.0 + 0.05 * k) for k in range(100)))
    proc = run("estimate", "--map", "example", "--poses", p, "--robots", r, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0, proc.stderr
    assert ("r.jsonl: the robots' second frame (t = 100 s) comes long after the last pose (t = 7.8 s): the robots "
            "stood at their first positions throughout (are its times in seconds?)") in proc.stderr
    r.write_text("".join(frame.format(t=round(0.1 * k, 1), y=10.0 + 0.05 * k) for k in range(100)))
    proc = run("estimate", "--map", "example", "--poses", p, "--robots", r, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0 and "second frame" not in proc.stderr, proc.stderr
    r.write_text('{"t": 0, "robots": [{"id": "a", "x": 20.0, "y": 10.0}, {"id": "a", "x": 25.0, "y": 10.0}]}\n')
    proc = run("estimate", "--map", "example", "--poses", p, "--robots", r, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0 and "line naming a robot id twice (both positions kept)" in proc.stderr, proc.stderr


@pytest.mark.parametrize(
    ("text", "line", "key"),
    [("goals:\n  - {id: a, x: 15.0, y: 16.5}\ngoals:\n  - {id: b, x: 28.0, y: 10.0}\n", 3, "goals"),
     ("goals:\n  - {id: a, x: 15.0, x: 16.0, y: 16.5}\n", 2, "x"),
     ("base: &b {x: 15.0}\nmore: &m {y: 16.5}\ngoals:\n  - {id: a, <<: *b, <<: *m}\n", 4, "<<")],
)
def test_a_key_given_twice_in_yaml_is_refused(tmp_path, text, line, key):
    """YAML keeps the last of two equal keys silently: a second goals list replaced the first."""
    g = tmp_path / "g.yaml"
    g.write_text(text)
    assert_one_line_error(run("graph", "--map", "example", "--goals", g, "-o", tmp_path / "x.json"), rf"g\.yaml: line {line}: key '{key}' given twice")


def test_options_a_graph_file_cannot_honour_are_refused(tmp_path):
    g = tmp_path / "g.json"
    assert run("graph", "--map", "example", "-o", g).returncode == 0
    p = tmp_path / "p.csv"
    p.write_text("t,x,y\n0,1.5,1.5\n")
    base = ["estimate", "--map", "example", "--graph", g, "--poses", p, "-o", tmp_path / "e.csv"]
    for extra in (["--prune", "none"], ["--goal-tolerance", "2"]):
        assert_one_line_error(run(*base, *extra), "--graph holds its nodes and goals as built")


def test_a_preset_named_twice_differently_is_refused(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("preset: paper\n")
    p = tmp_path / "p.csv"
    p.write_text("t,x,y\n0,1.5,1.5\n")
    base = ["estimate", "--map", "example", "--poses", p, "--params", f, "-o", tmp_path / "e.csv"]
    assert_one_line_error(run(*base, "--preset", "geodesic"), r"p\.yaml: preset: paper there and --preset geodesic here: give one")
    assert run(*base, "--preset", "paper").returncode == 0  # the same preset twice
    assert run(*base).returncode == 0  # the file's preset over the default




def test_service_log_lines_are_one_line_each_whoever_logs():
    """serve's log format: a client's line break cannot forge a line, a traceback is its last
    line and where it was raised, a huge message is cut to 1000 characters."""
    import logging

    from aislemind.cli import _OneLine

    fmt = _OneLine()
    rec = logging.LogRecord("foxglove", logging.WARNING, __file__, 1, "bad op %r", ("x\naislemind: FAKE\r\nsecond",), None)
    line = fmt.format(rec)
    assert "\n" not in line and "\r" not in line and line.startswith("aislemind: bad op ")
    try:
        b"\xff".decode()
    except UnicodeDecodeError:
        import sys

        rec = logging.LogRecord("uvicorn.error", logging.ERROR, __file__, 1, "Invalid UTF-8\nnext", (), sys.exc_info())
    line = fmt.format(rec)
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith("aislemind: Invalid UTF-8 | next | UnicodeDecodeError: 'utf-8' codec can't decode byte 0xff")
    assert "at test_hostile_cli.py:" in line
    rec = logging.LogRecord("foxglove", logging.WARNING, __file__, 1, "B" * 1_000_000, (), None)
    assert len(fmt.format(rec)) <= 1000


def test_a_flood_of_one_log_line_is_cut_to_a_burst_and_a_count(monkeypatch):
    """The same line logged 10 000 times in a burst: 5 pass, and the next of its kind after the
    window says how many were left out; another kind of line is not held back."""
    import logging

    from aislemind import cli

    clock = [0.0]
    monkeypatch.setattr("time.monotonic", lambda: clock[0])
    f = cli._NoFlood(burst=5, window=10.0)

    def rec(msg, *args):
        return logging.LogRecord("asyncio", logging.ERROR, __file__, 1, msg, args, None)

    passed = [f.filter(rec("socket.accept() out of system resource: %s", i)) for i in range(10_000)]
    assert sum(passed) == 5 and passed[:5] == [True] * 5
    assert f.filter(rec("another kind"))
    clock[0] = 10.5
    r = rec("socket.accept() out of system resource: %s", 1)
    assert f.filter(r) and r.getMessage() == "socket.accept() out of system resource: 1 (and 9995 more like it left out in 10 s)"
    # a line formatted before it was logged (the embedded broker names each client's port):
    # its numbers do not make it another kind (1 000 short connections gave 1 010 lines)
    lines = [f.filter(rec(f"No data from (client @=127.0.0.1:{51000 + i}) : No data to decode")) for i in range(1000)]
    assert sum(lines) == 5


def test_options_that_do_nothing_and_empty_input_are_said(tmp_path):
    """--at without --robots, an --at long after the robots' last frame, and a poses file with
    a header and no rows each get a warning; a summary speaks of warnings only when there are."""
    g = tmp_path / "g.json"
    proc = run("graph", "--map", "example", "--at", "5", "-o", g)
    assert proc.returncode == 0 and "--at 5 is not used: it picks a time in --robots, and none was given" in proc.stderr
    r = tmp_path / "r.jsonl"
    r.write_text('{"t": 0, "robots": [{"id": "a", "x": 20.0, "y": 10.0}]}\n{"t": 1, "robots": []}\n')
    proc = run("graph", "--map", "example", "--robots", r, "--at", "1e6", "-o", g)
    assert proc.returncode == 0
    assert "r.jsonl: --at 1e+06 s is long after its last frame (t = 1 s): the robots of that frame are taken" in proc.stderr
    assert "long after" not in run("graph", "--map", "example", "--robots", r, "--at", "30", "-o", g).stderr
    p = tmp_path / "p.csv"
    p.write_text("t,x,y\n")
    proc = run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0 and "p.csv: no poses (the file has a header and no rows that could be read)" in proc.stderr
    p.write_text("t,x,y\n" + "".join(f"{0.1 * k:.1f},1.5,{2 + 0.14 * k:.3f}\n" for k in range(40)))
    proc = run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "e.csv")
    assert proc.returncode == 0 and "warning" not in proc.stderr and "see the warnings" not in proc.stdout, proc.stdout


def test_a_missing_map_image_says_where_it_was_looked_for(tmp_path):
    (tmp_path / "m").mkdir()
    y = tmp_path / "m" / "map.yaml"
    y.write_text("image: nothere.png\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    proc = run("graph", "--map", y, "-o", tmp_path / "g.json")
    assert_one_line_error(proc, re.escape(f"field 'image': file {tmp_path / 'm' / 'nothere.png'} not found (a relative image is read "
                                          f"from the YAML file's folder, {(tmp_path / 'm').resolve()})"))


def test_a_graph_built_with_another_node_spacing_is_warned_about(tmp_path):
    """graph writes the node spacing it used; estimate --graph with parameters that build their
    graph otherwise (the paper's preset: no extra nodes) says so. graph --node-spacing 0 builds
    the paper's graph, which estimate --preset paper takes without a word."""
    p = tmp_path / "p.csv"
    p.write_text("t,x,y\n" + "".join(f"{0.1 * k:.1f},1.5,{2 + 0.14 * k:.3f}\n" for k in range(40)))
    assert run("graph", "--map", "example", "-o", tmp_path / "g.json").returncode == 0
    assert json.loads((tmp_path / "g.json").read_text())["node_spacing"] == 1.0
    proc = run("estimate", "--map", "example", "--graph", tmp_path / "g.json", "--poses", p, "--preset", "paper", "-o", tmp_path / "e.csv")
    assert proc.returncode == 0
    assert "g.json was built with node spacing 1 m, the parameters (paper) have none: its nodes are used as built" in proc.stderr
    assert "node spacing" not in run("estimate", "--map", "example", "--graph", tmp_path / "g.json", "--poses", p,
                                     "-o", tmp_path / "e.csv").stderr
    assert run("graph", "--map", "example", "--node-spacing", "0", "-o", tmp_path / "g0.json").returncode == 0
    assert json.loads((tmp_path / "g0.json").read_text())["node_spacing"] is None
    proc = run("estimate", "--map", "example", "--graph", tmp_path / "g0.json", "--poses", p, "--preset", "paper", "-o", tmp_path / "e.csv")
    assert proc.returncode == 0 and "node spacing" not in proc.stderr, proc.stderr


def test_resource_warnings_are_neither_shown_nor_kept(capsys):
    """The embedded broker leaves sockets for the collector: each was a ResourceWarning held in
    memory for as long as serve ran and printed at its end (5 535 lines after 3 000 short
    connections, with --quiet). They are not kept; an aislemind warning still is, and shown."""
    import warnings

    from aislemind import AislemindWarning, cli

    with cli._user_errors():
        for _ in range(100):
            warnings.warn("unclosed <socket.socket fd=9>", ResourceWarning, stacklevel=1)
        warnings.warn("a real one", AislemindWarning, stacklevel=1)
    err = capsys.readouterr().err
    assert "ResourceWarning" not in err and err.count("aislemind: warning: a real one") == 1
