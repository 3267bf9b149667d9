"""One observed walk with its ground truth: what every recogniser is replayed on."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError

__all__ = ["Leg"]


@dataclass(frozen=True, eq=False)
class Leg:
    """One observed walk with its ground truth, ready to replay through a recogniser.

    Attributes
    ----------
    poses : (n, 4) ndarray of float
        ``t [s], x [m], y [m], theta [rad]`` (heading of motion), time increasing.
    start : str or None
        The goal the walk started from.
    label : str
        The goal reached at the end.
    truth : tuple of (float, str)
        Truth timeline: ``(t_from, state)`` pairs, time increasing; the state (a goal id,
        'unknown' or 'irrational') holds until the next entry. Default: the label
        throughout.
    robots : tuple of (k, 2) ndarrays, or None
        Robot positions at every pose, metres (None: no robots).
    source : str
        Where the leg came from (e.g. the THÖR track ids).
    """

    poses: NDArray[np.float64]
    start: str | None
    label: str
    truth: tuple[tuple[float, str], ...] = ()
    robots: tuple[NDArray[np.float64], ...] | None = None
    source: str = ""
    meta: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        poses = np.asarray(self.poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 4 or len(poses) == 0:
            raise InputError(f"leg {self.source!r}: poses must be a non-empty (n, 4) array of t, x, y, theta")
        if np.any(np.diff(poses[:, 0]) < 0):
            raise InputError(f"leg {self.source!r}: pose times must not decrease")
        poses.setflags(write=False)
        object.__setattr__(self, "poses", poses)
        if not self.truth:
            object.__setattr__(self, "truth", ((float(poses[0, 0]), self.label),))
        if self.robots is not None and len(self.robots) != len(poses):
            raise InputError(f"leg {self.source!r}: {len(self.robots)} robot frames for {len(poses)} poses")

    @property
    def t0(self) -> float:
        return float(self.poses[0, 0])

    @property
    def t1(self) -> float:
        return float(self.poses[-1, 0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last pose."""
        return self.t1 - self.t0

    @property
    def length(self) -> float:
        """Metres walked (sum of the steps between poses)."""
        return float(np.hypot(*np.diff(self.poses[:, 1:3], axis=0).T).sum())
