"""Goals: where the worker may be heading, read from YAML."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .._errors import GoalError
from .._validation import MAX_ID, Real, cut, good_id, read_yaml, real_number, validate
from .._warnings import AislemindWarning

if TYPE_CHECKING:
    from ..maps import Layout

__all__ = ["Goal", "RESERVED_IDS", "load_goals", "goals_from_data"]

RESERVED_IDS = frozenset({"unknown", "irrational"})
"""Names of the estimator's own states: a goal of that name would clash in every output."""
_MAX_COORD = 1e9  # metres, as for maps: beyond, float64 metres lose a map's resolution


@dataclass(frozen=True)
class Goal:
    """A goal location.

    Parameters
    ----------
    id : str
        Unique name, used as the goal's node id and in every output.
    x, y : float
        Position, metres.
    added_at, removed_at : float or None
        When the goal becomes known / stops being a goal, seconds (None: always).

    Raises
    ------
    GoalError
        An id that is not a non-empty string or is reserved (``unknown``,
        ``irrational``); a position or time that is not a finite real number.
    """

    id: str
    x: float
    y: float
    added_at: float | None = None
    removed_at: float | None = None

    def __post_init__(self) -> None:
        gid = self.id
        if not isinstance(gid, str):
            raise GoalError(f"goal id must be a string (got {type(gid).__name__} {cut(gid)})")
        if not good_id(gid):
            raise GoalError(f"goal id must be 1 to {MAX_ID} printable characters (got {cut(gid)})")
        if gid in RESERVED_IDS:
            raise GoalError(f"goal id {gid!r} is reserved for the estimator's own state; rename the goal")
        for name in ("x", "y", "added_at", "removed_at"):
            v = getattr(self, name)
            if v is None and name in ("added_at", "removed_at"):
                continue
            f = real_number(v, f"goal {cut(gid)}: {name}", GoalError)
            if name in ("x", "y") and abs(f) > _MAX_COORD:
                raise GoalError(f"goal {cut(gid)}: {name} must be within {_MAX_COORD:g} m of the origin (got {f:g})")
            object.__setattr__(self, name, f)
        if self.added_at is not None and self.removed_at is not None and self.removed_at <= self.added_at:
            raise GoalError(f"goal {cut(gid)}: removed_at must come after added_at")

    def active(self, t: float) -> bool:
        """Whether the goal is a hypothesis at time ``t`` (seconds)."""
        if self.added_at is not None and t < self.added_at:
            return False
        return not (self.removed_at is not None and t >= self.removed_at)


class _GoalIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    id: str
    x: Real | None = None
    y: Real | None = None
    node: str | None = None
    added_at: Real | None = None
    removed_at: Real | None = None

    @field_validator("id", "node", mode="before")
    @classmethod
    def _str(cls, v: object) -> object:
        return str(v) if isinstance(v, int) else v

    @model_validator(mode="after")
    def _where(self) -> _GoalIn:
        has_xy = self.x is not None and self.y is not None
        if has_xy == (self.node is not None):
            raise ValueError(f"goal {cut(self.id)} needs either x and y, or node")
        if self.id in RESERVED_IDS:
            raise ValueError(f"goal id {self.id!r} is reserved for the estimator's own state; rename the goal")
        for name in ("x", "y", "added_at", "removed_at"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"goal {cut(self.id)}: {name} must be finite")
        if self.added_at is not None and self.removed_at is not None and self.removed_at <= self.added_at:
            raise ValueError(f"goal {cut(self.id)}: removed_at must come after added_at")
        return self


class _GoalsIn(BaseModel):
    model_config = ConfigDict(extra="ignore")
    goals: list[_GoalIn] = Field(min_length=1)

    @model_validator(mode="after")
    def _unique(self) -> _GoalsIn:
        ids = [g.id for g in self.goals]
        seen: set[str] = set()
        for i in ids:
            if i in seen:
                raise ValueError(f"duplicate goal id {cut(i)}")
            seen.add(i)
        return self


_SAME_PLACE = 0.1  # metres: goals closer than this are one place to the estimator


def goals_from_data(data: object, where: str, layout: Layout | None = None) -> tuple[Goal, ...]:
    """Validate goal data (the YAML structure) and resolve ``node`` references.

    Warns (:class:`~aislemind.AislemindWarning`) about top-level keys it does not read (a
    misspelt option has no effect) and about goals less than 0.1 m apart (the estimator
    cannot tell them apart: their probability splits between them).
    """
    if isinstance(data, list):
        data = {"goals": data}
    parsed = validate(_GoalsIn, data, where, GoalError)
    if isinstance(data, dict):
        extra = [str(k) for k in data if k != "goals"]
        if extra:
            warnings.warn(
                f"{where}: {'keys' if len(extra) > 1 else 'key'} {', '.join(cut(k, 40) for k in extra[:5])}"
                f"{' ...' if len(extra) > 5 else ''} not read (a goals file holds 'goals' only)",
                AislemindWarning, stacklevel=2,
            )
    out = []
    for g in parsed.goals:
        if g.node is not None:
            if layout is None:
                raise GoalError(f"{where}: goal {cut(g.id)} names node {cut(g.node)}, but the map has no node network")
            try:
                n = layout.node(g.node)
            except KeyError:
                raise GoalError(f"{where}: goal {cut(g.id)} names node {cut(g.node)}, which the layout does not have") from None
            x, y = n.x, n.y
        else:
            assert g.x is not None and g.y is not None
            x, y = g.x, g.y
        try:
            out.append(Goal(g.id, float(x), float(y), g.added_at, g.removed_at))
        except GoalError as exc:
            raise GoalError(f"{where}: {exc}") from None
    _warn_same_place(out, where)
    return tuple(out)


def _warn_same_place(goals: list[Goal], where: str) -> None:
    """One warning naming the first pair of goals less than ``_SAME_PLACE`` apart and active at
    the same time (a goal replacing another on its spot is no clash), and how many more."""
    if len(goals) < 2:
        return
    from scipy.spatial import cKDTree

    def together(a: Goal, b: Goal) -> bool:  # active at some moment both
        start = max(-math.inf if a.added_at is None else a.added_at, -math.inf if b.added_at is None else b.added_at)
        end = min(math.inf if a.removed_at is None else a.removed_at, math.inf if b.removed_at is None else b.removed_at)
        return start < end

    near = cKDTree([(g.x, g.y) for g in goals]).query_pairs(_SAME_PLACE)
    pairs = sorted(
        (i, j) for i, j in near
        if math.hypot(goals[i].x - goals[j].x, goals[i].y - goals[j].y) < _SAME_PLACE and together(goals[i], goals[j])
    )
    if pairs:
        i, j = pairs[0]
        a, b = goals[i], goals[j]
        more = f" (and {len(pairs) - 1} more pair{'s' if len(pairs) > 2 else ''})" if len(pairs) > 1 else ""
        warnings.warn(
            f"{where}: goals {cut(a.id)} and {cut(b.id)} are {math.hypot(a.x - b.x, a.y - b.y):.2f} m apart{more}: "
            "the estimator cannot tell them apart, their probability splits between them",
            AislemindWarning, stacklevel=3,
        )


def load_goals(path: str | Path, layout: Layout | None = None) -> tuple[Goal, ...]:
    """Read goals from YAML: ``goals: [{id, x, y} | {id, node}, ...]`` with optional
    ``added_at`` / ``removed_at`` in seconds."""
    return goals_from_data(read_yaml(path, GoalError, names=("id",)), str(path), layout)
