"""A recorded episode played back as an mp4 (`workbench dataset video FILE --episode N --out EP.mp4`).

An episode file holds the Kinect crops, the joints and the wrist wrench at every frame, not the
third-person view, so a frame here is the strip of `compose_frame` alone: the RGB and depth crops side by
side and a force bar. The bar shows the recorded wrist force low-passed as the protective stop sees it
(`learners.confidence.force_magnitudes`, 5 Hz); for a planner file, whose frames are poses sampled along a
planned scoop (not a timed recording), the caption counts poses and the default rate is 2 frames/s.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from workbench.errors import UserError

POSES_FPS = 2.0  # a planner file's poses, slowly enough to see each


def episode_video(path: str | os.PathLike, episode: int, out: str | os.PathLike, fps: float | None = None,
                  scale: int = 2, progress: bool = True) -> tuple[Path, int, float]:
    """Write episode `demo_<episode>` of `path` to the mp4 `out` (its folder must exist).

    `fps`: frames per second (default: the recording rate, or 2 for planner poses).
    Returns (out, frames written, fps used).

    Raises:
        DatasetError: the file or episode cannot be read. IndexError: no such episode. UserError: bad fps.
    """
    from tqdm import tqdm

    from learners.confidence import force_magnitudes
    from learners.episodes.inspect import load_episode
    from workbench.sim.safety import SafetyConfig
    from workbench.viz.cell_video import FORCE_BAR_MAX_N
    from workbench.viz.video import VideoWriter, compose_frame

    ep, env = load_episode(path, episode)
    poses = env.get("frames") == "planner poses"
    rate = env.get("rate_hz")
    rate = float(rate) if isinstance(rate, (int, float)) and not isinstance(rate, bool) and rate > 0 else None
    if fps is None:
        fps = POSES_FPS if poses or rate is None else rate
    if not (np.isfinite(fps) and fps > 0):
        raise UserError(f"--fps must be a positive number of frames per second (got {fps})")
    a = ep.attrs
    title = f"demo_{episode} {a.source} {a.bowl}/{a.volume} {a.position}"
    T = ep.num_samples
    if poses or rate is None:
        force = np.full(T, np.nan)  # poses are not a time series: a filter over them would mean nothing
        label = "no force: sampled poses" if poses else "no force: no rate"
    else:
        force = force_magnitudes(ep.obs["ft"], rate, SafetyConfig.cutoff_hz)
        label = f"wrist force, {SafetyConfig.cutoff_hz:g} Hz filter"
    with VideoWriter(out, fps=fps) as video:
        for t in tqdm(range(T), desc=f"video {Path(out).name}", unit="frame", disable=not progress, leave=False):
            when = f"pose {t + 1}/{T}" if poses or rate is None else f"t={t / rate:4.1f}s"
            video.append(compose_frame(None, ep.obs["rgb"][t], ep.obs["depth"][t], float(force[t]),
                                       FORCE_BAR_MAX_N, caption=f"{title}  {when}", inset_scale=scale,
                                       force_label=label))
    return Path(out), T, float(fps)
