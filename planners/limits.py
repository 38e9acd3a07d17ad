"""Joint limits of the arm: position bounds, velocity and acceleration limits.

The UR5 (CB3) figures come from Universal Robots' manuals as collected in ros-industrial's
`ur_description/config/ur5/joint_limits.yaml`: every joint turns +-360 deg (the elbow is usually
limited to +-180 deg because the arm collides with itself beyond it) at up to 180 deg/s.

Accelerations are not published by Universal Robots. We use 180 deg/s^2 (pi rad/s^2) on every joint,
the placeholder of the ROS 2 UR descriptions; it is gentler than what the real arm can do, which is
what a scooping spoon full of barley wants (a 0.8 m lever at pi rad/s^2 is 2.5 m/s^2 at the spoon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

UR5_POSITION_LOWER = (-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi)
UR5_POSITION_UPPER = tuple(-x for x in UR5_POSITION_LOWER)
UR5_MAX_VELOCITY = math.pi  # rad/s, 180 deg/s on every joint
UR5_MAX_ACCELERATION = math.pi  # rad/s^2, our documented choice (see the module docstring)


def _as_tuple(values, name: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in np.asarray(values, dtype=float).reshape(-1))
    except (TypeError, ValueError):
        raise ValueError(f"JointLimits.{name} must be a sequence of numbers, got {values!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"JointLimits.{name} must be finite, got {out}")
    return out


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of an arm.

    Attributes:
        lower: (dof,) lowest joint positions, rad.
        upper: (dof,) highest joint positions, rad; each above its `lower`.
        velocity: (dof,) largest |joint velocity|, rad/s, positive.
        acceleration: (dof,) largest |joint acceleration|, rad/s^2, positive.
    """

    lower: tuple[float, ...] = UR5_POSITION_LOWER
    upper: tuple[float, ...] = UR5_POSITION_UPPER
    velocity: tuple[float, ...] = (UR5_MAX_VELOCITY,) * 6
    acceleration: tuple[float, ...] = (UR5_MAX_ACCELERATION,) * 6
    _arrays: dict = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "velocity", "acceleration"):
            object.__setattr__(self, name, _as_tuple(getattr(self, name), name))
        dof = len(self.lower)
        if dof == 0:
            raise ValueError("JointLimits needs at least one joint")
        for name in ("upper", "velocity", "acceleration"):
            if len(getattr(self, name)) != dof:
                raise ValueError(f"JointLimits.{name} has {len(getattr(self, name))} entries but lower has "
                                 f"{dof}: give one value per joint")
        bad = [i for i in range(dof) if not self.lower[i] < self.upper[i]]
        if bad:
            raise ValueError(f"JointLimits: lower must be below upper for every joint; joints {bad} are not")
        for name in ("velocity", "acceleration"):
            if min(getattr(self, name)) <= 0:
                raise ValueError(f"JointLimits.{name} must be positive on every joint, "
                                 f"got {getattr(self, name)}")
        arrays = {n: np.array(getattr(self, n)) for n in ("lower", "upper", "velocity", "acceleration")}
        for a in arrays.values():
            a.setflags(write=False)
        object.__setattr__(self, "_arrays", arrays)

    @classmethod
    def ur5(cls, velocity_scale: float = 1.0, acceleration_scale: float = 1.0) -> JointLimits:
        """The UR5's limits, optionally with velocity and acceleration scaled down (0 < scale <= 1)."""
        return cls().scaled(velocity_scale, acceleration_scale)

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.lower)

    @property
    def lower_array(self) -> np.ndarray:
        """(dof,) read-only array of `lower`, rad."""
        return self._arrays["lower"]

    @property
    def upper_array(self) -> np.ndarray:
        """(dof,) read-only array of `upper`, rad."""
        return self._arrays["upper"]

    @property
    def velocity_array(self) -> np.ndarray:
        """(dof,) read-only array of `velocity`, rad/s."""
        return self._arrays["velocity"]

    @property
    def acceleration_array(self) -> np.ndarray:
        """(dof,) read-only array of `acceleration`, rad/s^2."""
        return self._arrays["acceleration"]

    def scaled(self, velocity_scale: float = 1.0, acceleration_scale: float = 1.0) -> JointLimits:
        """The same position bounds with velocity and acceleration limits multiplied by the scales."""
        for name, s in (("velocity_scale", velocity_scale), ("acceleration_scale", acceleration_scale)):
            if not 0 < s <= 1:
                raise ValueError(f"{name} must be in (0, 1] (a fraction of the arm's limit), got {s}")
        return JointLimits(self.lower, self.upper, tuple(v * velocity_scale for v in self.velocity),
                           tuple(a * acceleration_scale for a in self.acceleration))

    def contains(self, q: np.ndarray, tol: float = 0.0) -> bool:
        """True when every joint of `q` (dof,) lies within [lower - tol, upper + tol], rad."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower_array - tol) and np.all(q <= self.upper_array + tol))

    def clip(self, q: np.ndarray) -> np.ndarray:
        """`q` with every joint clipped into its position bounds, rad."""
        return np.clip(np.asarray(q, dtype=float), self.lower_array, self.upper_array)
