"""Did the scoop work? Lift, hold, then count the grains in the spoon and the grains spilled.

A grain is *in the spoon* when its centre, in the spoon head frame (`tcp_link`: origin on the cup's
floor, z = the opening normal), lies inside the cup's ellipse (semi-axes 32 x 25 mm, less a grain
radius) and between the floor and one grain diameter above the rim (a heaped spoon counts), and the
cup faces up (opening normal within 60 degrees of vertical). A grain is *in the bowl* when it is
within the bowl's rim radius of its axis and below the rim plus 2 cm; every other grain is *spilled*.

A scoop succeeds when at least `SUCCESS_MIN_GRAINS` = 5 grains (about 2.3 g of barley, a tenth of a
full spoon) are in the spoon after the lift-and-hold.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from workbench.sim.geometry import GRAIN_RADIUS, SPOON_CUP_DEPTH, SPOON_CUP_HALF_LENGTH, SPOON_CUP_HALF_WIDTH

SUCCESS_MIN_GRAINS = 5
_MAX_TILT_COS = 0.5  # cos(60 deg)


@dataclass(frozen=True)
class ScoopOutcome:
    """Grain counts after a scoop. `success` = in_spoon >= SUCCESS_MIN_GRAINS."""

    in_spoon: int
    in_bowl: int
    spilled: int
    total: int
    success: bool

    def to_dict(self) -> dict:
        return asdict(self)


def grains_in_spoon_mask(positions: np.ndarray, spoon_head: np.ndarray) -> np.ndarray:
    """Boolean mask (N,) of grain centres (N,3, world) resting in the cup; spoon_head is its 4x4 pose."""
    R, o = spoon_head[:3, :3], spoon_head[:3, 3]
    if R[2, 2] < _MAX_TILT_COS:  # the cup does not face up: nothing rests in it
        return np.zeros(len(positions), dtype=bool)
    local = (positions - o) @ R
    a = SPOON_CUP_HALF_LENGTH - GRAIN_RADIUS * 0.5
    b = SPOON_CUP_HALF_WIDTH - GRAIN_RADIUS * 0.5
    inside = (local[:, 0] / a) ** 2 + (local[:, 1] / b) ** 2 <= 1.0
    height_ok = (local[:, 2] > -0.002) & (local[:, 2] < SPOON_CUP_DEPTH + 2 * GRAIN_RADIUS)
    return inside & height_ok


def count_grains(cell) -> ScoopOutcome:
    """Count where the cell's grains are now (no motion)."""
    positions = cell.grain_positions()
    in_spoon = grains_in_spoon_mask(positions, cell.slave.tcp_matrix())
    shape = cell.bowl_shape
    radial = np.hypot(positions[:, 0] - cell.bowl_xy[0], positions[:, 1] - cell.bowl_xy[1])
    below_rim = positions[:, 2] < shape.floor + shape.depth + 0.02
    in_bowl = ~in_spoon & (radial <= shape.top_radius + shape.wall) & below_rim
    n_spoon, n_bowl = int(in_spoon.sum()), int(in_bowl.sum())
    return ScoopOutcome(in_spoon=n_spoon, in_bowl=n_bowl, spilled=len(positions) - n_spoon - n_bowl,
                        total=len(positions), success=n_spoon >= SUCCESS_MIN_GRAINS)


def lift_and_hold(cell, lift: float = 0.05, lift_seconds: float = 1.0, hold_seconds: float = 1.0) -> None:
    """Raise the spoon head by `lift` metres, keeping its orientation, then hold still.

    The lift is a straight vertical line, solved by IK every control tick (100 Hz) in the cell's own
    world (PyBullet's IK only reads the current state).
    """
    arm, c = cell.slave, cell.client
    start_pos, quat = arm.tcp_pose()
    dt = cell.config.physics.time_step
    substeps = max(1, int(round(0.01 / dt)))
    ticks = max(1, int(round(lift_seconds / (substeps * dt))))
    for k in range(1, ticks + 1):
        target = start_pos + np.array([0.0, 0.0, lift * k / ticks])
        q = c.calculateInverseKinematics(arm.body, arm.tcp_link, target.tolist(), quat.tolist(),
                                         lowerLimits=arm.LOWER.tolist(), upperLimits=arm.UPPER.tolist(),
                                         jointRanges=(arm.UPPER - arm.LOWER).tolist(),
                                         restPoses=arm.get_q().tolist(), maxNumIterations=50)
        arm.set_target(np.array(q[:6]))
        cell.step(substeps)
    cell.step(int(round(hold_seconds / dt)))


def scoop_outcome(cell, lift: float = 0.05, hold_seconds: float = 1.0) -> ScoopOutcome:
    """After a scoop: lift by `lift` m, hold `hold_seconds`, then count (the paper's success check)."""
    lift_and_hold(cell, lift=lift, hold_seconds=hold_seconds)
    return count_grains(cell)
