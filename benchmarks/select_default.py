"""Choose the default estimator's parameters on training data only.

Training data: THÖR exp-1 (scored by leave-one-walk-out cross-validation: the sample
has no person ids, so each goal-to-goal walk is its own fold) and the simulated legs of
the training worlds (``SUITE_WORLDS``, train seeds). The held-out worlds and the
JuPedSim walks are never run here. Each candidate is a set of overrides of the
``default`` preset; the search is coordinate-wise (one parameter at a time, a few
values each, two rounds), every candidate scored on the same legs.

Objective (higher is better), per data set then averaged: mean top-1 at 25, 50, 75 and
90 % observed + share of the second half of each walk in the true goal's state
− 3 x share in a wrong goal's state + share of the starts of wandering noticed (the state
reaches 'irrational' before the wandering ends; data sets without wandering, THÖR, have no
such term) − min(false alarms per hour, 20) / 20 (an alarm an hour costs 0.05; 20 and more
cost 1). Before 18 Dec (third session) the objective had no wandering term and charged
alarms min(fa, 40) / 40: it rewarded a model that rarely says 'irrational' at all (the
default chosen with it noticed 8 % of the training worlds' test-seed wanders).

The baselines get the same treatment (``--what baselines``): each family's parameters
on a grid, scored with the same objective on the same legs, the best kept.

Usage::

    .venv/bin/python benchmarks/select_default.py --thor ../shared/data/thor -o benchmarks/eval/selection.md
    .venv/bin/python benchmarks/select_default.py --what baselines --thor ../shared/data/thor -o benchmarks/eval/selection-baselines.md
    .venv/bin/python benchmarks/select_default.py --what current --thor ../shared/data/thor --param body_radius=0.25
    .venv/bin/python benchmarks/select_default.py --what baselines --only "cost difference, walking distance" \
        --param beta=0.125 --param body_radius=0.2 --thor ../shared/data/thor -o /tmp/cd-body.md
    .venv/bin/python benchmarks/select_default.py --what baselines --only "progress over the last seconds" \
        --only "share of the walking distance covered" --thor ../shared/data/thor -o benchmarks/eval/selection-rules.md
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

import numpy as np
from _overrides import overrides

from aislemind.estimation import PRESETS, Estimator
from aislemind.evaluation import evaluate_legs, evaluate_suite, suite_legs, thor_setup
from aislemind.evaluation._report import change_kinds

SEARCH = {
    "persistence": [0.0, 1.0, 2.0, 4.0],
    "concentration": [2.0, 4.0, 8.0],
    "evidence_length": [0.25, 0.5, 1.0, 2.0],
    "distraction": [0.05, 0.2, 0.4],
    "alpha": [0.2, 0.4, 0.8, 1.6],
    "beta": [0.2, 0.5, 1.0, 2.0],
    "arrival_rate": [0.5, 2.0, 8.0],
    "gamma": [0.1, 0.3, 0.9],
    "delta": [0.5, 1.05, 2.0],
}
FR = (0.25, 0.5, 0.75, 0.9)
# the families on the walking distance walk the default's (with its body; selection-baselines.md
# above its last section was tuned on the point walker)
_BODY = PRESETS["default"].body_radius
BASELINE_GRID = {
    "cost difference, walking distance": (
        "CostDifference", {"distance": "field", "body_radius": _BODY}, {"beta": [0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0]}
    ),
    "cost difference, graph": ("CostDifference", {"distance": "graph"}, {"beta": [0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0]}),
    "cost difference, straight line": ("CostDifference", {"distance": "euclidean"}, {"beta": [0.0625, 0.125, 0.25, 0.5, 1.0, 2.0, 4.0]}),
    "value iteration": ("GridValueIteration", {}, {"beta": [0.25, 0.5, 1.0, 2.0], "cell": [0.25, 0.4]}),
    "progress over the last seconds": ("ProgressRule", {"rule": "recent", "body_radius": _BODY}, {"window": [0.5, 1.0, 1.5, 2.0, 3.0]}),
    "share of the walking distance covered": ("ProgressRule", {"rule": "covered", "body_radius": _BODY}, {}),
}


def leg_scores(tab, legs) -> dict[str, np.ndarray]:
    """Per-leg arrays of what the objective needs (``legs``: the legs ``tab`` scored, in its order)."""
    idx = [tab.fractions.index(f) for f in FR]
    wander = [
        [d for kind, d in zip(change_kinds(leg.truth), r.delays, strict=True) if kind == "wandering"]
        for leg, r in zip(legs, tab.legs, strict=True)
    ]
    acc = np.array([np.asarray(r.correct)[idx] for r in tab.legs])
    true_late = np.array([r.commitment_late.true_goal for r in tab.legs])
    wrong_late = np.array([r.commitment_late.wrong_goal for r in tab.legs])
    alarms = np.array([r.alarms for r in tab.legs], float)
    hours = np.array([r.rational_hours for r in tab.legs], float)
    return {
        "acc": acc,
        "true_late": true_late,
        "wrong_late": wrong_late,
        "alarms": alarms,
        "hours": hours,
        "wander_n": np.array([len(w) for w in wander], float),
        "wander_hit": np.array([np.isfinite(w).sum() for w in wander], float),
    }


def wander_share(s: dict[str, np.ndarray], rows=slice(None)) -> float:
    """Share of the starts of wandering noticed; NaN where the legs have none."""
    n = float(np.sum(s["wander_n"][rows]))
    return float(np.sum(s["wander_hit"][rows]) / n) if n > 0 else float("nan")


def objective(s: dict[str, np.ndarray], rows: np.ndarray | None = None) -> float:
    sel = slice(None) if rows is None else rows
    acc = float(np.nanmean(s["acc"][sel]))
    true_late = float(np.nanmean(s["true_late"][sel]))
    wrong_late = float(np.nanmean(s["wrong_late"][sel]))
    hours = float(np.sum(s["hours"][sel]))
    fa = float(np.sum(s["alarms"][sel]) / hours) if hours > 0 else 0.0
    wander = wander_share(s, sel)
    return acc + true_late - 3.0 * wrong_late + (0.0 if np.isnan(wander) else wander) - min(fa, 20.0) / 20.0


def write_report(path: str | Path, lines: list[str]) -> None:
    """Write a markdown report (its folder made if missing) and print it."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thor", required=True)
    ap.add_argument("-o", "--output", default="benchmarks/eval/selection.md")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", default="benchmarks/eval/.selection-cache.json")
    ap.add_argument(
        "--what",
        choices=("default", "baselines", "current"),
        default="default",
        help="default: search the default's parameters; baselines: tune the baselines; current: score the "
        "default preset as it is (one table row, printed)",
    )
    ap.add_argument("--only", action="append", metavar="FAMILY", help="with --what baselines: tune only this family (repeatable)")
    ap.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="with --what current: score the default with this override; with --what baselines: this value in place of "
        "the parameter's grid, for the families that take it (repeatable)",
    )
    args = ap.parse_args(argv)
    if args.param and args.what == "default":
        ap.error("--param needs --what current or --what baselines")
    if args.what == "baselines":
        return select_baselines(args, argv)
    if args.what == "current":
        return score_current(args)

    t_legs, graph_for, _, _ = thor_setup(args.thor)
    s_legs = suite_legs(split="train")
    cache_path = Path(args.cache)
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}

    def run(over: dict[str, float]) -> dict[str, dict[str, np.ndarray]]:
        # a value the preset has already is no override: the same candidate, run once
        over = {k: v for k, v in over.items() if v != getattr(PRESETS["default"], k)}
        key = json.dumps(over, sort_keys=True)
        if key in cache:
            return {k: {n: np.array(v) for n, v in d.items()} for k, d in cache[key].items()}
        p = PRESETS["default"].replace(**over)
        fac = functools.partial(Estimator, params=p)
        t0 = time.perf_counter()
        thor = evaluate_legs(fac, t_legs, graph_for(p.node_spacing), workers=args.workers)
        sim = evaluate_suite(fac, s_legs, node_spacing=p.node_spacing, workers=args.workers)
        out = {"thor": leg_scores(thor, t_legs), "sim": leg_scores(sim, s_legs)}
        cache[key] = {k: {n: v.tolist() for n, v in d.items()} for k, d in out.items()}
        cache_path.parent.mkdir(parents=True, exist_ok=True)
        cache_path.write_text(json.dumps(cache))
        print(f"{key}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        return out

    def score(res) -> float:
        return 0.5 * (objective(res["thor"]) + objective(res["sim"]))

    best: dict[str, float] = {}
    rows = []
    best_res = run(best)
    rows.append((dict(best), best_res))
    for _ in range(args.rounds):
        for name, values in SEARCH.items():
            results = []
            for v in values:
                over = {**best, name: v}
                res = run(over)
                rows.append((over, res))
                results.append((score(res), v))
            top = max(results)[1]
            best = {**best, name: top} if top != getattr(PRESETS["default"], name) else {k: x for k, x in best.items() if k != name}
    # leave-one-walk-out on THÖR: for each walk, the candidate best on the other walks
    cands = {json.dumps(o, sort_keys=True): r for o, r in rows}
    n = len(t_legs)
    cv_acc, cv_true, cv_wrong = [], [], []
    for i in range(n):
        others = np.array([j for j in range(n) if j != i])
        pick = max(cands, key=lambda k: 0.5 * (objective(cands[k]["thor"], others) + objective(cands[k]["sim"])))
        s = cands[pick]["thor"]
        cv_acc.append(s["acc"][i])
        cv_true.append(s["true_late"][i])
        cv_wrong.append(s["wrong_late"][i])
    cv_acc = np.nanmean(np.array(cv_acc), axis=0)
    lines = [
        "# Choosing the default on training data",
        "",
        f"Produced by `{' '.join(['.venv/bin/python', 'benchmarks/select_default.py', *(argv or sys.argv[1:])])}`.",
        "",
        "Candidates: the `default` preset with the overrides listed. Objective: see the script's docstring.",
        "THÖR: 43 walks of exp-1; sim: the training worlds' train split.",
        "",
        "| overrides | objective | THÖR top-1 @25/50/75/90 | THÖR true/wrong late | sim top-1 @25/50/75/90 | sim true/wrong late | sim false alarms/h | sim wanders noticed |",
        "|---|---:|---|---|---|---|---:|---:|",
    ]
    seen = set()
    for over, res in rows:
        key = json.dumps(over, sort_keys=True)
        if key in seen:
            continue
        seen.add(key)
        th, sm = res["thor"], res["sim"]
        fa = float(np.sum(sm["alarms"]) / max(np.sum(sm["hours"]), 1e-9))
        lines.append(
            f"| {key} | {score(res):.3f} | {' / '.join(f'{x:.2f}' for x in np.nanmean(th['acc'], axis=0))} | "
            f"{np.nanmean(th['true_late']):.2f} / {np.nanmean(th['wrong_late']):.2f} | "
            f"{' / '.join(f'{x:.2f}' for x in np.nanmean(sm['acc'], axis=0))} | "
            f"{np.nanmean(sm['true_late']):.2f} / {np.nanmean(sm['wrong_late']):.2f} | {fa:.1f} | {wander_share(sm):.2f} |"
        )
    lines += [
        "",
        f"**Chosen:** {json.dumps(best, sort_keys=True)} (overrides of the preset this ran against).",
        "",
        "THÖR leave-one-walk-out (each walk scored with the candidate that is best on the other walks and the sim "
        f"training legs): top-1 @25/50/75/90 = {' / '.join(f'{x:.2f}' for x in cv_acc)}, "
        f"true-goal share late {np.nanmean(cv_true):.2f}, wrong-goal share late {np.nanmean(cv_wrong):.2f}.",
        "",
    ]
    write_report(args.output, lines)
    return 0


def score_current(args) -> int:
    """Score the current default preset (with any ``--param`` overrides) on the training data:
    one row of the selection table."""
    over = overrides(args.param)
    p = PRESETS["default"].replace(**over)
    fac = functools.partial(Estimator, params=p)
    t_legs, graph_for, _, _ = thor_setup(args.thor)
    s_legs = suite_legs(split="train")
    thor = leg_scores(evaluate_legs(fac, t_legs, graph_for(p.node_spacing), workers=args.workers), t_legs)
    sim = leg_scores(evaluate_suite(fac, s_legs, node_spacing=p.node_spacing, workers=args.workers), s_legs)
    fa = float(np.sum(sim["alarms"]) / max(np.sum(sim["hours"]), 1e-9))
    name = "current default" + "".join(f", {k}={v}" for k, v in over.items())
    print(
        f"| {name} | {0.5 * (objective(thor) + objective(sim)):.3f} | "
        f"{' / '.join(f'{x:.2f}' for x in np.nanmean(thor['acc'], axis=0))} | "
        f"{np.nanmean(thor['true_late']):.2f} / {np.nanmean(thor['wrong_late']):.2f} | "
        f"{' / '.join(f'{x:.2f}' for x in np.nanmean(sim['acc'], axis=0))} | "
        f"{np.nanmean(sim['true_late']):.2f} / {np.nanmean(sim['wrong_late']):.2f} | {fa:.1f} | {wander_share(sim):.2f} |"
    )
    print(f"objective per data set: THÖR {objective(thor):.3f}, sim {objective(sim):.3f}")
    return 0


def select_baselines(args, argv) -> int:
    import inspect
    import itertools

    from aislemind.evaluation import _baselines

    t_legs, graph_for, _, _ = thor_setup(args.thor)
    s_legs = suite_legs(split="train")
    lines = [
        "# Tuning the baselines on training data",
        "",
        f"Produced by `{' '.join(['.venv/bin/python', 'benchmarks/select_default.py', *(argv or sys.argv[1:])])}`.",
        "Same legs and objective as the default's selection (`selection.md`).",
        "",
        "| method | parameters | objective | THÖR top-1 @25/50/75/90 | sim top-1 @25/50/75/90 |",
        "|---|---|---:|---|---|",
    ]
    chosen = []
    extra = overrides(args.param)
    families = {}
    for name, (cls, fixed, grid) in BASELINE_GRID.items():
        if args.only and name not in args.only:
            continue
        # a --param takes its parameter out of the grid; a family that does not take it is
        # skipped (an error when --only names it)
        takes = inspect.signature(getattr(_baselines, cls)).parameters
        unknown = [k for k in extra if k not in takes]
        if unknown and args.only:
            raise SystemExit(f"--param {unknown[0]}: {cls} ({name}) takes no such parameter")
        if not unknown:
            families[name] = (cls, fixed, grid)
    if extra and not families:
        raise SystemExit("no baseline family takes " + ", ".join(f"--param {k}" for k in extra))
    for name, (cls, fixed, grid) in families.items():
        fixed = {**fixed, **extra}
        grid = {k: v for k, v in grid.items() if k not in extra}
        best = None
        for values in itertools.product(*grid.values()):
            kw = {**fixed, **dict(zip(grid, values))}
            fac = functools.partial(getattr(_baselines, cls), **kw)
            t0 = time.perf_counter()
            thor = leg_scores(evaluate_legs(fac, t_legs, graph_for(1.0), workers=args.workers), t_legs)
            sim = leg_scores(evaluate_suite(fac, s_legs, node_spacing=1.0, workers=args.workers), s_legs)
            sc = 0.5 * (objective(thor) + objective(sim))
            print(f"{name} {kw}: {sc:.3f} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
            lines.append(
                f"| {name} | {kw} | {sc:.3f} | {' / '.join(f'{x:.2f}' for x in np.nanmean(thor['acc'], axis=0))} | "
                f"{' / '.join(f'{x:.2f}' for x in np.nanmean(sim['acc'], axis=0))} |"
            )
            if best is None or sc > best[0]:
                best = (sc, kw)
        chosen.append(f"- {name}: {best[1]} (objective {best[0]:.3f})")
    lines += ["", "**Chosen:**", "", *chosen, ""]
    write_report(args.output, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
