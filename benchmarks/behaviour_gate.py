"""Put the selection's best candidates through the hand-built behaviour tests, best first.

``select_default.py`` scores candidates on THÖR exp-1 and the twin's training legs. Those
legs hold no walk that is clearly irrational (the twin's wanderers may come 2 m closer to a
goal and mostly walk the aisles as a goal-directed walker would), so a candidate can top the
objective by never saying *irrational* at all. The hand-built walks of the tests are the
behaviour the default promises (the paper's claims and the issues' cases): walking into a dead
end away from every goal is irrational within about a second; the long way round a robot is
heading for the goal beyond; a goal robots close off explains no random walk. They are
training material too (small hand-made floorplans, no evaluation world), so using them to
choose is no peek at held-out data.

For each candidate in the selection cache, best objective first, this runs the behaviour
tests with the default preset overridden (``AISLEMIND_TEST_DEFAULT``, read by
``tests/conftest.py``), stopping at each candidate's first failing test, until a candidate
passes them all; the table says which test each failed. The current default is in the cache
(no overrides) and passes them (CI runs them on every landing).

Usage::

    .venv/bin/python benchmarks/behaviour_gate.py --cache scratch/sel-cache.json -o benchmarks/eval/selection-gate.md
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from select_default import objective, wander_share, write_report

TESTS = (
    "tests/test_estimator_behaviour.py",
    "tests/test_estimator_transfer.py",
    "tests/test_walking_detour.py",
    "tests/test_estimator_properties.py",
)


def run_tests(over: dict, tests=TESTS) -> tuple[bool, str]:
    """Whether the tests pass with the default overridden so, and the first failure's id."""
    env = {**os.environ, "AISLEMIND_TEST_DEFAULT": json.dumps(over, sort_keys=True)}
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:xdist", "-p", "no:cacheprovider", "-m", "not serial", *tests]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False, cwd=Path(__file__).resolve().parents[1])
    if proc.returncode == 0:
        return True, ""
    failed = [ln.split(" ", 1)[1].split(" - ")[0] for ln in proc.stdout.splitlines() if ln.startswith(("FAILED ", "ERROR "))]
    return False, failed[0] if failed else proc.stdout.strip().splitlines()[-1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", required=True, help="select_default.py's --cache file")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--max", type=int, default=20, help="candidates tried at most")
    args = ap.parse_args(argv)
    cache = json.loads(Path(args.cache).read_text())
    scored = []
    for key, d in cache.items():
        res = {k: {n: np.array(v) for n, v in x.items()} for k, x in d.items()}
        scored.append((0.5 * (objective(res["thor"]) + objective(res["sim"])), key, res))
    scored.sort(key=lambda s: -s[0])
    lines = [
        "# The selection's best candidates against the hand-built behaviour tests",
        "",
        f"Produced by `{' '.join(['.venv/bin/python', 'benchmarks/behaviour_gate.py', *(argv or sys.argv[1:])])}`.",
        f"Tests: {', '.join(f'`{t}`' for t in TESTS)} (stopping at a candidate's first failure). Objective and",
        "columns as in `select_default.py`'s table.",
        "",
        "| overrides | objective | sim false alarms/h | sim wanders noticed | THÖR / sim true late | behaviour tests |",
        "|---|---:|---:|---:|---|---|",
    ]
    chosen = None
    seen: set[str] = set()
    for sc, key, res in scored[: args.max]:
        over = json.loads(key)
        sm, th = res["sim"], res["thor"]
        # a candidate whose scores equal one tried already (an override equal to the default) adds nothing
        sig = json.dumps({k: {n: np.round(v, 12).tolist() for n, v in x.items()} for k, x in res.items()})
        if sig in seen:
            continue
        seen.add(sig)
        t0 = time.perf_counter()
        ok, first = run_tests(over)
        print(f"{key}: {'pass' if ok else 'fail ' + first} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        fa = float(np.sum(sm["alarms"]) / max(np.sum(sm["hours"]), 1e-9))
        lines.append(
            f"| {key} | {sc:.3f} | {fa:.1f} | {wander_share(sm):.2f} | "
            f"{np.nanmean(th['true_late']):.2f} / {np.nanmean(sm['true_late']):.2f} | {'pass' if ok else 'fails `' + first + '`'} |"
        )
        if ok:
            chosen = key
            break
    lines += ["", f"**Best candidate that passes:** {chosen if chosen is not None else 'none of those tried'}.", ""]
    write_report(args.output, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
