"""Inverse kinematics of the spoon head (`tcp_link`) with joint limits, verified by forward kinematics.

PyBullet's `calculateInverseKinematics` (damped least squares) runs in the planning world's own
client (`CollisionWorld`), never in a running simulation. Each round starts from the previous
round's answer; a solution is accepted only when forward kinematics puts the spoon head within
`IKConfig.position_tol` and `IKConfig.angle_tol` of the target and the joints are within their
limits. Damped least squares converges to the solution nearest its start, so seeding every waypoint
with the previous waypoint's solution keeps the solutions on one branch along a scoop.

PyBullet's null-space variant (lower/upper limits, rest poses) was measured and rejected: it stalls
3-16 mm from targets in the folded postures scooping needs, where plain DLS with a small damping
(0.01) converges to < 0.5 mm in 1-4 rounds (about 0.3-0.8 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners import JointLimits
from workbench.errors import UserError


@dataclass(frozen=True)
class IKConfig:
    """Tolerances and effort of the IK solver.

    Args:
        position_tol: largest accepted spoon-head position error, metres.
        angle_tol: largest accepted spoon-head orientation error, rad.
        max_rounds: calls to PyBullet's solver (each continuing from the last answer).
        iterations: PyBullet's internal iterations per call.
        damping: DLS damping of every joint.
    """

    position_tol: float = 0.002
    angle_tol: float = math.radians(2.0)
    max_rounds: int = 10
    iterations: int = 20
    damping: float = 0.01

    def __post_init__(self) -> None:
        if self.position_tol <= 0 or self.angle_tol <= 0:
            raise UserError("IKConfig tolerances must be positive (metres, radians)")
        if self.damping <= 0:
            raise UserError(f"IKConfig.damping must be positive, got {self.damping}")
        if self.max_rounds < 1 or self.iterations < 1:
            raise UserError("IKConfig.max_rounds and iterations must be at least 1")


@dataclass(frozen=True, eq=False)
class IKSolution:
    """The answer for one target pose.

    Attributes:
        q: (6,) joint angles, rad (the best found, even when not accepted).
        position_error: spoon-head position error at q, metres.
        angle_error: spoon-head orientation error at q, rad.
        success: both errors are within the tolerances and q is within the joint limits.
    """

    q: np.ndarray
    position_error: float
    angle_error: float
    success: bool


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle of the rotation between two 3x3 rotation matrices, rad."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, cos))))


class SpoonIK:
    """IK for the slave's spoon head in a `CollisionWorld` (it moves that world's slave).

    Args:
        world: the planning world (`workbench.planning.collision.CollisionWorld`).
        limits: joint limits; solutions outside them are rejected.
        config: tolerances.
    """

    def __init__(self, world, limits: JointLimits | None = None, config: IKConfig = IKConfig()):
        self.world = world
        self.limits = limits if limits is not None else JointLimits.ur5()
        self.config = config
        c = world.client
        self._ik = c.calculateInverseKinematics
        self._link_state = c.getLinkState
        self._matrix = c.getMatrixFromQuaternion
        self._damping = [self.config.damping] * self.limits.dof
        self.calls = 0

    def _fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.world.set_q(q)
        state = self._link_state(self.world.slave, self.world.tcp_link, computeForwardKinematics=True)
        return np.array(state[4]), np.array(self._matrix(state[5])).reshape(3, 3)

    def solve(self, position: np.ndarray, rotation: np.ndarray, seed: np.ndarray) -> IKSolution:
        """Joint angles that put the spoon head at `position` (3,) m with orientation `rotation` (3x3).

        Args:
            position: target head origin, world frame, metres.
            rotation: target head orientation (columns: head x, y, z axes in the world frame).
            seed: (6,) joint angles to start from, rad (use the previous waypoint's solution).
        """
        position = np.asarray(position, dtype=float)
        rotation = np.asarray(rotation, dtype=float)
        quat = _quaternion_from_matrix(rotation)
        q = np.asarray(seed, dtype=float).copy()
        cfg = self.config
        best = None
        for _ in range(cfg.max_rounds):
            self.world.set_q(q)
            self.calls += 1
            raw = self._ik(self.world.slave, self.world.tcp_link, position.tolist(), quat.tolist(),
                           jointDamping=self._damping, maxNumIterations=cfg.iterations, residualThreshold=1e-9)
            q = np.array(raw[:6])
            pos, R = self._fk(q)
            perr, aerr = float(np.linalg.norm(pos - position)), rotation_angle(R, rotation)
            if best is None or perr + 0.1 * aerr < best[1] + 0.1 * best[2]:
                best = (q.copy(), perr, aerr)
            if perr <= cfg.position_tol * 0.25 and aerr <= cfg.angle_tol * 0.25:
                break
        q, perr, aerr = best
        ok = perr <= cfg.position_tol and aerr <= cfg.angle_tol and self.limits.contains(q)
        return IKSolution(q, perr, aerr, ok)


def _quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """xyzw quaternion of a 3x3 rotation matrix."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q)
    return q / np.linalg.norm(q)
