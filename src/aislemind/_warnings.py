"""Warnings aislemind emits for input it can repair (a goal moved off a wall, ...)."""

from __future__ import annotations

__all__ = ["AislemindWarning", "NarrowGapWarning"]


class AislemindWarning(UserWarning):
    """Input was repaired or is questionable; the result is still valid."""


class NarrowGapWarning(AislemindWarning):
    """A gap narrower than the walker's body (``Params.body_radius``) cuts floor off that a
    point walks to: a worker tracked there cannot be heading for the goals beyond. Raised once
    per map when the walking distance fields are solved; the live service logs it."""
