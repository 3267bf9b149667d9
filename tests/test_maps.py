"""Floorplans: ROS map_server maps, images, vector layouts, world <-> cell conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from PIL import Image

from aislemind import MapError
from aislemind.maps import Layout, OccupancyGrid, load_map, load_ros_map, occupancy_from_image, rasterize


def write_map(tmp_path, pixels, *, image_mode=None, name="map", suffix=".pgm", **fields):
    """Write ``pixels`` (row 0 = top) as an image and a map_server YAML next to it."""
    img = Image.fromarray(np.asarray(pixels, dtype=np.uint8), mode=image_mode)
    img.save(tmp_path / f"{name}{suffix}")
    doc = {"image": f"{name}{suffix}", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], **fields}
    doc = {k: v for k, v in doc.items() if v is not None}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


# -- world <-> cell -------------------------------------------------------------


def test_cell_centres_and_back():
    free = np.ones((4, 6), dtype=bool)
    grid = OccupancyGrid(free=free, resolution=0.25, origin=(2.0, -1.0, 0.0))
    # cell (row 1, col 3): lower-left corner at (2 + 3*0.25, -1 + 1*0.25), centre half a cell further
    assert_allclose(grid.cell_to_world(np.array([1, 3])), [2.875, -0.625], atol=1e-12)
    assert_array_equal(grid.world_to_cell([2.875, -0.625]), [1, 3])
    assert_array_equal(grid.world_to_cell([[2.0, -1.0], [2.2499, -0.7501], [2.25, -0.75]]), [[0, 0], [0, 0], [1, 1]])
    assert_allclose(grid.extent, (2.0, 3.5, -1.0, 0.0), atol=1e-12)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    x=st.floats(-50, 50),
    y=st.floats(-50, 50),
    ox=st.floats(-10, 10),
    oy=st.floats(-10, 10),
)
def test_world_continuous_round_trip_with_yaw(yaw, x, y, ox, oy):
    grid = OccupancyGrid(free=np.ones((3, 3), dtype=bool), resolution=0.05, origin=(ox, oy, yaw))
    rc = grid.world_to_continuous([x, y])
    assert_allclose(grid.cell_to_world(rc), [x, y], atol=1e-9)


def test_yaw_rotates_about_origin():
    grid = OccupancyGrid(free=np.ones((10, 10), dtype=bool), resolution=0.1, origin=(1.0, 2.0, math.pi / 2))
    # with yaw 90 deg the grid's column axis points along world +y, its row axis along -x
    assert_allclose(grid.cell_to_world(np.array([0.0, 3.0])), [1.0, 2.3], atol=1e-12)
    assert_allclose(grid.cell_to_world(np.array([3.0, 0.0])), [0.7, 2.0], atol=1e-12)
    assert_array_equal(grid.world_to_cell([0.95, 2.35]), [0, 3])


# -- occupancy values, checked against map_server's rule by hand ------------------


def ros_rule(avg, occ_th=0.65, free_th=0.196):
    occ = (255.0 - avg) / 255.0
    return 100 if occ > occ_th else (0 if occ < free_th else -1)


def test_trinary_grey_values():
    px = np.array([[0, 254, 205], [100, 200, 255]], dtype=np.uint8)
    got = occupancy_from_image(px)
    # row 0 of the result is the bottom of the map: the image's last row
    ref = np.array([[ros_rule(v) for v in row] for row in px[::-1].astype(float)])
    assert_array_equal(got, ref)
    assert_array_equal(got, [[-1, -1, 0], [100, 0, -1]])  # 100 -> occ 0.61: unknown


def test_trinary_rgba_averages_alpha_in():
    px = np.array([[[250, 250, 250, 0], [250, 250, 250, 255], [0, 0, 0, 255], [100, 200, 50, 255]]], dtype=np.uint8)
    got = occupancy_from_image(px, has_alpha=True)
    # averages including alpha: 187.5 -> occ 0.265 unknown; 251.25 free; 63.75 -> 0.75 occupied; 151.25 unknown
    ref = [ros_rule(a) for a in (187.5, 251.25, 63.75, 151.25)]
    assert ref == [-1, 0, 100, -1]
    assert_array_equal(got, [ref])


def test_rgb_png_map(tmp_path):
    px = np.zeros((3, 4, 3), dtype=np.uint8)
    px[:] = 255
    px[0, 0] = (0, 0, 0)  # top-left occupied
    px[2, 3] = (100, 200, 50)  # bottom-right: avg 116.7, occ 0.54 -> unknown
    path = write_map(tmp_path, px, image_mode="RGB", suffix=".png")
    grid = load_map(path).grid
    assert grid.shape == (3, 4)
    assert not grid.free[2, 0]  # image row 0 is the top: grid row 2
    assert not grid.free[0, 3] and grid.unknown[0, 3]
    assert grid.free.sum() == 10


def test_rgba_png_map_transparent_white_is_unknown(tmp_path):
    px = np.full((2, 2, 4), 255, dtype=np.uint8)
    px[0, 1, 3] = 0  # transparent white: (255*3 + 0)/4 = 191.25 -> occ 0.25 -> unknown in trinary
    grid = load_map(write_map(tmp_path, px, image_mode="RGBA", suffix=".png")).grid
    assert_array_equal(grid.free, [[True, True], [True, False]])
    assert_array_equal(grid.unknown, [[False, False], [False, True]])


def test_rgba_png_map_whose_alpha_frees_unknown_grey_is_warned(tmp_path):
    """map_server averages the alpha in with the colours in trinary mode: at full opacity the
    unknown grey 205 averages to 217.5, occ 0.15, free. The grid keeps map_server's reading,
    and says once how many pixels the alpha made free, where they make a square metre or more;
    the same image without alpha says nothing."""
    from aislemind import AislemindWarning

    px = np.full((3, 4, 4), 255, dtype=np.uint8)
    px[0, :, :3] = 205  # the top row: unmapped grey, fully opaque
    px[2, 0, :3] = 0  # a wall pixel
    with pytest.warns(AislemindWarning, match=r"alpha channel.* makes 4 pixels \(4 m²\) free that their colours leave unknown"):
        grid = load_map(write_map(tmp_path, px, image_mode="RGBA", suffix=".png", resolution=1.0)).grid
    assert grid.free[2].all()  # image row 0 is grid row 2: free, as map_server reads it
    rgb = load_map(write_map(tmp_path, px[..., :3], image_mode="RGB", suffix=".png", name="rgb", resolution=1.0)).grid
    assert not rgb.free[2].any() and rgb.unknown[2].all()
    assert rgb.free.sum() == grid.free.sum() - 4
    # under a square metre freed (at 10 cm: the anti-aliased rim of a drawn wall), nothing said
    fine = load_map(write_map(tmp_path, px, image_mode="RGBA", suffix=".png", name="fine", resolution=0.1)).grid
    assert fine.free.sum() == grid.free.sum()


def test_a_jpeg_map_is_read_and_warned_about(tmp_path):
    """A JPEG (or a JPEG renamed .png): read as map_server reads it, with a warning that its
    lossy compression puts noise in the map; the same pixels as a PNG say nothing."""
    from aislemind import AislemindWarning

    px = np.full((40, 40), 254, dtype=np.uint8)
    px[:20] = 205
    px[30:, :] = 0
    Image.fromarray(px).save(tmp_path / "m.jpg", quality=75)
    (tmp_path / "m.jpg").rename(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.warns(AislemindWarning, match=r"m\.png is a JPEG image, whose lossy compression moves grey values"):
        grid = load_map(tmp_path / "m.yaml").grid
    assert grid.free.any()
    load_map(write_map(tmp_path, px, suffix=".png", name="clean"))  # a PNG: quiet (warnings are errors here)


def test_grey_pgm_origin_and_resolution(tmp_path):
    px = np.full((5, 8), 254, dtype=np.uint8)
    px[:, 0] = 0
    px[1, 5] = 205  # unknown grey
    path = write_map(tmp_path, px, resolution=0.25, origin=[-1.0, 3.0, 0.0])
    grid = load_map(path).grid
    assert grid.resolution == 0.25
    assert_allclose(grid.origin, (-1.0, 3.0, 0.0), atol=0)
    # image pixel (row 1, col 5) is grid row 3: its centre at (-1 + 5.5*0.25, 3 + 3.5*0.25)
    assert_array_equal(grid.world_to_cell([0.375, 3.875]), [3, 5])
    assert not grid.is_free([0.375, 3.875])
    assert grid.unknown[3, 5]
    assert not grid.is_free([-0.9, 4.0])  # the black column
    assert grid.is_free([0.0, 4.0])
    assert grid.free.sum() == 5 * 7 - 1


def test_negate(tmp_path):
    px = np.array([[0, 255]], dtype=np.uint8)
    assert_array_equal(load_map(write_map(tmp_path, px, negate=0)).grid.free, [[False, True]])
    assert_array_equal(load_map(write_map(tmp_path, px, negate=1, name="neg")).grid.free, [[True, False]])


def test_scale_mode():
    px = np.array([[128, 128, 0, 255]], dtype=np.uint8)
    alpha = np.array([[255, 0, 255, 255]], dtype=np.uint8)
    got = occupancy_from_image(np.stack([px, px, px, alpha], axis=-1), mode="scale", has_alpha=True)
    occ = (255 - 128) / 255
    mid = int(1 + 98 * (occ - 0.196) / (0.65 - 0.196))
    assert_array_equal(got, [[mid, -1, 100, 0]])  # a transparent intermediate pixel is unknown


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_a_large_image_converted_a_block_of_rows_at_a_time_equals_one_pass(monkeypatch, mode, channels):
    """The conversion runs over blocks of rows (bounded memory on a large map): the blocks
    are stitched in order and flipped as a whole, pixel for pixel as in one pass."""
    from aislemind.maps import _ros

    rng = np.random.default_rng(5)
    px = rng.integers(0, 256, size=(23, 7, channels) if channels > 1 else (23, 7), dtype=np.uint8)
    kw = dict(mode=mode, has_alpha=channels == 4, negate=bool(channels == 3))
    whole = occupancy_from_image(px, **kw)  # 23 rows: one block
    monkeypatch.setattr(_ros, "_ROWS_AT_ONCE", 4)
    assert_array_equal(occupancy_from_image(px, **kw), whole)
    assert_array_equal(whole, _ros._occupancy(px, kw["negate"], 0.65, 0.196, mode, kw["has_alpha"])[::-1])


def test_scale_mode_intermediate_not_walkable(tmp_path):
    px = np.array([[128, 254]], dtype=np.uint8)
    grid = load_map(write_map(tmp_path, px, mode="scale")).grid
    assert_array_equal(grid.free, [[False, True]])


def test_raw_mode(tmp_path):
    px = np.array([[0, 19, 20, 100]], dtype=np.uint8)
    assert_array_equal(occupancy_from_image(px, mode="raw"), [[0, 19, 20, 100]])
    grid = load_map(write_map(tmp_path, px, mode="raw", free_thresh=0.196)).grid
    assert_array_equal(grid.free, [[True, True, False, False]])  # walkable up to 19.6


# -- bad input ------------------------------------------------------------------


def test_missing_image_file(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"image": "nothere.pgm", "resolution": 0.1, "origin": [0, 0, 0]}))
    with pytest.raises(MapError, match=r"m\.yaml: field 'image': file .*nothere\.pgm not found"):
        load_map(path)


def test_unreadable_image(tmp_path):
    (tmp_path / "junk.pgm").write_bytes(b"this is not an image")
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"image": "junk.pgm", "resolution": 0.1, "origin": [0, 0, 0]}))
    with pytest.raises(MapError, match=r"m\.yaml: field 'image': cannot read .*junk\.pgm"):
        load_map(path)


def test_missing_resolution(tmp_path):
    path = write_map(tmp_path, np.full((2, 2), 254), resolution=None)
    with pytest.raises(MapError, match=r"map\.yaml: missing field 'resolution'"):
        load_map(path)


@pytest.mark.parametrize("res", [0, -0.05])
def test_non_positive_resolution(tmp_path, res):
    path = write_map(tmp_path, np.full((2, 2), 254), resolution=res)
    with pytest.raises(MapError, match=r"map\.yaml: field 'resolution' must be positive"):
        load_map(path)


@pytest.mark.parametrize("res", [5.0, 1000])
def test_a_resolution_coarser_than_a_metre_is_warned_about(tmp_path, res):
    """A cell of metres cannot show an aisle: a typo, or centimetres given for metres. The map
    is still read as written (map_server reads it)."""
    from aislemind import AislemindWarning

    path = write_map(tmp_path, np.full((2, 2), 254), resolution=res)
    with pytest.warns(AislemindWarning, match=rf"map\.yaml: resolution {res:g} m per pixel: a cell wider than 1 m"):
        grid = load_ros_map(path)
    assert grid.resolution == res


def test_unknown_mode(tmp_path):
    path = write_map(tmp_path, np.full((2, 2), 254), mode="fancy")
    with pytest.raises(MapError, match=r"map\.yaml: field 'mode' must be one of trinary, scale, raw \(got 'fancy'\)"):
        load_map(path)


def test_no_free_cell(tmp_path):
    path = write_map(tmp_path, np.zeros((3, 3)))
    with pytest.raises(MapError, match=r"map\.yaml: the map has no free cell \(check 'negate'"):
        load_ros_map(path)


def test_missing_map_file(tmp_path):
    with pytest.raises(MapError, match=r"nope\.yaml: no such map file"):
        load_map(tmp_path / "nope.yaml")


# -- vector layouts ----------------------------------------------------------------


def test_rasterize_rack_cells():
    lay = Layout(name="t", resolution=0.1, outline=[(0, 0), (4, 0), (4, 3), (0, 3)], racks=[{"x": 2, "y": 1.5, "width": 1, "depth": 1}])
    grid = rasterize(lay)
    assert grid.shape == (32, 42)
    assert grid.free.sum() == 40 * 30 - 10 * 10
    assert not grid.is_free([2.0, 1.5]) and grid.is_free([1.45, 1.5]) and not grid.is_free([1.55, 1.5])
    assert not grid.is_free([-0.05, 1.0])  # the one-cell margin is an obstacle


def test_builtin_example_loads():
    fp = load_map("example", resolution=0.1)
    assert fp.layout is not None and fp.layout.name == "example"
    assert_allclose(fp.grid.extent, (-0.1, 30.1, -0.1, 20.1), atol=1e-9)


def test_clearance_and_nearest_free_cell_equal_scipys_whole_map_transform(monkeypatch):
    """The clearance is computed a block of rows at a time (bounded memory on large maps) and
    the nearest free cell from the feature transform alone: both equal scipy's transform of
    the whole map, bit for bit, the border counting as a wall."""
    from scipy import ndimage as ndi

    from aislemind.maps import _grid

    monkeypatch.setattr(_grid, "_ROWS_AT_ONCE", 5)  # several blocks, the last one short
    rng = np.random.default_rng(2)
    free = rng.random((23, 17)) > 0.35
    grid = OccupancyGrid(free=free, resolution=0.05)
    want = ndi.distance_transform_edt(np.pad(free, 1, constant_values=False))[1:-1, 1:-1] * 0.05
    assert_array_equal(grid.clearance, want)
    assert grid.clearance[0][free[0]].max() <= 0.05  # next to the border: a wall one cell away
    _, idx = ndi.distance_transform_edt(~free, return_indices=True)
    rc = np.argwhere(~free)[:10]
    pts, moved = grid.nearest_free(grid.cell_to_world(rc))
    assert_array_equal(grid.world_to_cell(pts), idx[:, rc[:, 0], rc[:, 1]].T)
    assert np.all(moved > 0)


def test_a_rack_yaw_in_degrees_is_warned_about(tmp_path):
    """yaw is read in radians; 90 (a quarter turn in degrees) turned the rack by 90 rad, about
    27 degrees off, without a word. Beyond 2 pi it is said, once, naming the rack."""
    import aislemind as am
    from aislemind.maps import load_layout

    f = tmp_path / "deg.yaml"
    f.write_text(
        "outline: [[0,0],[40,0],[40,25],[0,25]]\n"
        "racks:\n  - {id: R1, x: 20, y: 10, width: 1, depth: 12, yaw: 90}\n  - {id: R2, x: 30, y: 10, width: 1, depth: 12, yaw: 180}\n"
        "  - {id: R3, x: 10, y: 10, width: 1, depth: 12, yaw: 1.5708}\n"
    )
    with pytest.warns(am.AislemindWarning, match=r"rack R1's yaw 90 and 1 more looks like degrees"):
        load_layout(f)
    f.write_text("outline: [[0,0],[40,0],[40,25],[0,25]]\nracks:\n  - {id: R3, x: 10, y: 10, width: 1, depth: 12, yaw: -3.1}\n")
    load_layout(f)  # radians: nothing said (warnings are errors in the tests)


def test_a_resolution_given_for_a_ros_map_is_said_not_to_be_used(tmp_path):
    """A ROS map's cells are its image's pixels: --resolution (for vector layouts) did nothing
    on one, without a word."""
    import aislemind as am

    Image.fromarray(np.full((40, 60), 254, np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.warns(am.AislemindWarning, match="a resolution of 0.5 m is not used"):
        fp = am.load_map(tmp_path / "m.yaml", resolution=0.5)
    assert fp.grid.resolution == 0.05
    am.load_map(tmp_path / "m.yaml", resolution=0.05)  # its own: nothing to say (a render passes the run's)
