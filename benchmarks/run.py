"""Run every benchmarks/bench_*.py and write one markdown table per section.

Each module exposes ``run() -> list[dict]`` with keys section, case, metric, median,
p99 (optional), unit, ratio (optional), note.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import shlex
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _fmt(v: object) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--output", type=Path, default=HERE / "results.md")
    ap.add_argument("--only", help="run only bench_<ONLY>.py")
    args = ap.parse_args(argv)
    rows: list[dict] = []
    for path in sorted(HERE.glob("bench_*.py")):
        if args.only and path.stem != f"bench_{args.only}":
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
        spec.loader.exec_module(mod)  # type: ignore[union-attr]
        rows += mod.run()
    lines = [
        "# aislemind benchmarks",
        "",
        f"- command: `{shlex.join([Path(sys.executable).name, *sys.argv])}` (from the repository root)",
        f"- machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}",
        "",
    ]
    sections: dict[str, list[dict]] = {}
    for r in rows:
        sections.setdefault(r["section"], []).append(r)
    cols = ["case", "metric", "median", "p99", "unit", "ratio", "note"]
    for name, rs in sections.items():
        lines += [f"## {name}", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |" for r in rs]
        lines.append("")
    text = "\n".join(lines)
    args.output.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
