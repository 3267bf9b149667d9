"""Reports of an evaluation: summary rows, comparisons with paired bootstrap intervals,
commitment shares, markdown and CSV files, and the accuracy plot."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InputError
from ._leg import Leg
from ._run import EvaluationTable

__all__ = [
    "COMPARE_AT",
    "breakdown_markdown",
    "change_kinds",
    "commitment_markdown",
    "comparison_markdown",
    "comparison_rows",
    "delays_by_kind",
    "leg_rows",
    "now_markdown",
    "summary_markdown",
    "summary_row",
    "write_evaluation_report",
]


def change_kinds(truth: Sequence[tuple[float, str]]) -> list[str]:
    """The kind of every truth change, aligned with :func:`detection_delays`.

    ``'mind'``: from one goal to another (a change of mind); ``'wandering'``: into
    'irrational'; ``'other'``: standing still, resuming after a pause or wandering.
    """
    special = ("unknown", "irrational")
    out = []
    for (_, a), (_, b) in zip(truth[:-1], truth[1:], strict=False):
        if a == b:
            continue
        if b == "irrational":
            out.append("wandering")
        elif a not in special and b not in special:
            out.append("mind")
        else:
            out.append("other")
    return out


def delays_by_kind(table: EvaluationTable, legs: Sequence[Leg], *, settled: bool = False) -> dict[str, list[float]]:
    """Detection delays of a table's legs (in the order of ``legs``) split by :func:`change_kinds`; NaN: missed.
    ``settled``: the settling delays instead (``LegResult.settled``; ``inf``: never settled;
    NaN for a result made without them)."""
    out: dict[str, list[float]] = {"mind": [], "wandering": [], "other": []}
    for leg, r in zip(legs, table.legs, strict=True):
        values = r.delays
        if settled:
            values = r.settled if len(r.settled) == len(r.delays) else (float("nan"),) * len(r.delays)
        for kind, d in zip(change_kinds(leg.truth), values, strict=True):
            out[kind].append(float(d))
    return out


def summary_row(dataset: str, table: EvaluationTable, legs: Sequence[Leg]) -> dict[str, Any]:
    """One flat row of scores: accuracy at each fraction, convergence, detection, alarms, unknown, speed.

    Then ``irrational_state`` (whether the method has one; without it the alarm rate and
    the irrational shares are NaN), top-1 against the goal of the moment (``now@10`` ...)
    and the commitment aggregates of :meth:`EvaluationTable.summary` (``commit_*``,
    ``late_commit_*``, ``committed``, ``commit_s``, ``commit_at``).
    """
    row: dict[str, Any] = {"dataset": dataset, "method": table.name, "legs": len(table.legs)}
    s = table.summary()
    row.update({k: v for k, v in s.items() if k.startswith("acc@")})
    row.update(converged=table.converged, conv_at=table.median_convergence)
    for kind, d in delays_by_kind(table, legs).items():
        if kind == "other":
            continue
        a = np.asarray(d, float)
        row[f"{kind}_changes"] = int(a.size)
        row[f"{kind}_noticed"] = float(np.isfinite(a).mean()) if a.size else float("nan")
        row[f"{kind}_delay_s"] = float(np.median(a[np.isfinite(a)])) if np.isfinite(a).any() else float("nan")
    mind = np.asarray(delays_by_kind(table, legs, settled=True)["mind"], float)
    # the median with the changes never settled on counted as infinitely late (inf when they are half or more)
    row["mind_settled_s"] = float(np.median(mind)) if mind.size else float("nan")
    row.update(
        false_alarms_per_h=table.false_alarms_per_hour,
        unknown_share=table.unknown_share,
        ms_per_update=table.ms_per_update,
        failed=table.failed,
    )
    row["irrational_state"] = table.has_irrational
    row.update({k: v for k, v in s.items() if k.startswith("now@")})
    row.update({k: v for k, v in s.items() if "commit" in k})
    return row


def leg_rows(dataset: str, table: EvaluationTable, legs: Sequence[Leg]) -> list[dict[str, Any]]:
    """One row per leg: where it came from and its scores."""
    rows = []
    for leg, r in zip(legs, table.legs, strict=True):
        row: dict[str, Any] = {
            "dataset": dataset,
            "method": table.name,
            "source": r.source,
            "world": leg.meta.get("world", ""),
            "behaviour": leg.meta.get("behaviour", ""),
            "label": r.label,
            "duration_s": round(leg.duration, 2),
        }
        row.update({f"acc@{round(100 * f)}": float(c) for f, c in zip(table.fractions, r.correct, strict=True)})
        row.update(
            convergence=r.convergence,
            unknown_share=r.unknown_share,
            alarms=r.alarms,
            delays_s=" ".join(f"{d:.2f}" for d in r.delays),
            settled_s=" ".join(f"{d:.2f}" for d in r.settled),
            error=r.error or "",
        )
        if len(r.correct_now) == len(table.fractions):
            row.update({f"now@{round(100 * f)}": float(c) for f, c in zip(table.fractions, r.correct_now, strict=True)})
        for prefix, c in (("commit_", r.commitment), ("late_commit_", r.commitment_late)):
            row.update(
                {prefix + k: v for k, v in zip(("true", "wrong", "unknown", "irrational"), c.as_tuple(), strict=True)}
            )
        row.update(commit_s=r.time_to_commit, commit_at=r.commit_fraction)
        rows.append(row)
    return rows


def _fmt(v: Any, digits: int = 2) -> str:
    if isinstance(v, float):
        return "–" if not np.isfinite(v) else f"{v:.{digits}f}"
    return str(v)


def summary_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """A markdown table of one data set's summary rows, one method per row.

    Parameters
    ----------
    rows : sequence of dict
        :func:`summary_row` rows of one data set (as :func:`write_evaluation_report` returns
        them), the first method first.

    Returns
    -------
    str
        The table (top-1 at every fraction observed, convergence, changes of mind and
        wandering noticed with their median delays in seconds, false alarms per hour of
        rational walking -- "n/a" for a method without an irrational state --, the share of
        time in *unknown*, milliseconds per warm update, failed legs); "" without rows.
    """
    if not rows:
        return ""
    acc = [k for k in rows[0] if k.startswith("acc@")]
    head = ["method", "legs", *(k[4:] + " %" for k in acc), "converged", "conv. at"]
    head += ["mind noticed", "mind delay s", "mind settled s", "wander noticed", "wander delay s", "false alarms/h", "unknown"]
    head += ["ms/update", "failed"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for r in rows:
        cells = [r["method"], str(r["legs"]), *(_fmt(r[k]) for k in acc), _fmt(r["converged"]), _fmt(r["conv_at"])]
        for kind in ("mind", "wandering"):
            if r.get(f"{kind}_changes", 0):
                cells += [_fmt(r[f"{kind}_noticed"]), _fmt(r[f"{kind}_delay_s"], 1)]
                if kind == "mind":
                    settled = r.get("mind_settled_s", float("nan"))
                    cells.append("never" if settled == np.inf else _fmt(settled, 1))
            else:
                cells += ["n/a", "n/a", "n/a"] if kind == "mind" else ["n/a", "n/a"]
        cells += [
            _fmt(r["false_alarms_per_h"], 1) if r.get("irrational_state", True) else "n/a",
            _fmt(r["unknown_share"]),
            _fmt(r["ms_per_update"]),
            str(r["failed"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def now_markdown(rows: Sequence[dict[str, Any]], fractions: Sequence[float] = (0.25, 0.5, 0.75, 0.9)) -> str:
    """Top-1 against the goal the worker heads to at that moment (``now@…`` of the
    :func:`summary_row` rows) at ``fractions`` observed; "–" where no leg heads to a goal then."""
    keys = [f"now@{round(100 * f)}" for f in fractions]
    if not rows or any(k not in rows[0] for k in keys):
        return ""
    head = ["method", *(f"{round(100 * f)} %" for f in fractions)]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * len(keys)) + "|"]
    lines += ["| " + " | ".join([r["method"], *(_fmt(float(r[k])) for k in keys)]) + " |" for r in rows]
    return "\n".join(lines)


def breakdown_markdown(tables: Sequence[EvaluationTable], legs: Sequence[Leg], key: str, fraction: float = 0.5) -> str:
    """Top-1 accuracy at one fraction observed per ``leg.meta[key]`` value (columns) and method (rows)."""
    if not tables:
        return ""
    k = int(np.argmin(np.abs(np.asarray(tables[0].fractions) - fraction)))
    values = list(dict.fromkeys(str(leg.meta.get(key, "")) for leg in legs))
    head = ["method", *(f"{v} ({sum(str(leg.meta.get(key, '')) == v for leg in legs)})" for v in values)]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * len(values)) + "|"]
    for tab in tables:
        cells = [tab.name]
        for v in values:
            c = [r.correct[k] for leg, r in zip(legs, tab.legs, strict=True) if str(leg.meta.get(key, "")) == v]
            cells.append(_fmt(float(np.mean(c))) if c else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Fractions observed at which the report compares methods.
COMPARE_AT: tuple[float, ...] = (0.25, 0.5, 0.75, 0.9)


def _fraction_index(fractions: Sequence[float], f: float) -> int | None:
    k = int(np.argmin(np.abs(np.asarray(fractions, float) - f))) if len(fractions) else -1
    return k if k >= 0 and abs(fractions[k] - f) < 1e-9 else None


def comparison_rows(
    dataset: str,
    tables: Sequence[EvaluationTable],
    fractions: Sequence[float] = COMPARE_AT,
    *,
    n: int = 2000,
    seed: int = 0,
    ci: float = 0.95,
) -> list[dict[str, Any]]:
    """The first table's method against every other: paired bootstrap of top-1 per fraction.

    For each other method and each fraction observed (one of the tables' fractions; others
    are skipped) the per-leg top-1 credits against the final label are paired leg by leg:
    ``diff`` is the mean of (first - other), ``lo`` / ``hi`` its percentile bootstrap
    interval (:func:`~aislemind.evaluation._stats.paired_bootstrap`, legs resampled) and
    ``verdict`` says whether the first method is ``'ahead'``, ``'behind'`` or ``'not
    distinguishable'`` (the interval includes 0).

    Raises
    ------
    ValueError
        When the tables were not made on the same legs in the same order.
    """
    from ._stats import paired_bootstrap, verdict

    if len(tables) < 2:
        return []
    ref = tables[0]
    rows = []
    for tab in tables[1:]:
        if [r.source for r in tab.legs] != [r.source for r in ref.legs]:
            raise InputError(f"{tab.name!r} and {ref.name!r} were not run on the same legs; they cannot be paired")
        for f in fractions:
            i, j = _fraction_index(ref.fractions, f), _fraction_index(tab.fractions, f)
            if i is None or j is None:
                continue
            a = np.array([r.correct[i] for r in ref.legs], float)
            b = np.array([r.correct[j] for r in tab.legs], float)
            diff, lo, hi = paired_bootstrap(a, b, n=n, seed=seed, ci=ci)
            rows.append(
                {
                    "dataset": dataset,
                    "reference": ref.name,
                    "method": tab.name,
                    "fraction": float(f),
                    "legs": int(np.sum(np.isfinite(a) & np.isfinite(b))),
                    "reference_acc": float(np.nanmean(a)) if a.size else float("nan"),
                    "method_acc": float(np.nanmean(b)) if b.size else float("nan"),
                    "diff": diff,
                    "lo": lo,
                    "hi": hi,
                    "verdict": verdict(lo, hi),
                }
            )
    return rows


def comparison_markdown(rows: Sequence[dict[str, Any]], *, digits: int = 2) -> str:
    """A markdown table of :func:`comparison_rows` rows: one row per method, one column per fraction.

    Each cell: the reference's top-1 minus the method's, the interval, and the verdict
    for the reference.
    """
    if not rows:
        return ""
    fr = list(dict.fromkeys(r["fraction"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cell = {(r["method"], r["fraction"]): r for r in rows}
    head = [f"{rows[0]['reference']} minus", *(f"{round(100 * f)} %" for f in fr)]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * len(fr)) + "|"]
    for m in methods:
        cells = [m]
        for f in fr:
            r = cell.get((m, f))
            if r is None or not np.isfinite(r["diff"]):
                cells.append("n/a")
            else:
                cells.append(f"{r['diff']:+.{digits}f} [{r['lo']:+.{digits}f}, {r['hi']:+.{digits}f}] {r['verdict']}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt_share(v: float, digits: int = 2) -> str:
    return "n/a" if not np.isfinite(v) else f"{v:.{digits}f}"


def _fmt_late(v: float, digits: int) -> str:
    if np.isnan(v):
        return "–"
    return "never" if np.isinf(v) else f"{v:.{digits}f}"


def commitment_markdown(tables: Sequence[EvaluationTable], *, digits: int = 2) -> str:
    """Shares of time by the most likely state, whole legs and second halves, and the time to commit.

    One row per method: the mean over legs of the share of time whose state is the true
    goal of the moment, a wrong goal, unknown, irrational (n/a: the method has no such
    state), the same over each leg's second half, the share of legs that commit to the
    final goal for good, and the median time to commit in seconds and as a fraction of
    the leg ("never" when at least half of the legs never commit).
    """
    if not tables:
        return ""
    head = ["method", "true goal", "wrong goal", "unknown", "irrational"]
    head += ["2nd half: true", "wrong", "unknown", "irrational", "committed", "commit s", "commit at"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for tab in tables:
        cells = [tab.name]
        cells += [_fmt_share(v, digits) for v in tab.commitment.as_tuple()]
        cells += [_fmt_share(v, digits) for v in tab.commitment_late.as_tuple()]
        cells += [
            _fmt(tab.committed, digits),
            _fmt_late(tab.median_time_to_commit, 1),
            _fmt_late(tab.median_commit_fraction, digits),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)




def write_evaluation_report(
    sections: Sequence[tuple[str, Sequence[Leg], Sequence[EvaluationTable]]],
    chance: dict[str, float],
    notes: Sequence[str],
    output: Path,
    command: str,
) -> tuple[list[dict[str, Any]], list[Path]]:
    """Write ``evaluation.md``, ``evaluation.csv``, ``legs.csv``, ``comparison.csv`` and the accuracy plot to ``output``.

    Per section the markdown has the summary table (:func:`summary_markdown`), the first
    method against every other at 25/50/75/90 % observed with paired bootstrap intervals
    (:func:`comparison_markdown`), the commitment table (:func:`commitment_markdown`)
    and, for suite legs, accuracy by behaviour and warehouse.

    Parameters
    ----------
    sections : sequence of (name, legs, tables)
        One data set each (e.g. the simulated split, THÖR), any number of them, with one
        table per method, all on the legs in the order given; the first table is the
        reference of the comparison.
    chance : dict
        Chance-level top-1 accuracy of each section, drawn in the plot.
    notes : sequence of str
        Listed at the end of the markdown report.
    command : str
        The command that produced the report, quoted at its top.

    Returns
    -------
    summary : list of dict
        One row per (section, method), as in ``evaluation.csv``.
    files : list of Path
        The files written.
    """
    import csv

    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    summary = [summary_row(name, tab, lg) for name, lg, tabs in sections for tab in tabs]
    per_leg = [row for name, lg, tabs in sections for tab in tabs for row in leg_rows(name, tab, lg)]
    compared = {name: comparison_rows(name, tabs) for name, lg, tabs in sections}
    comparisons = [row for rows in compared.values() for row in rows]
    csvs = [(output / "evaluation.csv", summary), (output / "legs.csv", per_leg)]
    if comparisons:
        csvs.append((output / "comparison.csv", comparisons))
    for path, rows in csvs:
        if not rows:
            continue
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    plot_path = _save_accuracy_plot(
        [(f"{name}, {len(lg)} legs", tabs, chance[name]) for name, lg, tabs in sections], output / "accuracy.png"
    )
    md = [
        "# Goal recognition: aislemind against the paper's model and the baselines",
        "",
        f"Produced by `{command}`. Plot: `accuracy.png`; every number: `evaluation.csv`, per leg: `legs.csv`.",
        "",
        "Columns 10 % ... 90 %: mean top-1 credit when that fraction of each leg's duration has been",
        "observed (1 when the true final goal alone has the largest goal probability, 1/k when tied",
        "with k-1 others, 0 before any estimate). *converged*: share of legs right at the end and from",
        "some point on; *conv. at*: median fraction after which the answer stays right. *mind*: changes",
        "of mind (truth goes from one goal to another), *wander*: starts of wandering (truth becomes",
        "irrational); *noticed*: share whose new state the recogniser's state reached before the",
        "next change, *delay*: median seconds until then (noticed ones only); *mind settled*: median",
        "seconds until the state is the new goal and stays so until the next change or the end (a",
        "change never settled on counts as infinitely late: *never* when that is half of them or",
        "more; a recogniser that flickers among goals notices early and settles late). *false alarms/h*:",
        "entries into 'irrational' while the truth is a goal, per hour of such time (n/a: the method",
        "has no irrational state and cannot raise one). *unknown*: mean share of time in the unknown",
        "state (baselines: top two goals within 0.05). *ms/update*: mean wall time of one warm update",
        "(the first update of every leg, which carries one-off work such as compilation, is not timed).",
        "*failed*: legs where an update raised (scored on the estimates before). Baselines have no",
        "irrational state: they never notice wandering.",
        "",
        "*Comparison*: the first method's top-1 minus each other method's at 25/50/75/90 % observed,",
        "mean over the legs with a 95 % paired bootstrap interval (2000 resamples of the legs, seed 0):",
        "*ahead* / *behind* when the interval excludes 0, else *not distinguishable*.",
        "",
        "*Commitment*: share of time (each estimate holds until the next, from the first estimate to",
        "the end of the leg) in which the most likely state is the goal the worker heads to at that",
        "moment (*true goal*), another goal (*wrong goal*, also any goal while the worker stands or",
        "wanders), *unknown* or *irrational* (n/a without that state); the same over the second half",
        "of each leg; *committed*: share of legs whose state is the final goal from some estimate to",
        "the end; *commit s* / *commit at*: median seconds / fraction of the leg until then (legs",
        "that never commit count as infinitely late: *never* when that is half of them or more).",
        "The accuracy plot shades a 95 % bootstrap interval over legs around each line.",
        "",
    ]
    for name, lg, tabs in sections:
        rows = [r for r in summary if r["dataset"] == name]
        md += [f"## {name}", "", _legs_line(lg), "", summary_markdown(rows), ""]
        if compared[name]:
            md += [
                f"Top-1 of {tabs[0].name} minus each method's, 95 % paired bootstrap interval over legs:",
                "",
                comparison_markdown(compared[name]),
                "",
            ]
        now = now_markdown(rows)
        if now:
            md += [
                "Top-1 against the goal the worker heads to at that moment (the truth of the moment, not the",
                "leg's final goal; legs whose worker heads to no goal then, wandering or standing, left out):",
                "",
                now,
                "",
            ]
        if tabs:
            md += [
                "Commitment (shares of time by most likely state; time to commit):",
                "",
                commitment_markdown(tabs),
                "",
            ]
        if lg and "behaviour" in lg[0].meta:
            md += [
                "Top-1 accuracy at 50 % observed, by behaviour (legs):",
                "",
                breakdown_markdown(tabs, lg, "behaviour"),
                "",
            ]
            md += [
                "Top-1 accuracy at 50 % observed, by warehouse (legs):",
                "",
                breakdown_markdown(tabs, lg, "world"),
                "",
            ]
        failures = [(t.name, r.source, r.error) for t in tabs for r in t.legs if r.error]
        if failures:
            md += ["Updates that raised (the leg stops there and keeps its last estimate):", ""]
            md += [f"- {m}, {src}: {e}" for m, src, e in failures[:30]]
            if len(failures) > 30:
                md.append(f"- ... and {len(failures) - 30} more (see legs.csv)")
            md.append("")
    if notes:
        md += ["Notes:", "", *[f"- {n}" for n in notes], ""]
    (output / "evaluation.md").write_text("\n".join(md))
    files = [output / "evaluation.md", *(path for path, rows in csvs if rows), Path(plot_path)]
    return summary, files


def _legs_line(legs: Sequence[Leg]) -> str:
    if not legs:
        return "No legs."
    n = sum(len(leg.poses) for leg in legs)
    dur = sum(leg.duration for leg in legs) / len(legs)
    rate = n / max(sum(leg.duration for leg in legs), 1e-9)
    return f"**Legs:** {len(legs)}, {n} poses (about {rate:.1f} Hz), mean {dur:.1f} s and {sum(leg.length for leg in legs) / len(legs):.1f} m."


def _save_accuracy_plot(*args: Any, **kwargs: Any) -> Any:
    from ..viz import save_accuracy_plot

    return save_accuracy_plot(*args, **kwargs)
