"""One entry point for every floorplan source: ROS map, vector layout, or a built-in name."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .._errors import MapError
from .._validation import read_yaml
from .._warnings import AislemindWarning
from ._grid import OccupancyGrid
from ._layout import Layout, load_layout, rasterize
from ._ros import load_ros_map

__all__ = ["Floorplan", "builtin_maps", "load_map"]


@dataclass(frozen=True, eq=False)
class Floorplan:
    """A loaded floorplan: the grid, and the vector layout it came from (if any)."""

    grid: OccupancyGrid
    layout: Layout | None = None
    path: Path | None = None


def builtin_maps() -> dict[str, Path]:
    """Names of the layouts shipped with aislemind, and their files."""
    root = resources.files("aislemind") / "data" / "layouts"
    out: dict[str, Path] = {}
    for entry in root.iterdir():
        if entry.name.endswith(".yaml"):
            out[entry.name[: -len(".yaml")]] = Path(str(entry))
    return dict(sorted(out.items()))


def load_map(source: str | Path, *, resolution: float | None = None, max_cells: int | None = None) -> Floorplan:
    """Load a floorplan from a ROS map YAML, a layout YAML, or a built-in layout name.

    Parameters
    ----------
    source : str or Path
        A file path, or the name of a built-in layout (see :func:`builtin_maps`).
    resolution : float, optional
        Cell size in metres for rasterising a vector layout (default: the layout's
        own, 5 cm unless it says otherwise). Ignored for ROS maps, whose
        resolution is fixed by their image.
    max_cells : int, optional
        Refuse, before allocating it, a grid of more cells (default:
        ``$AISLEMIND_MAX_CELLS`` or 40 million, about 4 GB to build the graph).
    """
    path = Path(source)
    if not path.exists():
        names = builtin_maps()
        if str(source) in names:
            path = names[str(source)]
        else:
            known = ", ".join(names) or "none"
            raise MapError(f"{source}: no such map file, and not a built-in layout (built-in: {known})")
    doc = read_yaml(path, MapError)
    if isinstance(doc, dict) and "image" in doc:
        grid = load_ros_map(path, doc, max_cells=max_cells)
        if resolution is not None and abs(resolution - grid.resolution) > 1e-9 * grid.resolution:
            warnings.warn(f"{path}: a resolution of {resolution:g} m is not used: a ROS map's cells are its image's pixels "
                          f"({grid.resolution:g} m)", AislemindWarning, stacklevel=2)
        return Floorplan(grid=grid, path=path)
    if isinstance(doc, dict) and ("outline" in doc or "layout" in doc):
        layout = load_layout(path, doc)
        return Floorplan(grid=rasterize(layout, resolution, max_cells=max_cells), layout=layout, path=path)
    raise MapError(f"{path}: neither a ROS map (no field 'image') nor a vector layout (no field 'outline')")
