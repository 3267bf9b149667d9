"""What the unknown state's emission does to commitment, on the training data only.

The default's unknown state emits the even mixture of the two best goals' likelihood ratios
(``aislemind.estimation._estimator._unknown_loglik``: the walker heads for one of them,
undecided which). Two alternatives, put in its place for the run:

- ``all``: the even mixture of every active goal (undecided among all of them);
- ``belief``: the mixture weighted by the goal states' current belief, half of it spread
  evenly (so that a goal the belief has dropped can still be the one).

Each is scored as ``select_default.py`` scores a candidate (THÖR exp-1's 43 walks, the
training worlds' train split), with the same objective, and against the default leg by leg:
paired bootstrap 95 % intervals (2000 resamples of the legs, seed 0) on top-1 at 50 %
observed and on the second halves' true-goal and wrong-goal shares. Held-out data is never
run here.

Usage::

    .venv/bin/python benchmarks/unknown_mixture.py --thor ../shared/data/thor -o benchmarks/eval/unknown-mixture.md
"""

from __future__ import annotations

import argparse
import functools
import math
import sys

import numpy as np
from select_default import FR, leg_scores, objective, wander_share, write_report

from aislemind.estimation import PRESETS, Estimator, _estimator
from aislemind.evaluation import evaluate_legs, evaluate_suite, paired_bootstrap, suite_legs, thor_setup, verdict

_TWO = _estimator._unknown_loglik


def _all_goals(sample: np.ndarray) -> float:
    g = len(sample)
    return float(np.logaddexp.reduce(sample) - math.log(g)) if g else 0.0


def _belief(est_holder: list, sample: np.ndarray) -> float:
    g = len(sample)
    if g == 0:
        return 0.0
    hmm = est_holder[0]._hmm
    pr = hmm.probabilities[:g] if hmm is not None else np.zeros(g)
    w = pr / pr.sum() if pr.sum() > 0 else np.full(g, 1.0 / g)
    w = 0.5 * w + 0.5 / g
    return float(np.log(np.sum(w * np.exp(sample - sample.max()))) + sample.max())


class _BeliefEstimator(Estimator):
    """The default with the belief-weighted unknown emission (for this comparison only)."""

    def _observe_rational(self, t, dt, v):  # noqa: ANN001, ANN202
        holder = [self]
        saved = _estimator._unknown_loglik
        _estimator._unknown_loglik = functools.partial(_belief, holder)
        try:
            return super()._observe_rational(t, dt, v)
        finally:
            _estimator._unknown_loglik = saved


def _score(variant: str, thor_dir: str) -> dict[str, dict[str, np.ndarray]]:
    p = PRESETS["default"]
    cls = _BeliefEstimator if variant == "belief" else Estimator
    _estimator._unknown_loglik = _all_goals if variant == "all" else _TWO
    try:
        fac = functools.partial(cls, params=p)
        t_legs, graph_for, _, _ = thor_setup(thor_dir)
        s_legs = suite_legs(split="train")
        # in this process: the replaced emission does not reach worker processes
        thor = leg_scores(evaluate_legs(fac, t_legs, graph_for(p.node_spacing), workers=1), t_legs)
        sim = leg_scores(evaluate_suite(fac, s_legs, node_spacing=p.node_spacing, workers=1), s_legs)
    finally:
        _estimator._unknown_loglik = _TWO
    return {"thor": thor, "sim": sim}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thor", required=True)
    ap.add_argument("-o", "--output", default="benchmarks/eval/unknown-mixture.md")
    args = ap.parse_args(argv)
    res = {v: _score(v, args.thor) for v in ("two", "all", "belief")}
    i50 = FR.index(0.5)
    lines = [
        "# The unknown state's emission: two best goals (default), all goals, belief-weighted",
        "",
        f"Produced by `{' '.join(['.venv/bin/python', 'benchmarks/unknown_mixture.py', *(argv or sys.argv[1:])])}`. "
        "Training data only; method: see the script's docstring.",
        "",
        "| unknown emits | data | objective | top-1 @25/50/75/90 | true / wrong late | false alarms/h | wanders noticed |",
        "|---|---|---:|---|---|---:|---:|",
    ]
    for v, r in res.items():
        for data in ("thor", "sim"):
            s = r[data]
            fa = float(np.sum(s["alarms"]) / max(np.sum(s["hours"]), 1e-9))
            lines.append(
                f"| {v} | {data} | {objective(s):.3f} | {' / '.join(f'{x:.2f}' for x in np.nanmean(s['acc'], axis=0))} | "
                f"{np.nanmean(s['true_late']):.2f} / {np.nanmean(s['wrong_late']):.2f} | {fa:.1f} | {wander_share(s):.2f} |"
            )
    lines += [
        "",
        "Each alternative minus the default (two best goals), leg by leg, THÖR and the training worlds' legs together:",
        "",
        "| alternative | top-1 @50 % | true goal share late | wrong goal share late |",
        "|---|---|---|---|",
    ]
    for v in ("all", "belief"):
        cells = []
        for key, col in (("acc", i50), ("true_late", None), ("wrong_late", None)):
            a = np.concatenate([res[v][d][key] if col is None else res[v][d][key][:, col] for d in ("thor", "sim")])
            b = np.concatenate([res["two"][d][key] if col is None else res["two"][d][key][:, col] for d in ("thor", "sim")])
            m, lo, hi = paired_bootstrap(a, b)
            word = {"ahead": "higher", "behind": "lower"}.get(verdict(lo, hi), verdict(lo, hi))  # a share: higher, not better
            cells.append(f"{m:+.3f} [{lo:+.3f}, {hi:+.3f}] {word}")
        lines.append(f"| {v} | {' | '.join(cells)} |")
    write_report(args.output, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
