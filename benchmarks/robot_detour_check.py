"""How close is the default's robot-aware distance to the true one? One JuPedSim 'blocked' walk.

The walk: training world ``large``, seed 1 (brown -> yellow; a parked robot closes the aisle,
the agent walks the long way round by the bottom aisle, past purple). Along it, every fifth
pose: the default's distance to yellow with the robot (the way through the Voronoi nodes in
sight with the walk round the robot from them, ``PathDistances.walking_detour``; until the evening of
17 Dec (5f5ad3e) the walking distance plus the detour measured along the Voronoi graph, 9 m too long here),
the free walking distance (no robot),
and the true walking distance with the robot: fast marching on the grid with the robot's
disc, widened by the gap that the estimator's rule counts as closed (``worker_width``),
taken out of the free floor.

Usage::

    .venv/bin/python benchmarks/robot_detour_check.py
"""

from __future__ import annotations

import dataclasses

import numpy as np

from aislemind.estimation import Estimator
from aislemind.evaluation import suite_world
from aislemind.evaluation._jps import jupedsim_leg
from aislemind.evaluation._suite import suite_graph
from aislemind.graph import sample_field, walking_distance_fields


def main() -> int:
    world, goal = "large", "yellow"
    leg = jupedsim_leg(world, "blocked", 1)
    g = suite_graph(world, 1.0)
    grid = suite_world(world).grid
    est = Estimator(g)
    est.update_robots(leg.robots[0])
    robot = leg.robots[0][0]
    rows, cols = grid.shape
    rc = np.stack(np.mgrid[0:rows, 0:cols], -1).reshape(-1, 2)
    w = np.asarray(grid.cell_to_world(rc)).reshape(rows, cols, 2)
    closed = np.hypot(w[..., 0] - robot[0], w[..., 1] - robot[1]) <= est.params.robot_radius + est.params.worker_width
    with_robot = dataclasses.replace(grid, free=grid.free & ~closed)
    q = g.goals[g.goal_ids.index(goal)]
    true = walking_distance_fields(with_robot, [(q.x, q.y)], {})[0]
    col = np.array([g.goal_ids.index(goal)])
    print(f"# {leg.source}: {leg.start} -> {leg.label}, robot at ({robot[0]:.2f}, {robot[1]:.2f})")
    print("| fraction | x, y (m) | default with robot (m) | free (m) | true with robot (m) |")
    print("|---:|---|---:|---:|---:|")
    for k in range(0, len(leg.poses), 5):
        x = leg.poses[k, 1:3][None]
        d, _ = est._field_distances(x, np.array([0.0]), col)
        print(
            f"| {k / len(leg.poses):.2f} | {x[0, 0]:.1f}, {x[0, 1]:.1f} | {d[0, 0, 0]:.2f} | "
            f"{float(est.walking_distance(goal, x[0])):.2f} | {float(sample_field(true, with_robot, x)[0]):.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
