"""Hostile and careless input (issue 11): every bad input gets one line (exit 2) or a
counted skip (exit 0), never a traceback or a blown memory.

Memory is capped with ``RLIMIT_AS`` in the subprocesses that meet a bomb (the test fails
with a MemoryError traceback, not a machine brought down, if a limit is not honoured),
and measured with ``tracemalloc`` for the streaming reader.
"""

from __future__ import annotations

import math
import re
import resource
import struct
import subprocess
import sys
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest

from _cli import EXE, assert_one_line_error, run
from aislemind import AislemindWarning, GoalError, InputError, MapError
from aislemind.estimation import Estimator
from aislemind.graph import Goal, build_graph, load_goals
from aislemind.io import RobotStream, read_poses, read_robots
from aislemind.maps import load_map

MEM_CAP = 1_500_000_000  # bytes of address space for a CLI run that meets a bomb


def run_capped(*args, cap: int = MEM_CAP, timeout: float = 120, env=None) -> subprocess.CompletedProcess:
    """``aislemind ARGS`` with its address space capped at ``cap`` bytes."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    return subprocess.run(
        [str(EXE), *map(str, args)], capture_output=True, text=True, timeout=timeout, preexec_fn=limit, env=env
    )


# -- small ROS maps ----------------------------------------------------------------------------
def write_pgm(path: Path, pixels: np.ndarray) -> None:
    rows, cols = pixels.shape
    path.write_bytes(f"P5\n{cols} {rows}\n255\n".encode() + pixels.astype(np.uint8).tobytes())


def ros_map(tmp_path: Path, yaml_text: str | None = None, pixels: np.ndarray | None = None, name: str = "map") -> Path:
    """A 6 m x 4 m room at 0.1 m (walls round the edge) as ROS map YAML + PGM."""
    if pixels is None:
        pixels = np.full((40, 60), 254, np.uint8)
        pixels[0, :] = pixels[-1, :] = pixels[:, 0] = pixels[:, -1] = 0
    write_pgm(tmp_path / f"{name}.pgm", pixels)
    if yaml_text is None:
        yaml_text = "resolution: 0.1\norigin: [0.0, 0.0, 0.0]\n"
    y = tmp_path / f"{name}.yaml"
    y.write_text(f"image: {name}.pgm\n" + yaml_text)
    return y


def png_header_only(path: Path, width: int, height: int) -> None:
    """A PNG that declares width x height pixels and holds no image data (a few bytes on disk)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))


# == memory and size ===========================================================================
class TestMapsTooBig:
    def test_a_layout_at_a_tiny_resolution_is_refused_before_allocating(self, tmp_path):
        r = run_capped("graph", "--map", "large", "-o", tmp_path / "g.json", "--resolution", "0.002")
        assert_one_line_error(r, r"large: the map is 11302 x 18002 cells at 0.002 m.*the limit is 40000000 cells")
        assert not (tmp_path / "g.json").exists()

    def test_a_10000_squared_pgm_is_refused_from_its_header(self, tmp_path):
        (tmp_path / "big.pgm").write_bytes(b"P5\n10000 10000\n255\n" + b"\xfe" * 1000)  # header says 10^8 pixels
        (tmp_path / "big.yaml").write_text("image: big.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
        r = run_capped("graph", "--map", tmp_path / "big.yaml", "-o", tmp_path / "g.json")
        assert_one_line_error(r, r"image big.pgm: the map is 10000 x 10000 cells .* the limit is 40000000 cells")

    def test_a_20000_squared_png_decompression_bomb_is_one_line(self, tmp_path):
        png_header_only(tmp_path / "huge.png", 20000, 20000)
        (tmp_path / "huge.yaml").write_text("image: huge.png\nresolution: 0.05\norigin: [0, 0, 0]\n")
        r = run_capped("graph", "--map", tmp_path / "huge.yaml", "-o", tmp_path / "g.json")
        assert_one_line_error(r, r"huge.png: the map is 400000000 cells .* the limit is 40000000 cells")
        assert "DecompressionBomb" not in r.stderr

    def test_the_limit_is_configurable(self, tmp_path):
        r = run("graph", "--map", "example", "-o", tmp_path / "g.json", "--max-cells", "1000")
        assert_one_line_error(r, r"example: the map is 402 x 602 cells .* the limit is 1000 cells .*--max-cells")
        with pytest.raises(MapError, match="limit is 1000 cells"):
            load_map("example", max_cells=1000)
        assert load_map("example", max_cells=402 * 602).grid.shape == (402, 602)

    def test_the_environment_sets_the_default_limit(self, monkeypatch):
        monkeypatch.setenv("AISLEMIND_MAX_CELLS", "5000")
        with pytest.raises(MapError, match="limit is 5000 cells"):
            load_map("example")
        monkeypatch.setenv("AISLEMIND_MAX_CELLS", "lots")
        with pytest.raises(InputError, match="AISLEMIND_MAX_CELLS"):
            load_map("example")


BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi", strict=True)
)  # *i expands to 9^9 = 387 million values


class TestYamlBombs:
    @pytest.mark.parametrize("kind", ["map", "goals", "params"])
    def test_billion_laughs_is_refused_in_one_short_line(self, tmp_path, kind):
        if kind == "map":
            m = ros_map(tmp_path, BOMB + "resolution: 0.1\norigin: *i\n")
            args = ["graph", "--map", m, "-o", tmp_path / "g.json"]
        elif kind == "goals":
            (tmp_path / "goals.yaml").write_text(BOMB + "goals: *i\n")
            args = ["graph", "--map", "example", "--goals", tmp_path / "goals.yaml", "-o", tmp_path / "g.json"]
        else:
            (tmp_path / "p.yaml").write_text(BOMB + "sigma: *i\n")
            (tmp_path / "poses.csv").write_text("t,x,y\n0,1.5,1.5\n")
            args = ["estimate", "--map", "example", "--poses", tmp_path / "poses.csv", "--params", tmp_path / "p.yaml",
                    "-o", tmp_path / "e.csv"]
        r = run_capped(*args)
        assert_one_line_error(r, r"expands to more than 1000000 values")
        assert len(r.stderr) < 300

    @pytest.mark.parametrize(
        ("text", "message"),
        [
            ("a: &a [*a]\n", "recursive YAML alias"),
            ("x: " + "[" * 100_000 + "\n", "nested too deeply"),
            ("x:\n" + "- " * 300 + "1\n", "nested deeper than 200 levels"),
        ],
    )
    def test_self_reference_and_deep_nesting(self, tmp_path, text, message):
        (tmp_path / "goals.yaml").write_text(text)
        with pytest.raises(GoalError, match=message):
            load_goals(tmp_path / "goals.yaml")

    def test_a_huge_bad_value_is_cut_in_the_message(self, tmp_path):
        m = ros_map(tmp_path, "resolution: 0.1\norigin: [0, 0, 0]\nmode: " + "x" * 1_000_000 + "\n")
        r = run("graph", "--map", m, "-o", tmp_path / "g.json")
        assert_one_line_error(r, r"field 'mode' must be one of trinary, scale, raw \(got 'xxx+…\)")
        assert len(r.stderr) < 300

    def test_a_depth_5_bomb_in_a_valid_size_is_cut_too(self, tmp_path):
        # 9^4 values: under the expansion limit, but its repr would be megabytes
        small = "".join(BOMB.splitlines(keepends=True)[:5])  # anchors a to e only
        m = ros_map(tmp_path, small + "resolution: 0.1\norigin: *e\n")
        r = run_capped("graph", "--map", m, "-o", tmp_path / "g.json")
        assert_one_line_error(r, r"field 'origin' must be \[x, y, yaw\]")
        assert len(r.stderr) < 300


class TestRobotsStreamed:
    def _write(self, path: Path, lines: int) -> None:
        with path.open("w") as fh:
            for k in range(lines):
                robots = ", ".join(f'{{"id": "r{i}", "x": {i + 0.01 * k:.3f}, "y": 2.0}}' for i in range(10))
                fh.write(f'{{"t": {0.1 * k:.1f}, "robots": [{robots}]}}\n')

    def _peak(self, path: Path) -> int:
        tracemalloc.start()
        try:
            with RobotStream(path) as s:
                for k in range(0, 100_000, 7):
                    s.at(0.1 * k)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    def test_memory_does_not_grow_with_the_file(self, tmp_path):
        short, long_ = tmp_path / "short.jsonl", tmp_path / "long.jsonl"
        self._write(short, 2_000)
        self._write(long_, 20_000)  # 10x the lines: read whole, 10x the memory
        assert self._peak(long_) < 1.5 * self._peak(short) + 100_000
        assert self._peak(long_) < 1_000_000

    def test_the_stream_gives_the_frames_read_robots_gives(self, tmp_path):
        path = tmp_path / "r.jsonl"
        self._write(path, 300)
        track, _ = read_robots(path)
        with RobotStream(path) as s:
            for t in np.arange(-0.5, 31.0, 0.037):
                assert s.frame_index(t) == track.frame_index(t)
                np.testing.assert_array_equal(s.at(t), track.at(t))

    def test_a_10_mb_line_is_skipped_unread(self, tmp_path):
        path = tmp_path / "r.jsonl"
        robots = ", ".join('{"x": 1.0, "y": 2.0}' for _ in range(500_000))
        path.write_text('{"t": 0, "robots": [' + robots + "]}\n" + '{"t": 1, "robots": []}\n')
        assert path.stat().st_size > 10_000_000
        tracemalloc.start()
        try:
            track, report = read_robots(path)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 8_000_000  # a piece of a line at a time, not 10 MB and its 500 000 objects
        assert list(track.times) == [1.0]
        assert report.counts == {"line longer than 1048576 bytes (not read)": 1}


# == tracebacks that must become one line or a counted skip ======================================
@pytest.fixture(scope="module")
def example_graph():
    fp = load_map("example")
    return build_graph(fp.grid, [Goal("north", 15.0, 16.5), Goal("east", 28.0, 10.0)], node_spacing=1.0)


class TestHugeCoordinates:
    def test_poses_near_1e308_are_counted_outside_the_map(self, tmp_path):
        rows = ["t,x,y"] + [f"{0.1 * k:.1f},1.5,{1.5 + 0.14 * k:.3f}" for k in range(20)]
        rows[5] = "0.4,1e308,3.5"
        rows[6] = "0.5,1.5,-1.7e308"
        (tmp_path / "p.csv").write_text("\n".join(rows) + "\n")
        r = run("estimate", "--map", "example", "--poses", tmp_path / "p.csv", "-o", tmp_path / "e.csv")
        assert r.returncode == 0, r.stderr
        assert "Traceback" not in r.stderr
        assert "pose outside the map: 2" in r.stderr

    @pytest.mark.parametrize(("x", "y"), [(1e308, 3.5), (3.5, -1e308), (10**400, 3.5), (1.5, 1e300)])
    def test_estimator_update_counts_them(self, example_graph, x, y):
        est = Estimator(example_graph)
        assert est.update(0.0, x, y) is None
        assert est.report.total == 1

    def test_cell_of_far_away_is_outside(self, example_graph):
        grid = example_graph.grid
        rows, cols = grid.shape
        for p in [(1e308, 0.0), (-1e308, 1e308), (math.inf, 0.0), (math.nan, 1.0)]:
            r, c = grid.cell_of(*p)
            assert not (0 <= r < rows and 0 <= c < cols)
        assert not grid.contains(np.array([[1e308, 1.0], [np.nan, 2.0]])).any()

    @pytest.mark.parametrize(
        ("yaml_text", "message"),
        [
            ("resolution: 0.1\norigin: [1e308, 0, 0]\n", r"origin \(1e\+308, 0\) and size put the map beyond 1e\+09 m"),
            ("resolution: 0.1\norigin: [1.0e+308, 0.0, 0.0]\n", r"beyond 1e\+09 m"),
            ("resolution: 1e300\norigin: [0, 0, 0]\n", r"resolution must be between 0 and 1000 m"),
            ("resolution: 1.0e+400\n", r"field 'resolution' must be finite"),
        ],
    )
    def test_origin_and_resolution_far_out_are_refused(self, tmp_path, yaml_text, message):
        r = run("graph", "--map", ros_map(tmp_path, yaml_text), "-o", tmp_path / "g.json")
        assert_one_line_error(r, message)


class TestRobotsLines:
    def test_huge_integers_and_deep_nesting_are_counted(self, tmp_path):
        path = tmp_path / "r.jsonl"
        path.write_text(
            '{"t": 0, "robots": []}\n'
            '{"t": 1, "robots": [{"x": ' + "9" * 5000 + ', "y": 1}]}\n'
            + "[" * 100_000 + "\n"
            + '{"t": ' + "1" * 400 + ', "robots": []}\n'
            '{"t": 2, "robots": []}\n'
        )
        track, report = read_robots(path)
        assert list(track.times) == [0.0, 2.0]
        assert report.counts == {
            "line with a number too long or nesting too deep for JSON": 2,
            "line with a non-numeric or non-finite 't'": 1,
        }

    def test_the_cli_counts_them_and_goes_on(self, tmp_path):
        (tmp_path / "r.jsonl").write_text("[" * 100_000 + '\n{"t": 0, "robots": [{"x": 1e999, "y": 1}]}\n')
        r = run("graph", "--map", "example", "--robots", tmp_path / "r.jsonl", "-o", tmp_path / "g.json")
        assert r.returncode == 0, r.stderr
        assert "Traceback" not in r.stderr
        assert "nesting too deep" in r.stderr and "bad x/y" in r.stderr


class TestOutputsAndSpecialFiles:
    @pytest.fixture()
    def poses(self, tmp_path):
        p = tmp_path / "poses.csv"
        p.write_text("t,x,y\n" + "".join(f"{0.1 * k:.1f},1.5,{1.5 + 0.14 * k:.3f}\n" for k in range(20)))
        return p

    @pytest.mark.parametrize("command", ["estimate", "graph"])
    def test_bad_output_targets(self, tmp_path, poses, command):
        (tmp_path / "afile").write_text("x")
        cases = [
            (tmp_path, "is a directory"),
            (Path("/dev/full"), "cannot write the .* \\(No space left on device\\)"),
            (tmp_path / "afile" / "out.csv", "cannot create the folder .*afile: a file of that name exists"),
        ]
        for target, message in cases:
            if command == "estimate":
                r = run("estimate", "--map", "example", "--poses", poses, "-o", target)
            else:
                r = run("graph", "--map", "example", "-o", target)
            assert_one_line_error(r, message)

    def test_output_equal_to_the_input_is_refused(self, tmp_path, poses):
        before = poses.read_text()
        r = run("estimate", "--map", "example", "--poses", poses, "-o", poses)
        assert_one_line_error(r, "would overwrite the input")
        assert poses.read_text() == before

    def test_poses_from_proc_self_mem(self, tmp_path):
        r = run("estimate", "--map", "example", "--poses", "/proc/self/mem", "-o", tmp_path / "e.csv")
        assert_one_line_error(r, r"/proc/self/mem: cannot read poses file")

    def test_robots_from_proc_self_mem(self, tmp_path):
        with pytest.raises(InputError, match="cannot read robots file"):
            read_robots("/proc/self/mem")


class TestApiMisuse:
    @pytest.mark.parametrize(
        "robots",
        ["abc", [[1, 2], [3]], [[1, 2, 3]], (p for p in [(1.0, 2.0)]), {"r1": (1.0, 2.0)}, np.zeros((2, 3)), [["a", "b"]],
         [1, 2, 3, 4]],
        ids=["str", "ragged", "three-columns", "generator", "dict", "zeros-2x3", "strings", "flat-4"],
    )
    def test_bad_robots_raise_input_error(self, example_graph, robots):
        est = Estimator(example_graph)
        with pytest.raises(InputError, match=r"robots must be a \(k, 2\) array"):
            est.update(0.0, 1.5, 1.5, None, robots)

    @pytest.mark.parametrize("robots", [[], np.zeros((0, 2)), [(5.0, 5.0)], (5.0, 5.0), np.array([[5.0, 5.0]])])
    def test_good_robots_are_taken(self, example_graph, robots):
        est = Estimator(example_graph)
        est.update(0.0, 1.5, 1.5, None, robots)
        assert not est.report

    def test_nan_robots_are_dropped_and_counted(self, example_graph):
        est = Estimator(example_graph)
        est.update(0.0, 1.5, 1.5, None, [(5.0, 5.0), (np.nan, 1.0), (2.0, np.inf)])
        assert est.report.counts == {"robot position with a NaN or infinite value (dropped)": 2}
        assert est._robots.shape == (1, 2)

    @pytest.mark.parametrize("goal", [None, 123, 1.5, ("g", 1.0, 2.0)])
    def test_add_goal_needs_a_goal_or_an_id(self, example_graph, goal):
        with pytest.raises(GoalError, match="add_goal needs a Goal or a goal id"):
            Estimator(example_graph).add_goal(goal)

    @pytest.mark.parametrize(
        ("args", "message"),
        [
            ((7, 1.0, 2.0), "goal id must be a string"),
            (("s", "24.0", "10.0"), "goal 's': x must be a number"),
            (("s", 1.0, None), "y must be a number"),
            (("s", True, 1.0), "x must be a number"),
            (("s", math.nan, 1.0), "x must be finite"),
            (("s", 1.0, 1e300), "y must be within 1e\\+09 m of the origin"),
            (("", 1.0, 2.0), "goal id must be 1 to 200 printable characters"),
            (("unknown", 1.0, 2.0), "reserved"),
            (("irrational", 1.0, 2.0), "reserved"),
            (("s", 1.0, 2.0, 5.0, 3.0), "removed_at must come after added_at"),
        ],
    )
    def test_goal_checks_its_fields(self, args, message):
        with pytest.raises(GoalError, match=message):
            Goal(*args)

    def test_goal_takes_numpy_numbers_as_floats(self):
        g = Goal("a", np.float32(1.5), np.int64(2))
        assert (g.x, g.y) == (1.5, 2.0) and type(g.x) is float

    @pytest.mark.parametrize(("graph", "params"), [(None, None), ("graph", None), ("G", "default")])
    def test_estimator_needs_a_graph_and_params(self, example_graph, graph, params):
        g = example_graph if graph == "G" else graph
        with pytest.raises(InputError, match="Estimator"):
            Estimator(g, params)


# == wrong results that must not happen silently ====================================================
def walk_rows(n: int = 60) -> list[tuple[float, float, float]]:
    return [(round(0.1 * k, 1), 1.5, round(1.5 + 0.14 * k, 3)) for k in range(n)]


class TestWrongResults:
    def test_a_blank_theta_cell_is_the_direction_of_motion(self, tmp_path):
        walk = walk_rows()
        blank = tmp_path / "blank.csv"
        blank.write_text("t,x,y,theta\n" + "".join(f"{t},{x},{y},\n" for t, x, y in walk))
        none = tmp_path / "none.csv"
        none.write_text("t,x,y\n" + "".join(f"{t},{x},{y}\n" for t, x, y in walk))
        rb = run("estimate", "--map", "example", "--poses", blank, "-o", tmp_path / "b.csv")
        rn = run("estimate", "--map", "example", "--poses", none, "-o", tmp_path / "n.csv")
        assert rb.returncode == rn.returncode == 0, rb.stderr + rn.stderr
        assert "NaN" not in rb.stderr
        assert (tmp_path / "b.csv").read_text() == (tmp_path / "n.csv").read_text()
        poses, _ = read_poses(blank)
        assert all(th is None for *_, th in poses.rows())

    def test_an_explicit_nan_theta_is_still_a_counted_skip(self, tmp_path):
        p = tmp_path / "p.csv"
        p.write_text("t,x,y,theta\n0,1.5,1.5,1.57\n0.1,1.5,1.64,nan\n")
        poses, _ = read_poses(p)
        assert math.isnan(list(poses.rows())[1][3])

    @pytest.mark.parametrize("gid", ["unknown", "irrational"])
    def test_reserved_goal_ids_are_refused_from_yaml(self, tmp_path, gid):
        (tmp_path / "g.yaml").write_text(f"goals:\n  - {{id: {gid}, x: 15.0, y: 16.5}}\n")
        r = run("graph", "--map", "example", "--goals", tmp_path / "g.yaml", "-o", tmp_path / "g.json")
        assert_one_line_error(r, f"goal id '{gid}' is reserved")

    def test_a_glitched_time_stamp_is_an_outlier_not_the_new_clock(self, tmp_path):
        rows = walk_rows()
        lines = [f"{t},{x},{y}" for t, x, y in rows]
        lines[20] = f"1e9,{rows[20][1]},{rows[20][2]}"
        lines[40] = f"1_000,{rows[40][1]},{rows[40][2]}"  # Python's float reads 1000
        p = tmp_path / "p.csv"
        p.write_text("t,x,y\n" + "\n".join(lines) + "\n")
        poses, report = read_poses(p)
        assert len(poses) == 58
        assert report.counts == {
            "row whose time is far ahead of the rows after it (an outlier)": 1,
            "row with a non-numeric value (only plain decimal numbers are read)": 1,
        }
        assert report.examples["row whose time is far ahead of the rows after it (an outlier)"] == [22]
        r = run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "e.csv")
        assert r.returncode == 0
        assert "time does not advance" not in r.stderr
        clean = tmp_path / "clean.csv"
        clean.write_text("t,x,y\n" + "".join(f"{t},{x},{y}\n" for t, x, y in rows))
        assert run("estimate", "--map", "example", "--poses", clean, "-o", tmp_path / "c.csv").returncode == 0
        n_rows = len((tmp_path / "e.csv").read_text().splitlines())
        assert n_rows >= len((tmp_path / "c.csv").read_text().splitlines()) - 2  # two poses fewer, the run goes on

    def test_a_glitched_robots_time_does_not_freeze_the_fleet(self, tmp_path):
        path = tmp_path / "r.jsonl"
        lines = [f'{{"t": {0.1 * k:.1f}, "robots": [{{"x": {k}, "y": 1}}]}}' for k in range(160)]
        lines[20] = '{"t": 1e9, "robots": []}'
        path.write_text("\n".join(lines) + "\n")
        track, report = read_robots(path)
        assert len(track) == 159
        assert report.counts == {"line whose time is far ahead of the lines after it (an outlier)": 1}

    def test_small_steps_back_stay_the_time_does_not_advance_rule(self, tmp_path):
        p = tmp_path / "p.csv"
        p.write_text("t,x,y\n0,1,1\n1.0,1,1\n0.5,1,1\n2.5,1,1\n")
        poses, report = read_poses(p)
        assert list(poses.t) == [0.0, 1.0, 0.5, 2.5] and not report

    @pytest.mark.parametrize("value", ["1_000", "１２", "0x10", "1e", "--1", " 1 2"])
    def test_only_plain_decimal_numbers(self, tmp_path, value):
        p = tmp_path / "p.csv"
        p.write_text(f"t,x,y\n0,1.5,1.5\n{value},1.5,1.6\n")
        poses, report = read_poses(p)
        assert len(poses) == 1 and report.total == 1

    @pytest.mark.parametrize("value", ["12", "-0.5", "+3.", ".5", "1e3", "1E-3", "nan", "-inf", " 7 "])
    def test_plain_decimal_numbers_are_read(self, tmp_path, value):
        p = tmp_path / "p.csv"
        p.write_text(f"t,x,y\n{value},1.5,1.5\n")
        poses, report = read_poses(p)
        assert len(poses) == 1 and not report

    def test_resolution_true_is_refused(self, tmp_path):
        r = run("graph", "--map", ros_map(tmp_path, "resolution: true\n"), "-o", tmp_path / "g.json")
        assert_one_line_error(r, r"field 'resolution' must be a number \(got True\)")
        (tmp_path / "l.yaml").write_text("resolution: true\noutline: [[0, 0], [5, 0], [5, 5], [0, 5]]\n")
        with pytest.raises(MapError, match="resolution"):
            load_map(tmp_path / "l.yaml")

    def test_resolution_written_1e_minus_1_is_read(self, tmp_path):
        # YAML 1.1 reads 1e-1 as a string; map_server takes it as a number
        assert load_map(ros_map(tmp_path, "resolution: 1e-1\norigin: [0, 0, 0]\n")).grid.resolution == 0.1

    @pytest.mark.parametrize(
        ("option", "value", "message"),
        [("--at", "nan", "--at must be finite"), ("--goal-tolerance", "nan", "--goal-tolerance must be finite"),
         ("--goal-tolerance", "-1", "--goal-tolerance must be >= 0"), ("--robot-radius", "inf", "--robot-radius must be finite"),
         ("--node-spacing", "-1", "--node-spacing must be >= 0"), ("--resolution", "nan", "--resolution must be finite")],
    )
    def test_graph_options_must_be_finite_and_in_range(self, tmp_path, option, value, message):
        r = run("graph", "--map", "example", "-o", tmp_path / "g.json", option, value)
        assert_one_line_error(r, message)

    def test_a_csv_with_a_bom_is_read(self, tmp_path):
        p = tmp_path / "p.csv"
        p.write_bytes(b"\xef\xbb\xbft,x,y\n0,1.5,1.5\n0.1,1.5,1.64\n")
        poses, report = read_poses(p)
        assert len(poses) == 2 and not report
        r = tmp_path / "r.jsonl"
        r.write_bytes(b'\xef\xbb\xbf{"t": 0, "robots": []}\n')
        track, report = read_robots(r)
        assert len(track) == 1 and not report

    def test_the_summary_accounts_for_every_pose(self, tmp_path):
        rows = [f"{t},{x},{y}" for t, x, y in walk_rows()]
        rows += ["6.0,nan,3", "6.1,1.5,9.9", "6.1,1.5,10.0", "6.2,1.5,10.0", "6.3,1.5,10.0"]
        p = tmp_path / "p.csv"
        p.write_text("t,x,y\n" + "\n".join(rows) + "\n")
        r = run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "e.csv")
        assert r.returncode == 0, r.stderr
        m = re.search(r"estimate: (\d+) poses: (\d+) updates, (\d+) below the trigger .*, (\d+) skipped", r.stdout)
        assert m, r.stdout
        total, updates, quiet, skipped = map(int, m.groups())
        assert total == 65 and updates + quiet + skipped == total
        assert updates == len((tmp_path / "e.csv").read_text().splitlines()) - 1
        assert quiet >= 2 and skipped >= 2


class TestRealRosMaps:
    def test_free_thresh_that_frees_grey_pixels_is_said_once(self, tmp_path):
        px = np.full((40, 60), 254, np.uint8)
        px[0, :] = px[-1, :] = px[:, 0] = px[:, -1] = 0
        px[10:20, 10:30] = 205  # map_server's unknown grey
        m = ros_map(tmp_path, "resolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: 0.25\noccupied_thresh: 0.65\n", px)
        r = run("graph", "--map", m, "-o", tmp_path / "g.json")
        assert r.returncode == 0, r.stderr
        warn = [ln for ln in r.stderr.splitlines() if "grey pixels free" in ln]
        assert len(warn) == 1 and "200 grey pixels" in warn[0]
        m2 = ros_map(tmp_path, "resolution: 0.1\norigin: [0, 0, 0]\n", px, name="default")
        r2 = run("graph", "--map", m2, "-o", tmp_path / "g2.json")
        assert r2.returncode == 0 and "grey" not in r2.stderr


def _estimate_warnings(tmp_path: Path, csv_text: str, phrase: str) -> list[str]:
    """``aislemind estimate`` on a poses CSV: its stderr lines that hold ``phrase``."""
    p = tmp_path / "p.csv"
    p.write_text(csv_text)
    r = run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "e.csv")
    assert r.returncode == 0, r.stderr
    return [ln for ln in r.stderr.splitlines() if phrase in ln]


def _read_without_warning(path: Path, csv_text: str) -> None:
    import warnings

    path.write_text(csv_text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_poses(path)


class TestDegrees:
    def test_theta_in_degrees_is_warned_once(self, tmp_path):
        rows = "".join(f"{0.1 * k:.1f},1.5,{1.5 + 0.14 * k:.3f},90\n" for k in range(20))
        warn = _estimate_warnings(tmp_path, "t,x,y,theta\n" + rows, "looks like degrees")
        assert len(warn) == 1 and "theta goes up to 90 in 20 of 20 rows" in warn[0]

    def test_radians_are_not_warned(self, tmp_path):
        _read_without_warning(tmp_path / "p.csv", "t,x,y,theta\n0,1,1,3.14159\n0.1,1,1,-3.1\n0.2,1,1,6.2\n")


class TestMilliseconds:
    def test_times_in_milliseconds_are_warned(self, tmp_path):
        rows = "".join(f"{100 * k},1.5,{1.5 + 0.14 * k:.3f}\n" for k in range(20))
        warn = _estimate_warnings(tmp_path, "t,x,y\n" + rows, "looks like milliseconds")
        assert len(warn) == 1 and "median 0.0014 m/s, 100 time units between rows: that looks like milliseconds (1.4 m/s)" in warn[0]

    def test_a_slow_walk_in_seconds_and_standing_are_not_warned(self, tmp_path):
        p = tmp_path / "p.csv"
        # 0.3 m/s at 10 Hz, then standing for a minute with 1 cm of jitter
        rows = [f"{0.1 * k:.1f},1.5,{1.5 + 0.03 * k:.3f}" for k in range(30)]
        rows += [f"{3 + 5 * k},1.5,{2.4 + 0.01 * (k % 2):.3f}" for k in range(12)]
        # and standing, logged every 2 s and every 20 s, with 3 cm of jitter (slow, long steps)
        rows += [f"{63 + 2 * k},1.5,{2.4 + 0.03 * (k % 2):.3f}" for k in range(30)]
        rows += [f"{123 + 20 * k},1.5,{2.4 + 0.03 * (k % 2):.3f}" for k in range(30)]
        _read_without_warning(p, "t,x,y\n" + "\n".join(rows) + "\n")
        for every in (2, 20):  # each alone
            _read_without_warning(p, "t,x,y\n" + "".join(f"{every * k},1.5,{2.4 + 0.03 * (k % 2):.3f}\n" for k in range(40)))


class TestColumns:
    def test_a_column_of_people_ids_is_warned_about(self, tmp_path):
        p = tmp_path / "p.csv"
        p.write_text("t,track_id,x,y\n0,7,1.5,1.5\n0.1,8,1.5,1.64\n")
        with pytest.warns(AislemindWarning, match=r"p\.csv: column 'track_id' is not read: a poses file is one person's walk"):
            poses, _ = read_poses(p)
        assert len(poses) == 2

    def test_a_key_column_twice_is_refused(self, tmp_path):
        p = tmp_path / "p.csv"
        p.write_text("t,x,y,T\n0,1.5,1.5,3\n")
        assert_one_line_error(
            run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "e.csv"),
            r"p\.csv: column 't' appears 2 times in the header: which one is meant\?",
        )


class TestUnknownSpace:
    def _map(self, tmp_path):
        px = np.full((40, 60), 254, np.uint8)
        px[0, :] = px[-1, :] = px[:, 0] = px[:, -1] = 0
        px[28:38, 40:58] = 205  # unmapped corner, top right: x 4.0..5.8, y 0.2..1.2 m from the top
        px[5:15, 10:14] = 0  # a rack
        return ros_map(tmp_path, "resolution: 0.1\norigin: [0, 0, 0]\n", px)

    def test_a_goal_in_grey_space_says_unknown_space(self, tmp_path):
        m = self._map(tmp_path)
        (tmp_path / "g.yaml").write_text("goals:\n  - {id: a, x: 5.0, y: 0.5}\n")
        r = run("graph", "--map", m, "--goals", tmp_path / "g.yaml", "-o", tmp_path / "g.json")
        assert r.returncode == 0, r.stderr
        assert "goal 'a' at (5.000, 0.500) lies in unknown space; moved 0.35 m" in r.stderr
        r = run("graph", "--map", m, "--goals", tmp_path / "g.yaml", "-o", tmp_path / "g.json", "--goal-tolerance", "0.1")
        assert_one_line_error(r, r"goal 'a' at \(5.000, 0.500\) lies in unknown space \(nearest free cell 0.35 m away")

    def test_a_goal_in_a_rack_says_obstacle(self, tmp_path):
        m = self._map(tmp_path)
        (tmp_path / "g.yaml").write_text("goals:\n  - {id: a, x: 1.2, y: 3.0}\n")
        r = run("graph", "--map", m, "--goals", tmp_path / "g.yaml", "-o", tmp_path / "g.json", "--goal-tolerance", "0.05")
        assert_one_line_error(r, r"lies inside an obstacle")


def speckled_map(tmp_path: Path) -> Path:
    """A 10 m x 6 m hall at 0.05 m with a 2 m x 2 m rack block holding free specks (0.15 m
    squares) and a 0.2 m wide sliver, as SLAM maps have inside racks."""
    px = np.full((120, 200), 254, np.uint8)
    px[0, :] = px[-1, :] = px[:, 0] = px[:, -1] = 0
    px[40:80, 80:120] = 0  # the rack block: image rows 40..80 = y 2..4 m, x 4..6 m
    for r, c in [(45, 85), (45, 100), (60, 90), (70, 110), (50, 112)]:
        px[r : r + 3, c : c + 3] = 254
    px[74:78, 82:98] = 254  # 0.2 m x 0.8 m sliver
    return ros_map(tmp_path, "resolution: 0.05\norigin: [0.0, 0.0, 0.0]\n", px, name="speckled")


class TestWalkableFloor:
    def test_specks_and_slivers_are_dropped_and_reported(self, tmp_path):
        m = speckled_map(tmp_path)
        fp = load_map(m)
        from aislemind.maps import walkable_floor

        grid, rep = walkable_floor(fp.grid)
        assert (rep.regions, rep.kept) == (7, 1)
        assert rep.dropped_area == pytest.approx(5 * 9 * 0.05**2 + 4 * 16 * 0.05**2)
        assert grid.free.sum() == fp.grid.free.sum() - 5 * 9 - 4 * 16
        r = run("graph", "--map", m, "-o", tmp_path / "g.json")
        assert r.returncode == 0, r.stderr
        assert "floor: kept 1 of 7 free regions (6 narrower than 0.4 m or under 1 m² dropped, 0.27 m²)" in r.stdout
        nodes = int(re.search(r"graph: (\d+) nodes", r.stdout).group(1))
        r0 = run("graph", "--map", m, "-o", tmp_path / "g0.json", "--min-width", "0", "--min-area", "0")
        assert "floor:" not in r0.stdout
        assert int(re.search(r"graph: (\d+) nodes", r0.stdout).group(1)) > nodes

    def test_obstacle_specks_in_the_floor_are_cleared_and_reported(self, tmp_path):
        """A SLAM map's noise in the floor: lone black pixels, a 2 x 2 cluster and an unknown
        grey pixel are cleared; a 0.15 m pole (9 pixels, 0.0225 m²), a pixel touching the
        wall and the wall itself are kept. The graph is the clean hall's again."""
        from aislemind.maps import walkable_floor

        px = np.full((120, 200), 254, np.uint8)
        px[0, :] = px[-1, :] = px[:, 0] = px[:, -1] = 0
        clean = ros_map(tmp_path, "resolution: 0.05\norigin: [0.0, 0.0, 0.0]\n", px.copy(), name="clean")
        px[40:43, 150:153] = 0  # the pole
        px[1, 100] = 0  # a pixel on the wall (part of it)
        lone = [(20, 30), (60, 40), (90, 120), (30, 170)]
        for r, c in lone:
            px[r, c] = 0
        px[70:72, 60:62] = 0  # a 2 x 2 cluster, 0.01 m²: not under 0.01 m², kept
        px[80, 80] = 205  # unknown grey
        m = ros_map(tmp_path, "resolution: 0.05\norigin: [0.0, 0.0, 0.0]\n", px, name="noisy")
        fp = load_map(m)
        grid, rep = walkable_floor(fp.grid)
        assert (rep.specks, rep.dropped) == (5, 0)
        assert rep.speck_area == pytest.approx(5 * 0.05**2)
        assert grid.free.sum() == fp.grid.free.sum() + 5
        assert fp.grid.unknown is not None and fp.grid.unknown.sum() == 1 and not grid.unknown.any()
        assert not grid.free[77:80, 150:153].any() and not grid.free[48:50, 60:62].any()  # pole and cluster (image rows flip)
        r = run("graph", "--map", m, "-o", tmp_path / "g.json")
        assert r.returncode == 0, r.stderr
        assert "floor: cleared 5 obstacle specks under 0.01 m² (0.0125 m²)" in r.stdout
        r_clean = run("graph", "--map", clean, "-o", tmp_path / "c.json")
        r_all = run("graph", "--map", m, "-o", tmp_path / "a.json", "--min-obstacle", "0")
        nodes = [int(re.search(r"graph: (\d+) nodes", x.stdout).group(1)) for x in (r, r_clean, r_all)]
        assert nodes[2] > nodes[0] >= nodes[1]  # each speck kept is a loop of graph
        # serve takes the floor as graph does (here for half a second, reconnecting to a broker nobody runs)
        r_serve = run("serve", "--map", m, "--broker", "mqtt://127.0.0.1:1", "--quiet", "--duration", "0.5")
        assert r_serve.returncode == 2 and "--broker mqtt://127.0.0.1:1: never reached the broker" in r_serve.stderr
        assert "floor: cleared 5 obstacle specks under 0.01 m²" in r_serve.stdout
        assert_one_line_error(run("graph", "--map", m, "-o", tmp_path / "g.json", "--min-obstacle", "-1"), "--min-obstacle")

    @pytest.mark.parametrize("diagonal", [False, True])
    def test_a_wall_drawn_as_a_broken_line_is_not_cleared(self, tmp_path, diagonal):
        """A room split by a wall a cell thick with a door at its north end, drawn as a SLAM
        map draws glass or a fence: dashes of 3 cells (0.0075 m² each) with gaps of a cell,
        upright or diagonal. Each dash is smaller than min_obstacle, but they are less than a
        person's width apart: one barrier, kept. Clearing them one by one (a first version)
        let the body walk straight through, 4.0 m where the way round by the door is 9.6 m
        (found in review)."""
        from aislemind.graph import walking_distance_fields
        from aislemind.maps import OccupancyGrid, walkable_floor

        free = np.ones((120, 200), bool)
        free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
        for k in range(0, 100, 4):  # grid rows 1..100 (y 0.05..5 m): the door is y > 5 m
            for i in range(3):
                r = 1 + k + i
                free[r, 100 + (r // 2 if diagonal else 0) - (25 if diagonal else 0)] = False
        grid = OccupancyGrid(free=free, resolution=0.05, origin=(0.0, 0.0, 0.0))
        floor, rep = walkable_floor(grid)
        assert rep.specks == 0 and floor is grid
        f = walking_distance_fields(floor, [(9.0, 1.0)], {}, body_radius=0.2)[0]
        r, c = floor.cell_of(1.0, 1.0)
        assert f[r, c] > 9.0  # round by the door

    def test_a_clean_map_is_returned_unchanged(self):
        from aislemind.maps import walkable_floor

        fp = load_map("example")
        grid, rep = walkable_floor(fp.grid)
        assert grid is fp.grid and rep.dropped == 0

    def test_a_goal_keeps_its_region_and_goals_apart_are_warned(self, tmp_path):
        from aislemind.maps import walkable_floor

        m = speckled_map(tmp_path)
        fp = load_map(m)
        goals = [Goal("hall", 2.0, 1.0), Goal("pocket", 4.5, 2.2)]  # the sliver: image rows 74..78 = y 2.1..2.3 m
        with pytest.warns(UserWarning) as seen:
            grid, rep = walkable_floor(fp.grid, goals=goals)
        assert rep.kept == 2 and set(map(frozenset, rep.goal_regions)) == {frozenset({"hall"}), frozenset({"pocket"})}
        said = [str(w.message) for w in seen]
        assert len(said) == 2 and "the goals lie on 2 floor regions not connected to each other" in said[0]
        # the pocket is kept for its goal, but no person fits there
        assert "goal 'pocket' lies on a free region of 0.16 m², about 0.2 m wide at most: under min_area 1 m² or " in said[1]

    def test_a_goal_on_a_map_with_room_for_nobody_is_warned(self, tmp_path):
        px = np.full((1, 1), 254, np.uint8)  # one free pixel of 5 cm
        m = ros_map(tmp_path, "resolution: 0.05\norigin: [0.0, 0.0, 0.0]\n", px, name="dot")
        (tmp_path / "g.yaml").write_text("goals:\n  - {id: A, x: 0.025, y: 0.025}\n")
        r = run("graph", "--map", m, "--goals", tmp_path / "g.yaml", "-o", tmp_path / "g.json")
        assert r.returncode == 0, r.stderr
        assert "goal 'A' lies on a free region of 0.0025 m²" in r.stderr and "room for nobody" in r.stderr
        r0 = run("graph", "--map", m, "--goals", tmp_path / "g.yaml", "-o", tmp_path / "g.json", "--min-width", "0", "--min-area", "0")
        assert "room for nobody" not in r0.stderr  # the thresholds off: nothing to say

    def test_estimate_takes_the_graph_options_of_graph(self, tmp_path):
        grid = load_map("example").grid
        dist = grid.nearest_free(grid.cell_to_world(np.argwhere(~grid.free)))[1]
        x, y = grid.cell_to_world(np.argwhere(~grid.free)[np.argmin(np.abs(dist - 0.8))])  # 0.8 m into an obstacle
        (tmp_path / "g.yaml").write_text(f"goals:\n  - {{id: a, x: 15.0, y: 16.5}}\n  - {{id: deep, x: {x}, y: {y}}}\n")
        (tmp_path / "p.csv").write_text("t,x,y\n" + "".join(f"{0.1 * k:.1f},1.5,{1.5 + 0.14 * k:.3f}\n" for k in range(20)))
        args = ["--map", "example", "--goals", tmp_path / "g.yaml"]
        g = run("graph", *args, "-o", tmp_path / "g.json", "--goal-tolerance", "1.0", "--prune", "none")
        assert g.returncode == 0 and "lies inside an obstacle; moved 0.8" in g.stderr, g.stderr
        e = run("estimate", *args, "--poses", tmp_path / "p.csv", "-o", tmp_path / "e.csv", "--goal-tolerance", "1.0", "--prune", "none")
        assert e.returncode == 0 and "lies inside an obstacle; moved 0.8" in e.stderr, e.stderr
        assert_one_line_error(run("estimate", *args, "--poses", tmp_path / "p.csv", "-o", tmp_path / "e.csv"), "tolerance 0.5 m")
        r = run("estimate", *args, "--poses", tmp_path / "p.csv", "-o", tmp_path / "e.csv", "--goal-tolerance", "nan")
        assert_one_line_error(r, "--goal-tolerance must be finite")


def test_no_message_prints_a_whole_bad_value(tmp_path):
    # whatever layer words the message (here the parameters' own check), the line is cut
    (tmp_path / "p.yaml").write_text("distance: " + "x" * 200_000 + "\n")
    (tmp_path / "poses.csv").write_text("t,x,y\n0,1.5,1.5\n")
    r = run("estimate", "--map", "example", "--poses", tmp_path / "poses.csv", "--params", tmp_path / "p.yaml",
            "-o", tmp_path / "e.csv")
    assert_one_line_error(r, r"'distance' must be one of .*…$")
    assert len(r.stderr) <= 1030


class TestEndlessInputs:
    def test_a_device_is_refused_not_read_for_ever(self, tmp_path):
        r = run_capped("estimate", "--map", "example", "--poses", "/dev/zero", "-o", tmp_path / "e.csv", timeout=60)
        assert_one_line_error(r, r"/dev/zero: cannot read poses file \(a device, not a file\)")
        r = run_capped("graph", "--map", "example", "--robots", "/dev/urandom", "-o", tmp_path / "g.json", timeout=60)
        assert_one_line_error(r, r"/dev/urandom: cannot read robots file \(a device, not a file\)")

    def test_a_poses_line_without_end_is_one_line(self, tmp_path):
        p = tmp_path / "p.csv"
        p.write_bytes(b"t,x,y\n" + b"1" * 3_000_000)
        r = run_capped("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "e.csv")
        assert_one_line_error(r, r"line 2 is longer than 1048576 bytes")

    def test_a_pipe_is_read(self, tmp_path):
        r = subprocess.run(
            f"{EXE} estimate --map example --poses <(printf 't,x,y\\n0,1.5,1.5\\n0.5,1.5,2.5\\n') -o {tmp_path / 'e.csv'}",
            shell=True, executable="/bin/bash", capture_output=True, text=True, timeout=120,
        )
        assert r.returncode == 0, r.stderr
        assert "2 poses" in r.stdout


class TestParamsCommand:
    def test_every_key_is_documented(self):
        import dataclasses

        from aislemind.estimation import Params

        r = run("params")
        assert r.returncode == 0, r.stderr
        assert "(undocumented)" not in r.stdout
        for f in dataclasses.fields(Params):
            if f.name != "name":
                assert f"\n{f.name} (default " in r.stdout

    @pytest.mark.parametrize("preset", ["default", "paper", "geodesic"])
    def test_show_prints_a_preset_that_reads_back(self, tmp_path, preset):
        from aislemind.estimation import Params

        r = run("params", "--show", preset)
        assert r.returncode == 0, r.stderr
        (tmp_path / "p.yaml").write_text(r.stdout)
        assert Params.from_yaml(tmp_path / "p.yaml") == Params.preset(preset)

    def test_show_an_unknown_preset_is_one_line(self):
        assert_one_line_error(run("params", "--show", "nope"), "unknown preset 'nope'")


def _write_shift(tmp_path: Path, minutes: int, n_robots: int = 3) -> tuple[Path, Path]:
    """A worker pacing the example's west aisle at 10 Hz, ``n_robots`` robots reporting at 10 Hz."""
    import json

    poses, robots = tmp_path / f"p{minutes}.csv", tmp_path / f"r{minutes}.jsonl"
    with poses.open("w") as f, robots.open("w") as g:
        f.write("t,x,y\n")
        for k in range(minutes * 600):
            s = (0.14 * k) % 26.0
            f.write(f"{0.1 * k:.1f},1.5,{1.5 + (s if s < 13 else 26 - s):.3f}\n")
            frame = [{"id": f"r{i}", "x": 10 + 0.1 * i + 0.001 * (k % 100), "y": 5.0} for i in range(n_robots)]
            g.write(json.dumps({"t": round(0.1 * k, 1), "robots": frame}) + "\n")
    return poses, robots


def _max_rss_kb(*args) -> int:
    """Peak resident memory of ``aislemind ARGS`` alone, kB (measured from a fresh parent)."""
    code = (
        "import resource, subprocess, sys; r = subprocess.run(sys.argv[1:], capture_output=True); "
        "print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", code, str(EXE), *map(str, args)], capture_output=True, text=True, timeout=600)
    rc, rss = out.stdout.split()
    assert rc == "0", out.stderr
    return int(rss)


def test_a_longer_shift_costs_no_more_memory(tmp_path):
    rss = {}
    for minutes in (4, 16):
        poses, robots = _write_shift(tmp_path, minutes)
        rss[minutes] = _max_rss_kb("estimate", "--map", "example", "--poses", poses, "--robots", robots, "-o", tmp_path / "e.csv")
    # 4x the shift (9600 poses and robot frames more): the robots are streamed, the poses held
    # at 8 bytes a value; a few MB of slack for the allocator
    assert rss[16] - rss[4] < 15_000, rss


def test_reading_robots_to_the_end_costs_no_more_memory(tmp_path):
    # 30 robots a frame: held whole, 9600 frames more would cost over 20 MB
    rss = {}
    for minutes in (4, 16):
        _, robots = _write_shift(tmp_path, minutes, n_robots=30)
        rss[minutes] = _max_rss_kb("graph", "--map", "example", "--robots", robots, "--at", "1e6", "-o", tmp_path / "g.json")
    assert rss[16] - rss[4] < 8_000, rss


def test_plot_reads_jsonl_estimates_as_it_reads_csv(tmp_path):
    from aislemind.viz import read_estimates_csv

    p = tmp_path / "p.csv"
    p.write_text("t,x,y\n" + "".join(f"{0.1 * k:.1f},1.5,{1.5 + 0.14 * k:.3f}\n" for k in range(40)))
    for out in ("e.csv", "e.jsonl"):
        assert run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / out).returncode == 0
    a, b = read_estimates_csv(tmp_path / "e.csv"), read_estimates_csv(tmp_path / "e.jsonl")
    assert a.goal_ids == b.goal_ids and a.state == b.state
    np.testing.assert_allclose(a.p_goals, b.p_goals, atol=1e-5)
    np.testing.assert_allclose(a.p_unknown, b.p_unknown, atol=1e-5)
    r = run("plot", tmp_path / "e.jsonl", "-o", tmp_path / "plot.png")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "plot.png").stat().st_size > 1000


class TestPictures:
    def _arena(self, tmp_path: Path, yaw: float) -> Path:
        px = np.full((190, 190), 205, np.uint8)  # a 5 m arena in a 19 m canvas of unknown space
        px[70:120, 70:120] = 254
        px[70, 70:120] = px[119, 70:120] = px[70:120, 70] = px[70:120, 119] = 0
        px[85:105, 90:95] = 0
        return ros_map(tmp_path, f"resolution: 0.1\norigin: [-9.5, -9.5, {yaw}]\n", px, name=f"arena{yaw}")

    def test_pictures_are_cropped_to_the_mapped_area(self, tmp_path):
        grid = load_map(self._arena(tmp_path, 0.0)).grid
        xmin, xmax, ymin, ymax = grid.view_extent()
        # the arena: columns 70..120, image rows 70..120 = grid rows 70..120, cells from -9.5 m
        assert (xmin, xmax, ymin, ymax) == pytest.approx((-3.0, 3.0, -3.0, 3.0))
        r = run("graph", "--map", grid.source, "-o", tmp_path / "g.json", "--png", tmp_path / "g.png")
        assert r.returncode == 0, r.stderr

    def test_a_rotated_map_is_drawn_in_the_graphs_frame(self, tmp_path):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from aislemind.viz import draw_map

        grid = load_map(self._arena(tmp_path, 0.5)).grid
        g = build_graph(grid, ())
        xmin, xmax, ymin, ymax = grid.view_extent()
        assert np.all((g.node_xy[:, 0] > xmin) & (g.node_xy[:, 0] < xmax) & (g.node_xy[:, 1] > ymin) & (g.node_xy[:, 1] < ymax))
        fig, ax = plt.subplots()
        draw_map(ax, grid)
        fig.canvas.draw()
        # each graph node falls on a white (free) pixel of the drawn map
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3]
        h = img.shape[0]
        for x, y in g.node_xy:
            px, py = ax.transData.transform((x, y))
            assert (img[int(round(h - py)), int(round(px))] > 240).all()
        plt.close(fig)


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ("racks: [{x: .nan, y: 1, width: 1, depth: 1}]", "racks.0.x': must be a finite number"),
        ("walls: [{points: [[1, 1], [1.0e+308, 2]]}]", "walls.0.points.1.0': must be within 1e\\+09 m"),
        ("racks: [{x: 1, y: 1, width: .inf, depth: 1}]", "racks.0.width'"),
        ("racks: [{x: true, y: 1, width: 1, depth: 1}]", "racks.0.x'"),
    ],
)
def test_layout_coordinates_are_finite_real_numbers(tmp_path, extra, field):
    (tmp_path / "lay.yaml").write_text(f"outline: [[0, 0], [5, 0], [5, 5], [0, 5]]\n{extra}\n")
    assert_one_line_error(run("graph", "--map", tmp_path / "lay.yaml", "-o", tmp_path / "g.json"), field)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        # a bow tie: the points listed across the floor, not round it
        ("outline: [[0, 0], [5, 0], [0, 5], [5, 5]]", r"the outline crosses itself near \(2\.5, 2\.5\) \(its edges 2 and 4, counting"),
        # edges numbered as the user listed the points, repeats included
        ("outline: [[0, 0], [0, 0], [5, 0], [5, 0], [0, 5], [5, 5]]", r"crosses itself near \(2\.5, 2\.5\) \(its edges 4 and 6,"),
        ("outline: [[0, 0], [2, 2], [4, 4], [0, 0]]", "the outline encloses no floor"),
        (
            "outline: [[0, 0], [5, 0], [5, 5], [0, 5]]\nracks: [{x: 2, y: 2, width: 1, depth: 1}, {id: R7, x: 52, y: 2, width: 1, depth: 1}]",
            r"rack 'R7' \(centred near \(52, 2\)\) lies wholly outside the outline \(x 0–5, y 0–5 m\)",
        ),
        ("outline: [[0, 0], [5, 0], [5, 5], [0, 5]]\nobstacles: [[[6, 6], [7, 6], [7, 7]]]", "obstacle 1 .* lies wholly outside the outline"),
        ("outline: [[0, 0], [5, 0], [5, 5], [0, 5]]\nwalls: [{points: [[-3, -1], [-3, 6]]}]", "wall 1 .* lies wholly outside the outline"),
    ],
)
def test_layouts_drawn_wrong_are_refused_by_name(tmp_path, body, message):
    """An outline whose points are not listed in order round the floor, or a rack, obstacle or
    wall that misses the floor altogether (a coordinate typed wrong), is one line naming it;
    both built a graph without a word before."""
    (tmp_path / "lay.yaml").write_text(body + "\n")
    assert_one_line_error(run("graph", "--map", tmp_path / "lay.yaml", "-o", tmp_path / "g.json"), message)


def test_layouts_drawn_right_at_the_edges_are_taken():
    """What the checks must not refuse, each drawn with the floor it has: a closed outline that
    repeats its first point, outlines that touch themselves without crossing (two rooms meeting
    at a corner, a slit into a courtyard as CAD exports draw holes, a point on another edge),
    a wall along the outline's edge, a rack poking out of the floor, a rack smaller than a cell,
    and a wall thinner than a cell across the floor at a coarse resolution (it draws no cell)."""
    from aislemind.maps import Layout, rasterize

    def floor(res=0.1, **kw):
        return int(rasterize(Layout(resolution=res, **kw)).free.sum())

    square = [(0, 0), (5, 0), (5, 5), (0, 5)]
    assert floor(outline=[*square, (0, 0)], walls=[{"points": [(0, 5), (5, 5)], "thickness": 0.1}],
                 racks=[{"x": 5, "y": 2, "width": 1, "depth": 1}, {"x": 2, "y": 2, "width": 0.02, "depth": 0.02}]) > 0  # fmt: skip
    assert floor(outline=[(0, 0), (2, 0), (2, 2), (4, 2), (4, 4), (2, 4), (2, 2), (0, 2)]) == 800  # 2 x 4 m2
    keyhole = [(0, 0), (10, 0), (10, 10), (0, 10), (0, 0), (3, 3), (3, 7), (7, 7), (7, 3), (3, 3)]
    assert floor(outline=keyhole) == 8400  # 100 - 16 m2
    assert floor(outline=[(0, 0), (4, 0), (4, 4), (2, 0), (0, 4)]) > 0  # a point on the first edge
    wall = [{"points": [(10, -0.5), (10, 10.5)], "thickness": 0.2}]
    assert floor(0.25, outline=[(0, 0), (20, 0), (20, 10), (0, 10)], walls=wall) == 3200


def test_the_crossing_sweep_agrees_with_every_pair():
    """Brute force: the sweep finds a crossing exactly where testing every pair of edges does,
    on small random polygons (many touching and collinear), and on combs of long edges side by
    side whose candidate pairs span several batches."""
    from aislemind.maps import _layout

    def brute(pts):
        n = len(pts)
        a, b = pts, np.roll(pts, -1, axis=0)
        pairs = [(i, j) for i in range(n) for j in range(i + 2, n) if not (i == 0 and j == n - 1)]
        return any(_layout._cross(a[i], b[i], a[j], b[j]) for i, j in pairs)

    rng = np.random.default_rng(0)
    for _ in range(400):
        raw = rng.integers(0, 5, (int(rng.integers(3, 9)), 2)).astype(float)
        pts = raw[_layout._ring(raw)]
        if len(pts) >= 3:
            assert (_layout._crossing(pts) is not None) == brute(pts), pts
    teeth = [p for k in range(60) for p in ((0, 2 * k), (50, 2 * k), (50, 2 * k + 1), (0, 2 * k + 1))]
    comb = np.array([*teeth, (-1, 120), (-1, 0)], float)
    bent = comb.copy()
    bent[100] = (60, 0.5 + bent[100][1])  # a tooth's end pulled across the next tooth
    old = _layout._PAIRS_AT_ONCE
    try:
        _layout._PAIRS_AT_ONCE = 50  # batches of 50 candidate pairs
        assert _layout._crossing(comb) is None and not brute(comb)
        assert (_layout._crossing(bent) is not None) and brute(bent)
    finally:
        _layout._PAIRS_AT_ONCE = old


def test_an_outline_too_long_to_check_is_said_so(monkeypatch):
    from aislemind import AislemindWarning
    from aislemind.maps import Layout, _layout

    monkeypatch.setattr(_layout, "_MAX_PAIRS", 3)
    with pytest.warns(AislemindWarning, match=r"the outline's 8 points were not checked for edges that cross"):
        Layout(outline=[(0, 0), (4, 0), (4, 1), (1, 1), (1, 2), (4, 2), (4, 3), (0, 3)])


class TestGraphReuse:
    def test_estimate_with_a_graph_file_equals_estimate_from_the_map(self, tmp_path):
        p = tmp_path / "p.csv"
        p.write_text("t,x,y\n" + "".join(f"{0.1 * k:.1f},1.5,{1.5 + 0.14 * k:.3f}\n" for k in range(60)))
        # graph builds estimate's own graph by default: node spacing 1 m (the default
        # parameters'), spurs pruned (until 25 Dec graph's default held no extra nodes)
        assert run("graph", "--map", "example", "-o", tmp_path / "g.json").returncode == 0
        a = run("estimate", "--map", "example", "--graph", tmp_path / "g.json", "--poses", p, "-o", tmp_path / "a.csv")
        b = run("estimate", "--map", "example", "--poses", p, "-o", tmp_path / "b.csv")
        assert a.returncode == b.returncode == 0, a.stderr + b.stderr
        assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()

    def test_the_graph_round_trips_exactly(self):
        import json

        from aislemind.graph import PathDistances
        from aislemind.io import graph_from_json, graph_to_json

        grid = load_map("example").grid
        g = build_graph(grid, [Goal("a", 15.0, 16.5), Goal("b", 28.0, 10.0, 3.0, 9.0)], node_spacing=1.0)
        h = graph_from_json(json.loads(json.dumps(graph_to_json(g, PathDistances(g)))), grid)
        assert (g.node_ids, g.node_kind, g.goals) == (h.node_ids, h.node_kind, h.goals)
        for name in ("node_xy", "edge_nodes", "edge_length", "edge_clearance", "goal_nodes", "gvd"):
            np.testing.assert_array_equal(getattr(g, name), getattr(h, name))

    @pytest.mark.parametrize(
        ("setup", "message"),
        [
            ("other-map", "the graph was built on another floor than lab"),
            ("not-json", "not a graph JSON file"),
            ("old-format", "not a graph written by 'aislemind graph -o'"),
            ("with-goals", "give --goals or --graph, not both"),
            ("goal-twice", r"damaged graph file \(goal '\w+' twice\)"),
            ("goal-node", r"damaged graph file \(goal '\w+' names node 99999, of \d+\)"),
        ],
    )
    def test_a_wrong_graph_file_is_one_line(self, tmp_path, setup, message):
        p = tmp_path / "p.csv"
        p.write_text("t,x,y\n0,1.5,1.5\n")
        g = tmp_path / "g.json"
        assert run("graph", "--map", "example", "-o", g).returncode == 0
        args = ["estimate", "--map", "example", "--graph", g, "--poses", p, "-o", tmp_path / "e.csv"]
        if setup == "other-map":
            args[2] = "lab"
        elif setup == "not-json":
            g.write_text("{nope")
        elif setup == "old-format":
            g.write_text('{"nodes": [], "edges": []}')
        elif setup in ("goal-twice", "goal-node"):
            import json

            doc = json.loads(g.read_text())
            if setup == "goal-twice":  # its probability would be split over two columns
                doc["goals"].append(doc["goals"][0])
            else:
                doc["goals"][0]["node"] = 99999
            g.write_text(json.dumps(doc))
        else:
            args += ["--goals", "example"]
        assert_one_line_error(run(*args), message)


class TestGoalFiles:
    """A goals file that says more, or less, than the user meant is said so."""

    def test_a_key_the_file_does_not_read_is_warned_about(self, tmp_path):
        p = tmp_path / "g.yaml"
        p.write_text("goals:\n  - {id: a, x: 1.0, y: 2.0}\ntolerance: 0.5\nframe: map\n")
        with pytest.warns(AislemindWarning, match=r"keys 'tolerance', 'frame' not read \(a goals file holds 'goals' only\)"):
            goals = load_goals(p)
        assert [(g.id, g.x, g.y) for g in goals] == [("a", 1.0, 2.0)]

    def test_goals_on_one_spot_are_warned_about_once(self, tmp_path):
        p = tmp_path / "g.yaml"
        p.write_text(
            "goals:\n  - {id: a, x: 1.0, y: 2.0}\n  - {id: b, x: 1.05, y: 2.0}\n"
            "  - {id: c, x: 5.0, y: 5.0}\n  - {id: d, x: 5.0, y: 5.0}\n  - {id: e, x: 5.2, y: 5.0}\n"
        )
        with pytest.warns(AislemindWarning) as got:
            goals = load_goals(p)
        assert len(goals) == 5
        msgs = [str(w.message) for w in got if issubclass(w.category, AislemindWarning)]
        assert msgs == [f"{p}: goals 'a' and 'b' are 0.05 m apart (and 1 more pair): the estimator cannot tell them apart, "
                        "their probability splits between them"]

    def test_goals_a_step_apart_and_plain_lists_are_quiet(self, tmp_path):
        p = tmp_path / "g.yaml"
        p.write_text("- {id: a, x: 1.0, y: 2.0}\n- {id: b, x: 1.2, y: 2.0}\n- {id: c, x: 1.0, y: 2.1}\n")
        assert [g.id for g in load_goals(p)] == ["a", "b", "c"]  # warnings are errors in this suite (0.1 m: not less)
        # a goal that takes another's spot after it is removed is no clash
        p.write_text("- {id: a, x: 1.0, y: 2.0, removed_at: 10}\n- {id: b, x: 1.0, y: 2.0, added_at: 10}\n")
        assert [g.id for g in load_goals(p)] == ["a", "b"]
