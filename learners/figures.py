"""Training figures: loss curves and the DCAE reconstruction figure in the style of the paper's Fig. 7.

matplotlib with the Agg backend (no display needed); every function writes one PNG and returns its path.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402


def _finish(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_loss_curves(path: str | os.PathLike, curves: Mapping[str, tuple[Sequence[float], Sequence[float]]],
                     title: str, xlabel: str, ylabel: str = "MSE") -> Path:
    """One line per ``name -> (x, y)``, log-scale y when the values are positive."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    positive = True
    for name, (x, y) in curves.items():
        if len(y):
            ax.plot(x, y, marker="." if len(y) < 60 else None, label=name)
            positive &= bool(np.all(np.asarray(y) > 0))
    if positive:
        ax.set_yscale("log")
    ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.legend()
    return _finish(fig, path)


def _show(ax, image: np.ndarray) -> None:
    """``image``: float ``(C, H, W)`` in [0, 1]."""
    img = np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0)
    if img.shape[0] == 1:
        ax.imshow(img[0], cmap="viridis", vmin=0.0, vmax=1.0)
    else:
        ax.imshow(img.transpose(1, 2, 0))
    ax.set_xticks([])
    ax.set_yticks([])


def plot_reconstructions(path: str | os.PathLike, panels: Mapping[str, tuple[np.ndarray, np.ndarray]],
                         title: str = "DCAE reconstructions") -> Path:
    """Fig. 7 style: per panel, originals in the first row and reconstructions in the second.

    Args:
        panels: ``name -> (originals, reconstructions)``, each float ``(N, C, H, W)`` in [0, 1]; typically
            ``{"training": ..., "held-out": ...}``.
    """
    panels = {k: v for k, v in panels.items() if len(v[0])}
    cols = max((len(v[0]) for v in panels.values()), default=1)
    rows = 2 * max(len(panels), 1)
    fig, axes = plt.subplots(rows, cols, figsize=(1.3 * cols + 0.6, 1.35 * rows + 0.4), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for p, (name, (orig, recon)) in enumerate(panels.items()):
        for c in range(len(orig)):
            for r, img in ((2 * p, orig[c]), (2 * p + 1, recon[c])):
                axes[r, c].axis("on")
                _show(axes[r, c], img)
        axes[2 * p, 0].set_ylabel(f"{name}\noriginal", fontsize=8)
        axes[2 * p + 1, 0].set_ylabel(f"{name}\nreconstructed", fontsize=8)
    fig.suptitle(title, fontsize=10)
    return _finish(fig, path)


def plot_joint_predictions(path: str | os.PathLike, actual: np.ndarray, predicted: np.ndarray,
                           title: str = "LSTM one-step joint predictions (held out)") -> Path:
    """Actual joint angles ``(T, J)`` against the predictions for the same steps ``(T, J)``, radians; with
    ``J = 9`` the last three columns are a force-aware LSTM's contact force (N)."""
    joints = actual.shape[1]
    fig, axes = plt.subplots(joints, 1, figsize=(6, 1.1 * joints + 0.6), sharex=True, squeeze=False)
    for j in range(joints):
        ax = axes[j, 0]
        ax.plot(actual[:, j], color="k", lw=1.2, label="recorded")
        ax.plot(predicted[:, j], color="tab:orange", lw=1.0, ls="--", label="predicted")
        ax.set_ylabel(f"q{j + 1} [rad]" if j < 6 else f"F{'xyz'[j - 6]} [N]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("step (10 Hz)")
    fig.suptitle(title, fontsize=10)
    return _finish(fig, path)
