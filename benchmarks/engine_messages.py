"""The service engine's own cost per message, without a broker: ``Engine.handle`` over lab-1's
poses and robot messages, for one or more checkouts' ``src`` in the same run (alternate them).

Each SRC runs in a process of its own (so two versions of the package never meet); per SRC,
the median of 6 timed passes over the 1821 messages (a pass with a fresh engine; the engine is
built outside the timer, a first pass warms it).

Usage (against an older commit in a git worktree)::

    git worktree add /tmp/old d1e39be
    .venv/bin/python benchmarks/engine_messages.py /tmp/old/src src /tmp/old/src src
"""

from __future__ import annotations

import json
import statistics
import sys
import time

import _checkouts


def _one(src: str) -> str:
    sys.path.insert(0, src)
    from aislemind.service import Engine
    from aislemind.service._publish import plan_messages
    from aislemind.twin import simulate

    res = simulate("lab-1")
    plan = plan_messages(res, start_us=1_797_292_800_000_000)
    msgs = [(t, json.dumps(p).encode()) for _, t, p in plan.messages if not t.endswith("/truth")]
    times = []
    for _ in range(7):
        eng = Engine(res.scenario.floorplan.grid, res.goals)
        t0 = time.perf_counter()
        for topic, payload in msgs:
            eng.handle(topic, payload)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times[1:])
    return f"| {src} | {len(msgs)} | {med * 1e3:.1f} | {med / len(msgs) * 1e6:.1f} |"


def main(argv: list[str]) -> int:
    return _checkouts.main(__file__, __doc__ or "", "| src | messages | median ms per pass | µs per message |\n|---|---:|---:|---:|", _one, argv)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
