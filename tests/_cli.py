"""Running the ``aislemind`` command as a user does, for the CLI tests."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

EXE = Path(sys.executable).with_name("aislemind")


def run(*args, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``aislemind ARGS...`` and capture its output."""
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def assert_one_line_error(proc: subprocess.CompletedProcess, pattern: str) -> None:
    """Exit code 2, exactly one stderr line ``aislemind: error: ...`` matching ``pattern``, no traceback."""
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("aislemind: error: ")
    assert "Traceback" not in proc.stderr
    assert re.search(pattern, lines[0]), lines[0]
