"""The package's public surface: no module reaches into another subpackage's private modules.

A subpackage (``aislemind.graph``, ``aislemind.service``, ...) owns its ``_private`` modules;
everything else imports what it needs from the subpackage's ``__init__`` (its ``__all__``),
as hmmlearn keeps ``_utils`` private and exposes its models. The package root's own private
modules (``aislemind._errors``, ``_validation``, ``_warnings``, ``_buckets``) are the shared
internals of every subpackage and may be imported anywhere inside the package.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import aislemind

ROOT = Path(aislemind.__file__).resolve().parent

# (importer, imported): the only allowed imports of another subpackage's private module, all
# of them of the numba kernel modules. A compiled kernel calls another only through a direct
# reference to its dispatcher, and the runner counts the compiled specialisations of every
# kernel module (to leave compilation out of its timings); the kernels themselves (raw-array
# signatures, no checks) are not API, so they stay private rather than exported.
ALLOWED = {
    ("aislemind.estimation._jit", "aislemind.graph._jit"),  # _segment_point, field_sample
    ("aislemind.estimation._jit", "aislemind.maps._sight_jit"),  # _march
    ("aislemind.evaluation._run", "aislemind.estimation._jit"),  # _kernel_dispatchers
    ("aislemind.evaluation._run", "aislemind.graph._jit"),
    ("aislemind.evaluation._run", "aislemind.maps._sight_jit"),
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _owner(module: str) -> str | None:
    """The subpackage ``aislemind.X`` a module belongs to (None: the package root's own modules)."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and (ROOT / parts[1]).is_dir() else None


def _private_target(module: str) -> bool:
    """Whether ``module`` is (inside) a private module of a subpackage: ``aislemind.X._y...``."""
    parts = module.split(".")
    return len(parts) > 2 and (ROOT / parts[1]).is_dir() and any(p.startswith("_") for p in parts[2:])


def _imports(path: Path, module: str):
    """(line, imported module) of every import in the file, relative imports resolved; a
    ``from PKG import _name`` counts as an import of ``PKG._name``."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield node.lineno, target
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    yield node.lineno, f"{target}.{alias.name}"


def _violations() -> list[str]:
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        module = _module_name(path)
        for line, target in _imports(path, module):
            if not target.startswith("aislemind.") or not _private_target(target):
                continue
            if _owner(target) == _owner(module):
                continue
            owning = ".".join(target.split(".")[:3])
            if (module, owning) in ALLOWED:
                continue
            found.append(f"{path.relative_to(ROOT.parent)}:{line}: {module} imports {target}")
    return found


def test_no_private_imports_across_subpackages():
    assert _violations() == []


def test_allowed_exceptions_are_still_needed():
    """Each allowed exception is in use (a stale one would hide a new cross-import)."""
    used = set()
    for path in sorted(ROOT.rglob("*.py")):
        module = _module_name(path)
        for _, target in _imports(path, module):
            used.add((module, ".".join(target.split(".")[:3])))
    assert ALLOWED <= used


SUBPACKAGES = sorted(p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file())


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_every_exported_name_resolves_and_is_documented(name):
    """Each name of a subpackage's ``__all__`` (lazy ones included) resolves and has a docstring."""
    pkg = importlib.import_module(f"aislemind.{name}")
    for export in pkg.__all__:
        obj = getattr(pkg, export)
        if callable(obj) and not isinstance(obj, type(pkg)):
            assert (getattr(obj, "__doc__", None) or "").strip(), f"aislemind.{name}.{export} has no docstring"
