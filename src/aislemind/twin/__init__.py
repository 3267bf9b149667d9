"""The warehouse digital twin: warehouses, robot fleets, simulated workers, scenarios.

Built-in warehouses (``load_map("lab")``, ``load_map("large")``) rebuild the
paper's laboratory and larger VR warehouses. Their geometry is RECONSTRUCTED:
the paper publishes the node names (R32, R117, R17, R108/R109, R15, R107, R101,
P, R100) and the story of each experiment, not the floorplans; the layouts keep
those names and make the stories possible (see the comments at the top of
``data/layouts/lab.yaml`` and ``large.yaml``; ``lab-block`` is the earlier lab
reconstruction, kept for the evaluation). :func:`generate_warehouse` makes
halls of any size. Fleets produce :class:`aislemind.io.RobotTrack`; simulated
workers walk behaviour scripts and record their true intention per sample;
:func:`simulate` runs a whole scenario file (built-in: lab-1, lab-2,
large-known, large-added, large-24 -- see :func:`builtin_scenarios`), and
:func:`replay_estimator` feeds a run to the estimator.
"""

from ._fleet import (
    PlannedPath,
    RandomWalk,
    combine_tracks,
    corridor_groups,
    load_planned_paths,
    parked_track,
    planned_paths_from_data,
    planned_track,
    random_walk,
)
from ._generate import generate_warehouse
from ._replay import estimator_graph, replay_estimator, truth_changes, truth_timeline
from ._scenario import Scenario, SimulationResult, builtin_scenarios, load_scenario, simulate, write_simulation
from ._worker import (
    STANDING,
    WANDERING,
    GoStep,
    PoseNoise,
    WaitStep,
    WanderStep,
    WorkerParams,
    WorkerTrajectory,
    add_pose_noise,
    read_trajectory_csv,
    simulate_worker,
)

__all__ = [
    "STANDING",
    "WANDERING",
    "GoStep",
    "PlannedPath",
    "PoseNoise",
    "RandomWalk",
    "Scenario",
    "SimulationResult",
    "WaitStep",
    "WanderStep",
    "WorkerParams",
    "WorkerTrajectory",
    "add_pose_noise",
    "builtin_scenarios",
    "combine_tracks",
    "corridor_groups",
    "estimator_graph",
    "generate_warehouse",
    "load_planned_paths",
    "load_scenario",
    "parked_track",
    "planned_paths_from_data",
    "planned_track",
    "random_walk",
    "read_trajectory_csv",
    "replay_estimator",
    "simulate",
    "simulate_worker",
    "truth_changes",
    "truth_timeline",
    "write_simulation",
]
