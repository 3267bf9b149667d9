"""Evaluation: baselines, real walking data (THÖR), metrics and a runner."""

from ._baselines import CostDifference, GridValueIteration, coarse_free, value_iteration

__all__ = ["CostDifference", "GridValueIteration", "coarse_free", "value_iteration"]
