"""A seeded, human-like demonstrator that teleoperates through the same interface a person uses.

It watches the slave's spoon (as the paper's operator watches the slave), pushes the master's handle
with a bounded, compliant force toward where it wants the spoon to be, and reacts to the reflected
force: it lowers the spoon into the barley until it feels the bowl, drags through the grains
(backing off when the force builds up), tilts the spoon and lifts it. Its timing, path and depth
vary with the seed, as a person's would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.sim.geometry import SPOON_CUP_HALF_LENGTH
from workbench.teleop.devices import DEMONSTRATOR_HAND, DONE, Device, DeviceCommand, OperatorView, hand_wrench


def min_jerk(s: float) -> float:
    """The minimum-jerk profile on [0, 1] (how people move between two points)."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


def rot_y(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# The spoon-head orientation at the ready pose: handle pointing down, cup opening facing +x.
SPOON_DOWN = np.column_stack([(0.0, 0.0, -1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)])


def spoon_orientation(tilt: float, yaw: float = 0.0) -> np.ndarray:
    """Head orientation after tilting by `tilt` about y (negative turns the cup up) and a yaw."""
    return rot_z(yaw) @ rot_y(tilt) @ SPOON_DOWN


@dataclass(frozen=True)
class OperatorStyle:
    """One demonstrator's way of scooping, drawn from a seed (metres, radians, seconds)."""

    back: float  # where the spoon enters, behind the bowl centre (-x)
    lateral: float
    approach_height: float
    drag: float
    pre_tilt: float
    drag_tilt: float
    lift_tilt: float
    yaw: float
    approach_s: float
    insert_s: float
    drag_s: float
    tilt_s: float
    lift_s: float
    hold_s: float
    contact_force: float  # N: "I feel the bowl"
    tremor: float  # m, amplitude of slow hand wander

    @staticmethod
    def sample(rng: np.random.Generator) -> OperatorStyle:
        return OperatorStyle(
            back=rng.uniform(0.028, 0.04), lateral=rng.uniform(-0.008, 0.008),
            approach_height=rng.uniform(0.11, 0.14), drag=rng.uniform(0.04, 0.055),
            pre_tilt=rng.uniform(-0.35, -0.15), drag_tilt=rng.uniform(-1.1, -0.9), lift_tilt=rng.uniform(-1.5, -1.4),
            yaw=rng.uniform(-0.12, 0.12), approach_s=rng.uniform(2.2, 3.0), insert_s=rng.uniform(1.4, 2.0),
            drag_s=rng.uniform(2.0, 2.8), tilt_s=rng.uniform(0.9, 1.3), lift_s=rng.uniform(1.4, 2.0),
            hold_s=rng.uniform(0.7, 1.0),
            contact_force=rng.uniform(2.5, 4.0), tremor=rng.uniform(0.0005, 0.0015),
        )


class ScriptedOperator(Device):
    """The headless demonstrator.

    Args:
        seed: fixes its style (timing, path, depth, tilt).
        floor_z: height of the bowl's inner floor (m); rim_z: height of its rim (m). A person sees both.
    """

    name = "scripted"

    # The operator's arm: a compliant push toward the target, bounded (`HandGains`' defaults are these).
    GAINS = DEMONSTRATOR_HAND

    def __init__(self, seed: int, floor_z: float, rim_z: float):
        if rim_z <= floor_z:
            raise ValueError(f"the bowl's rim ({rim_z} m) must be above its floor ({floor_z} m)")
        self.rng = np.random.default_rng(seed)
        self.style = OperatorStyle.sample(self.rng)
        self.floor_z, self.rim_z = floor_z, rim_z
        self.phases = ("approach", "insert", "drag", "tilt", "lift", "hold")
        self._phase = 0
        self._phase_start_t = 0.0
        self._from: tuple[np.ndarray, float] | None = None
        self._contact_z: float | None = None
        self._backoff = 0.0
        self._tremor_phase = self.rng.uniform(0, 2 * np.pi, 3)
        self.reflected = np.zeros(6)
        self.log: list[str] = []

    @classmethod
    def for_cell(cls, cell, seed: int) -> ScriptedOperator:
        """An operator looking at `cell`'s bowl."""
        shape = cell.bowl_shape
        return cls(seed=seed, floor_z=shape.floor, rim_z=shape.floor + shape.depth)

    @property
    def phase(self) -> str:
        return self.phases[min(self._phase, len(self.phases) - 1)]

    def feedback(self, reflected_wrench: np.ndarray) -> None:
        self.reflected = np.asarray(reflected_wrench, dtype=float)

    # --- the plan ------------------------------------------------------------------------------------
    def _goal(self, phase: str, bowl_xy) -> tuple[np.ndarray, float, float]:
        """Target spoon-head position, tilt and phase duration for a phase."""
        s, (bx, by) = self.style, bowl_xy
        x0, y0 = bx - s.back, by + s.lateral
        contact = self._contact_z if self._contact_z is not None else self.floor_z + 0.035
        if phase == "approach":
            return np.array([x0, y0, self.floor_z + s.approach_height]), s.pre_tilt, s.approach_s
        if phase == "insert":  # aim below the floor: the bowl stops the spoon and the operator feels it
            return np.array([x0, y0, self.floor_z + 0.02]), s.pre_tilt, s.insert_s
        if phase == "drag":
            # Keep the cup's tip down in the grains while it tilts: tilting turns the tip up by
            # a (cos(pre_tilt) - cos(drag_tilt)), so the head goes down by as much (a person sees the spoon).
            sink = SPOON_CUP_HALF_LENGTH * (np.cos(s.pre_tilt) - np.cos(s.drag_tilt))
            return np.array([x0 + s.drag, y0, contact - sink + 0.004 + self._backoff]), s.drag_tilt, s.drag_s
        if phase == "tilt":  # level the cup while rising just enough for the handle to clear the rim
            return np.array([x0 + s.drag + 0.01, y0, self.rim_z + 0.015]), s.lift_tilt, s.tilt_s
        if phase == "lift":
            return np.array([x0 + s.drag + 0.01, y0, self.floor_z + 0.16]), s.lift_tilt, s.lift_s
        return np.array([x0 + s.drag + 0.01, y0, self.floor_z + 0.16]), s.lift_tilt, s.hold_s

    def _advance(self, view: OperatorView, reason: str) -> None:
        following = self.phases[self._phase + 1] if self._phase + 1 < len(self.phases) else "done"
        self.log.append(f"t={view.t:.2f}s {self.phase} -> {following}: {reason}")
        self._phase += 1
        self._phase_start_t = view.t
        self._from = (view.tcp_pose[:3, 3].copy(), self._current_tilt(view))

    def _current_tilt(self, view: OperatorView) -> float:
        x_axis = view.tcp_pose[:3, 0]  # along the handle; tilting turns it from -z toward +x
        return float(-np.arctan2(x_axis[0], -x_axis[2]))

    # --- the device ----------------------------------------------------------------------------------
    def read(self, view: OperatorView) -> DeviceCommand:
        if self._from is None:
            self._from = (view.tcp_pose[:3, 3].copy(), self._current_tilt(view))
            self._phase_start_t = view.t
        if self._phase >= len(self.phases):
            return DeviceCommand(np.zeros(6), frozenset({DONE}))
        phase = self.phase
        goal, tilt_goal, duration = self._goal(phase, view.bowl_xy)
        s = (view.t - self._phase_start_t) / duration
        felt_up = self.reflected[2]
        if phase == "insert" and felt_up > self.style.contact_force:
            self._contact_z = float(view.tcp_pose[2, 3])
            self._advance(view, f"felt {felt_up:.1f} N at z={self._contact_z:.3f} m")
            return self.read(view)
        if phase == "drag" and felt_up > 3 * self.style.contact_force:
            self._backoff = min(self._backoff + 0.0005, 0.01)  # pressing too hard: ease off a little
        if s >= 1.0:
            if phase == "insert" and self._contact_z is None:
                self._contact_z = float(view.tcp_pose[2, 3])
            self._advance(view, "reached")
            return self.read(view)
        start, tilt_start = self._from
        a = min_jerk(s)
        target = start + a * (goal - start)
        target = target + self.style.tremor * np.sin(2 * np.pi * 0.7 * view.t + self._tremor_phase)
        tilt = tilt_start + a * (tilt_goal - tilt_start)
        return DeviceCommand(self._push(view, target, spoon_orientation(tilt, self.style.yaw)))

    def _push(self, view: OperatorView, target: np.ndarray, R_target: np.ndarray) -> np.ndarray:
        """The operator's wrench on the handle: a bounded spring-damper toward the target pose."""
        return hand_wrench(view, target, R_target, self.GAINS)
