"""Measured figures of the bilateral controller: free-motion tracking and force reflection in contact.

Shared by the tests (tests/workbench/test_teleop.py) and the benchmarks (benchmarks/bench_teleop.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.teleop.bilateral import BilateralConfig, BilateralController
from workbench.teleop.devices import DeviceCommand

# A hand's pushes for free-motion tracking: forward, sideways and up with a twist, a tilt of the spoon.
FREE_MOTION_PUSHES = ([15, 0, 0, 0, 0, 0], [0, -15, 5, 0, 0, 0.5], [0, 0, 0, 0, -0.6, 0])


def free_motion_tracking(cell, config: BilateralConfig | None = None, seconds_per_push: float = 0.5,
                         ramp_s: float = 0.25) -> tuple[float, float, float]:
    """Drive the master through `FREE_MOTION_PUSHES`, each ramped in over `ramp_s` (a hand, not a step).

    Returns (worst TCP position error in metres, worst orientation error in degrees, distance moved).
    """
    controller = BilateralController(cell, config or BilateralConfig())
    dt = cell.config.physics.time_step
    start = cell.slave.tcp_pose()[0]
    worst_m = worst_deg = 0.0
    previous = np.zeros(6)
    for push in FREE_MOTION_PUSHES:
        push = np.asarray(push, dtype=float)
        for k in range(int(seconds_per_push / dt)):
            ramp = min(1.0, k * dt / ramp_s)
            controller.step(DeviceCommand(previous + ramp * (push - previous)))
            cell.step()
            err_m, err_deg = controller.tracking_error()
            worst_m, worst_deg = max(worst_m, err_m), max(worst_deg, err_deg)
        previous = push
    return worst_m, worst_deg, float(np.linalg.norm(cell.slave.tcp_pose()[0] - start))


@dataclass(frozen=True)
class PressResult:
    """Pressing the spoon down onto the bowl's floor with a constant push.

    Attributes:
        reflected_n: the reflected vertical force at the end (N).
        measured_n: the slave's measured vertical contact force, averaged over the last second (N).
        master_speed: the master's vertical speed at the end (m/s).
        master_z: the master TCP's height at the end, relative to its base (m).
        z_wobble_mm: peak-to-peak master height over the last second (mm): sustained oscillation shows here.
        reflected_std_n: the reflected force's standard deviation over the last second (N).
    """

    reflected_n: float
    measured_n: float
    master_speed: float
    master_z: float
    z_wobble_mm: float
    reflected_std_n: float

    @property
    def reflection_error(self) -> float:
        """|reflected - measured| / measured."""
        return abs(self.reflected_n - self.measured_n) / max(abs(self.measured_n), 1e-9)


def press_into_bowl(cell, push_n: float = 12.0, config: BilateralConfig | None = None,
                    seconds: float = 3.0) -> PressResult:
    """Push the master down with `push_n` newtons for `seconds`; the spoon meets the bowl on the way."""
    controller = BilateralController(cell, config or BilateralConfig())
    dt = cell.config.physics.time_step
    n = int(seconds / dt)
    last = int(1.0 / dt)
    measured, reflected, heights = [], [], []
    command = DeviceCommand(np.array([0.0, 0.0, -push_n, 0.0, 0.0, 0.0]))
    for k in range(n):
        controller.step(command)
        cell.step()
        if k >= n - last:  # the contact force chatters step to step: average it over the last second
            measured.append(controller.slave_wrench()[2])
            reflected.append(controller.reflected_wrench[2])
            heights.append(cell.master.tcp_pose()[0][2])
    heights = np.array(heights)
    return PressResult(reflected_n=float(controller.reflected_wrench[2]), measured_n=float(np.mean(measured)),
                       master_speed=float(abs(controller.twist[2])),
                       master_z=float(heights[-1] - cell.master.base_position[2]),
                       z_wobble_mm=float((heights.max() - heights.min()) * 1000),
                       reflected_std_n=float(np.std(reflected)))
