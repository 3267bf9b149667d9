"""Hand-built worlds and walks for estimator tests (shared by several test files)."""

from __future__ import annotations

import numpy as np

import aislemind as am
from aislemind.graph import Goal
from aislemind.maps import Layout, OccupancyGrid

RES = 0.1


def fork_layout() -> Layout:
    """A 20 m x 20 m hall where only corridors are free (2 m wide):

    - west arm: x 0..10, y 9..11 (goal W at its west end);
    - a north-south corridor x 10..12, y 0..20 (goals N at its north end, S at its south end);
    - east arm: x 12..20, y 9..11, a dead end with no goal.
    """
    return Layout(
        name="fork",
        resolution=RES,
        outline=[(0, 0), (20, 0), (20, 20), (0, 20)],
        obstacles=[
            [(0, 0), (10, 0), (10, 9), (0, 9)],
            [(0, 11), (10, 11), (10, 20), (0, 20)],
            [(12, 0), (20, 0), (20, 9), (12, 9)],
            [(12, 11), (20, 11), (20, 20), (12, 20)],
        ],
    )


FORK_GOALS = (Goal("N", 11.0, 19.0), Goal("S", 11.0, 1.0), Goal("W", 0.8, 10.0))


def loop_layout() -> Layout:
    """The paper's 'history' example: a 24 m x 12 m hall with two blocks.

    Corridors (2 m): bottom y 0..2, top y 10..12, and vertical ones at x 0..2,
    x 10..12 and x 22..24. G1 sits in the top corridor above the middle vertical
    corridor; G2 at the top right. A worker walking east along the bottom passes
    the middle corridor (the shortest way to G1), then turns north at the east end,
    where both G1 (along the top corridor) and G2 get closer.
    """
    return Layout(
        name="loop",
        resolution=RES,
        outline=[(0, 0), (24, 0), (24, 12), (0, 12)],
        obstacles=[
            [(2, 2), (10, 2), (10, 10), (2, 10)],
            [(12, 2), (22, 2), (22, 10), (12, 10)],
        ],
    )


LOOP_GOALS = (Goal("G1", 11.0, 11.0), Goal("G2", 23.0, 11.0))


def aisle_ring(height: float, block_y: tuple[float, float], res: float = 0.05) -> OccupancyGrid:
    """Free 20 m x ``height`` m, walled round, with a rack block at x 3..17 m, y ``block_y``:
    aisles all round it (bottom ``block_y[0]`` wide, top ``height - block_y[1]``, sides 3 m)."""
    rows, cols = round(height / res), round(20.0 / res)
    free = np.zeros((rows + 2, cols + 2), dtype=bool)
    free[1:-1, 1:-1] = True
    free[round(block_y[0] / res) + 1 : round(block_y[1] / res) + 1, round(3.0 / res) + 1 : round(17.0 / res) + 1] = False
    return OccupancyGrid(free=free, resolution=res, origin=(-res, -res, 0.0), source=f"ring {height:g} m")


def walk(points, speed: float = 1.4, rate: float = 10.0, t0: float = 0.0, noise: float = 0.0, seed: int = 0):
    """Poses (t, x, y, theta) along a polyline at constant speed, heading along the motion."""
    rng = np.random.default_rng(seed)
    pts = np.asarray(points, float)
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    n = int(cum[-1] / (speed / rate)) + 1
    s = np.linspace(0.0, cum[-1], n)
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = (s - cum[k]) / np.where(lengths[k] > 0, lengths[k], 1.0)
    xy = pts[k] + seg[k] * frac[:, None] + rng.normal(0.0, noise, (n, 2))
    theta = np.arctan2(seg[k, 1], seg[k, 0])
    t = t0 + np.arange(n) / rate
    return [(float(a), float(b), float(c), float(d)) for a, b, c, d in zip(t, xy[:, 0], xy[:, 1], theta)]


def graph_for(layout: Layout, goals, params: am.estimation.Params):
    grid = am.rasterize(layout)
    return am.build_graph(grid, goals, node_spacing=params.node_spacing)


def run(est, poses, robots=None):
    return est.run(poses, robots)


def assert_same_estimates(a, b, *, atol: float = 1e-12, v: bool = True) -> None:
    """Two runs' estimates agree one by one: times, goals and states exactly, probabilities
    (and, with ``v``, the motion validation) within ``atol``; more than five of them."""
    assert len(a) == len(b) > 5
    for x, y in zip(a, b):
        assert x.t == y.t and x.goal_ids == y.goal_ids and x.state == y.state
        np.testing.assert_allclose(x.p_goals, y.p_goals, rtol=0, atol=atol)
        assert abs(x.p_unknown - y.p_unknown) <= atol and abs(x.p_irrational - y.p_irrational) <= atol
        if v:
            np.testing.assert_allclose(x.v, y.v, rtol=0, atol=atol)
