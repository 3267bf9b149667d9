"""aislemind: where is the warehouse worker going?

Online estimation of a walking worker's goal among known goals, or *unknown*, or
*irrational*, from a floorplan's Voronoi graph, path distances that robots cut,
motion validation and a hidden Markov model (Petković et al.).
"""

from ._errors import AislemindError, GoalError, InputError, MapError, NumericalError, ParameterError
from ._warnings import AislemindWarning, NarrowGapWarning
from .graph import Goal, PathDistances, VoronoiGraph, build_graph, load_goals
from .maps import Floorplan, Layout, OccupancyGrid, builtin_maps, load_layout, load_map, load_ros_map, rasterize

__version__ = "0.1.0"

__all__ = [
    "AislemindError",
    "AislemindWarning",
    "NarrowGapWarning",
    "Floorplan",
    "Goal",
    "GoalError",
    "InputError",
    "Layout",
    "MapError",
    "OccupancyGrid",
    "NumericalError",
    "ParameterError",
    "PathDistances",
    "VoronoiGraph",
    "__version__",
    "build_graph",
    "builtin_maps",
    "load_goals",
    "load_layout",
    "load_map",
    "load_ros_map",
    "rasterize",
]
