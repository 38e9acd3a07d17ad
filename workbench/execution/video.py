"""Video of an executed scoop: third-person view, Kinect crops, the policy in control."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.teleop.overlay import OVERVIEW_SIZE, VIDEO_FPS


class RunVideo:
    def __init__(self, path: Path, caption: str = "", fps: int = VIDEO_FPS):
        from workbench.video import VideoWriter

        self.path = Path(path)
        if not self.path.parent.exists():
            raise FileNotFoundError(f"the folder {self.path.parent} for the video does not exist: create it first")
        self.writer = VideoWriter(self.path, fps=fps)
        self.caption = caption
        self.period = 1.0 / fps
        self.next_t = 0.0

    def on_tick(self, cell, t: float, action) -> None:
        if t + 1e-9 < self.next_t:
            return
        self.next_t += self.period
        from workbench.render import overview_image
        from workbench.video import compose_frame

        rgb, depth = cell.camera.capture()
        force = float(np.linalg.norm(cell.slave.ft_world()[:3]))
        source = action.source if action is not None else "-"
        self.writer.append(compose_frame(overview_image(cell.client, *OVERVIEW_SIZE), rgb, depth, force, 30.0,
                                         caption=f"{self.caption}  {source}  t={t:4.1f}s"))

    def close(self) -> Path:
        return self.writer.close()
