"""`aislemind evaluate` run as a user would: a subprocess, exit codes, the table, CSV and plot."""

from __future__ import annotations

import csv
import re

import pytest

from _cli import run as run_cli

METHODS = 10  # the estimator's four presets, four tuned baselines, two one-line rules


def run(*args, cwd):
    return run_cli("evaluate", *args, cwd=cwd)


def test_quick_run_writes_table_csv_and_plot(tmp_path):
    out = tmp_path / "eval"
    r = run("--quick", "--no-thor", "--no-heldout", "--resolution", 0.1, "--workers", 2, "-o", out, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    md = (out / "evaluation.md").read_text()
    assert "| method | legs | 10 % |" in md and "## training worlds (test seeds)" in md
    for name in ("aislemind (default)", "paper HMM (literal)", "cost difference, walking distance", "value iteration"):
        assert name in md
    with (out / "evaluation.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == METHODS
    assert {
        "acc@50",
        "mind_delay_s",
        "mind_settled_s",
        "wandering_noticed",
        "false_alarms_per_h",
        "unknown_share",
        "ms_per_update",
    } <= set(rows[0])
    assert all(row["legs"] == "15" for row in rows)
    assert all(0.0 <= float(row["acc@50"]) <= 1.0 for row in rows)
    with (out / "legs.csv").open() as fh:
        assert sum(1 for _ in csv.DictReader(fh)) == 15 * METHODS
    assert (out / "accuracy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--split", "held-out"), "--split must be train, test or all"),
        (("--workers", "0"), "--workers must be at least 1"),
        (("--thor", "no-such-dir"), "not a THÖR folder"),
        (("--resolution", "5"), "--resolution must be between"),
    ],
)
def test_bad_arguments_are_one_line_errors(tmp_path, args, message):
    r = run("--quick", *args, "-o", tmp_path / "eval", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aislemind: error:"), r.stderr
    assert re.search(re.escape(message), lines[0]), lines[0]
    assert not (tmp_path / "eval").exists()
