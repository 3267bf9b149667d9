"""Generalized Voronoi diagram of the free space, traced into a pixel graph.

The GVD is computed as the topology-preserving thinning of the free space
(scikit-image's ``skeletonize``): the result is one cell thin, 8-connected,
runs along the middle of every aisle, stays connected within each connected
free region and keeps exactly one loop around every free-standing obstacle
(thinning preserves the number of holes). Corner spurs are pruned afterwards.

Everything here works on pixel ids (indices into the skeleton's pixel list);
:mod:`aislemind.graph._graph` turns the result into world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage as ndi
from scipy import sparse
from scipy.sparse import csgraph
from skimage.morphology import skeletonize

__all__ = ["PixelGraph", "gvd_mask", "trace_skeleton", "prune"]

Prune = Literal["spurs", "dead-ends", "none"]

# 4-neighbour offsets first, then the two "forward" diagonals
_FWD4 = ((0, 1), (1, 0))
_FWD_DIAG = ((1, 1), (1, -1))


def gvd_mask(free: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The GVD of a free-space mask: its one-cell-thin, topology-preserving skeleton."""
    skel = skeletonize(np.array(free, dtype=bool))  # a writable copy: the grid is read-only
    return _break_squares(skel)


_EIGHT = np.ones((3, 3), dtype=bool)


def _is_simple(win: NDArray[np.bool_]) -> bool:
    """Whether removing the centre of a 3x3 window keeps the local topology (and is not an end)."""
    fg = win.copy()
    fg[1, 1] = False
    if fg.sum() < 2 or ndi.label(fg, structure=_EIGHT)[1] != 1:
        return False
    bg, _ = ndi.label(~fg)
    bg[1, 1] = 0
    touching = {bg[0, 1], bg[1, 0], bg[1, 2], bg[2, 1]} - {0}
    return len(touching) == 1


def _break_squares(skel: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Remove one simple pixel from every 2x2 block Zhang-Suen thinning leaves (where diagonals cross)."""
    pad = np.pad(skel, 1)
    while True:
        sq = pad[:-1, :-1] & pad[1:, :-1] & pad[:-1, 1:] & pad[1:, 1:]
        blocks = np.argwhere(sq)
        if blocks.size == 0:
            break
        changed = False
        for r, c in blocks:
            cells = [(r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1)]
            if not all(pad[i, j] for i, j in cells):
                continue  # already broken by an earlier removal
            for i, j in cells:
                if 1 <= i < pad.shape[0] - 1 and 1 <= j < pad.shape[1] - 1 and _is_simple(pad[i - 1 : i + 2, j - 1 : j + 2]):
                    pad[i, j] = False
                    changed = True
                    break
        if not changed:
            break  # no pixel can go without changing the topology: leave the block
    return pad[1:-1, 1:-1].copy()


@dataclass
class PixelGraph:
    """A multigraph whose edges are ordered chains of skeleton pixels.

    Attributes
    ----------
    rc : (P, 2) int array
        (row, col) of every skeleton pixel.
    node_pixel : list of int
        Representative pixel of each node.
    node_kind : list of str
        'junction', 'end' or 'loop'.
    edges : list of (u, v, pixels)
        ``pixels`` is an int array of pixel ids from node u's pixel to node v's pixel.
    """

    rc: NDArray[np.intp]
    node_pixel: list[int] = field(default_factory=list)
    node_kind: list[str] = field(default_factory=list)
    edges: list[tuple[int, int, NDArray[np.intp]]] = field(default_factory=list)

    def degree(self) -> NDArray[np.intp]:
        deg = np.zeros(len(self.node_pixel), dtype=np.intp)
        for u, v, _ in self.edges:
            deg[u] += 1
            deg[v] += 1
        return deg


def _adjacency(skel: NDArray[np.bool_]) -> tuple[NDArray[np.intp], sparse.csr_matrix]:
    """Pixel coordinates and the 8-adjacency of a skeleton, without redundant diagonals.

    A diagonal pair is linked only when neither of the two 4-neighbours it shares is
    a skeleton pixel: otherwise the path through that 4-neighbour already connects
    them, and the diagonal would create a spurious triangle (and fake junctions).
    """
    rows, cols = skel.shape
    pad = np.pad(skel, 1)
    ids = np.full(pad.shape, -1, dtype=np.int64)
    rr, cc = np.nonzero(pad)
    n = rr.size
    ids[rr, cc] = np.arange(n)
    src: list[NDArray[np.int64]] = []
    dst: list[NDArray[np.int64]] = []
    for dr, dc in _FWD4:
        other = ids[rr + dr, cc + dc]
        ok = other >= 0
        src.append(ids[rr, cc][ok])
        dst.append(other[ok])
    for dr, dc in _FWD_DIAG:
        other = ids[rr + dr, cc + dc]
        shared = pad[rr + dr, cc] | pad[rr, cc + dc]
        ok = (other >= 0) & ~shared
        src.append(ids[rr, cc][ok])
        dst.append(other[ok])
    s = np.concatenate(src)
    d = np.concatenate(dst)
    data = np.ones(2 * s.size, dtype=np.int8)
    adj = sparse.csr_matrix((data, (np.concatenate([s, d]), np.concatenate([d, s]))), shape=(n, n))
    return np.stack([rr - 1, cc - 1], axis=1), adj


def trace_skeleton(skel: NDArray[np.bool_], clearance: NDArray[np.float64]) -> PixelGraph:
    """Trace a skeleton mask into nodes (junctions, ends) and pixel-chain edges."""
    rc, adj = _adjacency(skel)
    n = rc.shape[0]
    g = PixelGraph(rc=rc)
    if n == 0:
        return g
    deg = np.diff(adj.indptr)
    is_node = deg != 2
    node_of = np.full(n, -1, dtype=np.int64)

    # junction pixels that touch form one node
    junction = deg >= 3
    jid = np.flatnonzero(junction)
    if jid.size:
        sub = adj[jid][:, jid]
        ncomp, lab = csgraph.connected_components(sub, directed=False)
        clear = clearance[rc[jid, 0], rc[jid, 1]]
        order = np.lexsort((-clear, lab))  # best clearance first within each cluster
        first = np.ones(order.size, dtype=bool)
        first[1:] = lab[order][1:] != lab[order][:-1]
        reps = jid[order[first]]
        for k in range(ncomp):
            g.node_pixel.append(int(reps[k]))
            g.node_kind.append("junction")
        node_of[jid] = lab
    for p in np.flatnonzero(deg <= 1):
        node_of[p] = len(g.node_pixel)
        g.node_pixel.append(int(p))
        g.node_kind.append("end")

    # node-to-node adjacencies (e.g. an end pixel touching a junction) are edges of one step
    coo = sparse.triu(adj, k=1).tocoo()
    both = is_node[coo.row] & is_node[coo.col]
    seen: set[tuple[int, int]] = set()
    for a, b in zip(coo.row[both], coo.col[both]):
        u, v = int(node_of[a]), int(node_of[b])
        if u == v or (min(u, v), max(u, v)) in seen:
            continue
        seen.add((min(u, v), max(u, v)))
        g.edges.append((u, v, _with_reps(g, u, v, np.array([a, b]))))

    # chains of degree-2 pixels: order them all with one depth-first search from a
    # virtual root linked to one end of every chain (any pixel of a closed loop)
    chain = np.flatnonzero(~is_node)
    if chain.size == 0:
        return g
    sub = adj[chain][:, chain].tocsr()
    ncomp, lab = csgraph.connected_components(sub, directed=False)
    in_deg = np.diff(sub.indptr)
    start = np.full(ncomp, -1, dtype=np.int64)
    ends = np.flatnonzero(in_deg <= 1)
    start[lab[ends[::-1]]] = ends[::-1]  # the first end pixel of each chain
    loops = np.flatnonzero(start < 0)
    if loops.size:
        first_px = np.full(ncomp, chain.size, dtype=np.int64)
        np.minimum.at(first_px, lab, np.arange(chain.size))
        start[loops] = first_px[loops]
    m = chain.size
    ext = sparse.bmat(
        [[sub, sparse.csr_matrix((np.ones(ncomp), (start, np.zeros(ncomp))), shape=(m, 1))],
         [sparse.csr_matrix((np.ones(ncomp), (np.zeros(ncomp), start)), shape=(1, m)), None]],
        format="csr",
    )
    order = csgraph.depth_first_order(ext, m, directed=False, return_predecessors=False)[1:]
    labs = lab[order]
    cuts = np.flatnonzero(np.diff(labs)) + 1
    is_loop = np.zeros(ncomp, dtype=bool)
    is_loop[loops] = True
    indptr, indices = adj.indptr, adj.indices
    for run in np.split(order, cuts):
        px = chain[run]
        if is_loop[lab[run[0]]]:
            u = len(g.node_pixel)
            g.node_pixel.append(int(px[0]))
            g.node_kind.append("loop")
            g.edges.append((u, u, np.concatenate([px, px[:1]])))
            continue
        a_nb = [q for q in indices[indptr[px[0]] : indptr[px[0] + 1]] if is_node[q]]
        b_nb = [q for q in indices[indptr[px[-1]] : indptr[px[-1] + 1]] if is_node[q]]
        if px.size == 1:
            if len(a_nb) < 2:
                continue
            qa, qb = a_nb[0], a_nb[1]
        else:
            if not a_nb or not b_nb:
                continue
            qa, qb = a_nb[0], b_nb[0]
        u, v = int(node_of[qa]), int(node_of[qb])
        g.edges.append((u, v, _with_reps(g, u, v, np.concatenate([[qa], px, [qb]]))))
    return g


def _with_reps(g: PixelGraph, u: int, v: int, px: NDArray[np.intp]) -> NDArray[np.intp]:
    """Make a chain start at node u's and end at node v's representative pixel."""
    ru, rv = g.node_pixel[u], g.node_pixel[v]
    parts = [px]
    if px[0] != ru:
        parts.insert(0, np.array([ru]))
    if px[-1] != rv:
        parts.append(np.array([rv]))
    return np.concatenate(parts).astype(np.intp)


def chain_length(rc: NDArray[np.intp], px: NDArray[np.intp]) -> float:
    """Length of a pixel chain in cells (steps of 1 or sqrt 2)."""
    if px.size < 2:
        return 0.0
    d = np.diff(rc[px], axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def prune(
    g: PixelGraph,
    clearance: NDArray[np.float64],
    mode: Prune = "spurs",
    *,
    spur_factor: float = 1.5,
    keep: set[int] | None = None,
) -> PixelGraph:
    """Remove dead-end branches and merge the degree-2 nodes this leaves.

    ``mode='spurs'`` removes a branch ending in a dead end when it is no longer than
    ``spur_factor`` times the clearance at the junction it leaves (plus two cells):
    the branches thinning grows into the corners of the free space. Real dead-end
    aisles are longer and stay. ``mode='dead-ends'`` removes every dead-end branch
    until none is left (the paper's choice; a lone corridor keeps its centre line).
    ``clearance`` is in cells. Nodes in ``keep`` are never removed or merged.
    """
    keep = keep or set()
    # a lone skeleton pixel (a tiny free pocket) is still a place; a tip pruned below is not
    lone = {k for k, d in enumerate(g.degree()) if d == 0}
    if mode == "none":
        return _drop_isolated(_merge_degree2(g, keep), keep | lone)
    for _ in range(64):
        deg = g.degree()
        drop: set[int] = set()
        by_root: dict[int, list[int]] = {}
        for k, (u, v, px) in enumerate(g.edges):
            if u == v:
                continue
            for tip, root in ((u, v), (v, u)):
                if deg[tip] != 1 or deg[root] < 3 or tip in keep:
                    continue
                if mode == "spurs":
                    rr, cc = g.rc[g.node_pixel[root]]
                    limit = spur_factor * clearance[rr, cc] + 2.0
                    if chain_length(g.rc, px) > limit:
                        continue
                by_root.setdefault(root, []).append(k)
        for root, ks in by_root.items():
            if len(ks) >= deg[root]:
                # only dead ends meet here (a tree-shaped free space): keep the two longest
                # so that the line through the junction survives, as in a lone corridor
                ks = sorted(ks, key=lambda k: chain_length(g.rc, g.edges[k][2]))[:-2]
            drop.update(ks)
        if not drop:
            break
        g.edges = [e for k, e in enumerate(g.edges) if k not in drop]
        g = _merge_degree2(g, keep)
    return _drop_isolated(_merge_degree2(g, keep), keep | lone)


def _merge_degree2(g: PixelGraph, keep: set[int]) -> PixelGraph:
    """Join the two edges at every node of degree 2 into one (except nodes in keep)."""
    edges: dict[int, tuple[int, int, NDArray[np.intp]]] = dict(enumerate(g.edges))
    incident: dict[int, set[int]] = {}
    for k, (u, v, _) in edges.items():
        incident.setdefault(u, set()).add(k)
        incident.setdefault(v, set()).add(k)
    next_id = len(edges)
    for node in range(len(g.node_pixel)):
        ks = incident.get(node, set())
        if len(ks) != 2 or node in keep:
            continue  # a self-loop alone (an isolated ring) also keeps its node
        if any(edges[k][0] == edges[k][1] for k in ks):
            continue  # a self-loop plus one branch is degree 3, not 2: a real junction
        k1, k2 = ks
        (u1, v1, p1), (u2, v2, p2) = edges.pop(k1), edges.pop(k2)
        a, pa = (u1, p1) if v1 == node else (v1, p1[::-1])  # pa ends at node
        b, pb = (v2, p2) if u2 == node else (u2, p2[::-1])  # pb starts at node
        for end, k in ((u1, k1), (v1, k1), (u2, k2), (v2, k2)):
            incident[end].discard(k)
        edges[next_id] = (a, b, np.concatenate([pa, pb[1:]]))
        incident[a].add(next_id)
        incident[b].add(next_id)
        next_id += 1
    g.edges = list(edges.values())
    return g


def _drop_isolated(g: PixelGraph, keep: set[int]) -> PixelGraph:
    """Renumber nodes, dropping those no edge uses (except kept ones)."""
    used = {u for u, _, _ in g.edges} | {v for _, v, _ in g.edges} | set(keep)
    old = sorted(used)
    remap = {o: i for i, o in enumerate(old)}
    out = PixelGraph(rc=g.rc)
    out.node_pixel = [g.node_pixel[o] for o in old]
    out.node_kind = [g.node_kind[o] for o in old]
    out.edges = [(remap[u], remap[v], px) for u, v, px in g.edges]
    return out
