"""Evaluation: baselines, real walking data (THÖR), a simulated suite, metrics and a runner.

Baselines share the estimator's online interface (``update(t, x, y, theta, robots)``);
:func:`evaluate_legs` replays :class:`Leg` s through any of them and aggregates the
scores of :mod:`aislemind.evaluation._metrics`.
"""

from ._baselines import CostDifference, GridValueIteration, coarse_free, coarse_grid, value_iteration
from ._metrics import (
    FRACTIONS,
    accuracy_at_fractions,
    answer_at,
    convergence_fraction,
    detection_delays,
    false_alarms_per_hour,
    state_share,
    top1_credit,
    top_goals,
    truth_at,
)
from ._run import EvaluationTable, LegResult, evaluate_legs, markdown_table, replay_leg
from ._suite import (
    BEHAVIOURS,
    SUITE_WORLDS,
    SuiteWorld,
    evaluate_suite,
    make_leg,
    suite_graph,
    suite_legs,
    suite_seeds,
    suite_world,
)
from ._thor import THOR_BEYOND, THOR_GOAL_RADIUS, Leg, ThorData, headings, join_tracklets, load_thor, thor_legs

__all__ = [
    "BEHAVIOURS",
    "SUITE_WORLDS",
    "SuiteWorld",
    "evaluate_suite",
    "make_leg",
    "suite_graph",
    "suite_legs",
    "suite_seeds",
    "suite_world",
    "FRACTIONS",
    "THOR_BEYOND",
    "THOR_GOAL_RADIUS",
    "CostDifference",
    "EvaluationTable",
    "GridValueIteration",
    "Leg",
    "LegResult",
    "ThorData",
    "accuracy_at_fractions",
    "answer_at",
    "coarse_free",
    "coarse_grid",
    "convergence_fraction",
    "detection_delays",
    "evaluate_legs",
    "false_alarms_per_hour",
    "headings",
    "join_tracklets",
    "load_thor",
    "markdown_table",
    "replay_leg",
    "state_share",
    "thor_legs",
    "top1_credit",
    "top_goals",
    "truth_at",
    "value_iteration",
]
