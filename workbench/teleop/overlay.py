"""What the operator sees of the reflected force: a GUI force arrow and the demo video's force bar."""

from __future__ import annotations

from pathlib import Path

import numpy as np

VIDEO_FPS = 15
OVERVIEW_SIZE = (624, 468)  # fills the width of the strip of crops below it
FORCE_BAR_MAX_N = 30.0


class CellVideo:
    """A headless video of a cell: third-person view + Kinect crops + a force bar, `fps` frames/s."""

    def __init__(self, path: Path, caption: str = "", fps: int = VIDEO_FPS):
        from workbench.video import VideoWriter

        self.path = Path(path)
        if not self.path.parent.exists():
            raise FileNotFoundError(f"the folder {self.path.parent} for the video does not exist: create it first")
        self.writer = VideoWriter(self.path, fps=fps)
        self.caption = caption
        self.period = 1.0 / fps
        self.next_t = 0.0

    def record(self, cell, t: float, force_n: float, label: str = "") -> None:
        """Add a frame if one is due at simulated time `t` (s)."""
        if t + 1e-9 < self.next_t:
            return
        self.next_t += self.period
        from workbench.render import overview_image
        from workbench.video import compose_frame

        rgb, depth = cell.camera.capture()
        overview = overview_image(cell.client, *OVERVIEW_SIZE)
        self.writer.append(compose_frame(overview, rgb, depth, force_n, FORCE_BAR_MAX_N,
                                         caption=f"{self.caption}  {label}t={t:4.1f}s"))

    def close(self) -> Path:
        return self.writer.close()


class DemoVideo(CellVideo):
    """A teleoperation hook: the bar shows the force reflected to the master."""

    def on_step(self, cell, controller, t: float) -> None:
        self.record(cell, t, float(np.linalg.norm(controller.reflected_wrench[:3])))


class GuiForceDisplay:
    """In the PyBullet window: an arrow at the master's handle along the reflected force, and its value."""

    def __init__(self, every_steps: int = 12, metres_per_newton: float = 0.01):
        self.every = every_steps
        self.scale = metres_per_newton
        self.count = 0
        self.line = -1
        self.text = -1

    def on_step(self, cell, controller, t: float) -> None:
        self.count += 1
        if self.count % self.every:
            return
        c = cell.client
        start, _ = cell.master.tcp_pose()
        force = controller.reflected_wrench[:3]
        end = start + force * self.scale
        magnitude = float(np.linalg.norm(force))
        color = [min(1.0, magnitude / FORCE_BAR_MAX_N), max(0.0, 1 - magnitude / FORCE_BAR_MAX_N), 0.1]
        self.line = c.addUserDebugLine(start.tolist(), end.tolist(), color, lineWidth=4,
                                       replaceItemUniqueId=self.line)
        label = f"reflected {magnitude:5.1f} N" + ("  E-STOP" if controller.estopped else "")
        self.text = c.addUserDebugText(label, (start + [0, 0, 0.08]).tolist(), [0.9, 0.1, 0.1], textSize=1.4,
                                       replaceItemUniqueId=self.text)
