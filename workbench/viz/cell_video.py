"""Headless videos of the cell: a third-person view, the Kinect crops and a force bar, at `fps` frames/s.

`CellVideo` is the one recorder; `DemoVideo` is its teleoperation hook (the bar shows the force reflected
to the master) and `RunVideo` its execution hook (the bar shows the slave's contact force low-passed as
the protective stop sees it, not the raw wrist reading: that holds the arm's inertia, hundreds of newtons
in one frame of a fast move). Each bar is labelled with what it shows. With `progress_s` a recorder shows
a bar over simulated seconds (rendering a frame takes ~30 ms, a scoop's video ~30 s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from learners.episodes.force import LowPass

VIDEO_FPS = 15
OVERVIEW_SIZE = (624, 468)  # fills the width of the strip of crops below it
FORCE_BAR_MAX_N = 30.0


class CellVideo:
    """A headless video of a cell: third-person view + Kinect crops + a force bar, `fps` frames/s.

    The video's folder is created when missing (every output path is, `workbench/cli/paths.py`).
    `progress_s`: show a progress bar over this many simulated seconds (the run's longest), or None.
    """

    force_label = "force"

    def __init__(self, path: Path, caption: str = "", fps: int = VIDEO_FPS, progress_s: float | None = None):
        from workbench.viz.video import VideoWriter

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = VideoWriter(self.path, fps=fps)
        self.caption = caption
        self.period = 1.0 / fps
        self.next_t = 0.0
        # The video's own depth noise: drawing it from the camera's generator shifted the noise of every later
        # capture the policy or the recording made, so a case filmed was another run (issue 32).
        self.depth_noise = np.random.default_rng(0)
        self.bar = None
        if progress_s is not None:
            from workbench.progress import SimTimeBar

            self.bar = SimTimeBar(f"video {self.path.name}", progress_s)

    def record(self, cell, t: float, force_n: float, label: str = "") -> None:
        """Add a frame if one is due at simulated time `t` (s)."""
        if self.bar is not None:
            self.bar.update_to(t)
        if t + 1e-9 < self.next_t:
            return
        self.next_t += self.period
        from workbench.viz.video import compose_frame

        rgb, depth = cell.camera.capture(rng=self.depth_noise)
        overview = cell.overview_image(*OVERVIEW_SIZE)
        self.writer.append(compose_frame(overview, rgb, depth, force_n, FORCE_BAR_MAX_N,
                                         caption=f"{self.caption}  {label}t={t:4.1f}s", force_label=self.force_label))

    def close(self) -> Path:
        if self.bar is not None:
            self.bar.close()
        return self.writer.close()


class DemoVideo(CellVideo):
    """A teleoperation hook: the bar shows the force reflected to the master (already filtered there)."""

    force_label = "force reflected to master"

    def on_step(self, cell, controller, t: float) -> None:
        self.record(cell, t, float(np.linalg.norm(controller.reflected_wrench[:3])))


class ContactForceFilter:
    """|F| of the slave's wrist force through the protective stop's low-pass (`learners.episodes.force.LowPass`
    at `SafetyConfig.cutoff_hz`), fed once per call at time `t` (s): the step is the time since the last call."""

    def __init__(self, cutoff_hz: float):
        self.low_pass = LowPass(cutoff_hz)
        self.t = 0.0

    def update(self, force: np.ndarray, t: float) -> float:
        dt = max(t - self.t, 0.0)
        self.t = t
        return float(np.linalg.norm(self.low_pass.update(np.asarray(force)[:3], dt)))


class RunVideo(CellVideo):
    """A `run_episode` hook (`on_tick(cell, t, action)`): the bar shows the filtered contact force, the
    protective stop's own (`cell.force_guard`, set by the loop's servo), else the same filter per tick."""

    def __init__(self, path: Path, caption: str = "", fps: int = VIDEO_FPS, progress_s: float | None = None):
        from workbench.sim.safety import SafetyConfig

        super().__init__(path, caption, fps, progress_s)
        cutoff = SafetyConfig.cutoff_hz
        self.force_label = f"contact force, {cutoff:g} Hz filter"
        self.force = ContactForceFilter(cutoff)

    def on_tick(self, cell, t: float, action) -> None:
        source = action.source if action is not None else "-"
        guard = getattr(cell, "force_guard", None)  # the servo's: filtered at every physics step
        own = self.force.update(cell.slave.ft_world()[:3], t)  # every tick, for a cell without a servo
        self.record(cell, t, guard.magnitude if guard is not None else own, label=f"{source}  ")
