"""A contact sheet of one recorded episode: RGB and depth crops at evenly spaced frames, and the joints."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from learners.episodes.inspect import load_episode
from workbench.errors import MissingFileError, UserError


def preview(path: str | os.PathLike, episode: int, out: str | os.PathLike, n_frames: int = 8) -> Path:
    """Write a contact sheet of one episode as a PNG: a row of RGB crops and a row of colour-mapped
    depth at `n_frames` evenly spaced frames, and the 6 slave joint angles (degrees) over time
    (seconds when env_args has `rate_hz`; planner files' frames are sampled poses, labelled as such) with the
    shown frames marked.

    Raises:
        FileNotFoundError: the output folder does not exist. ValueError: n_frames < 1.
    """
    from matplotlib.figure import Figure
    from matplotlib.gridspec import GridSpec

    from workbench.viz.images import colorize_depth

    out = Path(out)
    if not out.parent.is_dir():
        raise MissingFileError(f"the folder {out.parent} for {out.name} does not exist: create it first")
    if n_frames < 1:
        raise UserError(f"n_frames must be >= 1 (got {n_frames})")
    ep, env = load_episode(path, episode)
    T = ep.num_samples
    idx = np.unique(np.linspace(0, T - 1, min(n_frames, T)).round().astype(int))
    depth = ep.obs["depth"]
    valid = depth[idx][depth[idx] > 0]
    lo, hi = (float(np.percentile(valid, 1)), float(np.percentile(valid, 99.5))) if valid.size else (None, None)
    rate = env.get("rate_hz")
    # A planner file's frames are poses sampled along the planned scoop, not a timed recording: never seconds.
    poses = env.get("frames") == "planner poses"
    has_rate = isinstance(rate, (int, float)) and not isinstance(rate, bool) and rate > 0 and not poses
    time = np.arange(T) / rate if has_rate else np.arange(T, dtype=float)
    unit = "s" if has_rate else ("recorded pose" if poses else "frame")

    n = len(idx)
    fig = Figure(figsize=(max(1.6 * n, 8.0), 6.4), dpi=100)  # no pyplot: no global backend or figure state
    grid = GridSpec(3, n, figure=fig, height_ratios=[1, 1, 1.4], hspace=0.3, wspace=0.05)
    for col, t in enumerate(idx):
        for row, image in enumerate((ep.obs["rgb"][t], colorize_depth(depth[t], lo, hi))):
            ax = fig.add_subplot(grid[row, col])
            ax.imshow(image, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(f"{time[t]:.1f} s" if has_rate else f"{'pose' if poses else 'frame'} {t}", fontsize=8)
        if col == 0:
            fig.axes[-2].set_ylabel("rgb", fontsize=9)
            fig.axes[-1].set_ylabel("depth", fontsize=9)
    ax = fig.add_subplot(grid[2, :])
    for j in range(ep.obs["joint_pos"].shape[1]):
        ax.plot(time, np.degrees(ep.obs["joint_pos"][:, j]), label=f"q{j + 1}", lw=1.2)
    for t in idx:
        ax.axvline(time[t], color="0.8", lw=0.8, ls="--", zorder=0)
    ax.set_xlabel(f"time ({unit})" if has_rate else f"{unit} (in recording order)")
    ax.set_ylabel("slave joint angle (deg)")
    ax.legend(ncol=6, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.22), frameon=False)
    ax.grid(alpha=0.3)
    a = ep.attrs
    fig.suptitle(f"demo_{episode} [{a.key}]: {a.source}, {a.bowl} bowl, {a.volume} volume, {a.position}, "
                 f"seed {a.seed}: {'success' if a.success else 'failure'}, {a.grains_scooped} grains, {T} frames",
                 fontsize=10)
    fig.savefig(out, bbox_inches="tight")
    return out
