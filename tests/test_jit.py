"""The compiled kernels against the numpy references they replace, and brute force."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from _reference import (
    association,
    forward_step,
    modulated_distance,
    transition_matrix,
    validation,
    viterbi_step,
)
from aislemind._buckets import bucket_points
from aislemind.estimation import _jit as est_jit
from aislemind.graph import segment_point_distance
from aislemind.maps import OccupancyGrid


def _numpy_line_of_sight(grid, a, b, step=0.5, margin=0.0):
    """The numpy sphere tracing that ``line_of_sight`` used before it was compiled."""
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
    ca = grid.world_to_continuous(a).reshape(-1, 2)
    cb = grid.world_to_continuous(b).reshape(-1, 2)
    free, clear = grid.free, grid.clearance / grid.resolution
    rows, cols = grid.shape
    keep_out = margin / grid.resolution
    guard = keep_out + 1.5 if keep_out > 0 else 0.0

    def free_at(p):
        rc = np.floor(p).astype(np.intp)
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < rows) & (rc[:, 1] >= 0) & (rc[:, 1] < cols)
        r, c = np.where(inside, rc[:, 0], 0), np.where(inside, rc[:, 1], 0)
        ok = inside & free[r, c]
        if guard:
            ok &= clear[r, c] >= guard
        return ok, r, c

    d = cb - ca
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.where(length > 0, length, 1.0)[:, None]
    visible = free_at(cb)[0].copy()
    s = np.zeros(len(ca))
    active = np.flatnonzero(visible)
    while active.size:
        ok, r, c = free_at(ca[active] + u[active] * s[active, None])
        visible[active[~ok]] = False
        s[active] += np.maximum(clear[r, c] - 1.5 - keep_out, step)
        active = active[ok & (s[active] < length[active])]
    return visible.reshape(a.shape[:-1])


def _numpy_visible_from(grid, xy, n_rays=4096):
    """The numpy ray casting that ``visible_from`` used before it was compiled."""
    o = grid.world_to_continuous(np.asarray(xy, float))
    rows, cols = grid.shape
    steps = np.arange(0.0, float(np.hypot(rows, cols)) + 1.0, 0.5)
    ang = 2.0 * np.pi * np.arange(n_rays) / n_rays
    d_all = np.stack([np.sin(ang), np.cos(ang)], axis=1)
    rc = np.floor(o + d_all[:, None, :] * steps[None, :, None]).astype(np.int64)
    inside = (rc[..., 0] >= 0) & (rc[..., 0] < rows) & (rc[..., 1] >= 0) & (rc[..., 1] < cols)
    ok = np.zeros(inside.shape, bool)
    ok[inside] = grid.free[rc[..., 0][inside], rc[..., 1][inside]]
    first_bad = np.argmin(ok, axis=1)  # every ray leaves the grid, so each has a bad step
    reach = np.maximum((first_bad - 1) * 0.5, 0.0)
    rr, cc = np.nonzero(grid.free)
    dr, dc = rr + 0.5 - o[0], cc + 0.5 - o[1]
    lo = np.floor((np.arctan2(dr, dc) % (2.0 * np.pi)) / (2.0 * np.pi / n_rays)).astype(np.int64) % n_rays
    mask = np.zeros(grid.shape, dtype=bool)
    mask[rr, cc] = np.hypot(dr, dc) <= np.minimum(reach[lo], reach[(lo + 1) % n_rays]) + 0.5
    return mask


@pytest.fixture(scope="module")
def clutter():
    """A 20 m x 12 m room at 5 cm, yawed, with 40 random boxes."""
    rng = np.random.default_rng(0)
    free = np.ones((240, 400), dtype=bool)
    free[[0, -1], :] = free[:, [0, -1]] = False
    for _ in range(40):
        r, c = rng.integers(0, 230), rng.integers(0, 390)
        free[r : r + rng.integers(1, 12), c : c + rng.integers(1, 12)] = False
    return OccupancyGrid(free=free, resolution=0.05, origin=(1.0, -2.0, 0.3))


def _points(grid, rng, n):
    xy = grid.cell_to_world(np.stack([rng.uniform(-5, 245, n), rng.uniform(-5, 405, n)], axis=1))
    return xy


@pytest.mark.parametrize("margin", [0.0, 0.3])
def test_line_of_sight_equals_the_numpy_sphere_tracing(clutter, margin):
    rng = np.random.default_rng(1)
    a, b = _points(clutter, rng, 4000), _points(clutter, rng, 4000)
    got = clutter.line_of_sight(a, b, margin=margin)
    assert_array_equal(got, _numpy_line_of_sight(clutter, a, b, margin=margin))
    assert 0.1 < got.mean() < 0.9  # both outcomes are exercised


def test_a_blocked_sight_line_really_crosses_a_wall(clutter):
    # brute force: sample the segment every 1/100 cell; a line called blocked must
    # touch a non-free cell (or leave the map), and a line clear of walls by a cell is seen
    rng = np.random.default_rng(2)
    a, b = _points(clutter, rng, 600), _points(clutter, rng, 600)
    got = clutter.line_of_sight(a, b)
    s = np.linspace(0, 1, 4000)[None, :, None]
    pts = a[:, None, :] + (b - a)[:, None, :] * s
    rc = np.floor(clutter.world_to_continuous(pts)).astype(int)
    inside = (rc[..., 0] >= 0) & (rc[..., 0] < 240) & (rc[..., 1] >= 0) & (rc[..., 1] < 400)
    on_free = np.zeros(inside.shape, bool)
    on_free[inside] = clutter.free[rc[..., 0][inside], rc[..., 1][inside]]
    dense_clear = on_free.all(axis=1)
    assert not (~got & dense_clear).any()
    assert got.sum() > 50


@pytest.mark.parametrize("n_rays", [64, 4096])
def test_visible_from_equals_the_numpy_ray_casting(clutter, n_rays):
    rng = np.random.default_rng(13)
    points = _points(clutter, rng, 12)
    points = points[clutter.is_free(points)][:5]
    assert len(points) >= 3
    for xy in points:
        got = clutter.visible_from(xy, n_rays=n_rays)
        assert_array_equal(got, _numpy_visible_from(clutter, xy, n_rays))
        assert got[clutter.world_to_cell(xy)[0], clutter.world_to_cell(xy)[1]]  # a point sees its own cell
        assert not (got & ~clutter.free).any()


def test_free_points_equals_is_free(clutter):
    pts = _points(clutter, np.random.default_rng(3), 5000)
    assert_array_equal(est_jit.free_points(clutter.world_to_continuous(pts), clutter.free), clutter.is_free(pts))


@pytest.mark.parametrize("cell", [0.3, 2.0, 15.0, 200.0])
def test_nearest_nodes_equals_sorting_all(cell):
    rng = np.random.default_rng(4)
    pts = rng.uniform(0, 50, (700, 2))
    pts[:40] = np.round(pts[:40])  # some ties in distance
    pts[40:60] = pts[:20]  # and duplicates
    b = bucket_points(pts, cell)
    for _ in range(60):
        x, y = rng.uniform(-30, 80, 2)  # inside and outside the points' box
        if rng.random() < 0.3:
            x, y = np.round([x, y])
        for k in (1, 5, 24, 700, 900):
            d, i = est_jit.nearest_nodes(pts, b.origin, b.cell, b.shape, b.start, b.order, x, y, k)
            ref = np.sqrt((pts[:, 0] - x) ** 2 + (pts[:, 1] - y) ** 2)
            order = np.argsort(ref, kind="stable")[: min(k, 700)]
            assert_array_equal(i, order)
            assert_array_equal(d, ref[order])


def _association_case(rng, visible_p=0.6):
    P, H, K = int(rng.integers(1, 18)), int(rng.integers(1, 10)), int(rng.integers(1, 30))
    pos = rng.uniform(0, 5, (P, 2))
    nodes = rng.uniform(0, 5, (K, 2))
    visible = rng.random((P, K)) < visible_p
    headings = rng.uniform(-np.pi, np.pi, H)
    return pos, headings, nodes, visible


@pytest.mark.parametrize("use_heading", [True, False])
def test_association_equals_the_numpy_kernel(use_heading):
    rng = np.random.default_rng(5)
    for _ in range(200):
        pos, headings, nodes, visible = _association_case(rng, visible_p=rng.choice([0.0, 0.1, 0.6, 1.0]))
        sigma = float(rng.choice([0.07, 0.5, 2.0]))
        c, ok = est_jit.association(pos, headings, nodes, visible, sigma, use_heading)
        c_ref, ok_ref = association(pos, headings, nodes, visible, sigma, use_heading=use_heading)
        assert_array_equal(ok, ok_ref)
        assert_allclose(c, c_ref, rtol=1e-12, atol=1e-300)


def test_association_where_every_visible_node_is_behind():
    # Φ = 0 for the only visible node: the heading term is dropped, not divided by zero
    pos = np.array([[0.0, 0.0]])
    nodes = np.array([[-1.0, 0.0], [3.0, 0.0]])
    visible = np.array([[True, False]])
    c, ok = est_jit.association(pos, np.array([0.0]), nodes, visible, 0.5, True)
    assert ok[0, 0] and c[0, 0, 0] == 1.0 and c[0, 0, 1] == 0.0


def test_motion_distances_equal_the_numpy_kernel():
    rng = np.random.default_rng(6)
    for _ in range(200):
        pos, headings, nodes, visible = _association_case(rng)
        c, ok = association(pos, headings, nodes, visible, 0.5)
        g = int(rng.integers(1, 6))
        f = rng.uniform(0, 40, (len(nodes), g))
        f[rng.random(f.shape) < 0.3] = np.inf  # goals cut off from some nodes
        approach = np.hypot(*(nodes[None] - pos[:, None]).transpose(2, 0, 1))
        base = rng.uniform(0, 10, (len(pos), g))
        for use_approach in (False, True):
            got = est_jit.motion_distances(c, ok, f, approach, use_approach, base)
            ref = base[:, None, :] + modulated_distance(c, f, approach[:, None, :] if use_approach else None)
            assert_allclose(got, ref, rtol=1e-12)


def test_geodesic_walk_is_the_best_visible_node():
    rng = np.random.default_rng(7)
    approach = rng.uniform(0, 5, (17, 20))
    visible = rng.random((17, 20)) < 0.4
    geo = rng.uniform(0, 30, (20, 4))
    ref = np.min(np.where(visible[:, :, None], approach[:, :, None] + geo[None], np.inf), axis=1)
    assert_array_equal(est_jit.geodesic_walk(approach, visible, geo), ref)


def test_robots_hide_equals_brute_force():
    rng = np.random.default_rng(8)
    pos = rng.uniform(0, 20, (17, 2))
    goals = rng.uniform(0, 20, (5, 2))
    robots = rng.uniform(0, 20, (24, 2))
    seen = rng.random((17, 5)) < 0.8
    d = segment_point_distance(pos[:, None, None, :], goals[None, :, None, :], robots[None, None, :, :])
    ref = seen & ~(d <= 1.0).any(axis=2)
    got = est_jit.robots_hide(pos, goals, robots, 1.0, seen.copy())
    assert_array_equal(got, ref)
    assert (ref != seen).any()


def test_sight_shortcut_takes_the_straight_line_where_seen():
    rng = np.random.default_rng(9)
    pos, goals = rng.uniform(0, 20, (6, 2)), rng.uniform(0, 20, (3, 2))
    d = rng.uniform(0, 40, (6, 4, 3))
    seen = rng.random((6, 3)) < 0.5
    straight = np.hypot(*(goals[None] - pos[:, None]).transpose(2, 0, 1))
    ref = np.where(seen[:, None, :], np.minimum(straight[:, None, :], d), d)
    assert_allclose(est_jit.sight_shortcut(d.copy(), seen, pos, goals), ref, rtol=1e-15)


def test_motion_validation_equals_the_numpy_kernel():
    rng = np.random.default_rng(10)
    for _ in range(300):
        P, H, g = int(rng.integers(2, 18)), int(rng.integers(2, 10)), int(rng.integers(1, 6))
        d_all = rng.uniform(0, 20, (P, H, g))
        d_all[rng.random(d_all.shape) < 0.1] = np.inf
        if rng.random() < 0.2:
            d_all[1:, 1:, 0] = 7.0  # every alternative ties for goal 0
        ok = rng.random((P, H)) < 0.8
        v, defined, real_ok = est_jit.motion_validation(d_all, ok, 1e-9)
        assert real_ok == ok[0, 0]
        if not real_ok:
            continue
        v_ref, defined_ref = validation(d_all[0, 0], d_all[1:, 1:][ok[1:, 1:]].reshape(-1, g))
        assert_array_equal(defined, defined_ref)
        assert_allclose(v, v_ref, rtol=1e-12, atol=1e-15)


def test_rational_loglik_equals_brute_force():
    """The von Mises walker's log-likelihood ratio per goal, against the definition: the real
    move's weight exp(−β d) over the mean weight of the alternatives (rows and slots 1..), the
    ones that cannot reach the goal weighing 0; a goal no alternative reaches carries no
    evidence; a real move that cannot reach a goal some alternative reaches is marked cut.
    With persistence κ_p each position's weight is multiplied by exp(κ_p cos τ), τ its turn
    from the last move (``turn`` holds cos τ per position, row 0 the real move's); with
    reorientation ρ the ratio is that of the mixture (1 − ρ) · persistent + ρ · memoryless."""
    rng = np.random.default_rng(12)
    seen = {"formula": 0, "none": 0, "cut": 0}
    for _ in range(300):
        P, H, g = int(rng.integers(2, 10)), int(rng.integers(2, 6)), int(rng.integers(1, 5))
        d_all = rng.uniform(0, 20, (P, H, g))
        d_all[rng.random(d_all.shape) < 0.15] = np.inf
        if rng.random() < 0.3:
            d_all[:, :, 0] = np.inf  # robots close every way to goal 0 round here
        ok = rng.random((P, H)) < 0.9
        beta = float(rng.uniform(0.5, 20.0))
        turn = np.cos(rng.uniform(-np.pi, np.pi, P))
        kp = 0.0 if rng.random() < 0.3 else float(rng.uniform(0.1, 8.0))
        rho = float(rng.choice([0.0, 1.0, rng.uniform(0.01, 0.99)]))
        out, defined, cut = est_jit.rational_loglik(d_all, ok, beta, turn, kp, rho)
        if not ok[0, 0]:
            assert not defined.any() and not cut.any() and not out.any()
            continue
        alt = d_all[1:, 1:][ok[1:, 1:]].reshape(-1, g)
        alt_turn = np.broadcast_to(turn[1:, None], (P - 1, H - 1))[ok[1:, 1:]]
        for j in range(g):
            reach = np.isfinite(alt[:, j])
            if not reach.any():  # no alternative reaches j: no evidence, also where the real pose is cut off
                assert not defined[j] and not cut[j] and out[j] == 0.0
                seen["none"] += 1
            elif not np.isfinite(d_all[0, 0, j]):
                assert defined[j] and cut[j]
                seen["cut"] += 1
            else:
                weight = np.where(reach, np.exp(-beta * np.where(reach, alt[:, j], 0.0) + kp * alt_turn), 0.0)
                ref = np.log(np.exp(-beta * d_all[0, 0, j] + kp * turn[0]) / np.mean(weight))
                if kp > 0 and rho > 0:  # a share rho of the moves keeps no direction: the mixture
                    w0 = np.where(reach, np.exp(-beta * np.where(reach, alt[:, j], 0.0)), 0.0)
                    memoryless = np.exp(-beta * d_all[0, 0, j]) / np.mean(w0)
                    ref = np.log((1 - rho) * np.exp(ref) + rho * memoryless)
                assert defined[j] and not cut[j]
                assert_allclose(out[j], ref, rtol=1e-9, atol=1e-9)
                seen["formula"] += 1
    assert min(seen.values()) > 20  # every case met


@pytest.mark.parametrize("viterbi", [True, False])
def test_hmm_step_equals_the_numpy_steps(viterbi):
    rng = np.random.default_rng(11)
    for _ in range(200):
        g = int(rng.integers(0, 6))
        rates = rng.uniform([0.01, 0.0, 0.0, 0.01], [0.9, 0.9 / (g + 1), 0.1, 0.9])
        log_prev = np.log(rng.dirichlet(np.ones(g + 2)))
        b = rng.uniform(0.0, 1.0, g + 2)
        new, psi = est_jit.hmm_step(log_prev, b, *rates, 1e-9, viterbi)
        t = transition_matrix(g, *rates)
        bb = np.maximum(b, 1e-9)
        with np.errstate(divide="ignore"):
            if viterbi:
                ref, psi_ref = viterbi_step(log_prev, np.log(t), np.log(bb))
                assert_array_equal(psi, psi_ref)
            else:
                ref = np.log(forward_step(np.exp(log_prev) / np.exp(log_prev).sum(), t, bb))
        ref = ref - np.log(np.sum(np.exp(ref - ref.max()))) - ref.max()
        assert_allclose(new, ref, rtol=1e-12, atol=1e-12)
        assert_allclose(est_jit.softmax(new).sum(), 1.0, rtol=1e-14)


def test_transition_matrix_equals_the_reference():
    rng = np.random.default_rng(3)
    for g in range(6):
        rates = rng.uniform([0.01, 0.0, 0.0, 0.01], [0.9, 0.9 / (g + 1), 0.1, 0.9])
        t = est_jit.transition_matrix(g, *rates)
        assert_allclose(t, transition_matrix(g, *rates), rtol=0, atol=0)
        assert_allclose(t.sum(axis=1), 1.0, rtol=1e-15)


_SCRIPT = """
import json
import aislemind as am
from aislemind.estimation import Estimator
fp = am.load_map("example")
g = am.build_graph(fp.grid, [am.Goal("north", 15.0, 16.5), am.Goal("south", 24.0, 1.5)], node_spacing=1.0)
est = Estimator(g)
out = [est.update(0.1 * k, 1.5, 2.0 + 0.14 * k, 1.5708, robots=[[1.5, 9.0 - 0.1 * k]]) for k in range(25)]
print(json.dumps([[*map(float, o.p_goals), o.p_unknown, o.p_irrational] for o in out if o is not None]))
"""


def test_the_kernels_run_as_plain_python_with_the_jit_disabled():
    # NUMBA_DISABLE_JIT=1 (for debugging) must give the compiled estimates
    import json
    import os
    import subprocess
    import sys

    def estimates(**env):
        proc = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, env={**os.environ, **env}, timeout=300)
        assert proc.returncode == 0, proc.stderr
        return np.array(json.loads(proc.stdout))

    compiled, plain = estimates(), estimates(NUMBA_DISABLE_JIT="1")
    assert compiled.shape[0] > 10  # about one update per 0.2 m walked
    assert_allclose(plain, compiled, rtol=1e-9, atol=1e-12)


def test_move_turns_equals_the_definition():
    """``move_turns`` (the estimator's turns in one compiled call): row 0 the cosine of the real
    move's turn from the last direction, then one row per alternative l' + r·circle[k] on a free
    cell, in the circle's order; and the wanderer's ratio, a von Mises of concentration κ_p
    against a random direction, mixed with the random one by the reorientation ρ."""
    rng = np.random.default_rng(5)
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    circle = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    for _ in range(200):
        free = rng.random((40, 50)) < 0.8
        res, ox, oy = 0.1, float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3))
        l_prev = np.array([ox + rng.uniform(0, 5), oy + rng.uniform(0, 4)])
        r, here, prev = float(rng.uniform(0.05, 0.6)), float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(-np.pi, np.pi))
        kp, rho = float(rng.uniform(0.1, 6.0)), float(rng.choice([0.0, 1.0, rng.uniform(0.01, 0.99)]))
        pts = l_prev + r * circle
        cells = np.stack([(pts[:, 1] - oy) / res, (pts[:, 0] - ox) / res], axis=1)
        turn, wander = est_jit.move_turns(cells, circle, here, prev, free, kp, rho)
        rc = np.floor(cells).astype(int)
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < 40) & (rc[:, 1] >= 0) & (rc[:, 1] < 50)
        keep = np.zeros(16, bool)
        keep[inside] = free[rc[inside, 0], rc[inside, 1]]
        assert_allclose(turn, np.concatenate([[np.cos(here - prev)], np.cos(ang[keep] - prev)]), atol=1e-12)
        if keep.sum() == 0:
            assert wander == 0.0
            continue
        w = np.exp(kp * turn[0]) / np.mean(np.exp(kp * turn[1:]))
        assert wander == pytest.approx(np.log((1 - rho) * w + rho), abs=1e-9)
