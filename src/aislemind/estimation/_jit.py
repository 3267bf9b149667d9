"""Compiled (numba) kernels of the estimator's per-update hot path and of its HMM.

Each kernel is a plain loop over small arrays that computes what a numpy
reference computes (the plain references are in ``tests/_reference.py``; the tests
compare them, and brute force). At the sizes of one update
(17 positions, 9 headings, a few dozen nodes, up to 5 goals) numpy spends most of
its time dispatching calls; these loops do not. They are compiled on first use and
cached on disk (``cache=True``), so only the first run on a machine pays the
compilation. ``NUMBA_DISABLE_JIT=1`` runs them as plain Python, for debugging.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# numba kernels call kernels by direct reference: an allowed private cross-import (ALLOWED in tests/test_api.py)
from ..graph._jit import _segment_point, field_sample
from ..maps._sight_jit import _march
from ._kernels import _TWO_LOG_PI

__all__ = [
    "association",
    "backtrack",
    "field_motion",
    "free_points",
    "geodesic_walk",
    "hmm_step",
    "motion_distances",
    "motion_validation",
    "nearest_nodes",
    "rational_loglik",
    "robots_hide",
    "round_discs",
    "sight_shortcut",
    "softmax",
    "transition_matrix",
    "visibility",
    "visible_detour",
]

_TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True)
def visibility(pos_rc, node_rc, centre_rc, spread_cells, free, clear, min_step):
    """(P, K) which nodes each position sees (continuous (row, col) cells throughout).

    A node whose sight line from the centre keeps ``spread_cells`` of clearance is
    seen from every position within that distance of the centre (each position's
    sight line lies in that tube); only the other nodes are traced position by position.
    """
    n_pos, n_nodes = pos_rc.shape[0], node_rc.shape[0]
    out = np.empty((n_pos, n_nodes), dtype=np.bool_)
    for k in range(n_nodes):
        tube = spread_cells > 0.0 and _march(
            centre_rc[0], centre_rc[1], node_rc[k, 0], node_rc[k, 1], free, clear, spread_cells, min_step
        )
        for p in range(n_pos):
            out[p, k] = tube or _march(pos_rc[p, 0], pos_rc[p, 1], node_rc[k, 0], node_rc[k, 1], free, clear, 0.0, min_step)
    return out


@njit(cache=True, nogil=True)
def association(positions, headings, node_xy, visible, sigma, use_heading):
    """Compiled the reference ``association`` (``tests/_reference.py``): ``(c, ok)``, c (P, H, K)."""
    n_pos, n_head, n_nodes = positions.shape[0], headings.shape[0], node_xy.shape[0]
    c = np.zeros((n_pos, n_head, n_nodes))
    ok = np.zeros((n_pos, n_head), dtype=np.bool_)
    logg = np.empty(n_nodes)
    bearing = np.empty(n_nodes)
    logw = np.empty(n_nodes)
    two_var = 2.0 * sigma * sigma
    for p in range(n_pos):
        for k in range(n_nodes):
            dx = node_xy[k, 0] - positions[p, 0]
            dy = node_xy[k, 1] - positions[p, 1]
            logg[k] = -(dx * dx + dy * dy) / two_var if visible[p, k] else -np.inf
            bearing[k] = math.atan2(dy, dx)
        for h in range(n_head):
            dead = True
            for k in range(n_nodes):
                if not visible[p, k]:
                    logw[k] = -np.inf
                elif use_heading:
                    diff = bearing[k] - headings[h]
                    theta = abs((diff + math.pi) % _TWO_PI - math.pi)
                    rest = math.pi - theta
                    logw[k] = logg[k] + ((math.log(rest) - _TWO_LOG_PI) if rest > 0.0 else -np.inf)
                else:
                    logw[k] = logg[k]
                if logw[k] > -np.inf:
                    dead = False
            if dead:  # Φ zeroes every visible node: the distance term alone
                for k in range(n_nodes):
                    logw[k] = logg[k]
            top = -np.inf
            for k in range(n_nodes):
                top = max(top, logw[k])
            if not top > -np.inf:
                continue
            s = 0.0
            for k in range(n_nodes):
                if visible[p, k]:
                    w = math.exp(logw[k] - top)
                    c[p, h, k] = w
                    s += w
            for k in range(n_nodes):
                c[p, h, k] /= s
            ok[p, h] = True
    return c, ok


@njit(cache=True, nogil=True)
def motion_distances(c, ok, weighted, approach, use_approach, base):
    """Modulated distance (P, H, g): ``base_pj + Σ_k c_phk (a_pk + W_kj)`` over the nodes
    that reach goal j (``W_kj`` finite), renormalised; ``inf`` where none does.

    ``weighted`` (K, g) is the node → goal term (path distances, or robots' detours),
    ``approach`` (P, K) the straight way from each position to each node (added when
    ``use_approach``), ``base`` (P, g) a per-position term added to every heading.
    """
    n_pos, n_head, n_nodes = c.shape
    n_goals = weighted.shape[1]
    d = np.full((n_pos, n_head, n_goals), np.inf)
    for p in range(n_pos):
        for h in range(n_head):
            if not ok[p, h]:
                continue
            for j in range(n_goals):
                mass = 0.0
                total = 0.0
                for k in range(n_nodes):
                    w = weighted[k, j]
                    if w < np.inf:
                        ck = c[p, h, k]
                        mass += ck
                        total += ck * (w + approach[p, k]) if use_approach else ck * w
                if mass > 1e-300:
                    d[p, h, j] = base[p, j] + total / mass
    return d


@njit(cache=True, nogil=True)
def geodesic_walk(approach, visible, geodesic):
    """(P, g) ``min_k a_pk + G_kj`` over the nodes each position sees (``inf`` if none)."""
    n_pos, n_nodes = approach.shape
    n_goals = geodesic.shape[1]
    out = np.full((n_pos, n_goals), np.inf)
    for p in range(n_pos):
        for k in range(n_nodes):
            if visible[p, k]:
                for j in range(n_goals):
                    out[p, j] = min(out[p, j], approach[p, k] + geodesic[k, j])
    return out


@njit(cache=True, nogil=True)
def visible_detour(approach, visible, base, detour, walk):
    """(P, g) extra walk robots force from each position. The shortest way through a node in
    sight, ``cut = min_k a_pk + B_kj + X_kj`` (``approach`` (P, K) metres to the nodes,
    ``visible`` (P, K), ``base`` (K, g) the nodes' walking distances, ``detour`` (K, g) the
    extra walk robots force from them, ``inf`` where cut), against the same without robots,
    ``free = min_k a_pk + B_kj``: where they are equal (to rounding) the robots leave the
    position's way alone and nothing is added; otherwise the position walks ``cut``, which
    is added as ``cut - walk`` (``walk`` (P, g) the positions' own walking distances, so the
    distance becomes ``cut``). Subtracting ``free`` instead would subtract the way through
    the nodes' own excess over the taut walk, which differs between the way round and the
    way the robot closed (it under-counted progress round a robot by up to 0.4 m per metre).
    Where the robots' effect begins the distance steps up by the nodes' own excess,
    ``free - walk`` (a few decimetres in aisles). 0 where no node is in sight; ``inf`` where
    every way in sight is cut off. It does not depend on the heading.

    A node in sight that the walker cannot walk straight to on its way to goal j is no way
    there: one whose way, ``a_pk + B_kj``, is shorter than the position's own walking distance
    by more than a metre (and 1 %), as through a hole a cell wide in a wall, which a point sees
    through and a body's field goes round (the triangle inequality of the walking distance)."""
    n_pos, n_nodes = approach.shape
    n_goals = base.shape[1]
    out = np.zeros((n_pos, n_goals))
    for p in range(n_pos):
        for j in range(n_goals):
            free = np.inf
            cut = np.inf
            short = 0.99 * walk[p, j] - 1.0 if walk[p, j] < np.inf else -np.inf  # (no walk reaches: none left out)
            for k in range(n_nodes):
                if visible[p, k]:
                    w = approach[p, k] + base[k, j]
                    if w < short:
                        continue
                    free = min(free, w)
                    cut = min(cut, w + detour[k, j])
            if free < np.inf and cut > free + 1e-9 * (1.0 + free):
                # (a position no walk reaches, walk inf, keeps the difference: inf - inf is NaN)
                out[p, j] = max(cut - walk[p, j], cut - free) if walk[p, j] < np.inf else cut - free
    return out


@njit(cache=True, nogil=True)
def robots_hide(positions, goals, robots, radius, seen):
    """Clear ``seen[p, j]`` (in place) where a robot disc meets the segment position p -> goal j."""
    for p in range(positions.shape[0]):
        for j in range(goals.shape[0]):
            if not seen[p, j]:
                continue
            for r in range(robots.shape[0]):
                if _segment_point(positions[p, 0], positions[p, 1], goals[j, 0], goals[j, 1], robots[r, 0], robots[r, 1]) <= radius:
                    seen[p, j] = False
                    break
    return seen


@njit(cache=True, nogil=True)
def motion_validation(d_all, ok, tie):
    """Compiled step 10 on the (P, H, g) distances: row (0, 0) is the real pose, rows
    (1:, 1:) the alternatives. Returns ``(v, defined, real_ok)`` as
    the reference ``validation`` on the defined alternatives."""
    n_pos, n_head, n_goals = d_all.shape
    v = np.zeros(n_goals)
    defined = np.zeros(n_goals, dtype=np.bool_)
    if not ok[0, 0]:
        return v, defined, False
    for j in range(n_goals):
        hi = -np.inf
        lo = np.inf
        for p in range(1, n_pos):
            for h in range(1, n_head):
                if ok[p, h]:
                    x = d_all[p, h, j]
                    if abs(x) < np.inf:
                        hi = max(hi, x)
                        lo = min(lo, x)
        spread = hi - lo
        dj = d_all[0, 0, j]
        if not abs(dj) < np.inf:
            defined[j] = True  # an unreachable goal has a definite v of 0
        elif abs(spread) < np.inf and spread > tie:
            defined[j] = True
            v[j] = min(max((hi - dj) / spread, 0.0), 1.0)
    return v, defined, True


@njit(cache=True, nogil=True)
def sight_shortcut(d, seen, positions, goals):
    """In place: ``d[p, h, j] = min(d[p, h, j], |positions[p] - goals[j]|)`` where ``seen[p, j]``."""
    n_pos, n_head, n_goals = d.shape
    for p in range(n_pos):
        for j in range(n_goals):
            if seen[p, j]:
                straight = math.hypot(goals[j, 0] - positions[p, 0], goals[j, 1] - positions[p, 1])
                for h in range(n_head):
                    d[p, h, j] = min(straight, d[p, h, j])
    return d


@njit(cache=True, nogil=True)
def _offer(best_d, best_i, d, i):
    """Insert (d, i) into the sorted k-best lists if it beats the last (ties: lower index first)."""
    k = best_d.shape[0]
    if d > best_d[k - 1] or (d == best_d[k - 1] and i >= best_i[k - 1]):
        return
    j = k - 1
    while j > 0 and (best_d[j - 1] > d or (best_d[j - 1] == d and best_i[j - 1] > i)):
        best_d[j] = best_d[j - 1]
        best_i[j] = best_i[j - 1]
        j -= 1
    best_d[j] = d
    best_i[j] = i


@njit(cache=True, nogil=True)
def nearest_nodes(points, origin, cell, shape, start, order, x, y, k):
    """The ``k`` points nearest (x, y): ``(distances, indices)``, nearest first, ties by
    lower index (what a stable sort of all distances gives).

    ``origin, cell, shape, start, order`` bucket the points (see ``aislemind._buckets``).
    Square rings of buckets are searched outwards from the query's; a point in ring
    R + 1 or beyond is farther than R cells, so the search stops once the k-th best is
    within R cells: the cost follows the points near the query, not all of them.
    """
    n = points.shape[0]
    k = min(k, n)
    best_d = np.full(k, np.inf)
    best_i = np.full(k, n, dtype=np.intp)
    if k == 0:
        return best_d, best_i
    ny, nx = shape
    cx = int(math.floor((x - origin[0]) / cell))
    cy = int(math.floor((y - origin[1]) / cell))
    r_max = max(abs(cx), abs(cx - (nx - 1)), abs(cy), abs(cy - (ny - 1)))
    for r in range(r_max + 1):
        for by in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
            edge_row = by == cy - r or by == cy + r
            step = 1 if edge_row else 2 * r
            bx = cx - r
            while bx <= cx + r:
                if 0 <= bx < nx:
                    b = by * nx + bx
                    for q in range(start[b], start[b + 1]):
                        i = order[q]
                        dx = points[i, 0] - x
                        dy = points[i, 1] - y
                        _offer(best_d, best_i, math.sqrt(dx * dx + dy * dy), i)
                bx += step
        if best_d[k - 1] <= r * cell:
            break
    return best_d, best_i


@njit(cache=True, nogil=True)
def free_points(rc, free):
    """Whether each continuous (row, col) point ((n, 2) cells) lies on a free cell (False outside)."""
    rows, cols = free.shape
    out = np.zeros(rc.shape[0], dtype=np.bool_)
    for i in range(rc.shape[0]):
        r = math.floor(rc[i, 0])
        c = math.floor(rc[i, 1])
        if 0 <= r < rows and 0 <= c < cols:
            out[i] = free[int(r), int(c)]
    return out


@njit(cache=True, nogil=True)
def log_mix(x, y, rho):
    """``log((1 − rho) e^x + rho e^y)``: a share ``rho`` of moves by the walker whose
    log-likelihood is ``y``, the rest by the one of ``x`` (``rho`` in [0, 1])."""
    if rho <= 0.0:
        return x
    if rho >= 1.0:
        return y
    a = math.log1p(-rho) + x
    b = math.log(rho) + y
    hi = max(a, b)
    return hi + math.log(math.exp(a - hi) + math.exp(b - hi))


@njit(cache=True, nogil=True)
def move_turns(rc, circle, here, prev, free, persistence, reorientation):
    """``Estimator._turns`` in one call: the cosine of the turn from the last move's direction
    ``prev`` to the real move's ``here`` (row 0) and to each alternative whose continuous cell
    ``rc[k]`` ((n, 2), the point ``l' + r · circle[k]``) is free, in the circle's order (rows
    1..: the alternatives of :func:`free_points`); and the wandering walker's log-likelihood
    ratio of the real move's direction (von Mises of concentration ``persistence`` against a
    random direction, mixed with the random one by ``reorientation``, :func:`log_mix`)."""
    keep = free_points(rc, free)
    n = circle.shape[0]
    turn = np.empty(n + 1)
    turn[0] = math.cos(here - prev)
    cp, sp = math.cos(prev), math.sin(prev)
    m = 1
    for k in range(n):
        if keep[k]:
            turn[m] = circle[k, 0] * cp + circle[k, 1] * sp  # cos(angle_k - prev), circle[k] a unit vector
            m += 1
    turn = turn[:m]
    if m < 2:
        return turn, 0.0
    top = turn[1]
    for i in range(2, m):
        top = max(top, turn[i])
    s = 0.0
    for i in range(1, m):
        s += math.exp(persistence * (turn[i] - top))
    return turn, log_mix(persistence * (turn[0] - top) - math.log(s / (m - 1)), 0.0, reorientation)


@njit(cache=True, nogil=True)
def rational_loglik(d_all, ok, beta, turn, persistence, reorientation):
    """(g,) log-likelihood ratio of the real move under each goal against a random move.

    A walker heading for goal j picks among the alternative moves (rows 1.. of
    ``d_all``, (P, H, g) distances in metres, with ``ok`` (P, H); heading slot 0 is the
    real pose's, so the alternatives are rows 1.. and slots 1.., as in
    :func:`motion_validation`) with probability
    ``∝ exp(−β D_j)``; a random walker picks uniformly. The ratio for the real move
    (row 0, heading slot 0) is ``exp(−β d_j) / mean_a exp(−β D_aj)``, taken in logs
    (alternatives that cannot reach j count with probability 0). Returned with
    ``defined`` (g,): False where no alternative reaches j (also when the real pose
    cannot either: robots close every way to j round here, or the map leaves none; the
    caller decides what such a move says, see ``Estimator._direction_loglik``), and
    ``cut`` where the real pose cannot reach j while some alternative can (it stepped
    where the goal is cut off: the caller gives it a worst-case ratio).

    A walker keeps its direction too: with ``persistence`` κ_p > 0 a move ``a`` is chosen
    ``∝ exp(−β D_aj + κ_p turn_a)``, ``turn`` (at least P,) the cosine of each position's direction
    from the last move's (row 0: the real move's): the product of the pull towards j and the
    pull straight on, a von Mises round a direction between the two (a walker turning
    towards its goal over a few steps, not at once). With ``reorientation`` ρ > 0 a share ρ of
    the moves picks its direction anew: the move's probability is the mixture
    ``(1 − ρ) · persistent + ρ · memoryless`` (the latter ``∝ exp(−β D_aj)``), ρ = 1 the
    memoryless walker alone.
    """
    n_pos, n_head, n_goals = d_all.shape
    mixed = reorientation > 0.0 and persistence != 0.0  # (without persistence both walkers are one)
    out = np.zeros(n_goals)
    defined = np.zeros(n_goals, dtype=np.bool_)
    cut = np.zeros(n_goals, dtype=np.bool_)
    if not ok[0, 0]:
        return out, defined, cut
    for j in range(n_goals):
        lo = np.inf
        count = 0
        for p in range(1, n_pos):
            for h in range(1, n_head):
                if ok[p, h]:
                    count += 1
                    v = d_all[p, h, j]
                    if v < lo:
                        lo = v
        if count == 0 or not lo < np.inf:
            continue
        if not d_all[0, 0, j] < np.inf:  # stepped where j is cut off, where others keep it: worst case
            defined[j] = True
            cut[j] = True
            continue
        # the largest exponent first (the log-sum-exp shift); 0, at lo, when the walker keeps no direction
        top = 0.0
        if persistence != 0.0:
            top = -np.inf
            for p in range(1, n_pos):
                for h in range(1, n_head):
                    if ok[p, h]:
                        v = d_all[p, h, j]
                        if v < np.inf:
                            top = max(top, -beta * (v - lo) + persistence * (turn[p] - 1.0))
        s = 0.0
        fresh = 0.0  # the memoryless walker's sum (its largest exponent is 0, at lo)
        for p in range(1, n_pos):
            for h in range(1, n_head):
                if ok[p, h]:
                    v = d_all[p, h, j]
                    if v < np.inf:
                        s += math.exp(-beta * (v - lo) + persistence * (turn[p] - 1.0) - top)
                        if mixed:
                            fresh += math.exp(-beta * (v - lo))
        defined[j] = True
        x = -beta * (d_all[0, 0, j] - lo) + persistence * (turn[0] - 1.0) - top - math.log(s / count)
        if mixed:
            x = log_mix(x, -beta * (d_all[0, 0, j] - lo) - math.log(fresh / count), reorientation)
        out[j] = x
    return out, defined, cut


@njit(cache=True, nogil=True)
def round_discs(d, positions, goals, robots, radius, walk):
    """Add to ``d`` (P, H, g) the way round each robot disc on the straight line from a
    position to a goal it walks to straight (``walk`` (P, g) within 1 % + 5 cm of the
    straight distance), in place.

    The shortest way from A to B round a disc (centre C, radius R) that the segment
    crosses runs along the tangents and the arc between them:
    ``sqrt(|AC|² − R²) + sqrt(|BC|² − R²) + R (∠ACB − acos(R/|AC|) − acos(R/|BC|))``.
    A position or goal inside a disc adds nothing (the disc is a rough outline).
    """
    n_pos = positions.shape[0]
    n_head = d.shape[1]
    n_goals = goals.shape[0]
    for p in range(n_pos):
        ax, ay = positions[p, 0], positions[p, 1]
        for j in range(n_goals):
            bx, by = goals[j, 0], goals[j, 1]
            straight = math.hypot(bx - ax, by - ay)
            if not walk[p, j] <= 1.01 * straight + 0.05:
                continue  # walks round a wall: the disc is not on a straight line to it
            extra = 0.0
            for k in range(robots.shape[0]):
                cx, cy = robots[k, 0], robots[k, 1]
                if _segment_point(ax, ay, bx, by, cx, cy) >= radius:
                    continue
                da = math.hypot(ax - cx, ay - cy)
                db = math.hypot(bx - cx, by - cy)
                if da <= radius or db <= radius:
                    continue
                cos_ab = ((ax - cx) * (bx - cx) + (ay - cy) * (by - cy)) / (da * db)
                angle = math.acos(min(1.0, max(-1.0, cos_ab)))
                arc = angle - math.acos(radius / da) - math.acos(radius / db)
                if arc > 0.0:
                    extra += (
                        math.sqrt(da * da - radius * radius) + math.sqrt(db * db - radius * radius) + radius * arc - straight
                    )
            if extra > 0.0:
                for h in range(n_head):
                    d[p, h, j] += extra


@njit(cache=True, nogil=True)
def _logsumexp(a):
    m = -np.inf
    for x in a:
        m = max(m, x)
    if not abs(m) < np.inf:
        return m
    s = 0.0
    for x in a:
        s += math.exp(x - m)
    return m + math.log(s)


@njit(cache=True, nogil=True)
def softmax(log_p):
    """Normalised probabilities from unnormalised log-probabilities."""
    p = np.exp(log_p - _logsumexp(log_p))
    return p / p.sum()


@njit(cache=True, nogil=True)
def transition_matrix(g, alpha, beta, gamma, delta):
    """The paper's (g + 2) x (g + 2) transition matrix over ``[goals..., unknown, irrational]``:
    goal -> unknown α, unknown -> each goal β, unknown -> irrational γ, irrational ->
    unknown δ, the rest of each row stays. Needs ``1 - g β - γ >= 0`` (the caller checks)."""
    n = g + 2
    t = np.zeros((n, n))
    for i in range(g):
        t[i, i] = 1.0 - alpha
        t[i, g] = alpha
        t[g, i] = beta
    t[g, g] = max(1.0 - g * beta - gamma, 0.0)
    t[g, g + 1] = gamma
    t[g + 1, g] = delta
    t[g + 1, g + 1] = 1.0 - delta
    return t


@njit(cache=True, nogil=True)
def hmm_step(log_prev, b, alpha, beta, gamma, delta, floor, viterbi):
    """One HMM step on ``[goals..., unknown, irrational]`` with the paper's T (:func:`transition_matrix`).

    ``viterbi``: max-product on the log message (returns the back-pointers psi);
    otherwise sum-product on its probabilities (psi the identity). Returns
    ``(log_new - logsumexp(log_new), psi)``; ``log_new`` is all ``-inf`` if the belief
    underflowed (the caller raises). Needs ``1 - g beta - gamma >= 0`` (checked by the caller).
    """
    n = log_prev.shape[0]
    t = transition_matrix(n - 2, alpha, beta, gamma, delta)
    new = np.empty(n)
    psi = np.arange(n)
    if viterbi:
        for j in range(n):
            best = -np.inf
            arg = 0
            for i in range(n):
                lt = math.log(t[i, j]) if t[i, j] > 0.0 else -np.inf
                score = log_prev[i] + lt
                if score > best:
                    best = score
                    arg = i
            psi[j] = arg
            new[j] = best + math.log(max(b[j], floor))
    else:
        p = softmax(log_prev)
        for j in range(n):
            q = 0.0
            for i in range(n):
                q += p[i] * t[i, j]
            q *= max(b[j], floor)
            new[j] = math.log(q) if q > 0.0 else -np.inf
    top = _logsumexp(new)
    if abs(top) < np.inf:
        new -= top
    else:
        new[:] = -np.inf
    return new, psi


@njit(cache=True, nogil=True)
def backtrack(psi, n, state):
    """States of steps 0..n-1 on the Viterbi path ending in ``state`` after step n-1,
    following the back-pointers ``psi[i, s]`` (the predecessor of state s at step i)."""
    out = np.empty(n, dtype=np.intp)
    for i in range(n - 1, -1, -1):
        out[i] = state
        state = psi[i, state]
    return out


@njit(cache=True, nogil=True)
def field_motion(xy, theta, l_prev, r, circle, headings, oy, ox, res, free, clear, fields, cols, goal_xy,
                 robots, radius, blocked, detour, node_xy, node_rc, node_field, b_origin, b_cell, b_shape, b_start,
                 b_order, max_candidates, sigma):
    """One update's distances and motion validation with ``distance='field'`` in one call: the
    estimator's ``_alternatives``, ``_field_distances`` (with ``_robot_detour``) and
    :func:`motion_validation`, the same operations in the same order, on an unrotated grid
    (continuous cells ``(y - oy, x - ox) / res``).

    Position 0 is the real pose ``xy``, the others the alternatives ``l_prev + r * circle`` on
    free cells; heading slot 0 is ``theta``, the others ``headings[1:]``. The distances are
    the fields' samples (:func:`~aislemind.graph._jit.field_sample`); with robots, where they
    cut ways of the graph (``blocked`` (n_edges,)), the detour they force from the nodes near
    here (``detour`` (n_nodes, all goals), ``PathDistances.walking_detour``) taken through the nodes in sight
    (robot discs hiding nodes; :func:`visible_detour` with the nodes' walking distances
    ``node_field`` (n_nodes, all goals)), and the way round the discs (:func:`round_discs`).

    Returns
    -------
    d : (P, H, g) distances, metres; ok : (P, H) which are defined (all of them)
    v, defined : (g,) :func:`motion_validation`'s (``real_ok`` is always true here)
    """
    n_circle = circle.shape[0]
    n_head = headings.shape[0]
    n_goals = cols.shape[0]
    rows, n_cols = free.shape
    # the real pose, then the alternatives on free cells (_alternatives, free_points)
    pos = np.empty((n_circle + 1, 2))
    rc = np.empty((n_circle + 2, 2))  # the last row: the positions' centre
    pos[0, 0], pos[0, 1] = xy[0], xy[1]
    rc[0, 0], rc[0, 1] = (xy[1] - oy) / res, (xy[0] - ox) / res
    n_pos = 1
    for i in range(n_circle):
        px = l_prev[0] + r * circle[i, 0]
        py = l_prev[1] + r * circle[i, 1]
        ry, rx = (py - oy) / res, (px - ox) / res
        cr, cc = math.floor(ry), math.floor(rx)
        if 0 <= cr < rows and 0 <= cc < n_cols and free[int(cr), int(cc)]:
            pos[n_pos, 0], pos[n_pos, 1] = px, py
            rc[n_pos, 0], rc[n_pos, 1] = ry, rx
            n_pos += 1
    positions = pos[:n_pos]
    walk = field_sample(fields, cols, rc[:n_pos])  # (P, g)
    ok = np.ones((n_pos, n_head), dtype=np.bool_)
    d = np.empty((n_pos, n_head, n_goals))
    for p in range(n_pos):
        for h in range(n_head):
            for j in range(n_goals):
                d[p, h, j] = walk[p, j]
    if robots.shape[0] > 0 and n_goals > 0:
        cut = False
        for e in range(blocked.shape[0]):
            if blocked[e]:
                cut = True
                break
        if cut:
            _add_detour(d, walk, positions, rc, n_pos, robots, radius, detour, cols, node_xy, node_rc, node_field,
                        b_origin, b_cell, b_shape, b_start, b_order, max_candidates, sigma, oy, ox, res, free, clear)
        goals = np.empty((n_goals, 2))
        for j in range(n_goals):
            goals[j, 0], goals[j, 1] = goal_xy[cols[j], 0], goal_xy[cols[j], 1]
        round_discs(d, positions, goals, robots, radius, walk)
    v, defined, _ = motion_validation(d, ok, 1e-9)
    return d, ok, v, defined


@njit(cache=True, nogil=True)
def _add_detour(d, walk, positions, rc, n_pos, robots, radius, detour, cols, node_xy, node_rc, node_field,
                b_origin, b_cell, b_shape, b_start, b_order, max_candidates, sigma, oy, ox, res, free, clear):
    """:func:`field_motion`'s part of ``_robot_detour``: add to ``d`` the extra walk robots
    force, through the nodes near here in sight (:func:`visible_detour`)."""
    n_goals = cols.shape[0]
    cx, cy = 0.0, 0.0
    for p in range(n_pos):
        cx += positions[p, 0]
        cy += positions[p, 1]
    cx /= n_pos
    cy /= n_pos
    spread = -np.inf
    for p in range(n_pos):
        spread = max(spread, math.hypot(positions[p, 0] - cx, positions[p, 1] - cy))
    rc[n_pos, 0], rc[n_pos, 1] = (cy - oy) / res, (cx - ox) / res
    dist, idx = nearest_nodes(node_xy, b_origin, b_cell, b_shape, b_start, b_order, cx, cy, max_candidates)
    reach = dist[0] + 2 * spread + 4.0 * sigma
    n_keep = 0
    for k in range(dist.shape[0]):
        if dist[k] <= reach:
            n_keep += 1
    kept = np.empty(n_keep, dtype=np.intp)
    last = 0.0
    n_keep = 0
    for k in range(dist.shape[0]):
        if dist[k] <= reach:
            kept[n_keep] = idx[k]
            last = dist[k]
            n_keep += 1
    det = np.empty((n_keep, n_goals))
    any_detour = False
    for k in range(n_keep):
        for j in range(n_goals):
            det[k, j] = detour[kept[k], cols[j]]
            if det[k, j] != 0.0:
                any_detour = True
    if not any_detour:  # no way from any node near here is longer for the robots: nothing to add
        return
    nodes_rc = np.empty((n_keep, 2))
    nodes_xy = np.empty((n_keep, 2))
    for k in range(n_keep):
        nodes_rc[k, 0], nodes_rc[k, 1] = node_rc[kept[k], 0], node_rc[kept[k], 1]
        nodes_xy[k, 0], nodes_xy[k, 1] = node_xy[kept[k], 0], node_xy[kept[k], 1]
    visible = visibility(rc[:n_pos], nodes_rc, rc[n_pos], spread / res, free, clear, 0.5)
    # a robot disc hides the nodes behind it; only robots within reach of a sight line can
    n_near = 0
    for q in range(robots.shape[0]):
        if math.hypot(robots[q, 0] - cx, robots[q, 1] - cy) <= last + spread + radius:
            n_near += 1
    if n_near:
        near = np.empty((n_near, 2))
        n_near = 0
        for q in range(robots.shape[0]):
            if math.hypot(robots[q, 0] - cx, robots[q, 1] - cy) <= last + spread + radius:
                near[n_near, 0], near[n_near, 1] = robots[q, 0], robots[q, 1]
                n_near += 1
        robots_hide(positions, nodes_xy, near, radius, visible)
    seen = False
    for p in range(n_pos):
        for k in range(n_keep):
            if visible[p, k]:
                seen = True
    if not seen:
        return
    approach = np.empty((n_pos, n_keep))
    base = np.empty((n_keep, n_goals))
    for p in range(n_pos):
        for k in range(n_keep):
            approach[p, k] = math.hypot(nodes_xy[k, 0] - positions[p, 0], nodes_xy[k, 1] - positions[p, 1])
    for k in range(n_keep):
        for j in range(n_goals):
            base[k, j] = node_field[kept[k], cols[j]]
    out = visible_detour(approach, visible, base, det, walk)
    n_head = d.shape[1]
    for p in range(n_pos):
        for h in range(n_head):
            for j in range(n_goals):
                d[p, h, j] += out[p, j]
