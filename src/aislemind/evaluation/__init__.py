"""Evaluation: baselines, real walking data (THÖR), simulated suites, metrics and a runner.

Baselines share the estimator's online interface (``update(t, x, y, theta, robots)``);
:func:`evaluate_legs` replays :class:`Leg` s through any of them and scores them
(:class:`EvaluationTable`, one :class:`LegResult` per leg). ``aislemind evaluate`` runs
:func:`standard_methods` on every data set and writes the report
(:func:`write_evaluation_report`, its summary rows as a table: :func:`summary_markdown`);
:func:`paired_bootstrap` and :func:`verdict` compare two methods on the same legs,
:func:`bootstrap_band` bands a curve over legs.

Data sets: :func:`suite_legs` (the training worlds), :func:`heldout_legs` (worlds no
selection step sees), :func:`jupedsim_legs` (walkers of an independent pedestrian
simulator, optional extra ``jps``), :func:`load_thor` / :func:`thor_legs` /
:func:`thor_setup` (real walks); :func:`suite_world` rasterises one world by name. Metric definitions and report formatting live in the
private modules ``_metrics``, ``_run`` and ``_suite``.
"""

from ._baselines import CostDifference, GridValueIteration, ProgressRule
from ._jps import jupedsim_legs
from ._leg import Leg
from ._metrics import FRACTIONS
from ._report import summary_markdown, write_evaluation_report
from ._run import EvaluationTable, LegResult, evaluate_legs, replay_leg
from ._stats import bootstrap_band, paired_bootstrap, verdict
from ._suite import (
    BEHAVIOURS,
    SUITE_WORLDS,
    Method,
    evaluate_methods,
    evaluate_suite,
    make_leg,
    standard_methods,
    suite_legs,
    suite_world,
    thor_setup,
)
from ._thor import ThorData, load_thor, thor_legs
from ._worlds import HELDOUT_WORLDS, heldout_legs

__all__ = [
    # data
    "Leg",
    "ThorData",
    "load_thor",
    "thor_legs",
    "thor_setup",
    "BEHAVIOURS",
    "SUITE_WORLDS",
    "HELDOUT_WORLDS",
    "make_leg",
    "suite_legs",
    "suite_world",
    "heldout_legs",
    "jupedsim_legs",
    # recognisers
    "CostDifference",
    "GridValueIteration",
    "ProgressRule",
    # running and scoring
    "FRACTIONS",
    "EvaluationTable",
    "LegResult",
    "Method",
    "evaluate_legs",
    "evaluate_methods",
    "evaluate_suite",
    "replay_leg",
    "standard_methods",
    "bootstrap_band",
    "paired_bootstrap",
    "verdict",
    "summary_markdown",
    "write_evaluation_report",
]
