"""ROS map_server maps: a YAML description next to a PGM/PNG image."""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any, cast

import numpy as np
from PIL import Image, UnidentifiedImageError

from .._errors import MapError
from .._validation import as_number, check_map_frame, check_map_size, cut, read_yaml
from .._warnings import AislemindWarning
from ._grid import _ROWS_AT_ONCE, OccupancyGrid

_COARSEST = 1.0  # metres per pixel: coarser maps are warned about (a typo, or centimetres for metres)

__all__ = ["load_ros_map", "occupancy_from_image"]

_MODES = ("trinary", "scale", "raw")


def occupancy_from_image(
    pixels: np.ndarray,
    *,
    negate: bool = False,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
    mode: str = "trinary",
    has_alpha: bool = False,
) -> np.ndarray:
    """Convert image pixels to ROS occupancy values exactly as ROS 1 map_server does.

    Parameters
    ----------
    pixels : (rows, cols) or (rows, cols, channels) ndarray of uint8
        The image as stored: row 0 is the top of the map.
    has_alpha : bool
        Whether the last channel is alpha. In ``trinary`` mode map_server averages
        the alpha channel in with the colour channels (a documented quirk kept for
        compatibility); in the other modes it is left out of the average, and in
        ``scale`` mode a fully transparent pixel is unknown.

    Returns
    -------
    (rows, cols) ndarray of int16
        0 free, 100 occupied, -1 unknown, 1..99 intermediate (``scale``); in ``raw``
        mode the averaged value itself. Row 0 is the *bottom* of the map.
    """
    if mode not in _MODES:
        raise MapError(f"unknown mode {mode!r} (expected one of {', '.join(_MODES)})")
    pixels = np.asarray(pixels)
    out = np.empty(pixels.shape[:2], dtype=np.int16)
    # a block of rows at a time: the float arithmetic on a whole 16 M pixel image held
    # 600 MB at once; per pixel, so the blocks give the same values
    for r0 in range(0, pixels.shape[0], _ROWS_AT_ONCE):
        block = slice(r0, r0 + _ROWS_AT_ONCE)
        out[block] = _occupancy(pixels[block], negate, occupied_thresh, free_thresh, mode, has_alpha)
    return out[::-1].copy()


def _occupancy(pixels: np.ndarray, negate: bool, occupied_thresh: float, free_thresh: float, mode: str, has_alpha: bool) -> np.ndarray:
    """:func:`occupancy_from_image` of some rows, as stored (row 0 at the top)."""
    px = np.asarray(pixels, dtype=np.float64)
    if px.ndim == 2:
        px = px[..., None]
    n = px.shape[-1]
    avg_channels = n if (mode == "trinary" or not has_alpha) else n - 1
    color_avg = px[..., :avg_channels].sum(axis=-1) / avg_channels
    # map_server stores color_avg in an int in ROS 1's raw branch; keep the float elsewhere
    if negate:
        color_avg = 255.0 - color_avg
    if mode == "raw":
        return np.floor(color_avg).astype(np.int16)
    occ = (255.0 - color_avg) / 255.0
    value = np.full(occ.shape, -1, dtype=np.int16)
    occupied = occ > occupied_thresh
    free = (occ < free_thresh) & ~occupied
    value[occupied] = 100
    value[free] = 0
    if mode == "scale":
        alpha = px[..., -1] if n > 1 else np.full(color_avg.shape, 1.0)
        mid = ~occupied & ~free & (alpha >= 1.0)
        ratio = (occ[mid] - free_thresh) / (occupied_thresh - free_thresh)
        value[mid] = (1 + 98 * ratio).astype(np.int16)
    return value


def _field(doc: dict[str, Any], name: str, path: Path, default: Any = ...) -> Any:
    if name not in doc:
        if default is ...:
            raise MapError(f"{path}: missing field '{name}'")
        return default
    return doc[name]


def _number(doc: dict[str, Any], name: str, path: Path, default: Any = ...) -> float:
    value = _field(doc, name, path, default)
    out = as_number(value)
    if out is None:
        raise MapError(f"{path}: field '{name}' must be a number (got {cut(value)})")
    if not np.isfinite(out):
        raise MapError(f"{path}: field '{name}' must be finite (got {cut(value)})")
    return out


def load_ros_map(path: str | Path, doc: dict[str, Any] | None = None, *, max_cells: int | None = None) -> OccupancyGrid:
    """Load a ROS map_server map (YAML + PGM/PNG) as an :class:`OccupancyGrid`.

    Follows map_server's conventions: ``image`` is relative to the YAML file, row 0 of
    the image is the top of the map, ``origin`` is the pose of the lower-left pixel's
    corner, and a cell is walkable only when it is free (unknown is not walkable; in
    ``scale`` mode intermediate values are not walkable either; in ``raw`` mode a cell
    is walkable when its value is at most ``free_thresh * 100``). A nonzero yaw is
    supported: world <-> cell conversions rotate about ``origin``.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    doc : dict, optional
        The already parsed YAML (to avoid reading it twice).
    max_cells : int, optional
        Refuse an image of more pixels, before decoding it (default:
        ``$AISLEMIND_MAX_CELLS`` or 40 million, about 4 GB to build the graph).

    Raises
    ------
    MapError
        Naming the file and the field for any missing or invalid entry.
    """
    path = Path(path)
    if doc is None:
        doc = read_yaml(path, MapError)
    if not isinstance(doc, dict):
        raise MapError(f"{path}: a ROS map YAML must be a mapping with 'image' and 'resolution'")
    image_name = _field(doc, "image", path)
    if not isinstance(image_name, str) or not image_name:
        raise MapError(f"{path}: field 'image' must be a file name")
    resolution = _number(doc, "resolution", path)
    if resolution <= 0:
        raise MapError(f"{path}: field 'resolution' must be positive (got {resolution})")
    if "origin" not in doc:  # map_server refuses such a map; a guessed [0, 0, 0] would shift every pose
        raise MapError(f"{path}: missing field 'origin' (the world pose [x, y, yaw] of the lower-left pixel, metres and radians)")
    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) not in (2, 3):
        raise MapError(f"{path}: field 'origin' must be [x, y, yaw] (got {cut(origin)})")
    values = [as_number(v) for v in origin]
    if any(v is None for v in values):
        raise MapError(f"{path}: field 'origin' must hold numbers (got {cut(origin)})")
    origin_t = cast(tuple[float, ...], tuple(values)) + ((0.0,) if len(origin) == 2 else ())  # no None: checked above
    if not all(np.isfinite(origin_t)):
        raise MapError(f"{path}: field 'origin' must be finite (got {cut(origin)})")
    negate = _field(doc, "negate", path, 0)
    if negate not in (0, 1, True, False):
        raise MapError(f"{path}: field 'negate' must be 0 or 1 (got {cut(negate)})")
    occ_th = _number(doc, "occupied_thresh", path, 0.65)
    free_th = _number(doc, "free_thresh", path, 0.196)
    if not 0.0 <= free_th <= occ_th <= 1.0:
        raise MapError(
            f"{path}: fields 'free_thresh' ({free_th}) and 'occupied_thresh' ({occ_th}) "
            "must satisfy 0 <= free_thresh <= occupied_thresh <= 1"
        )
    mode = _field(doc, "mode", path, "trinary")
    if not isinstance(mode, str) or mode.lower() not in _MODES:
        raise MapError(f"{path}: field 'mode' must be one of {', '.join(_MODES)} (got {cut(mode)})")
    mode = mode.lower()

    image_path = (path.parent / image_name) if not Path(image_name).is_absolute() else Path(image_name)
    try:
        with warnings.catch_warnings():
            # the size is checked against our own limit below, before decoding
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(image_path) as img:
                cols, rows = img.size
                check_map_size(f"{path}: image {image_path.name}", rows, cols, resolution, max_cells)
                check_map_frame(str(path), resolution, origin_t, rows, cols)
                img.load()
                pixels, has_alpha = _pixels(img)
                lossy = img.format in ("JPEG", "MPO")
    except MapError:
        raise
    except FileNotFoundError:
        where = "" if Path(image_name).is_absolute() else f" (a relative image is read from the YAML file's folder, {path.parent.resolve()})"
        raise MapError(f"{path}: field 'image': file {image_path} not found{where}") from None
    except Image.DecompressionBombError as exc:
        # Pillow refuses before we see the size (beyond twice its own limit): say it our way
        m = re.search(r"\((\d+) pixels\)", str(exc))
        if m:
            check_map_size(f"{path}: image {image_path.name}", int(m.group(1)), 1, resolution, max_cells)
        raise MapError(f"{path}: field 'image': {image_path.name} is too large to decode ({cut(str(exc), 120)})") from None
    except (UnidentifiedImageError, OSError, ValueError, MemoryError) as exc:
        raise MapError(f"{path}: field 'image': cannot read {image_path} ({cut(str(exc), 120)})") from None

    if lossy:  # map_server reads it; its noise is in the map
        warnings.warn(
            f"{path}: {image_path.name} is a JPEG image, whose lossy compression moves grey values across the "
            "thresholds (the unknown grey 205 read as floor here and there, speckles along walls); save maps as PNG or PGM",
            AislemindWarning,
            stacklevel=2,
        )
    value = occupancy_from_image(
        pixels, negate=bool(negate), occupied_thresh=occ_th, free_thresh=free_th, mode=mode, has_alpha=has_alpha
    )
    if mode == "raw":
        free = (value >= 0) & (value <= free_th * 100)
        unknown = (value < 0) | (value > 100)
    else:
        free = value == 0
        unknown = value == -1
    if not free.any():
        raise MapError(f"{path}: the map has no free cell (check 'negate', 'free_thresh' and the image)")
    _warn_grey_free(path, pixels, bool(negate), free_th, mode)
    if mode == "trinary" and has_alpha:
        _warn_alpha_free(path, pixels, free, bool(negate), occ_th, free_th, resolution)
    grid = OccupancyGrid(free=free, resolution=resolution, origin=origin_t, unknown=unknown, source=str(path))  # type: ignore[arg-type]
    if resolution > _COARSEST:  # (after the grid's own checks, which refuse what is beyond float precision)
        warnings.warn(
            f"{path}: resolution {resolution:g} m per pixel: a cell wider than {_COARSEST:g} m cannot show the aisles a "
            "worker walks (ROS maps give metres per pixel, typically 0.01-0.1)",
            AislemindWarning,
            stacklevel=2,
        )
    return grid


def _warn_grey_free(path: Path, pixels: np.ndarray, negate: bool, free_th: float, mode: str) -> None:
    """Say once when ``free_thresh`` makes grey pixels free that map_server's default
    (0.196) leaves unknown: the unknown grey 205, anti-aliased outlines."""
    default = 0.196
    if mode == "raw" or free_th <= default:
        return
    px = pixels if pixels.ndim == 2 else pixels[..., 0]
    value = 255 - px.astype(np.int16) if negate else px.astype(np.int16)
    occ_lo, occ_hi = default, free_th  # occ = (255 - value) / 255 in [default, free_th): grey now free
    n = int(np.count_nonzero((value <= 255 - occ_lo * 255) & (value > 255 - occ_hi * 255)))
    if n:
        warnings.warn(
            f"{path}: free_thresh {free_th:g} makes {n} grey pixels free that map_server's default "
            f"{default} leaves unknown (e.g. the unknown grey 205): unmapped space counts as floor",
            AislemindWarning,
            stacklevel=3,
        )


def _warn_alpha_free(
    path: Path, pixels: np.ndarray, free: np.ndarray, negate: bool, occ_th: float, free_th: float, resolution: float
) -> None:
    """Say once when, in trinary mode, the alpha channel frees pixels that their colours leave
    unknown: map_server averages the alpha in as a colour, so at full opacity the unknown grey
    205 averages to 217.5, free by the default threshold (GIMP saves maps with alpha). Said
    where it frees a square metre or more, the floor filter's least region: the anti-aliased
    grey of drawn walls, a few pixels wide, is freed as map_server frees it. ``free`` is the
    map's (row 0 at the bottom); counted a block of rows at a time, as the conversion runs."""
    stored = free[::-1]  # as the image stores its rows (a view)
    n = 0
    for r0 in range(0, pixels.shape[0], _ROWS_AT_ONCE):
        block = slice(r0, r0 + _ROWS_AT_ONCE)
        by_colour = _occupancy(pixels[block][..., :-1], negate, occ_th, free_th, "trinary", False)
        n += int(np.count_nonzero(stored[block] & (by_colour == -1)))
    if n * resolution**2 >= 1.0:
        warnings.warn(
            f"{path}: the image's alpha channel, which map_server averages in with the colours in trinary "
            f"mode, makes {n} pixels ({n * resolution**2:.3g} m²) free that their colours leave unknown (e.g. the "
            "unknown grey 205): unmapped space counts as floor; save the image without alpha, or use mode: scale",
            AislemindWarning,
            stacklevel=3,
        )


def _pixels(img: Image.Image) -> tuple[np.ndarray, bool]:
    """Image to a uint8 array with channels last, and whether it has an alpha channel."""
    mode = img.mode
    if mode in ("I;16", "I;16B", "I;16L", "I"):
        arr = np.asarray(img, dtype=np.float64)
        top = 65535.0 if mode.startswith("I;16") or arr.max(initial=0) > 255 else 255.0
        return np.round(arr * 255.0 / top).astype(np.uint8), False
    if mode == "1":
        return np.asarray(img.convert("L")), False
    if mode == "P":
        img = img.convert("RGBA" if "transparency" in img.info else "RGB")
        mode = img.mode
    if mode not in ("L", "LA", "RGB", "RGBA"):
        img = img.convert("RGBA" if "A" in mode else "RGB")
        mode = img.mode
    return np.asarray(img), mode in ("LA", "RGBA")
