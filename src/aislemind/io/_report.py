"""Counting the bad records a stream reader skipped."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

__all__ = ["SkipReport"]


@dataclass
class SkipReport:
    """What a reader skipped or repaired, by reason, with the first line numbers of each.

    Attributes
    ----------
    source : str
        File name, used in :meth:`summary`.
    counts : Counter
        Number of records per reason.
    """

    source: str = "<stream>"
    counts: Counter[str] = field(default_factory=Counter)
    examples: dict[str, list[int]] = field(default_factory=dict)

    def add(self, reason: str, line: int | None = None) -> None:
        self.counts[reason] += 1
        if line is not None:
            ex = self.examples.setdefault(reason, [])
            if len(ex) < 3:
                ex.append(line)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def __bool__(self) -> bool:
        return self.total > 0

    def summary(self) -> str:
        """One line: ``poses.csv: 3 records skipped or repaired (pose with a NaN or infinite value: 2
        at lines 4, 9; ...)``: each reason with its count (the reasons are singular phrases)."""
        if not self:
            return f"{self.source}: no problems"
        parts = []
        for reason, n in self.counts.most_common():
            ex = self.examples.get(reason)
            where = f" at line{'s' if len(ex) > 1 else ''} {', '.join(map(str, ex))}{', ...' if n > len(ex) else ''}" if ex else ""
            parts.append(f"{reason}: {n}{where}")
        return f"{self.source}: {self.total} record{'s' if self.total > 1 else ''} skipped or repaired ({'; '.join(parts)})"
