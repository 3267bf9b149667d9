"""Run one measurement per checkout's ``src``, each in a process of its own (two versions of
the package never meet), and print one markdown table: the runner of ``engine_messages.py``
and ``estimator_checkouts.py``."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable


def main(script: str, doc: str, header: str, one: Callable[[str], str], argv: list[str]) -> int:
    """``script --one SRC`` prints ``one(SRC)``, a table row; ``script SRC...`` runs that for each
    SRC in turn under ``header``; no arguments print ``doc``."""
    if len(argv) == 2 and argv[0] == "--one":
        print(one(argv[1]))
        return 0
    if not argv:
        print(doc)
        return 2
    print(header)
    for src in argv:
        out = subprocess.run([sys.executable, script, "--one", src], capture_output=True, text=True, check=True)
        print(out.stdout.strip())
    return 0
