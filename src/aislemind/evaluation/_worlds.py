"""Held-out warehouses: generated halls that no model-selection step ever sees.

:data:`HELDOUT_WORLDS` are further worlds for the simulated suite, of other sizes, rack
patterns and goal placements than the training worlds (:data:`SUITE_WORLDS`):

- ``'narrow-9x4'``: a long hall of 9 x 4 blocks with narrow 2 m aisles (53 m x 36.2 m),
  HoloLens noise, 5 goals: two in line in one aisle (5 m apart), a picking face further
  up, the end of an aisle on the east border lane and the bottom border lane;
- ``'wide-staging'``: 3 x 4 blocks with 5 m aisles and 6 m cross aisles, a 4 m border and
  an open staging area with four scattered pallets where the two bottom-left blocks would
  be (58 m x 25.2 m), VR noise, 6 goals: one on the open staging floor, two in line in
  one wide aisle, a picking face, an aisle end and the top border lane;
- ``'dense-3x3'``: a small dense hall of 3 x 3 short blocks with 2.4 m aisles
  (23 m x 12.8 m), HoloLens noise, 6 goals: two in line 2.6 m apart in one aisle, an
  aisle middle, an aisle end and both border lanes.

They are ordinary suite worlds: :func:`~aislemind.evaluation._suite.suite_world`,
:func:`~aislemind.evaluation._suite.suite_graph` and :func:`~aislemind.evaluation.make_leg`
take their names, and :func:`heldout_legs` simulates all of them. Held-out names never
appear in :data:`SUITE_WORLDS`, so nothing that iterates over the training worlds
(tuning, ablations, the default suite) touches them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .._errors import ParameterError
from ..graph import Goal
from ..maps import Floorplan, rasterize
from ..twin import PoseNoise, generate_warehouse

if TYPE_CHECKING:
    from ._leg import Leg

__all__ = ["HELDOUT_SEEDS", "HELDOUT_WORLDS", "heldout_legs", "heldout_parts"]


@dataclass(frozen=True)
class _Spec:
    """A generated held-out hall: :func:`generate_warehouse` arguments, goals, noise, fleet."""

    rows: int
    cols: int
    kwargs: dict[str, Any]
    goals: tuple[tuple[str, float, float], ...]
    noise: str
    fleet: int


# Coordinates, metres. Block (i, j) spans x = border + j (block_width + cross_aisle) + [0,
# block_width] and y = border + i (block_depth + aisle) + [0, block_depth]; aisle i lies
# between block rows i and i + 1.
_SPECS: dict[str, _Spec] = {
    # aisle centres y = 4.8 + 3.8 i (i = 0..7), cross-aisle centres x = 13.5, 26.5, 39.5
    "narrow-9x4": _Spec(
        9,
        4,
        dict(block_width=10.0, block_depth=1.8, aisle=2.0, cross_aisle=3.0, border=2.0),
        (
            ("na-1", 4.5, 12.4),  # picking face, aisle 2, west block
            ("na-2", 9.5, 12.4),  # in line with na-1, 5 m further east in the same aisle
            ("na-3", 33.0, 31.4),  # picking face, top aisle, third block
            ("na-4", 52.0, 23.8),  # east end of aisle 5, on the border lane
            ("na-5", 20.0, 1.0),  # bottom border lane
        ),
        "hololens",
        8,
    ),
    # aisle centres y = 8.9, 16.3; cross-aisle centres x = 15, 29, 43; staging floor
    # x 0..29, y 0..11.4 (blocks (0, 0) and (0, 1) left out) with pallets off the lanes
    "wide-staging": _Spec(
        3,
        4,
        dict(
            block_width=8.0,
            block_depth=2.4,
            aisle=5.0,
            cross_aisle=6.0,
            border=4.0,
            omit=((0, 0), (0, 1)),
            pallets=((7.0, 5.2), (10.5, 4.6), (20.5, 5.5), (23.5, 4.4)),
        ),
        (
            ("wd-stage", 13.0, 6.8),  # open staging floor among the pallets
            ("wd-a", 33.5, 16.3),  # picking face, upper wide aisle
            ("wd-b", 38.5, 16.3),  # in line with wd-a, 5 m further east
            ("wd-c", 50.0, 8.9),  # picking face, lower aisle, east block
            ("wd-end", 56.0, 16.3),  # east end of the upper aisle, on the border lane
            ("wd-top", 22.0, 23.2),  # top border lane
        ),
        "vr",
        6,
    ),
    # aisle centres y = 4.4, 8.4; cross-aisle centres x = 7.8, 15.2; border lanes y = 0.8, 12.0
    "dense-3x3": _Spec(
        3,
        3,
        dict(block_width=5.0, block_depth=1.6, aisle=2.4, cross_aisle=2.4, border=1.6),
        (
            ("dn-1", 3.0, 4.4),  # picking face, lower aisle, west block
            ("dn-2", 5.6, 4.4),  # in line with dn-1, 2.6 m further east
            ("dn-3", 11.5, 8.4),  # middle of the upper aisle
            ("dn-4", 22.2, 8.4),  # east end of the upper aisle, on the border lane
            ("dn-5", 18.9, 12.0),  # top border lane
            ("dn-6", 7.8, 0.8),  # bottom border lane, at the end of a cross aisle
        ),
        "hololens",
        3,
    ),
}

#: Names of the held-out warehouses (never in :data:`SUITE_WORLDS`).
HELDOUT_WORLDS: tuple[str, ...] = tuple(_SPECS)

#: Default seeds per (world, behaviour) of :func:`heldout_legs`, and the ``quick`` ones.
HELDOUT_SEEDS: tuple[int, ...] = tuple(range(6))
_QUICK_SEEDS: tuple[int, ...] = (0, 1)


def heldout_parts(name: str, resolution: float = 0.05) -> tuple[Floorplan, tuple[Goal, ...], PoseNoise, int]:
    """The parts of a held-out :class:`SuiteWorld`: floorplan, goals, pose noise, fleet size.

    Parameters
    ----------
    name : str
        One of :data:`HELDOUT_WORLDS`.
    resolution : float
        Map cell size, metres.

    Raises
    ------
    ParameterError
        For an unknown name.
    """
    spec = _SPECS.get(name)
    if spec is None:
        raise ParameterError(f"unknown held-out world {name!r} (known: {', '.join(HELDOUT_WORLDS)})")
    layout = generate_warehouse(spec.rows, spec.cols, resolution=resolution, name=name, **spec.kwargs)
    fp = Floorplan(rasterize(layout, resolution), layout)
    goals = tuple(Goal(gid, x, y) for gid, x, y in spec.goals)
    return fp, goals, PoseNoise.preset(spec.noise), spec.fleet  # type: ignore[arg-type]


def heldout_legs(
    seeds: Sequence[int] | None = None,
    quick: bool = False,
    *,
    worlds: Sequence[str] = HELDOUT_WORLDS,
    behaviours: Sequence[str] | None = None,
    resolution: float = 0.05,
) -> list[Leg]:
    """Twin legs in the held-out worlds: every world x behaviour x seed (deterministic).

    Parameters
    ----------
    seeds : sequence of int, optional
        Seeds per (world, behaviour); default :data:`HELDOUT_SEEDS` (six), or two with
        ``quick``.
    quick : bool
        Seeds 0 and 1 only (when ``seeds`` is not given).
    worlds : sequence of str
        A subset of :data:`HELDOUT_WORLDS`.
    behaviours : sequence of str, optional
        A subset of :data:`BEHAVIOURS` (default: all).
    resolution : float
        Map cell size, metres; evaluate on ``suite_graph(world, ..., resolution)``.

    Returns
    -------
    list of Leg
        Ordered by world, behaviour, seed; ``meta['split']`` is ``'heldout'``.
    """
    from ._suite import BEHAVIOURS, make_leg

    for w in worlds:
        if w not in _SPECS:
            raise ParameterError(f"unknown held-out world {w!r} (known: {', '.join(HELDOUT_WORLDS)})")
    if seeds is None:
        seeds = _QUICK_SEEDS if quick else HELDOUT_SEEDS
    out = []
    for w in worlds:
        for b in behaviours if behaviours is not None else BEHAVIOURS:
            for s in seeds:
                leg = make_leg(w, b, int(s), resolution=resolution)
                leg.meta["split"] = "heldout"
                out.append(leg)
    return out
