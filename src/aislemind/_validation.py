"""Turning pydantic validation errors and YAML problems into one-line messages."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from ._errors import AislemindError

M = TypeVar("M", bound=BaseModel)


def read_yaml(path: str | Path, error: type[AislemindError]) -> Any:
    """Parse a YAML file, raising ``error`` with a one-line message on failure."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f"{path}: cannot read file ({exc.strerror or exc})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None


def validate(model: type[M], data: Any, where: str, error: type[AislemindError]) -> M:
    """Validate ``data`` against ``model``; the first problem becomes a one-line ``error``."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
        msg = first["msg"]
        more = len(exc.errors()) - 1
        tail = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
        raise error(f"{where}: field '{loc}': {msg}{tail}") from None
