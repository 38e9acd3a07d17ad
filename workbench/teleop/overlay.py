"""What the operator sees of the reflected force in the PyBullet window: an arrow and its value."""

from __future__ import annotations

import numpy as np

from workbench.viz.cell_video import FORCE_BAR_MAX_N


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
        start, _ = cell.master.tcp_pose()
        force = controller.reflected_wrench[:3]
        end = start + force * self.scale
        magnitude = float(np.linalg.norm(force))
        color = [min(1.0, magnitude / FORCE_BAR_MAX_N), max(0.0, 1 - magnitude / FORCE_BAR_MAX_N), 0.1]
        self.line = cell.debug_line(start.tolist(), end.tolist(), color, width=4, replace=self.line)
        label = f"reflected {magnitude:5.1f} N" + ("  E-STOP" if controller.estopped else "")
        self.text = cell.debug_text(label, (start + [0, 0, 0.08]).tolist(), [0.9, 0.1, 0.1], size=1.4,
                                    replace=self.text)
