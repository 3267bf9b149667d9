"""`aislemind simulate` run as a user would: a subprocess, exit codes, the four files."""

from __future__ import annotations

import csv
import json

import yaml

from _cli import assert_one_line_error, run


def test_simulate_lab_1_writes_four_files(tmp_path):
    out = tmp_path / "sim"
    proc = run("simulate", "lab-1", "-o", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "simulate lab-1" in proc.stdout and str(out) in proc.stdout
    with (out / "poses.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "x", "y", "theta"]
    assert len(rows) > 100 and all(len(r) == 4 for r in rows[1:])
    with (out / "truth.csv").open() as fh:
        truth = list(csv.reader(fh))
    assert truth[0] == ["t", "truth"]
    assert len(truth) == len(rows)
    assert [r[0] for r in truth[1:]] == [r[0] for r in rows[1:]]  # same sample times
    assert {"R117", "wandering", "P"} <= {r[1] for r in truth[1:]}
    frames = [json.loads(line) for line in (out / "robots.jsonl").read_text().splitlines()]
    assert [r["id"] for r in frames[0]["robots"]] == ["parked", "mobile"]
    goals = yaml.safe_load((out / "goals.yaml").read_text())["goals"]
    assert [g["id"] for g in goals] == ["R117", "R17", "R108"]
    assert set(goals[0]) == {"id", "x", "y"}


def test_simulate_bad_scenario_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("warehouse: lab\nworker: {start: R32, script: [{go: R999}]}\n")
    assert_one_line_error(
        run("simulate", bad, "-o", tmp_path / "o", cwd=tmp_path),
        r"bad\.yaml: field 'worker\.script\.0\.go': no goal or layout node named 'R999'",
    )
    assert_one_line_error(
        run("simulate", "no-such-scenario", "-o", tmp_path / "o", cwd=tmp_path), r"not a built-in scenario"
    )
    assert not (tmp_path / "o").exists()


def tiny_scenario(tmp_path):
    f = tmp_path / "tiny.yaml"
    f.write_text(
        "warehouse: lab\nresolution: 0.2\ngoals: lab\nrobots: {parked: [{id: p, node: R15}]}\n"
        "worker: {start: R32, heading: 0, script: [{go: R117, for: 4}]}\nseed: 3\n"
    )
    return f


def test_demo_writes_estimates_plot_and_animation(tmp_path):
    out = tmp_path / "demo"
    proc = run("demo", "-o", out, "--scenario", tiny_scenario(tmp_path), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name in (
        "poses.csv",
        "robots.jsonl",
        "goals.yaml",
        "truth.csv",
        "estimates.csv",
        "probabilities.png",
        "animation.gif",
    ):
        assert (out / name).is_file(), name
        assert str(out / name) in proc.stdout
    header = (out / "estimates.csv").read_text().splitlines()[0]
    assert header == "t,state,p_R117,p_R17,p_R108,p_unknown,p_irrational"
    assert len((out / "estimates.csv").read_text().splitlines()) > 5


def test_plot_and_render_commands(tmp_path):
    sim = tmp_path / "sim"
    assert run("simulate", tiny_scenario(tmp_path), "-o", sim, cwd=tmp_path).returncode == 0
    est = tmp_path / "est.csv"
    proc = run(
        "estimate",
        "--map",
        "lab",
        "--poses",
        sim / "poses.csv",
        "--robots",
        sim / "robots.jsonl",
        "-o",
        est,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    proc = run("plot", est, "--truth", sim / "truth.csv", "-o", tmp_path / "p.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "p.png").stat().st_size > 10_000
    proc = run("render", sim, "--estimates", est, "-o", tmp_path / "a.gif", "--speedup", "4", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "a.gif").stat().st_size > 10_000
    assert "rendering" not in proc.stderr  # piped: no progress bar
    # on a terminal the long run shows one (stderr on a pseudo-terminal)
    import os
    import pty
    import subprocess

    from _cli import EXE

    leader, follower = pty.openpty()
    cmd = [str(EXE), "render", str(sim), "-o", str(tmp_path / "b.gif"), "--speedup", "4"]
    env = {**os.environ, "COLUMNS": "100", "TERM": "xterm"}
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=follower, cwd=tmp_path, env=env) as proc2:
        os.close(follower)
        seen = b""
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            seen += chunk
        assert proc2.wait(timeout=300) == 0
    os.close(leader)
    assert b"rendering" in seen


def test_plot_and_render_errors(tmp_path):
    bad = tmp_path / "est.csv"
    bad.write_text("t,x\n1,2\n")
    assert_one_line_error(
        run("plot", bad, "-o", tmp_path / "p.png", cwd=tmp_path), r"est\.csv: the estimates CSV lacks column"
    )
    assert_one_line_error(run("render", tmp_path, "-o", tmp_path / "a.gif", cwd=tmp_path), r"no poses\.csv here")


def test_pictures_that_cannot_be_written_are_refused_before_any_work(tmp_path):
    """A picture of a type nobody can write, or in a place nobody can write to, is a one-line
    error before the work (a render took 26 s before it failed at the end)."""
    import sys

    est = tmp_path / "est.csv"
    est.write_text("t,state,p_A,p_unknown,p_irrational\n0,A,0.8,0.1,0.1\n")
    assert_one_line_error(run("plot", est, "-o", tmp_path / "p.foo", cwd=tmp_path), r"p\.foo: the plot cannot be written as '\.foo' \(use .*\.png")
    assert_one_line_error(run("plot", est, "-o", tmp_path / "p", cwd=tmp_path), r"the plot needs a file extension naming its format")
    # the simulation folder does not exist: the output is checked first
    assert_one_line_error(run("render", tmp_path / "nosim", "-o", tmp_path / "a.bmp", cwd=tmp_path), r"a\.bmp: the animation cannot be written as '\.bmp' \(use \.gif, ")
    assert_one_line_error(run("graph", "--map", "lab", "-o", tmp_path / "g.json", "--png", tmp_path / "g.bmp", cwd=tmp_path), r"g\.bmp: the picture cannot")
    assert not (tmp_path / "g.json").exists()
    if sys.platform.startswith("linux"):  # /proc takes no new files, not even from root
        assert_one_line_error(run("plot", est, "-o", "/proc/aislemind-p.png", cwd=tmp_path), r"/proc/aislemind-p\.png: cannot write the plot \(")
        assert_one_line_error(run("render", tmp_path / "nosim", "-o", "/proc/aislemind-a.gif", cwd=tmp_path), r"cannot write the animation")
        assert_one_line_error(run("graph", "--map", "lab", "-o", tmp_path / "g.json", "--png", "/proc/aislemind-g.png", cwd=tmp_path), r"cannot write the picture")
    # a file that was not there before the check is not left behind by it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est.csv"]
    # nor is a link to a file not there yet lost (the probe removes the file it made, not the link)
    from aislemind._validation import prepare_picture

    (tmp_path / "link.png").symlink_to(tmp_path / "target.png")
    prepare_picture(tmp_path / "link.png")
    assert (tmp_path / "link.png").is_symlink() and not (tmp_path / "target.png").exists()


def test_pgf_is_offered_only_where_its_tex_is_installed(monkeypatch):
    """matplotlib's PGF output needs a TeX system and fails only after the drawing."""
    import shutil

    from aislemind import _validation

    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert "pgf" not in _validation._picture_formats() and "png" in _validation._picture_formats()
    monkeypatch.setattr(shutil, "which", lambda name: f"/usr/bin/{name}")
    assert "pgf" in _validation._picture_formats()
