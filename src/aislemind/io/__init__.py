"""Reading and writing the files aislemind exchanges: robots, poses, estimates, graphs, ROS bags.

:func:`read_bag` is imported on first use, and the ROS bag reader (the ``ros`` extra) when it runs.
"""

from typing import TYPE_CHECKING

from ._graph_json import graph_from_json, graph_goals, graph_to_json, read_graph_doc, read_graph_json
from ._poses import EstimateWriter, Poses, read_poses, write_poses
from ._report import SkipReport
from ._robots import RobotStream, RobotTrack, read_robots, write_robots

if TYPE_CHECKING:
    from ._bag import read_bag

__all__ = [
    "EstimateWriter",
    "Poses",
    "RobotStream",
    "RobotTrack",
    "SkipReport",
    "graph_from_json",
    "graph_goals",
    "graph_to_json",
    "read_bag",
    "read_graph_doc",
    "read_graph_json",
    "read_poses",
    "read_robots",
    "write_poses",
    "write_robots",
]


def __getattr__(name: str):
    if name == "read_bag":
        from ._bag import read_bag

        return read_bag
    raise AttributeError(f"module 'aislemind.io' has no attribute {name!r}")
