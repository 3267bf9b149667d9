"""`aislemind simulate` run as a user would: a subprocess, exit codes, the four files."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import yaml

EXE = Path(sys.executable).with_name("aislemind")


def run(*args, cwd):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=120)


def assert_one_line_error(proc, pattern):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("aislemind: error: ")
    assert "Traceback" not in proc.stderr
    assert re.search(pattern, lines[0]), lines[0]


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
