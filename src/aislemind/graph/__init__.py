"""From floorplan to graph: the Voronoi diagram, goal nodes, and path distances robots cut."""

from ._distances import PathDistances, segment_point_distance
from ._field import sample_field, walking_distance_field
from ._goals import Goal, goals_from_data, load_goals
from ._graph import VoronoiGraph, build_graph
from ._gvd import gvd_mask

__all__ = [
    "Goal",
    "PathDistances",
    "VoronoiGraph",
    "build_graph",
    "goals_from_data",
    "gvd_mask",
    "load_goals",
    "sample_field",
    "segment_point_distance",
    "walking_distance_field",
]
