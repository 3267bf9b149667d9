"""The Voronoi diagram and the graph built from it, against hand-computed geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from scipy import ndimage as ndi

from aislemind import AislemindWarning, GoalError, Layout, rasterize
from aislemind.graph import Goal, PathDistances, build_graph, gvd_mask, load_goals
from aislemind.twin import generate_warehouse
from conftest import RES, corridor_grid

EIGHT = np.ones((3, 3), dtype=bool)


def squares_left_are_junctions(mask):
    """Every 2x2 block the thinning leaves is one it cannot break: no pixel of it can go without
    changing the topology (four branches meeting there, each held by one of its pixels), as
    ``gvd_mask`` promises; anywhere else the skeleton is one cell thin."""
    from aislemind.graph._gvd import _is_simple

    pad = np.pad(mask, 1)
    for r, c in np.argwhere(pad[:-1, :-1] & pad[1:, :-1] & pad[:-1, 1:] & pad[1:, 1:]):
        if any(_is_simple(pad[i - 1 : i + 2, j - 1 : j + 2]) for i, j in ((r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1))):
            return False
    return True


def degrees(g):
    return np.bincount(g.edge_nodes.ravel(), minlength=g.n_nodes)


# -- closed-form cases ------------------------------------------------------------


def test_corridor_gvd_is_centre_line():
    grid = corridor_grid(10.0, 2.0)
    skel = gvd_mask(grid.free)
    y = grid.cell_to_world(np.argwhere(skel))[:, 1]
    assert_allclose(y, 1.0, atol=RES)  # within one cell of y = 1
    g = build_graph(grid)
    assert g.n_edges == 1 and g.cycle_rank() == 0
    poly = g.edge_polylines[0]
    assert_allclose(poly[:, 1], 1.0, atol=RES)
    # thinning shortens the line by about half the width at each end
    assert_allclose(g.edge_length[0], 10.0 - 2.0, atol=3 * RES)


def ring_grid():
    """A 6 m x 6 m room with a 2 m x 2 m rack in the middle: aisles 2 m wide, centre lines on a 8 m x 8 m... square of side 4."""
    lay = Layout(name="ring", resolution=RES, outline=[(0, 0), (6, 0), (6, 6), (0, 6)], racks=[{"x": 3, "y": 3, "width": 2, "depth": 2}])
    return rasterize(lay)


def test_ring_around_one_rack():
    grid = ring_grid()
    g = build_graph(grid)
    assert g.cycle_rank() == 1
    assert g.components()[0] == 1
    # the loop runs along the aisle centres: a square of side 4 around (3, 3), corners cut a little
    assert_allclose(g.edge_length.sum(), 16.0, atol=8 * RES)
    pts = np.concatenate(g.edge_polylines)
    cheb = np.max(np.abs(pts - 3.0), axis=1)
    assert_allclose(np.median(cheb), 2.0, atol=RES)


@pytest.mark.parametrize(("rows", "cols"), [(1, 1), (2, 3), (3, 2)])
def test_generated_warehouse_cycle_rank(rows, cols):
    grid = rasterize(generate_warehouse(rows, cols, resolution=RES))
    g = build_graph(grid)
    assert g.cycle_rank() == rows * cols
    assert g.components()[0] == 1


def hand_grid(rows, cols, rack=1.0, aisle=1.5):
    """Square racks of side ``rack`` on a regular grid with aisles (and borders) ``aisle`` wide."""
    side_x = cols * rack + (cols + 1) * aisle
    side_y = rows * rack + (rows + 1) * aisle
    racks = [
        {"x": aisle + rack / 2 + j * (rack + aisle), "y": aisle + rack / 2 + i * (rack + aisle), "width": rack, "depth": rack}
        for i in range(rows)
        for j in range(cols)
    ]
    return Layout(name="hand", resolution=RES, outline=[(0, 0), (side_x, 0), (side_x, side_y), (0, side_y)], racks=racks)


@pytest.mark.parametrize(("rows", "cols"), [(1, 4), (2, 2), (3, 4)])
def test_hand_built_grid_cycle_rank(rows, cols):
    g = build_graph(rasterize(hand_grid(rows, cols)))
    assert g.cycle_rank() == rows * cols
    assert g.components()[0] == 1


def test_gvd_within_one_cell_of_aisle_middles(hall3x3):
    layout, grid = hall3x3
    skel = gvd_mask(grid.free)
    xy = grid.cell_to_world(np.argwhere(skel))
    # horizontal aisles (centre y), sampled at the middle of each block's length, away from junctions
    for yc in (1.5, 6.9, 12.3, 17.7):
        for xc in (7.0, 19.0, 31.0):
            near = xy[np.abs(xy[:, 0] - xc) < RES / 2 + 1e-9]
            near = near[np.abs(near[:, 1] - yc) < 1.5]
            assert len(near) >= 1, (xc, yc)
            assert_allclose(near[:, 1], yc, atol=RES)
    # vertical cross aisles (centre x) in the middle of each block's depth
    for xc in (13.0, 25.0):
        for yc in (4.2, 9.6, 15.0):
            near = xy[np.abs(xy[:, 1] - yc) < RES / 2 + 1e-9]
            near = near[np.abs(near[:, 0] - xc) < 2.0]
            assert len(near) >= 1, (xc, yc)
            assert_allclose(near[:, 0], xc, atol=RES)


# -- properties on random rack layouts -----------------------------------------------


racks_strategy = st.lists(
    st.tuples(st.floats(1.0, 11.0), st.floats(1.0, 7.0), st.floats(0.3, 3.0), st.floats(0.3, 2.0)), min_size=0, max_size=7
)


# (the example: five branches meet in a 2x2 block that no single removal breaks; it was drawn
# only when the modules imported before this test gave Hypothesis the constants it holds)
@settings(derandomize=True, max_examples=25, deadline=None)
@given(racks=racks_strategy)
@example(racks=[(8.0, 4.8125, 1.0, 1.0), (9.0, 1.875, 1.0, 1.75), (7.5, 2.0, 1.5, 2.0), (10.875, 2.0, 2.25, 2.0)])
def test_gvd_properties(racks):
    lay = Layout(
        name="random",
        resolution=RES,
        outline=[(0, 0), (12, 0), (12, 8), (0, 8)],
        racks=[{"x": x, "y": y, "width": w, "depth": d} for x, y, w, d in racks],
    )
    grid = rasterize(lay)
    skel = gvd_mask(grid.free)
    assert not (skel & ~grid.free).any()
    assert squares_left_are_junctions(skel)
    # connected (8-neighbours) within each connected free region
    free_lab, n_free = ndi.label(grid.free, structure=EIGHT)
    skel_lab, _ = ndi.label(skel, structure=EIGHT)
    for k in range(1, n_free + 1):
        inside = np.unique(skel_lab[(free_lab == k) & skel])
        assert len(inside) == 1, f"free region {k} has {len(inside)} GVD pieces"
    # one loop per free-standing obstacle (4-connected obstacle pieces not touching the border)
    obst_lab, n_obst = ndi.label(~grid.free)
    border = set(np.unique(np.concatenate([obst_lab[0], obst_lab[-1], obst_lab[:, 0], obst_lab[:, -1]])))
    holes = len(set(range(1, n_obst + 1)) - border)
    for mode in ("none", "spurs"):
        g = build_graph(grid, prune_mode=mode)
        assert g.cycle_rank() == holes, mode
        assert g.components()[0] == n_free, mode
        assert_simple(g)


def assert_simple(g):
    u, v = g.edge_nodes[:, 0], g.edge_nodes[:, 1]
    assert (u != v).all()
    pairs = {(min(a, b), max(a, b)) for a, b in zip(u, v, strict=False)}
    assert len(pairs) == g.n_edges


# -- pruning ---------------------------------------------------------------------


def room_with_dead_end():
    """A 10 m x 8 m hall with one rack (a ring), a bent dead-end corridor out of it, and a small notch."""
    outline = [(0, 0), (10, 0), (10, 8), (6, 8), (6, 12), (12, 12), (12, 13.5), (4.5, 13.5), (4.5, 8), (0, 8)]
    return rasterize(Layout(name="dead-end", resolution=RES, outline=outline, racks=[{"x": 5, "y": 4, "width": 4, "depth": 2}]))


def notched_corridor():
    outline = [(0, 0), (10, 0), (10, 2), (5.4, 2), (5.4, 2.6), (4.6, 2.6), (4.6, 2), (0, 2)]
    return rasterize(Layout(name="notch", resolution=RES, outline=outline))


def dead_end_xy(g):
    return g.node_xy[degrees(g) == 1]


def test_prune_dead_ends_keeps_only_the_ring():
    g = build_graph(room_with_dead_end(), prune_mode="dead-ends")
    assert g.cycle_rank() == 1 and g.components()[0] == 1
    assert len(dead_end_xy(g)) == 0


@pytest.mark.parametrize("mode", ["spurs", "none"])
def test_long_dead_end_aisle_is_kept(mode):
    g = build_graph(room_with_dead_end(), prune_mode=mode)
    assert g.cycle_rank() == 1 and g.components()[0] == 1
    ends = dead_end_xy(g)
    assert len(ends) == 1
    # the corridor's end: y centre 12.75, thinning stops about half its width (0.75 m) short of x = 12
    assert_allclose(ends[0], [12.0 - 0.75, 12.75], atol=2 * RES)


def test_spur_into_a_notch():
    grid = notched_corridor()
    raw = build_graph(grid, prune_mode="none")
    assert len(dead_end_xy(raw)) == 3  # both corridor ends and the spur into the notch
    assert any(abs(x - 5.0) < 0.3 and y > 2.0 for x, y in dead_end_xy(raw))
    for mode in ("spurs", "dead-ends"):
        g = build_graph(grid, prune_mode=mode)
        assert g.n_edges == 1, mode
        # a lone corridor keeps its whole centre line (not half of it)
        assert_allclose(sorted(dead_end_xy(g)[:, 0]), [1.0, 9.0], atol=2 * RES)


# -- graph structure ---------------------------------------------------------------


def test_edge_lengths_match_polylines(hall3x3):
    _, grid = hall3x3
    g = build_graph(grid, [Goal("A", 7.0, 1.5)])
    assert_simple(g)
    for (u, v), poly, length in zip(g.edge_nodes, g.edge_polylines, g.edge_length, strict=False):
        assert_allclose(poly[0], g.node_xy[u], atol=1e-12)
        assert_allclose(poly[-1], g.node_xy[v], atol=1e-12)
        raw = np.hypot(*np.diff(poly, axis=0).T).sum()
        chord = np.hypot(*(poly[-1] - poly[0]))
        assert chord - 1e-9 <= length <= raw + 1e-9
        # the staircase of an 8-connected chain overestimates by at most 8 % (+ a cell)
        assert_allclose(length, raw, rtol=0.09, atol=RES)


def test_edge_length_of_straight_run():
    g = build_graph(corridor_grid(10.0, 2.0))
    poly = g.edge_polylines[0]
    assert_allclose(g.edge_length[0], np.hypot(*(poly[-1] - poly[0])), atol=RES)


@pytest.mark.parametrize("spacing", [1.0, 0.55])
def test_node_spacing(hall3x3, spacing):
    _, grid = hall3x3
    plain = build_graph(grid)
    g = build_graph(grid, [Goal("A", 7.0, 1.5)], node_spacing=spacing)
    assert g.edge_length.max() <= spacing + 1e-9
    assert_simple(g)
    assert g.cycle_rank() == plain.cycle_rank()
    assert "waypoint" in g.node_kind
    # waypoints only subdivide: total length stays (up to the re-simplification of the pieces)
    assert_allclose(g.edge_length.sum(), plain.edge_length.sum() + g.edge_length[-1], rtol=0.02)


def test_node_ids_stable_across_builds(hall3x3):
    _, grid = hall3x3
    goals = [Goal("A", 7.0, 1.5), Goal("B", 21.0, 12.3)]
    a = build_graph(grid, goals, node_spacing=1.0)
    b = build_graph(grid, goals, node_spacing=1.0)
    assert a.node_ids == b.node_ids
    assert_array_equal(a.node_xy, b.node_xy)
    assert_array_equal(a.edge_nodes, b.edge_nodes)
    assert a.node_ids[-2:] == ("A", "B")
    assert_array_equal(a.goal_nodes, [a.n_nodes - 2, a.n_nodes - 1])


def test_goal_linked_by_straight_free_segment(hall3x3):
    _, grid = hall3x3
    g = build_graph(grid, [Goal("A", 7.0, 2.4), Goal("B", 13.8, 9.6)])
    for gid, node in zip(g.goal_ids, g.goal_nodes, strict=False):
        (k,) = np.flatnonzero((g.edge_nodes == node).any(axis=1))
        poly = g.edge_polylines[k]
        a, b = poly[0], poly[-1]
        d = poly - a
        t = (d[:, 0] * (b - a)[1] - d[:, 1] * (b - a)[0]) / np.hypot(*(b - a))
        assert_allclose(t, 0.0, atol=1e-9)  # straight
        assert grid.line_of_sight(a, b)
        other = g.node_xy[g.edge_nodes[k][g.edge_nodes[k] != node][0]]
        # the link reaches the aisle's centre line (y 1.5 for A, x 13 for B)
        assert_allclose(other, [7.0, 1.5] if gid == "A" else [13.0, 9.6], atol=1.5 * RES)
        assert_allclose(g.edge_length[k], 0.9 if gid == "A" else 0.8, atol=1.5 * RES)


def test_goal_just_inside_a_rack_moves_with_warning(hall3x3):
    _, grid = hall3x3
    # block (0, 0) spans x 3..11: the cell centred at x 10.95 is rack, 11.05 is free
    with pytest.warns(AislemindWarning, match=r"goal 'edge' at \(10\.970, 4\.250\) lies inside an obstacle; moved 0\.08 m"):
        g = build_graph(grid, [Goal("edge", 10.97, 4.25)])
    assert_allclose([g.goals[0].x, g.goals[0].y], [11.05, 4.25], atol=1e-9)
    assert_allclose(g.node_xy[g.goal_nodes[0]], [11.05, 4.25], atol=1e-9)


def test_goal_deep_inside_an_obstacle(hall3x3):
    _, grid = hall3x3
    with pytest.raises(GoalError, match=r"goal 'deep' at \(7\.000, 4\.200\) lies inside an obstacle \(nearest free cell 1\.2\d m away"):
        build_graph(grid, [Goal("deep", 7.0, 4.2)])


def test_goal_outside_the_map(hall3x3):
    _, grid = hall3x3
    with pytest.raises(GoalError, match=r"goal 'far' at \(-5\.000, 2\.000\) lies outside the map"):
        build_graph(grid, [Goal("far", -5.0, 2.0)])


def test_goal_outside_a_turned_map_is_told_where_the_map_is():
    """On a map turned by its yaw, a box of x and y would hold the goal it calls outside."""
    import math

    from aislemind.maps import OccupancyGrid

    free = np.ones((40, 60), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    grid = OccupancyGrid(free, 0.1, origin=(0.0, 0.0, math.pi / 2))  # x -4..0, y 0..6
    with pytest.raises(GoalError, match=r"goal 'G' at \(1\.000, 1\.000\) lies outside the map \(6\.00 m x 4\.00 m from its origin \(0\.00, 0\.00\), turned 1\.571 rad\)"):
        build_graph(grid, [Goal("G", 1.0, 1.0)])
    build_graph(grid, [Goal("G", -2.0, 3.0)])  # inside the turned map


def test_goal_sees_no_voronoi_point():
    # with dead ends pruned, the bent corridor's far end sees no GVD cell around the bend
    grid = room_with_dead_end()
    with pytest.raises(GoalError, match=r"goal 'pocket' at \(11\.500, 12\.750\) sees no point of the Voronoi graph"):
        build_graph(grid, [Goal("pocket", 11.5, 12.75)], prune_mode="dead-ends")


def test_goal_ids_are_read_as_written(tmp_path):
    """YAML 1.1 makes a plain off / yes false and true, 007 the number 7 and 1:30 the number 90:
    a goal id is a name, read as the text written (a quoted one too); an empty id is refused."""
    path = tmp_path / "goals.yaml"
    path.write_text(
        "goals:\n  - {id: off, x: 1, y: 1}\n  - {id: yes, x: 2, y: 1}\n  - {id: 007, x: 3, y: 1}\n"
        "  - {id: 1:30, x: 4, y: 1}\n  - {id: 2.50, x: 5, y: 1}\n  - {id: 'No', x: 6, y: 1}\n"
    )
    goals = load_goals(path)
    assert [g.id for g in goals] == ["off", "yes", "007", "1:30", "2.50", "No"]
    assert [g.x for g in goals] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]  # the coordinates stay numbers
    path.write_text("goals:\n  - &b {id: off, x: 1, y: 1}\n  - {<<: *b, id: 007, y: 2}\n  - {id: 2024-01-05, x: 2, y: 1}\n")
    assert [g.id for g in load_goals(path)] == ["off", "007", "2024-01-05"]  # the id given last wins, as written
    path.write_text("goals:\n  - {id: ~, x: 1, y: 1}\n")
    with pytest.raises(GoalError, match=r"goals\.0\.id"):
        load_goals(path)


def test_goals_by_layout_node(tmp_path):
    layout = generate_warehouse(2, 2, resolution=RES)
    path = tmp_path / "goals.yaml"
    path.write_text("goals:\n  - {id: here, node: R1_1}\n  - {id: there, x: 7.0, y: 1.5}\n")
    goals = load_goals(path, layout)
    assert goals[0].id == "here"
    assert_allclose([goals[0].x, goals[0].y], [13.0, 6.9], atol=1e-12)  # R1_1: the central aisle crossing
    g = build_graph(rasterize(layout), goals)
    d = PathDistances(g).matrix
    # from the central crossing down the cross aisle (6.9 - 1.5) and left along the bottom lane (13 - 7)
    assert_allclose(d[g.index("here"), g.goal_ids.index("there")], 5.4 + 6.0, atol=8 * RES)
    path.write_text("goals:\n  - {id: bad, node: R9_9}\n")
    with pytest.raises(GoalError, match=r"goal 'bad' names node 'R9_9', which the layout does not have"):
        load_goals(path, layout)
