"""From floorplan to graph: the Voronoi diagram, goal nodes, and path distances robots cut.

:func:`field_sample` is compiled (numba): it is imported, and numba with it, on first use.
"""

from typing import TYPE_CHECKING

from ._distances import PathDistances, segment_point_distance
from ._field import sample_field, walking_distance_field, walking_distance_fields
from ._goals import Goal, goals_from_data, load_goals
from ._graph import VoronoiGraph, build_graph
from ._gvd import gvd_mask

if TYPE_CHECKING:
    from ._jit import field_sample

__all__ = [
    "Goal",
    "PathDistances",
    "VoronoiGraph",
    "build_graph",
    "field_sample",
    "goals_from_data",
    "gvd_mask",
    "load_goals",
    "sample_field",
    "segment_point_distance",
    "walking_distance_field",
    "walking_distance_fields",
]


def __getattr__(name: str):
    if name == "field_sample":
        from ._jit import field_sample

        return field_sample
    raise AttributeError(f"module 'aislemind.graph' has no attribute {name!r}")
