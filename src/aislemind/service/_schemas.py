"""The JSON Schemas of the service's messages (ours, and the official VDA 5050 ones)."""

from __future__ import annotations

import json
import re
from functools import cache
from importlib import resources

__all__ = ["OUR_SCHEMAS", "load_schema", "validator", "vda_schema"]

OUR_SCHEMAS = ("pose", "goal", "intention", "service", "stats", "truth")


@cache
def load_schema(name: str) -> dict:
    """Our schema ``name`` (one of :data:`OUR_SCHEMAS`) as a dict."""
    return json.loads((resources.files("aislemind.service") / "schemas" / f"{name}.schema.json").read_text())


@cache
def vda_schema(version: str, topic: str) -> dict:
    """The official VDA 5050 schema of ``topic`` (state, visualization, connection) for
    ``version`` ('2.1.0' or '3.0.0'), read leniently (one file has a trailing comma)."""
    text = (resources.files("aislemind.service") / "schemas" / "vda5050" / version / f"{topic}.schema").read_text()
    return json.loads(re.sub(r",(\s*[}\]])", r"\1", text))


def validator(schema: dict):
    """A ``jsonschema`` validator (draft 2020-12, formats checked) for ``schema``; needs
    the jsonschema package (a test dependency)."""
    import jsonschema

    cls = jsonschema.validators.validator_for(schema)
    return cls(schema, format_checker=cls.FORMAT_CHECKER)
