"""Compiled (numba) kernels of the graph: where robot discs cut its edges, the path-distance
chains round cut edges, the walk round robots, bilinear reads of the walking distance fields,
and the way out of the cells too near a wall for a walker's body.

Plain loops, compiled on first use and cached on disk (``cache=True``);
``NUMBA_DISABLE_JIT=1`` runs them as plain Python. References: ``tests/test_jit.py``,
``tests/test_robot_blocking.py``, ``tests/test_field.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "band_exits",
    "band_fill",
    "discs_cut",
    "field_sample",
    "fill_chains",
    "walk_round",
]


@njit(cache=True, nogil=True)
def _segment_point(ax, ay, bx, by, px, py):
    abx, aby = bx - ax, by - ay
    denom = abx * abx + aby * aby
    t = ((px - ax) * abx + (py - ay) * aby) / denom if denom > 0 else 0.0
    t = min(max(t, 0.0), 1.0)
    return math.hypot(px - (ax + abx * t), py - (ay + aby * t))


@njit(cache=True, nogil=True)
def _narrowest_gap(ax, ay, bx, by, ca, cb, px, py, radius):
    """Smallest ``c(x) + |x - p| - radius`` over the points x of segment a -> b within
    ``radius`` of p, metres (``inf`` if none is).

    ``c`` (the clearance, metres) runs linearly from ``ca`` at a to ``cb`` at b. Along
    the segment (arc length s) the quantity is ``ca + k s + hypot(s - s0, h)`` with
    ``k = (cb - ca) / L``, s0 the foot of p and h its distance from the line: convex
    in s, least at ``s0 - k h / sqrt(1 - k^2)`` when ``|k| < 1`` (else at the end it
    falls towards), clipped to the part inside the disc.
    """
    dx, dy = bx - ax, by - ay
    length = math.hypot(dx, dy)
    if length <= 0.0:
        d = math.hypot(px - ax, py - ay)
        return min(ca, cb) + d - radius if d <= radius else np.inf
    ux, uy = dx / length, dy / length
    s0 = (px - ax) * ux + (py - ay) * uy
    h = abs((px - ax) * uy - (py - ay) * ux)
    if h > radius:
        return np.inf
    half = math.sqrt(max(radius * radius - h * h, 0.0))
    lo = max(s0 - half, 0.0)
    hi = min(s0 + half, length)
    if lo > hi:  # only rounding separates the disc from the segment: its nearest point
        lo = hi = min(max(s0, 0.0), length)
    k = (cb - ca) / length
    if k <= -1.0:
        s = hi
    elif k >= 1.0:
        s = lo
    else:
        s = min(max(s0 - k * h / math.sqrt(1.0 - k * k), lo), hi)
    return ca + k * s + math.hypot(s - s0, h) - radius


@njit(cache=True, nogil=True)
def discs_cut(a, b, clear_a, clear_b, owner, n_edges, bucket_start, bucket_seg, origin, cell, shape, reach, robots, radius, width):
    """(n_edges,) which edges robots cut: those with a segment a[s] -> b[s] (owned by
    edge ``owner[s]``) that comes within ``radius`` of a robot where the free width
    beside the disc is less than ``width`` (metres; ``inf``: wherever the disc meets it).

    The free width beside the disc at a point x of the segment inside the disc is
    estimated as ``c(x) + |x - p| - radius`` (see :func:`_narrowest_gap`), with the
    clearance c interpolated linearly between ``clear_a[s]`` and ``clear_b[s]``.
    Segments are bucketed by midpoint in square cells of ``cell`` metres from
    ``origin`` (``shape`` = (ny, nx) cells; bucket i holds
    ``bucket_seg[bucket_start[i]:bucket_start[i + 1]]``); ``reach`` = radius + half the
    longest segment bounds how far a cut segment's midpoint can be from the robot.
    """
    out = np.zeros(n_edges, dtype=np.bool_)
    ny, nx = shape
    every = not width < np.inf
    for r in range(robots.shape[0]):
        px, py = robots[r, 0], robots[r, 1]
        x0 = max(int(math.floor((px - reach - origin[0]) / cell)), 0)
        x1 = min(int(math.floor((px + reach - origin[0]) / cell)), nx - 1)
        y0 = max(int(math.floor((py - reach - origin[1]) / cell)), 0)
        y1 = min(int(math.floor((py + reach - origin[1]) / cell)), ny - 1)
        for cy in range(y0, y1 + 1):
            for cx in range(x0, x1 + 1):
                i = cy * nx + cx
                for q in range(bucket_start[i], bucket_start[i + 1]):
                    s = bucket_seg[q]
                    e = owner[s]
                    if out[e] or _segment_point(a[s, 0], a[s, 1], b[s, 0], b[s, 1], px, py) > radius:
                        continue
                    if every or _narrowest_gap(
                        a[s, 0], a[s, 1], b[s, 0], b[s, 1], clear_a[s], clear_b[s], px, py, radius
                    ) < width:
                        out[e] = True
    return out


@njit(cache=True, nogil=True)
def fill_chains(m, cols, d_core, inner_node, inner_chain, inner_pos, inner_s, chain_a, chain_b, chain_len, first_cut, last_cut):
    """In place: each chain node's distance to goal columns ``cols`` from its chain's two
    ends, ``min(d_a + s, d_b + L - s)``, using only the side no cut edge separates it from."""
    for i in range(inner_node.shape[0]):
        c = inner_chain[i]
        s = inner_s[i]
        from_a = inner_pos[i] <= first_cut[c]
        from_b = inner_pos[i] > last_cut[c]
        rest = chain_len[c] - s
        for j in range(cols.shape[0]):
            best = np.inf
            if from_a:
                best = d_core[chain_a[c], j] + s
            if from_b:
                best = min(best, d_core[chain_b[c], j] + rest)
            m[inner_node[i], cols[j]] = best
    return m


@njit(cache=True, nogil=True)
def field_sample(fields, cols, rc):
    """Bilinear samples of several walking distance fields at many points, metres.

    The batched form of :func:`~aislemind.graph.sample_field`, in grid coordinates: the
    four cell centres round each point take part where finite (free and reached), their
    weights renormalised. Compiled (numba); it checks nothing.

    Parameters
    ----------
    fields : (n, rows, cols) ndarray of float
        A stack of fields, e.g. :func:`~aislemind.graph.walking_distance_fields`.
    cols : (g,) ndarray of int
        The fields to sample (indices into ``fields``).
    rc : (P, 2) ndarray of float
        Continuous (row, col) grid points (:meth:`OccupancyGrid.world_to_continuous`).

    Returns
    -------
    (P, g) ndarray of float64
        ``inf`` where none of a point's four neighbouring cell centres is finite.
    """
    n_goals = cols.shape[0]
    rows, n_cols = fields.shape[1], fields.shape[2]
    n = rc.shape[0]
    out = np.full((n, n_goals), np.inf)
    for i in range(n):
        y = rc[i, 0] - 0.5
        x = rc[i, 1] - 0.5
        r0 = math.floor(y)
        c0 = math.floor(x)
        fy = y - r0
        fx = x - c0
        for j in range(n_goals):
            total = 0.0
            mass = 0.0
            plain = 0.0
            count = 0
            for dr in range(2):
                r = int(r0) + dr
                if r < 0 or r >= rows:
                    continue
                wy = fy if dr else 1.0 - fy
                for dc in range(2):
                    c = int(c0) + dc
                    if c < 0 or c >= n_cols:
                        continue
                    v = fields[cols[j], r, c]
                    if v < np.inf:
                        w = wy * (fx if dc else 1.0 - fx)
                        total += w * v
                        mass += w
                        plain += v
                        count += 1
            if mass > 1e-9:
                out[i, j] = total / mass
            elif count:  # the point sits on the centre of an unreached cell: its finite neighbours
                out[i, j] = plain / count
    return out


@njit(cache=True, nogil=True)
def _heap_push(hd, hi, size, d, i):
    """Push (d, i) on the binary min-heap held in ``hd``/``hi`` (``size`` entries); new size."""
    k = size
    hd[k], hi[k] = d, i
    while k > 0:
        up = (k - 1) // 2
        if hd[up] <= hd[k]:
            break
        hd[up], hd[k] = hd[k], hd[up]
        hi[up], hi[k] = hi[k], hi[up]
        k = up
    return size + 1


@njit(cache=True, nogil=True)
def _heap_pop(hd, hi, size):
    """Pop the smallest (d, i) from the heap; returns d, i and the new size."""
    d, i = hd[0], hi[0]
    size -= 1
    hd[0], hi[0] = hd[size], hi[size]
    k = 0
    while True:
        a = 2 * k + 1
        if a >= size:
            break
        if a + 1 < size and hd[a + 1] < hd[a]:
            a += 1
        if hd[k] <= hd[a]:
            break
        hd[a], hd[k] = hd[k], hd[a]
        hi[a], hi[k] = hi[k], hi[a]
        k = a
    return d, i, size


@njit(cache=True, nogil=True)
def walk_round(indptr, nbr, length, allowed, way, walked, pattern, walk, dirty, out):
    """The walk round robots from the dirty nodes, in place (``PathDistances.walking_detour``).

    For each goal j: a Dijkstra search over the nodes with ``dirty[:, j]`` (their way to the
    goal is longer for the robots), each starting at its best step to a clean neighbour
    ``k`` (``length + walk[k, j]``), stepping only between dirty nodes; ``out[i, j]`` becomes
    the distance found minus ``walk[i, j]`` (at least 0), ``inf`` where no clean node is
    reached. ``indptr``, ``nbr``, ``length`` are the CSR adjacency (both directions),
    ``allowed`` which entries are open now, ``walked[way[e], pattern[j]]`` whether the walker
    to goal j walks entry e's way at all (goals with the same closed ways share a column);
    clean nodes' ``out`` is left as it is.
    """
    n, g = walk.shape
    dist = np.empty(n)
    # a node is pushed once as a start and once per improvement along an entry
    hd = np.empty(n + nbr.shape[0])
    hi = np.empty(n + nbr.shape[0], dtype=np.int64)
    for j in range(g):
        any_dirty = False
        for i in range(n):
            if dirty[i, j]:
                any_dirty = True
                break
        if not any_dirty:
            continue
        size = 0
        for i in range(n):
            dist[i] = np.inf
            if not dirty[i, j]:
                continue
            best = np.inf
            for e in range(indptr[i], indptr[i + 1]):
                k = nbr[e]
                if allowed[e] and walked[way[e], pattern[j]] and not dirty[k, j]:
                    best = min(best, length[e] + walk[k, j])
            dist[i] = best
            if best < np.inf:
                size = _heap_push(hd, hi, size, best, i)
        while size > 0:
            d, i, size = _heap_pop(hd, hi, size)
            if d > dist[i]:
                continue
            for e in range(indptr[i], indptr[i + 1]):
                k = nbr[e]
                if allowed[e] and walked[way[e], pattern[j]] and dirty[k, j]:
                    nd = d + length[e]
                    if nd < dist[k]:
                        dist[k] = nd
                        size = _heap_push(hd, hi, size, nd, k)
        for i in range(n):
            if dirty[i, j]:
                out[i, j] = max(dist[i] - walk[i, j], 0.0) if dist[i] < np.inf else np.inf
    return out


@njit(cache=True, nogil=True)
def _push_grow(hd, hi, size, d, k):
    """``_heap_push`` onto arrays that double when full; returns them and the new size."""
    if size == hd.shape[0]:
        hd2, hi2 = np.empty(2 * size), np.empty(2 * size, dtype=np.int64)
        hd2[:size], hi2[:size] = hd[:size], hi[:size]
        hd, hi = hd2, hi2
    return hd, hi, _heap_push(hd, hi, size, d, k)


@njit(cache=True, nogil=True)
def band_exits(cfree, free, depth):
    """Each free cell's nearest roomy cell along the floor: a multi-source Dijkstra
    (8 neighbours, steps of 1 and sqrt 2 cells) from the cells of ``cfree`` into the other
    cells of ``free``, no farther than ``depth`` cells (``_field.walking_distance_field``).

    Returns ``src`` (rows, cols) int64, the flat index of the nearest ``cfree`` cell (itself
    on ``cfree``; -1 where none is within ``depth``), and ``dist`` (rows, cols) float64, the
    steps to it in cells (``inf`` where ``src`` is -1).
    """
    rows, cols = free.shape
    src = np.full((rows, cols), -1, dtype=np.int64)
    dist = np.full((rows, cols), np.inf)
    hd = np.empty(1024)
    hi = np.empty(1024, dtype=np.int64)
    size = 0
    diag = math.sqrt(2.0)
    for r in range(rows):
        for c in range(cols):
            if not cfree[r, c]:
                continue
            src[r, c] = r * cols + c
            dist[r, c] = 0.0
            edge = False  # a roomy cell next to a cramped free one seeds the search
            for dr in range(-1, 2):
                for dc in range(-1, 2):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < rows and 0 <= cc < cols and free[rr, cc] and not cfree[rr, cc]:
                        edge = True
            if edge:
                hd, hi, size = _push_grow(hd, hi, size, 0.0, r * cols + c)
    while size > 0:
        d, k, size = _heap_pop(hd, hi, size)
        r, c = k // cols, k % cols
        if d > dist[r, c]:
            continue
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr, cc = r + dr, c + dc
                if not (0 <= rr < rows and 0 <= cc < cols) or not free[rr, cc] or cfree[rr, cc]:
                    continue
                if dr != 0 and dc != 0 and not (free[r + dr, c] and free[r, c + dc]):
                    continue  # no cutting through the corner of an obstacle cell
                nd = d + (diag if dr != 0 and dc != 0 else 1.0)
                if nd <= depth and nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    src[rr, cc] = src[r, c]
                    hd, hi, size = _push_grow(hd, hi, size, nd, rr * cols + cc)
    return src, dist


@njit(cache=True, nogil=True)
def _band_search(best, free, band, exit_dist, res, seed_r, seed_c, depth, outward):
    """One Dijkstra search into the cells of ``band`` (8 neighbours, steps of 1 and sqrt 2
    cells, no corner cutting past a non-free cell), lowering ``best`` (metres) in place.
    ``outward``: from every finite cell of ``best`` not in ``band`` that borders the band,
    stepping only to cells whose ``exit_dist`` (floor steps to the nearest roomy cell) is
    larger, so a way never climbs back towards room, nor crosses a gap to the band beyond;
    else from the cell ``(seed_r, seed_c)`` alone, at most ``depth`` cells of steps."""
    rows, cols = best.shape
    hd = np.empty(1024)
    hi = np.empty(1024, dtype=np.int64)
    size = 0
    diag = math.sqrt(2.0)
    if outward:
        for r in range(rows):
            for c in range(cols):
                if band[r, c] or not best[r, c] < np.inf:
                    continue
                near = False
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        rr, cc = r + dr, c + dc
                        if 0 <= rr < rows and 0 <= cc < cols and band[rr, cc]:
                            near = True
                if near:
                    hd, hi, size = _push_grow(hd, hi, size, best[r, c], r * cols + c)
    else:
        hd, hi, size = _push_grow(hd, hi, size, best[seed_r, seed_c], seed_r * cols + seed_c)
    base = best[seed_r, seed_c] if not outward else 0.0
    while size > 0:
        d, k, size = _heap_pop(hd, hi, size)
        r, c = k // cols, k % cols
        if d > best[r, c]:
            continue
        here = exit_dist[r, c] if band[r, c] else 0.0
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if dr == 0 and dc == 0:
                    continue
                rr, cc = r + dr, c + dc
                if not (0 <= rr < rows and 0 <= cc < cols) or not band[rr, cc]:
                    continue
                if dr != 0 and dc != 0 and not (free[r + dr, c] and free[r, c + dc]):
                    continue
                if outward and not exit_dist[rr, cc] > here:
                    continue
                nd = d + (diag if dr != 0 and dc != 0 else 1.0) * res
                if not outward and (nd - base) / res > depth + 1e-9:
                    continue
                if nd < best[rr, cc]:
                    best[rr, cc] = nd
                    hd, hi, size = _push_grow(hd, hi, size, nd, rr * cols + cc)


@njit(cache=True, nogil=True)
def band_fill(out, free, roomy, band, exit_dist, depth, res, goal_r, goal_c):
    """The walking distance of the cramped cells near walls, in place
    (``_field.walking_distance_field``): the smaller of two searches into the cells of
    ``band``, 8 neighbours, steps of 1 and sqrt 2 cells, ``res`` metres a cell, no corner
    cutting. From the reached ``roomy`` cells at their value in ``out`` (metres), stepping
    only away from room (to cells of larger ``exit_dist``, the floor steps to the nearest
    roomy cell from ``band_exits``): every cramped cell whose way to room is reached gets
    a value, and none from beyond a gap too narrow for a body. And from the goal's own
    cell ``(goal_r, goal_c)`` at 0 when it is cramped (pass -1 otherwise), at most
    ``depth`` cells of steps, so the last steps onto a goal at a wall approach it."""
    rows, cols = out.shape
    best = out.astype(np.float64)  # the searches' own values: out's float32 would round them
    _band_search(best, free, band, exit_dist, res, 0, 0, depth, True)
    if 0 <= goal_r < rows and 0 <= goal_c < cols and band[goal_r, goal_c]:
        from_goal = np.full((rows, cols), np.inf)
        from_goal[goal_r, goal_c] = 0.0
        _band_search(from_goal, free, band, exit_dist, res, goal_r, goal_c, depth, False)
        for r in range(rows):
            for c in range(cols):
                if from_goal[r, c] < best[r, c]:
                    best[r, c] = from_goal[r, c]
    for r in range(rows):
        for c in range(cols):
            if band[r, c]:
                out[r, c] = best[r, c]
    return out
