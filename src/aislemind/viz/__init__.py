"""Plots and pictures (matplotlib, imported lazily)."""

from ._graph_plot import GOAL_COLORS, draw_graph, draw_map, save_graph_png

__all__ = ["GOAL_COLORS", "draw_graph", "draw_map", "save_graph_png"]
