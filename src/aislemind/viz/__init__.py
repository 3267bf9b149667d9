"""Plots and pictures (matplotlib, imported lazily)."""

from ._accuracy import save_accuracy_plot
from ._animate import load_simulation_dir, save_animation
from ._graph_plot import GOAL_COLORS, draw_graph, draw_map, save_graph_png
from ._timeline import (
    EstimateSeries,
    draw_timeline,
    read_estimates_csv,
    read_truth_csv,
    save_timeline_png,
    series_from_estimates,
)

__all__ = [
    "GOAL_COLORS",
    "EstimateSeries",
    "draw_graph",
    "draw_map",
    "draw_timeline",
    "load_simulation_dir",
    "read_estimates_csv",
    "read_truth_csv",
    "save_accuracy_plot",
    "save_animation",
    "save_graph_png",
    "save_timeline_png",
    "series_from_estimates",
]
