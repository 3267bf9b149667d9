"""THÖR: real people walking between known goals (Rudenko et al., RA-L 2020).

:func:`load_thor` reads one recording directory (``*.csv`` tracks, ``map.yaml`` ROS map,
``goals.yaml``); :func:`thor_legs` joins broken tracklets into walks and cuts the walks
into goal-to-goal legs with a known label. The data are never copied into the project:
the directory is always a parameter.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._errors import InputError
from ..graph import Goal, load_goals
from ..maps import OccupancyGrid, load_map
from ._leg import Leg

__all__ = ["THOR_BEYOND", "THOR_GOAL_RADIUS", "Leg", "ThorData", "headings", "join_tracklets", "load_thor", "thor_legs"]

#: Goals outside the motion-capture area: a walk towards them ends at the edge of the
#: tracked area. ``{goal: (axis, threshold)}`` -- the goal counts as reached once the
#: coordinate (0 = x, 1 = y) exceeds the threshold (positive) or falls below minus it.
#: THÖR's G2 lies beyond x = 9 m, walks to it end at x = 5.5-6.7 m (dataset notes).
THOR_BEYOND: dict[str, tuple[int, float]] = {"G2": (0, 5.5)}

#: Per-goal zone radii, metres. G4 sits in a corner, a few cm inside the wall: people
#: turn back 1.6-2.1 m from it (every walk that ends there), so 1.5 m would miss them.
THOR_GOAL_RADIUS: dict[str, float] = {"G4": 2.2}


@dataclass(frozen=True, eq=False)
class ThorData:
    """One THÖR recording.

    Attributes
    ----------
    tracks : (N, 6) ndarray of float
        Rows ``t [s], track_id, x [m], y [m], speed [m/s], motion_angle [rad]``, sorted by
        track id then time.
    grid : OccupancyGrid
    goals : tuple of Goal
        Goals inside an obstacle already moved to the nearest free cell (see ``notes``).
    notes : tuple of str
        What was repaired while loading (moved goals, skipped rows).
    directory : Path
    """

    tracks: NDArray[np.float64]
    grid: OccupancyGrid
    goals: tuple[Goal, ...]
    notes: tuple[str, ...]
    directory: Path


def _find_csv(directory: Path) -> Path:
    files = sorted(directory.glob("*.csv"))
    if not files:
        raise InputError(f"{directory}: no THÖR track file (*.csv) found")
    if len(files) > 1:
        raise InputError(f"{directory}: several track files ({', '.join(f.name for f in files)}); pass one with csv=")
    return files[0]


def load_thor(directory: str | Path, *, csv: str | Path | None = None) -> ThorData:
    """Read a THÖR recording: tracks CSV, ``map.yaml`` (ROS map) and ``goals.yaml``.

    Parameters
    ----------
    directory : str or Path
        Folder holding ``map.yaml``, its image, ``goals.yaml`` and one ``*.csv``.
    csv : str or Path, optional
        The track file (default: the only ``*.csv`` in the folder).

    Rows with a non-finite value are skipped and counted in ``notes``. Goals lying in an
    obstacle (two of THÖR's do, by a few cm) are moved to the nearest free cell and the
    move recorded in ``notes`` instead of warned about.

    Raises
    ------
    InputError
        When the folder or a file is missing or the CSV has not six columns.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: no such THÖR directory")
    path = Path(csv) if csv is not None else _find_csv(directory)
    if not path.is_absolute() and not path.exists():
        path = directory / path
    try:
        raw = np.loadtxt(path, delimiter=",", ndmin=2)
    except OSError as exc:
        raise InputError(f"{path}: cannot read track file ({exc})") from None
    except ValueError as exc:
        raise InputError(f"{path}: not a numeric CSV ({exc})") from None
    if raw.shape[1] != 6:
        raise InputError(f"{path}: expected 6 columns t, track_id, x, y, speed, motion_angle (got {raw.shape[1]})")
    notes: list[str] = []
    ok = np.isfinite(raw).all(axis=1)
    if not ok.all():
        notes.append(f"{path.name}: skipped {int((~ok).sum())} rows with non-finite values")
    tracks = raw[ok]
    tracks = tracks[np.lexsort((tracks[:, 0], tracks[:, 1]))]
    tracks.setflags(write=False)
    grid = load_map(directory / "map.yaml").grid
    goals = []
    for g in load_goals(directory / "goals.yaml"):
        p = np.array([g.x, g.y])
        if grid.contains(p) and not grid.is_free(p):
            q, dist = grid.nearest_free(p)
            notes.append(
                f"goal {g.id!r} at ({g.x:.3f}, {g.y:.3f}) lies inside an obstacle; moved {float(dist):.2f} m "
                f"to the nearest free cell ({q[0]:.3f}, {q[1]:.3f})"
            )
            g = Goal(g.id, float(q[0]), float(q[1]), g.added_at, g.removed_at)
        goals.append(g)
    return ThorData(tracks=tracks, grid=grid, goals=tuple(goals), notes=tuple(notes), directory=directory)


def join_tracklets(
    tracks: NDArray[np.float64], *, max_gap: float = 4.0, max_jump: float = 1.0
) -> list[NDArray[np.intp]]:
    """Group tracklets of one person into walks.

    Tracklet B continues tracklet A when B starts no earlier than A's end and at most
    ``max_gap`` seconds later, within ``max_jump`` metres of where A ended. Among several
    candidates the closest in space (then time) wins; each tracklet continues at most one.

    Returns
    -------
    list of (k,) int arrays
        Track ids of each walk in order; every tracklet appears in exactly one walk.
    """
    ids = np.unique(tracks[:, 1]).astype(np.intp)
    first = {}
    last = {}
    for tid in ids:
        rows = tracks[tracks[:, 1] == tid]
        first[tid] = rows[0]
        last[tid] = rows[-1]
    nxt: dict[int, int] = {}
    taken: set[int] = set()
    # earliest-ending tracklets pick first, so chains follow time
    for a in sorted(ids, key=lambda i: last[i][0]):
        best = None
        for b in ids:
            if b == a or b in taken:
                continue
            gap = first[b][0] - last[a][0]
            jump = float(np.hypot(*(first[b][2:4] - last[a][2:4])))
            if 0.0 <= gap <= max_gap and jump <= max_jump:
                key = (jump, gap)
                if best is None or key < best[0]:
                    best = (key, b)
        if best is not None:
            nxt[int(a)] = int(best[1])
            taken.add(int(best[1]))
    walks = []
    for a in sorted(ids, key=lambda i: first[i][0]):
        if int(a) in taken:
            continue
        chain = [int(a)]
        while chain[-1] in nxt:
            chain.append(nxt[chain[-1]])
        walks.append(np.array(chain, dtype=np.intp))
    return walks


def headings(
    xy: NDArray[np.float64], motion_angle: NDArray[np.float64], *, min_step: float = 0.05
) -> NDArray[np.float64]:
    """Heading of motion at every pose.

    THÖR's ``motion_angle`` is 0.0 when the person stands still (and so also for a
    walk exactly along +x, which cannot be told apart): there the heading is the
    direction of the last step of at least ``min_step`` metres, else the previous
    heading (the next step's direction at the very start).
    """
    n = len(xy)
    theta = np.asarray(motion_angle, float).copy()
    missing = theta == 0.0
    step = np.diff(xy, axis=0)
    moved = np.hypot(*step.T) >= min_step
    step_dir = np.arctan2(step[:, 1], step[:, 0])
    prev = np.nan
    for i in range(n):
        if not missing[i]:
            prev = theta[i]
            continue
        if i > 0 and moved[i - 1]:
            prev = step_dir[i - 1]
        if np.isnan(prev):
            later = np.flatnonzero(moved[i:]) + i
            prev = step_dir[later[0]] if later.size else 0.0
        theta[i] = prev
    return theta


def _zone(
    xy: NDArray[np.float64], goals: Sequence[Goal], radius: Mapping[str, float], beyond: Mapping[str, tuple[int, float]]
) -> NDArray[np.intp]:
    """Index of the goal whose zone each point lies in (-1: none; the nearest goal wins)."""
    gxy = np.array([[g.x, g.y] for g in goals])
    d = np.hypot(xy[:, None, 0] - gxy[None, :, 0], xy[:, None, 1] - gxy[None, :, 1])
    inside = d <= np.array([radius[g.id] for g in goals])[None, :]
    for j, g in enumerate(goals):
        if g.id in beyond:
            axis, thr = beyond[g.id]
            inside[:, j] |= xy[:, axis] >= thr if thr >= 0 else xy[:, axis] <= -thr
    d = np.where(inside, d, np.inf)
    out = np.argmin(d, axis=1)
    return np.where(inside.any(axis=1), out, -1)


def _visits(zone: NDArray[np.intp]) -> list[tuple[int, int, int]]:
    """Runs of consecutive poses in one goal's zone: (goal index, first, last)."""
    out = []
    i = 0
    while i < len(zone):
        j = i
        while j + 1 < len(zone) and zone[j + 1] == zone[i]:
            j += 1
        if zone[i] >= 0:
            out.append((int(zone[i]), i, j))
        i = j + 1
    return out


def _turn(xy: NDArray[np.float64], i: int, j: int, reach: int = 3) -> float:
    """Angle between the way in (``reach`` poses before i -> i) and out (j -> ``reach`` after j), radians."""
    a = xy[i] - xy[max(i - reach, 0)]
    b = xy[min(j + reach, len(xy) - 1)] - xy[j]
    na, nb = np.hypot(*a), np.hypot(*b)
    if na == 0 or nb == 0:
        return 0.0
    return float(np.arccos(np.clip(np.dot(a, b) / (na * nb), -1.0, 1.0)))


def thor_legs(
    data: ThorData,
    radius: float | Mapping[str, float] = 1.5,
    *,
    goal_radius: Mapping[str, float] | None = None,
    beyond: Mapping[str, tuple[int, float]] | None = None,
    stop_speed: float = 0.5,
    turn: float = np.pi / 2,
    max_gap: float = 4.0,
    max_jump: float = 1.0,
    min_length: float = 2.0,
) -> list[Leg]:
    """Cut a THÖR recording into goal-to-goal legs.

    Tracklets are joined into walks (:func:`join_tracklets`). A pose is in the zone of a
    goal when within its radius of it, or past the ``beyond`` threshold of a goal the
    tracking cannot reach (default :data:`THOR_BEYOND`: G2 once x >= 5.5 m). A run of poses
    in one zone is a *visit* when the walk begins or ends there, the person slows below
    ``stop_speed`` in it, or turns by more than ``turn`` between entering and leaving;
    otherwise the person only passed by (G5 and G3 lie beside the ways between other
    goals). A leg runs from the last pose of one visit to the first pose of the next
    visit of another goal; its label is that goal. Walks that begin or end outside every
    visit contribute only their goal-to-goal parts; returns to the same goal and legs
    shorter than ``min_length`` metres are dropped.

    Parameters
    ----------
    data : ThorData
    radius : float or mapping goal id -> float
        Zone radius, metres (a mapping may leave goals out: they get 1.5 m).
    goal_radius : mapping goal id -> float, optional
        Per-goal overrides of ``radius``; default :data:`THOR_GOAL_RADIUS` (G4 2.2 m).
    beyond : mapping goal id -> (axis, threshold), optional
    stop_speed : float
        m/s.
    turn : float
        Radians.
    max_gap, max_jump : float
        Seconds and metres for joining tracklets.
    min_length : float
        Metres walked.

    Returns
    -------
    list of Leg
        In order of start time; ``source`` names the track ids, ``meta`` holds the walk index.
    """
    goals = data.goals
    if isinstance(radius, Mapping):
        radii = {g.id: float(radius.get(g.id, 1.5)) for g in goals}
    else:
        radii = {g.id: float(radius) for g in goals}
    overrides = THOR_GOAL_RADIUS if goal_radius is None else goal_radius
    radii.update({k: float(v) for k, v in overrides.items() if k in radii})
    beyond = THOR_BEYOND if beyond is None else beyond
    beyond = {k: v for k, v in beyond.items() if k in radii}
    tracks = data.tracks
    legs: list[Leg] = []
    for w, chain in enumerate(join_tracklets(tracks, max_gap=max_gap, max_jump=max_jump)):
        rows = np.concatenate([tracks[tracks[:, 1] == tid] for tid in chain])
        xy = rows[:, 2:4]
        zone = _zone(xy, goals, radii, beyond)
        theta = headings(xy, rows[:, 5])
        n = len(rows)
        visits = [
            (g, i, j)
            for g, i, j in _visits(zone)
            if i == 0 or j == n - 1 or rows[i : j + 1, 4].min() < stop_speed or _turn(xy, i, j) > turn
        ]
        for (ga, _, ia), (gb, jb, _) in zip(visits[:-1], visits[1:], strict=True):
            if ga == gb:
                continue
            seg = slice(ia, jb + 1)
            length = float(np.hypot(*np.diff(xy[seg], axis=0).T).sum())
            if length < min_length:
                continue
            used = list(dict.fromkeys(int(t) for t in rows[seg, 1]))
            legs.append(
                Leg(
                    poses=np.column_stack([rows[seg, 0], xy[seg], theta[seg]]),
                    start=goals[ga].id,
                    label=goals[gb].id,
                    source="thor:" + "+".join(str(t) for t in used),
                    meta={"walk": w},
                )
            )
    legs.sort(key=lambda leg: leg.t0)
    return legs
