"""Two candidates of a ``select_default.py`` search, leg by leg: the second minus the first.

Reads the search's ``--cache`` (per-leg scores of every candidate it ran; training data only:
THÖR exp-1 and the training worlds' train legs) and prints, per data set, the mean difference
with its 95 % paired bootstrap interval (``paired_bootstrap``: 2000 resamples of the legs,
seed 0) of top-1 at 25 / 50 / 75 / 90 % observed, of its mean over the four, and of the true
and the wrong goal's shares of the second halves; and how many legs score lower (higher) at
some fraction. A candidate is its overrides as the cache keys them (``{}``: the preset).

Usage::

    .venv/bin/python benchmarks/paired_candidates.py --cache scratch/sel-persist-cache.json '{}' '{"persistence": 2.0}'
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from aislemind.evaluation import paired_bootstrap, verdict

FRACTIONS = ("25 %", "50 %", "75 %", "90 %")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", required=True, help="select_default.py's --cache file")
    ap.add_argument("first", help="overrides as the cache keys them, e.g. '{}'")
    ap.add_argument("second")
    args = ap.parse_args(argv)
    cache = json.loads(open(args.cache).read())
    keys = []
    for k in (args.first, args.second):
        key = json.dumps(json.loads(k), sort_keys=True)
        if key not in cache:
            ap.error(f"{key} is not in {args.cache} (it has {len(cache)} candidates)")
        keys.append(key)
    a_all, b_all = cache[keys[0]], cache[keys[1]]
    print(f"{keys[1]} minus {keys[0]}, leg by leg\n")
    print("| data set | measure | difference [95 % interval] | verdict |\n|---|---|---|---|")
    for data in a_all:
        a = {k: np.asarray(v, float) for k, v in a_all[data].items()}
        b = {k: np.asarray(v, float) for k, v in b_all[data].items()}
        rows = [(f"top-1 @{f}", b["acc"][:, i], a["acc"][:, i]) for i, f in enumerate(FRACTIONS)]
        rows += [
            ("mean top-1 @25-90 %", np.nanmean(b["acc"], axis=1), np.nanmean(a["acc"], axis=1)),
            ("true goal share late", b["true_late"], a["true_late"]),
            ("wrong goal share late", b["wrong_late"], a["wrong_late"]),
        ]
        for name, y, x in rows:
            m, lo, hi = paired_bootstrap(y, x)
            print(f"| {data} | {name} | {m:+.3f} [{lo:+.3f}, {hi:+.3f}] | {verdict(lo, hi)} |")
        d = b["acc"] - a["acc"]
        print(f"| {data} | legs lower / higher at some fraction | {int(np.sum(np.nanmin(d, axis=1) < 0))} / "
              f"{int(np.sum(np.nanmax(d, axis=1) > 0))} of {len(d)} | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
