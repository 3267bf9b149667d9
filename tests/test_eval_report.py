"""Report writing: paired comparisons, the commitment table, n/a where a method cannot say irrational, the plot."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest

import aislemind as am
from aislemind.evaluation import EvaluationTable, Leg, LegResult
from aislemind.evaluation._metrics import Commitment
from aislemind.evaluation._report import (
    commitment_markdown,
    comparison_markdown,
    comparison_rows,
    now_markdown,
    summary_markdown,
    summary_row,
    write_evaluation_report,
)
from aislemind.viz._accuracy import save_accuracy_plot

FR = (0.25, 0.5, 0.75, 0.9)


def _legs(n: int) -> list[Leg]:
    t = np.arange(6) * 0.5
    poses = np.column_stack([t, np.linspace(0.0, 3.0, 6), np.zeros(6), np.zeros(6)])
    return [Leg(poses=poses, start=None, label="A", source=f"leg-{i}") for i in range(n)]


def _result(i: int, correct, *, irrational=True, commit=float("nan"), shares=(1.0, 0.0, 0.0, 0.0)) -> LegResult:
    c = Commitment(*shares[:3], shares[3] if irrational else float("nan"))
    return LegResult(
        source=f"leg-{i}",
        label="A",
        n_poses=6,
        n_estimates=6,
        correct=np.asarray(correct, float),
        convergence=0.5,
        unknown_share=shares[2],
        irrational_share=shares[3],
        alarms=0,
        rational_hours=0.01,
        delays=(),
        seconds_per_update=1e-3,
        correct_now=np.asarray(correct, float),
        commitment=c,
        commitment_late=c,
        time_to_commit=commit,
        commit_fraction=commit / 2.5,
        has_irrational=irrational,
        n_timed=5,
    )


def _table(name: str, rows, **kw) -> EvaluationTable:
    return EvaluationTable(name, FR, tuple(_result(i, c, **kw) for i, c in enumerate(rows)))


def test_comparison_of_the_first_method_against_the_others() -> None:
    ref = _table("ours", [[1, 1, 1, 1]] * 6)
    worse = _table("worse", [[0, 0, 1, 1]] * 6, irrational=False)
    mixed = _table("mixed", [[0, 1, 1, 1], [1, 1, 1, 1]] * 3)
    rows = comparison_rows("sim", [ref, worse, mixed])
    assert [(r["method"], r["fraction"]) for r in rows] == [(m, f) for m in ("worse", "mixed") for f in FR]
    by = {(r["method"], r["fraction"]): r for r in rows}
    # a constant gap: the interval is the gap itself
    assert (by["worse", 0.25]["diff"], by["worse", 0.25]["lo"], by["worse", 0.25]["hi"]) == (1.0, 1.0, 1.0)
    assert by["worse", 0.25]["verdict"] == "ahead" and by["worse", 0.75]["verdict"] == "not distinguishable"
    # half the legs differ by 1: mean 0.5, the interval reaches 0 in some resamples at most
    assert by["mixed", 0.25]["diff"] == 0.5 and by["mixed", 0.25]["legs"] == 6
    assert by["mixed", 0.25]["lo"] >= 0.0 and by["mixed", 0.25]["hi"] <= 1.0
    md = comparison_markdown(rows)
    assert md.splitlines()[0] == "| ours minus | 25 % | 50 % | 75 % | 90 % |"
    assert (
        "| worse | +1.00 [+1.00, +1.00] ahead | +1.00 [+1.00, +1.00] ahead | +0.00 [+0.00, +0.00] not distinguishable |"
        in md
    )
    # fractions the tables do not have are skipped; a single method has nothing to compare
    assert {r["fraction"] for r in comparison_rows("sim", [ref, worse], fractions=(0.5, 0.33))} == {0.5}
    assert comparison_rows("sim", [ref]) == []


def test_comparison_refuses_tables_of_different_legs() -> None:
    ref = _table("ours", [[1, 1, 1, 1]] * 3)
    other = EvaluationTable("other", FR, tuple(reversed(_table("x", [[1, 1, 1, 1]] * 3).legs)))
    with pytest.raises(am.InputError, match="same legs"):
        comparison_rows("sim", [ref, other])


def test_commitment_table_says_n_a_for_a_missing_state_and_never_for_late_commitment() -> None:
    ours = _table("ours", [[1, 1, 1, 1]] * 3, commit=1.0, shares=(0.5, 0.25, 0.125, 0.125))
    base = EvaluationTable(
        "base",
        FR,
        (
            _result(0, [1, 1, 1, 1], irrational=False, commit=2.0, shares=(0.5, 0.5, 0.0, 0.0)),
            _result(1, [1, 1, 1, 1], irrational=False),
            _result(2, [1, 1, 1, 1], irrational=False),
        ),
    )
    lines = commitment_markdown([ours, base]).splitlines()
    assert lines[2] == "| ours | 0.50 | 0.25 | 0.12 | 0.12 | 0.50 | 0.25 | 0.12 | 0.12 | 1.00 | 1.0 | 0.40 |"
    assert lines[3] == "| base | 0.83 | 0.17 | 0.00 | n/a | 0.83 | 0.17 | 0.00 | n/a | 0.33 | never | never |"


def test_summary_says_n_a_for_false_alarms_of_a_method_without_an_irrational_state() -> None:
    legs = _legs(2)
    ours = _table("ours", [[1, 1, 1, 1]] * 2)
    base = _table("base", [[1, 1, 1, 1]] * 2, irrational=False)
    rows = [summary_row("sim", t, legs) for t in (ours, base)]
    assert rows[0]["irrational_state"] and not rows[1]["irrational_state"]
    assert rows[0]["false_alarms_per_h"] == 0.0 and np.isnan(rows[1]["false_alarms_per_h"])
    md = summary_markdown(rows).splitlines()
    head = [c.strip() for c in md[0].strip("|").split("|")]
    k = head.index("false alarms/h")
    assert [c.strip() for c in md[2].strip("|").split("|")][k] == "0.0"
    assert [c.strip() for c in md[3].strip("|").split("|")][k] == "n/a"
    assert rows[0]["commit_true"] == 1.0 and rows[0]["now@50"] == 1.0


def test_the_top_1_of_the_moment_table_shows_each_methods_mean_against_the_goal_of_the_moment() -> None:
    legs = _legs(2)
    ours = _table("ours", [[1, 1, 0, 1], [0, 1, 1, 1]])
    base = _table("base", [[0, 0, 0, 1], [0, 1, 0, 1]], irrational=False)
    rows = [summary_row("sim", t, legs) for t in (ours, base)]
    lines = now_markdown(rows).splitlines()
    assert lines[0] == "| method | 25 % | 50 % | 75 % | 90 % |"
    assert lines[2] == "| ours | 0.50 | 1.00 | 0.50 | 1.00 |"
    assert lines[3] == "| base | 0.00 | 0.50 | 0.00 | 1.00 |"
    assert now_markdown(rows, (0.25, 0.33)) == ""  # no such fraction scored: no table


def test_report_with_three_sections(tmp_path) -> None:
    sections = []
    for k, name in enumerate(("sim", "real", "held-out")):
        legs = _legs(3 + k)
        tabs = [_table("ours", [[1, 1, 1, 1]] * (3 + k)), _table("base", [[0, 1, 1, 1]] * (3 + k), irrational=False)]
        sections.append((name, legs, tabs))
    summary, files = write_evaluation_report(
        sections, {"sim": 0.5, "real": 0.25, "held-out": 1 / 3}, ["a note"], tmp_path / "out", "cmd"
    )
    assert [f.name for f in files] == ["evaluation.md", "evaluation.csv", "legs.csv", "comparison.csv", "accuracy.png"]
    assert len(summary) == 6
    md = (tmp_path / "out" / "evaluation.md").read_text()
    for name in ("sim", "real", "held-out"):
        assert f"## {name}" in md
    assert md.count("| ours minus | 25 % | 50 % | 75 % | 90 % |") == 3
    assert md.count("| base | +1.00 [+1.00, +1.00] ahead | +0.00 [+0.00, +0.00] not distinguishable |") == 3
    assert md.count("| method | true goal | wrong goal |") == 3
    assert md.count("Top-1 against the goal the worker heads to at that moment") == 3
    with (tmp_path / "out" / "comparison.csv").open() as fh:
        comp = list(csv.DictReader(fh))
    assert len(comp) == 3 * 4 and {r["verdict"] for r in comp} == {"ahead", "not distinguishable"}
    with (tmp_path / "out" / "legs.csv").open() as fh:
        assert sum(1 for _ in csv.DictReader(fh)) == 2 * (3 + 4 + 5)
    assert (tmp_path / "out" / "accuracy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_takes_any_number_of_panels_and_no_bands(tmp_path) -> None:
    tabs = [_table("ours", [[1, 0, 1, 1], [0, 1, 1, 1]]), _table("base", [[0, 0, 1, 1]] * 2, irrational=False)]
    for n in (1, 4):
        path = save_accuracy_plot([(f"p{i}", tabs, 0.5) for i in range(n)], tmp_path / f"acc{n}.png")
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    path = save_accuracy_plot([("p", tabs, None)], tmp_path / "plain.png", band=None)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_summary_shows_when_a_change_of_mind_settles_and_never_when_half_never_do() -> None:
    # legs with one change of mind each (A, then B from 1 s): noticed after 0.5 s in all, settled
    # after 1.0 s, 2.0 s and never (a flickering recogniser)
    poses = np.column_stack([np.arange(6) * 0.5, np.linspace(0.0, 3.0, 6), np.zeros(6), np.zeros(6)])
    legs = [Leg(poses=poses, start=None, label="B", truth=((0.0, "A"), (1.0, "B")), source=f"leg-{i}") for i in range(3)]

    def table(settled):
        return EvaluationTable(
            "ours", FR,
            tuple(dataclasses.replace(_result(i, [1, 1, 1, 1]), delays=(0.5,), settled=(s,)) for i, s in enumerate(settled)),
        )  # fmt: skip

    for settled, want in (((1.0, 2.0, np.inf), "2.0"), ((1.0, np.inf, np.inf), "never")):
        row = summary_row("sim", table(settled), legs)
        assert row["mind_noticed"] == 1.0 and row["mind_delay_s"] == 0.5
        md = summary_markdown([row]).splitlines()
        head = [c.strip() for c in md[0].strip("|").split("|")]
        cells = [c.strip() for c in md[2].strip("|").split("|")]
        assert cells[head.index("mind delay s")] == "0.5" and cells[head.index("mind settled s")] == want
    # results made without the settling delays (older code, other tools): shown as unknown, no error
    bare = EvaluationTable("ours", FR, tuple(dataclasses.replace(_result(i, [1, 1, 1, 1]), delays=(0.5,)) for i in range(3)))
    row = summary_row("sim", bare, legs)
    assert row["mind_delay_s"] == 0.5 and np.isnan(row["mind_settled_s"])
