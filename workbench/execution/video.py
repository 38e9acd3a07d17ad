"""Video of an executed scoop: third-person view, Kinect crops, the slave's contact force, the policy in control."""

from __future__ import annotations

import numpy as np

from workbench.teleop.overlay import CellVideo


class RunVideo(CellVideo):
    """A `run_episode` hook (`on_tick(cell, t, action)`)."""

    def on_tick(self, cell, t: float, action) -> None:
        source = action.source if action is not None else "-"
        self.record(cell, t, float(np.linalg.norm(cell.slave.ft_world()[:3])), label=f"{source}  ")
