"""Headless videos of the cell: a third-person view, the Kinect crops and a force bar, at `fps` frames/s.

`CellVideo` is the one recorder; `DemoVideo` is its teleoperation hook (the bar shows the force reflected
to the master) and `RunVideo` its execution hook (the bar shows the slave's contact force, the caption
the policy in control).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.errors import MissingFileError

VIDEO_FPS = 15
OVERVIEW_SIZE = (624, 468)  # fills the width of the strip of crops below it
FORCE_BAR_MAX_N = 30.0


class CellVideo:
    """A headless video of a cell: third-person view + Kinect crops + a force bar, `fps` frames/s."""

    def __init__(self, path: Path, caption: str = "", fps: int = VIDEO_FPS):
        from workbench.viz.video import VideoWriter

        self.path = Path(path)
        if not self.path.parent.exists():
            raise MissingFileError(f"the folder {self.path.parent} for the video does not exist: create it first")
        self.writer = VideoWriter(self.path, fps=fps)
        self.caption = caption
        self.period = 1.0 / fps
        self.next_t = 0.0

    def record(self, cell, t: float, force_n: float, label: str = "") -> None:
        """Add a frame if one is due at simulated time `t` (s)."""
        if t + 1e-9 < self.next_t:
            return
        self.next_t += self.period
        from workbench.viz.video import compose_frame

        rgb, depth = cell.camera.capture()
        overview = cell.overview_image(*OVERVIEW_SIZE)
        self.writer.append(compose_frame(overview, rgb, depth, force_n, FORCE_BAR_MAX_N,
                                         caption=f"{self.caption}  {label}t={t:4.1f}s"))

    def close(self) -> Path:
        return self.writer.close()


class DemoVideo(CellVideo):
    """A teleoperation hook: the bar shows the force reflected to the master."""

    def on_step(self, cell, controller, t: float) -> None:
        self.record(cell, t, float(np.linalg.norm(controller.reflected_wrench[:3])))


class RunVideo(CellVideo):
    """A `run_episode` hook (`on_tick(cell, t, action)`)."""

    def on_tick(self, cell, t: float, action) -> None:
        source = action.source if action is not None else "-"
        self.record(cell, t, float(np.linalg.norm(cell.slave.ft_world()[:3])), label=f"{source}  ")
