"""The accuracy plot of an evaluation: top-1 against the fraction of each walk observed."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..evaluation import EvaluationTable

__all__ = ["save_accuracy_plot"]


def save_accuracy_plot(
    panels: Sequence[tuple[str, Sequence[EvaluationTable], float | None]],
    path: str | Any,
    *,
    band: float | None = 0.95,
    n_boot: int = 1000,
    seed: int = 0,
) -> Any:
    """Top-1 accuracy against the fraction of the walk observed, one line per method.

    Around each line a shaded bootstrap band: the ``band`` percentile interval of the
    mean over ``n_boot`` resamples of the legs (:func:`~aislemind.evaluation.bootstrap_band`).

    Parameters
    ----------
    panels : sequence of (str, sequence of EvaluationTable, float or None)
        One subplot each, any number of them: its title, the tables of its methods
        (:func:`~aislemind.evaluation.evaluate_methods`) and the chance level (None: no line).
    path : str or path-like
        The image to write (matplotlib picks the format from the suffix).
    band : float or None
        Coverage of the bands; None draws no bands.
    n_boot : int
        Bootstrap resamples of each band.
    seed : int
        Seed of the resampling.

    Returns
    -------
    path
        ``path``, as given.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..evaluation import bootstrap_band

    n_panels = max(len(panels), 1)
    cols = min(n_panels, 3)
    grid_rows = -(-n_panels // cols)
    fig, axes = plt.subplots(grid_rows, cols, figsize=(6.4 * cols, 5.0 * grid_rows + 0.6), squeeze=False, sharey=True)
    flat = list(axes.ravel())
    markers = "osD^vP*X"
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (title, tables, chance) in zip(flat, panels, strict=False):
        for i, tab in enumerate(tables):
            x = 100 * np.asarray(tab.fractions)
            colour = colours[i % len(colours)]
            ax.plot(
                x,
                tab.accuracy,
                marker=markers[i % len(markers)],
                ms=4,
                lw=2 if i == 0 else 1.3,
                color=colour,
                label=tab.name,
            )
            if band is not None and tab.legs:
                scores = np.array([r.correct for r in tab.legs], float)
                _, lo, hi = bootstrap_band(scores, n=n_boot, seed=seed, ci=band)
                ax.fill_between(x, lo, hi, color=colour, alpha=0.12, lw=0)
        if chance is not None:
            ax.axhline(chance, color="0.5", ls="--", lw=1, label="chance (1 / goals)")
        ax.set_title(title)
        ax.set_xlabel("fraction of the walk observed (%)")
        ax.set_xlim(5, 95)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    for ax in flat[len(panels) :]:
        ax.set_visible(False)
    for row in axes:
        row[0].set_ylabel("top-1 accuracy (share of legs, ties share credit)")
    handles, labels = flat[0].get_legend_handles_labels()
    ncol = 2 if cols == 1 else 3
    leg_rows_ = -(-len(labels) // ncol)
    if band is not None:
        fig.text(0.99, 0.005, f"bands: {round(100 * band)} % bootstrap interval over legs", ha="right", fontsize=8)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False, fontsize=9)
    fig.tight_layout(rect=(0, (0.045 * leg_rows_ + 0.02) / grid_rows, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
