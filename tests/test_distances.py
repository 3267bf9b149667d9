"""Path distances that robots cut, against detours computed by hand and a fresh Dijkstra."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.sparse.csgraph import dijkstra

from aislemind import ParameterError
from aislemind.graph import Goal, PathDistances, build_graph, segment_point_distance
from conftest import RES

# generate_warehouse(3, 3): the centre block (1, 1) spans x 15..23, y 8.4..10.8; the aisles
# around it have centre lines y 6.9 and 12.3, the cross aisles x 13 and 25.
GOALS = [Goal("A", 17.0, 12.3), Goal("B", 21.0, 12.3), Goal("C", 13.0, 9.6)]


@pytest.fixture(scope="module")
def graph(hall3x3):
    return build_graph(hall3x3[1], GOALS, node_spacing=1.0)


def goal_to_goal(dist, g, a, b):
    return dist.matrix[g.goal_nodes[g.goal_ids.index(a)], g.goal_ids.index(b)]


def test_free_distances(graph):
    d = PathDistances(graph)
    assert_allclose(goal_to_goal(d, graph, "A", "B"), 4.0, atol=3 * RES)
    assert_allclose(goal_to_goal(d, graph, "A", "C"), 4.0 + 2.7, atol=4 * RES)  # one turn at a crossing
    assert_allclose(d.matrix[graph.goal_nodes, np.arange(3)], 0.0, atol=0)
    assert_allclose(d.matrix[graph.goal_nodes[0]], d.matrix[graph.goal_nodes].T[0], atol=1e-9)  # symmetric


def test_parked_robot_forces_the_detour(graph):
    d = PathDistances(graph)
    assert d.update([[19.0, 12.3]])
    assert d.blocked.sum() >= 1
    # around the centre block: 4 left, 5.4 down, 12 right, 5.4 up, 4 left (four turns at crossings)
    assert_allclose(goal_to_goal(d, graph, "A", "B"), 4 + 5.4 + 12 + 5.4 + 4, atol=6 * RES)
    assert_allclose(goal_to_goal(d, graph, "A", "C"), 4.0 + 2.7, atol=4 * RES)  # unaffected


def test_goal_enclosed_by_robots_is_unreachable(graph):
    d = PathDistances(graph)
    assert d.update([[15.5, 12.3], [19.0, 12.3]])  # both sides of A along its aisle
    a = graph.goal_ids.index("A")
    col = d.matrix[:, a]
    assert col[graph.goal_nodes[a]] == 0.0
    assert np.isinf(col[graph.goal_nodes[1]]) and np.isinf(col[graph.goal_nodes[2]])
    assert np.isfinite(goal_to_goal(d, graph, "B", "C"))


def test_update_reports_changes(graph):
    d = PathDistances(graph)
    free = d.matrix.copy()
    assert not d.update(None)
    assert not d.update(np.zeros((0, 2)))
    assert d.update([[19.0, 12.3]])
    d.blocked.copy()
    n = d.recomputations
    assert not d.update([[19.0, 12.3]])
    assert not d.update(np.array([[19.0, 12.3], [np.nan, 1.0]]))  # non-finite robots are ignored
    assert d.recomputations <= n + 1
    assert d.update(None)
    assert_array_equal(d.matrix, free)
    assert not d.blocked.any()


def brute_force_blocked(g, robots, radius):
    out = np.zeros(g.n_edges, dtype=bool)
    margin = np.full(g.n_edges, np.inf)
    for e, poly in enumerate(g.edge_polylines):
        a, b = poly[:-1], poly[1:]
        for p in robots:
            dmin = segment_point_distance(a, b, np.asarray(p, float)).min()
            out[e] |= dmin <= radius
            margin[e] = min(margin[e], abs(dmin - radius))
    return out, margin


@pytest.mark.parametrize("radius", [0.3, 1.0, 2.5])
def test_blocked_by_matches_brute_force(graph, radius):
    # the paper's rule: every edge the disc meets (the default rule: tests/test_robot_blocking.py)
    d = PathDistances(graph, robot_radius=radius, worker_width=None)
    rng = np.random.default_rng(7)
    cut = 0
    for _ in range(5):
        robots = rng.uniform([-4, -4], [42, 23.2], size=(12, 2))  # some off the map
        ref, margin = brute_force_blocked(graph, robots, radius)
        got = d.blocked_by(robots)
        sure = margin > RES  # the query works on polylines simplified to within a quarter cell
        assert_array_equal(got[sure], ref[sure])
        cut += int(ref.sum())
    assert cut >= 5  # robots do cut edges (at 0.3 m, only those near an edge)


@pytest.mark.parametrize("worker_width", [0.6, None])
def test_incremental_equals_fresh_dijkstra(graph, worker_width):
    d = PathDistances(graph, worker_width=worker_width)
    rng = np.random.default_rng(3)
    nbr = [[] for _ in range(graph.n_nodes)]
    for u, v in graph.edge_nodes:
        nbr[u].append(v)
        nbr[v].append(u)
    pos = rng.choice(graph.n_nodes - len(graph.goals), size=8, replace=False)
    changed = 0
    for _ in range(150):
        pos = np.array([rng.choice(nbr[p]) for p in pos])
        robots = graph.node_xy[pos]
        changed += d.update(robots)
        fresh = dijkstra(graph.adjacency(d.blocked_by(robots)), directed=False, indices=graph.goal_nodes).T
        assert_allclose(d.matrix, fresh, rtol=1e-12, atol=0)  # contracted chains add in another order
    assert changed > 50


def test_bad_radius(graph):
    with pytest.raises(ParameterError, match=r"robot_radius must be a non-negative number of metres \(got -1"):
        PathDistances(graph, robot_radius=-1.0)
