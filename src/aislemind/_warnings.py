"""Warnings aislemind emits for input it can repair (a goal moved off a wall, ...)."""

from __future__ import annotations

__all__ = ["AislemindWarning"]


class AislemindWarning(UserWarning):
    """Input was repaired or is questionable; the result is still valid."""
