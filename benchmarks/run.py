"""Run every benchmarks/bench_*.py and write one markdown table per section.

Each module exposes ``run() -> list[dict]`` with keys section, case, metric, median,
p99 (optional), unit, ratio (optional), note; or section and markdown (a table of its own,
written as it is under the section's heading: bench_service's sweep).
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
    body: dict[str, list[str]] = {}
    for name, rs in sections.items():
        out = [r["markdown"] + "\n" for r in rs if "markdown" in r]
        rs = [r for r in rs if "markdown" not in r]
        if rs:
            out += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
            out += ["| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |" for r in rs]
            out.append("")
        body[name] = out
    if args.only and args.output.exists():
        # one benchmark re-run: its sections replace theirs in the file, the others stay
        prev = args.output.read_text()
        old = _sections(prev)
        head = prev.split("\n## ", 1)[0].rstrip("\n").splitlines()
        lines = [*head, ""] if head else lines
        for name, out in body.items():
            old[name] = [f"- re-run alone: `{shlex.join([Path(sys.executable).name, *sys.argv])}`", "", *out]
        body = old
    for name, out in body.items():
        lines += [f"## {name}", "", *out]
    text = "\n".join(lines)
    args.output.write_text(text)
    print(text)
    return 0


def _sections(text: str) -> dict[str, list[str]]:
    """The '## ' sections of a results file: heading -> its lines (the blank line after the
    heading left out)."""
    out: dict[str, list[str]] = {}
    cur: list[str] | None = None
    for line in text.splitlines():
        if line.startswith("## "):
            cur = out.setdefault(line[3:].strip(), [])
            continue
        if cur is not None:
            if not cur and not line.strip():
                continue
            cur.append(line)
    return out


if __name__ == "__main__":
    sys.exit(main())
