"""Floorplans: ROS map_server maps, vector layouts, and the occupancy grid."""

from ._floor import FloorReport, walkable_floor
from ._grid import OccupancyGrid
from ._layout import Layout, LayoutNode, Network, Rack, Wall, load_layout, rasterize
from ._load import Floorplan, builtin_maps, load_map
from ._ros import load_ros_map, occupancy_from_image

__all__ = [
    "FloorReport",
    "Floorplan",
    "Layout",
    "LayoutNode",
    "Network",
    "OccupancyGrid",
    "Rack",
    "Wall",
    "builtin_maps",
    "load_layout",
    "load_map",
    "load_ros_map",
    "occupancy_from_image",
    "rasterize",
    "walkable_floor",
]
