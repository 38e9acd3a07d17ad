"""What the operator sees in the PyBullet window (`workbench.sim.gui.TeleopWindow`), besides the cell.

- head-up text that stays readable (placed just in front of the camera, redrawn when the view
  changes): the key map, the e-stop / protective-stop state, the reflected force, where the spoon is
  relative to the bowl (height above its floor, distance from its centre), and whether the physics keeps
  up with real time;
- the reflected force as an arrow with an arrowhead at the slave's spoon (where the operator looks):
  green up to 5 N, yellow to 15 N, red above, longer as it grows;
- the spoon's projection on the table (a disc and a drop line; green inside the bowl's rim, orange
  outside): the depth cue the oblique camera lacks;
- the bowl's rim as a blue ring;
- with key C, the Kinect's top-down crop in PyBullet's preview panel (an inset; `TeleopWindow`).

The window draws in a process of its own; each debug text it redraws costs it a frame under a software
display (20-30 ms), so the changing text is sent at most `text_hz` times a second, only when it
changed, and what moves every frame is made of visual-only bodies (moving them is cheap).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

INSIDE, OUTSIDE = (0.05, 0.75, 0.15, 1.0), (1.0, 0.45, 0.0, 1.0)
HUD_COLOR, ALARM_COLOR, RIM = [0.05, 0.05, 0.15], [0.85, 0.0, 0.0], [0.1, 0.2, 0.95]
# Force arrows: (up to N, length m, colour).
ARROWS = ((5.0, 0.05, (0.1, 0.8, 0.1, 1.0)), (15.0, 0.09, (0.95, 0.75, 0.0, 1.0)),
          (float("inf"), 0.14, (0.9, 0.05, 0.05, 1.0)))
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def quaternion_z_to(direction: np.ndarray) -> tuple[float, float, float, float]:
    """The rotation (xyzw) that turns +z onto `direction`."""
    d = np.asarray(direction, dtype=float)
    d = d / max(np.linalg.norm(d), 1e-12)
    axis = np.cross([0.0, 0.0, 1.0], d)
    s, c = np.linalg.norm(axis), d[2]
    if s < 1e-9:
        return IDENTITY if c > 0 else (1.0, 0.0, 0.0, 0.0)
    half = np.arctan2(s, c) / 2
    axis = axis / s * np.sin(half)
    return (float(axis[0]), float(axis[1]), float(axis[2]), float(np.cos(half)))


def arrow_parts(length: float, rgba) -> list:
    """A shaft along +z from the origin and a head of two barbs at its tip, as `visual_body` parts."""
    shaft = length * 0.75
    head = length * 0.3
    parts = [("cylinder", (0.003, shaft), ((0, 0, shaft / 2), IDENTITY), rgba)]
    for sign in (1.0, -1.0):  # two barbs, 30 deg off the shaft, meeting at the tip
        angle = sign * np.radians(150.0)
        quat = (0.0, float(np.sin(angle / 2)), 0.0, float(np.cos(angle / 2)))
        centre = (np.sin(angle) * head / 2, 0.0, length + np.cos(angle) * head / 2)
        parts.append(("box", (0.0025, 0.0025, head / 2), (centre, quat), rgba))
    parts.append(("box", (0.0025, 0.0025, head / 2), ((0.0, 0.0, length - head / 2), IDENTITY), rgba))
    return parts


def spoon_report(tcp: np.ndarray, bowl_xy, floor_z: float, rim_radius: float) -> tuple[str, bool]:
    """A line on where the spoon head is relative to the bowl, and whether it is above the bowl's opening."""
    offset = float(np.hypot(tcp[0] - bowl_xy[0], tcp[1] - bowl_xy[1]))
    inside = offset < rim_radius
    where = "above the bowl" if inside else f"{100 * (offset - rim_radius):.1f} cm outside the rim"
    return (f"spoon: {100 * (tcp[2] - floor_z):+.1f} cm above the bowl floor, {100 * offset:.1f} cm from its "
            f"centre ({where})"), inside


class TeleopOverlay:
    """Draws the operator's overlay into a `TeleopWindow` and keeps the window in sync with the cell.

    Use `on_step` as a `record_demonstration` hook: it sends the window a frame when `1 / fps` wall seconds
    have passed.

    Args:
        window: the TeleopWindow.
        help_lines: the key map, one line each (shown at the top left).
        status: optional callables returning extra lines (the pacer's real-time factor, the device's state).
        hud_file: if given, the status lines are also written there every frame (as the window shows them).
    """

    def __init__(self, window, help_lines: Sequence[str] = (), status: Sequence[Callable[[], str]] = (),
                 fps: float = 20.0, text_hz: float = 2.0, clock: Callable[[], float] = time.perf_counter,
                 hud_file: Path | None = None):
        self.window = window
        self.help_lines = list(help_lines)
        self.status = list(status)
        self.frame_s, self.text_s = 1.0 / fps, 1.0 / text_hz
        self.clock = clock
        self._last_frame = self._last_text = -float("inf")
        self.frames = 0
        self._drawn: dict[str, tuple] = {}
        self._view = None
        self._bodies: dict[str, int] = {}
        self._shown: dict[str, bool] = {}
        self.lines: list[str] = []
        self.hud_file = Path(hud_file) if hud_file is not None else None

    # --- drawing primitives that only call PyBullet when something changed ---------------------------
    def _text(self, key: str, text: str, position, color, size: float) -> None:
        state = (text, tuple(np.round(position, 4)), tuple(color), size)
        if self._drawn.get(key) == state:
            return
        self.window.text(text, position, color, size, key=key)
        self._drawn[key] = state

    def _body(self, key: str, parts) -> int:
        if key not in self._bodies:
            self._bodies[key] = self.window.visual_body(parts)
        return self._bodies[key]

    def _show(self, key: str, position=None, quaternion=IDENTITY) -> None:
        if position is None:
            if self._shown.get(key, False):
                self.window.hide(self._bodies[key])
            self._shown[key] = False
            return
        self.window.place(self._bodies[key], position, quaternion)
        self._shown[key] = True

    def _build(self, cell) -> None:
        """The rim ring (debug lines, drawn once) and the bodies that move."""
        shape, (bx, by) = cell.bowl_shape, cell.bowl_xy
        z = shape.floor + shape.depth + 0.003
        angles = np.linspace(0, 2 * np.pi, 21)
        points = [(bx + shape.top_radius * np.cos(a), by + shape.top_radius * np.sin(a), z) for a in angles]
        for k in range(len(points) - 1):
            self.window.line(points[k], points[k + 1], RIM, 3, key=f"rim{k}")
        for name, rgba in (("in", INSIDE), ("out", OUTSIDE)):
            self._body(f"disc_{name}", [("cylinder", (0.012, 0.002), ((0, 0, 0), IDENTITY), rgba)])
            self._body(f"drop_{name}", [("cylinder", (0.0015, 0.6), ((0, 0, -0.3), IDENTITY), rgba)])
        for k, (_, length, rgba) in enumerate(ARROWS):
            self._body(f"arrow{k}", arrow_parts(length, rgba))

    # --- the overlay ---------------------------------------------------------------------------------
    def draw(self, cell, controller) -> list[str]:
        """Draw everything once; returns the head-up status lines (for tests and logs)."""
        if not self._bodies:
            self._build(cell)
        tcp, _ = cell.slave.tcp_pose()
        shape = cell.bowl_shape
        report, inside = spoon_report(tcp, cell.bowl_xy, shape.floor, shape.top_radius)
        shown, other = ("in", "out") if inside else ("out", "in")
        self._show(f"disc_{shown}", (tcp[0], tcp[1], 0.002))
        self._show(f"drop_{shown}", tcp)  # 0.6 m down from the spoon: the table hides what is below it
        self._show(f"disc_{other}")
        self._show(f"drop_{other}")
        force = controller.reflected_wrench[:3]
        magnitude = float(np.linalg.norm(force))
        band = next(k for k, (limit, _, _) in enumerate(ARROWS) if magnitude <= limit)
        for k in range(len(ARROWS)):
            visible = magnitude > 0.5 and k == band
            self._show(f"arrow{k}", tcp if visible else None, quaternion_z_to(force) if visible else IDENTITY)
        first = [f"t = {controller._t:5.1f} s", f"reflected force {magnitude:4.1f} N"]
        lines = ["    ".join(first + [status() for status in self.status]), report]
        alarm = ""
        if controller.estopped:
            alarm = "E-STOP: both arms frozen (release SPACE)"
        elif controller.protective_stopped:
            alarm = "PROTECTIVE STOP: contact force over the limit, backing off"
        self.lines = [*lines, *([alarm] if alarm else [])]
        if self.hud_file is not None:  # what the window shows, as text, every frame (scripts, screen readers)
            partial = self.hud_file.with_name(self.hud_file.name + ".part")
            partial.write_text("\n".join(self.lines) + "\n")
            partial.replace(self.hud_file)
        now = self.clock()
        layout = (self.window.view_name, getattr(self.window, "inset", False))
        if now - self._last_text < self.text_s and alarm == self._drawn.get("alarm", (" ",))[0].strip() \
                and layout == self._view:
            return self.lines
        self._last_text = now
        self._view = layout
        left = -0.36 if layout[1] else -0.98  # PyBullet's panels (the Kinect inset) cover the edges
        for k, line in enumerate([f"view: {layout[0]}", *self.help_lines]):
            self._text(f"help{k}", line, self.window.screen_point(left, 0.93 - 0.07 * k), HUD_COLOR, 1.1)
        for k, line in enumerate(lines):
            color = ALARM_COLOR if ("SLOWER" in line or "NOT CONNECTED" in line) else HUD_COLOR
            self._text(f"status{k}", line, self.window.screen_point(left, -0.66 - 0.08 * k), color, 1.2)
        self._text("alarm", alarm or " ", self.window.screen_point(-0.5, 0.1), ALARM_COLOR, 2.0)
        return self.lines

    def on_step(self, cell, controller, t: float) -> None:
        now = self.clock()
        if now - self._last_frame < self.frame_s:
            return
        self._last_frame = now
        self.frames += 1
        self.window.sync(draw=lambda: self.draw(cell, controller))
