"""JuPedSim walks in the training worlds: the default against the baselines, by behaviour.

Training data (the worlds of ``SUITE_WORLDS``; the held-out worlds are not run here), so a
change to how robots count can be judged before the held-out evaluation: 20 seeds of
``blocked`` (a parked robot closes the agent's shortest way; seeds whose draws find no way
to close are left out) and 4 of each other behaviour, per world. Top-1 at 25 / 50 / 75 /
90 % observed, the true and wrong goal's shares of the second halves, false alarms.

Usage::

    .venv/bin/python benchmarks/jps_training_check.py            # about 5 minutes on 2 cores
    .venv/bin/python benchmarks/jps_training_check.py --default-only --param alpha=0.4   # a variant
"""

from __future__ import annotations

import argparse
import functools

import numpy as np
from _overrides import default_with

from aislemind.estimation import Estimator
from aislemind.evaluation import evaluate_suite, jupedsim_legs
from aislemind.evaluation._baselines import CostDifference, ProgressRule
from aislemind.evaluation._suite import SUITE_WORLDS, TUNED_BASELINES

FR = (0.25, 0.5, 0.75, 0.9)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override a parameter of the default (repeatable)")
    ap.add_argument("--default-only", action="store_true", help="score only the default (with --param: the variant)")
    args = ap.parse_args(argv)
    params = default_with(args.param)
    legs = [leg for w in SUITE_WORLDS for leg in jupedsim_legs(w, range(20), behaviours=("blocked",))]
    legs += [leg for w in SUITE_WORLDS for leg in jupedsim_legs(w, range(4), behaviours=("plain", "change-of-mind", "detour"))]
    label = "aislemind (default" + "".join(f", {a}" for a in args.param) + ")"
    methods = {
        label: functools.partial(Estimator, params=params),
        "cost difference, walking distance": functools.partial(CostDifference, distance="field", beta=TUNED_BASELINES["field"], body_radius=params.body_radius),
        "rule: recent progress": functools.partial(ProgressRule, rule="recent", window=TUNED_BASELINES["recent_window"], body_radius=params.body_radius),
    }
    if args.default_only:
        methods = {label: methods[label]}
    beh = np.array([leg.meta["behaviour"] for leg in legs])
    print(f"{len(legs)} JuPedSim legs in {', '.join(SUITE_WORLDS)}")
    print("| method | behaviour | legs | top-1 @25/50/75/90 | true / wrong late | false alarms |")
    print("|---|---|---:|---|---|---:|")
    for name, fac in methods.items():
        tab = evaluate_suite(fac, legs, node_spacing=1.0, workers=args.workers, progress=False)
        fr = list(tab.fractions)
        acc = np.array([r.correct for r in tab.legs])
        tl = np.array([r.commitment_late.true_goal for r in tab.legs])
        wl = np.array([r.commitment_late.wrong_goal for r in tab.legs])
        for b in sorted(set(beh)):
            m = beh == b
            tops = " / ".join(f"{acc[m, fr.index(f)].mean():.2f}" for f in FR)
            alarms = sum(r.alarms for r, k in zip(tab.legs, m) if k)
            print(f"| {name} | {b} | {m.sum()} | {tops} | {np.nanmean(tl[m]):.2f} / {np.nanmean(wl[m]):.2f} | {alarms} |")
        tops = " / ".join(f"{acc[:, fr.index(f)].mean():.2f}" for f in FR)
        print(f"| {name} | all | {len(legs)} | {tops} | {np.nanmean(tl):.2f} / {np.nanmean(wl):.2f} | {sum(r.alarms for r in tab.legs)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
