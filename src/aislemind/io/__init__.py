"""Reading and writing the files aislemind exchanges: robots, poses, estimates, graphs."""

from ._graph_json import graph_from_json, graph_to_json, read_graph_json
from ._poses import EstimateWriter, Poses, read_poses, write_poses
from ._report import SkipReport
from ._robots import RobotStream, RobotTrack, read_robots, write_robots

__all__ = [
    "EstimateWriter",
    "Poses",
    "RobotStream",
    "RobotTrack",
    "SkipReport",
    "graph_from_json",
    "graph_to_json",
    "read_graph_json",
    "read_poses",
    "read_robots",
    "write_poses",
    "write_robots",
]
