"""The linear probes' figure: predicted against true bowl positions (and spoon tip pixels), one arrow per sample."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_probe(path: Path, bowl_true: np.ndarray, bowl_pred: np.ndarray, bowl_median_cm: float,
               tip: tuple[np.ndarray, np.ndarray] | None = None, tip_median_px: float | None = None) -> Path:
    """Left: bowl positions (cm) on the table, truth (circles) and the probe's out-of-group predictions
    (dots, joined to their truth). Right, when `tip` = (true, predicted) pixels is given: the same in the crop.
    The titles show the medians given (the probe's headline, over positions), so figure and JSON agree."""
    panels = 1 if tip is None else 2
    fig, axes = plt.subplots(1, panels, figsize=(5.2 * panels, 4.8), squeeze=False)
    ax = axes[0, 0]
    _arrows(ax, 100 * np.asarray(bowl_true), 100 * np.asarray(bowl_pred))
    ax.set(title=f"bowl position, unseen positions (median over positions {bowl_median_cm:.2f} cm)",
           xlabel="x (cm)", ylabel="y (cm)")
    ax.set_aspect("equal")
    if tip is not None:
        ax = axes[0, 1]
        _arrows(ax, *tip)
        ax.set(title=f"spoon tip in the crop (median over positions {tip_median_px:.1f} px)", xlabel="u (px)",
               ylabel="v (px)")
        ax.invert_yaxis()
        ax.set_aspect("equal")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _arrows(ax, true: np.ndarray, pred: np.ndarray) -> None:
    for (x0, y0), (x1, y1) in zip(true, pred, strict=True):
        ax.plot([x0, x1], [y0, y1], color="0.7", linewidth=0.5, zorder=1)
    ax.scatter(pred[:, 0], pred[:, 1], s=6, color="tab:blue", label="probe", zorder=2)
    ax.scatter(true[:, 0], true[:, 1], s=40, facecolors="none", edgecolors="tab:red", label="truth", zorder=3)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
