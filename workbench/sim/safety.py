"""The protective stop: the slave's filtered wrist force against a limit, as a real UR5's safety system.

`ForceGuard` low-passes the slave's gravity-compensated wrist force (world frame, N) at `cutoff_hz`
after every physics step: the raw reading also carries the payload's inertial forces while the arm
accelerates (the filter is the teleoperation's: `learners.episodes.force.LowPass`, 5 Hz). Above
`force_limit` it trips a protective stop: the caller holds the arm (commanded motion stops within the
control tick it trips in), then backs the spoon off `backoff_m` along the contact force, i.e. away from
what it pressed into, with `backoff_target`. The guard records every stop (time, force, where) and the
run's peak force and time above the limit.

What happens after the back-off (the recovery window) is the caller's: `JointServo` hands control
back to the policy and ends the run as a failure when a second stop comes within `recovery_s` of the
first one's back-off (docs/execution.md); teleoperation hands control back to the operator.
`SafetyConfig` is the one home of these defaults; `LoopConfig.safety` and `BilateralConfig.safety`
carry it, and `--force-limit` sets `force_limit`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from learners.episodes.force import FORCE_CUTOFF_HZ, LowPass
from workbench.errors import UserError

DEFAULT_FORCE_LIMIT_N = 150.0  # Universal Robots' default protective-stop force limit


@dataclass(frozen=True)
class SafetyConfig:
    """The protective stop's limit and its reaction. Units: N, Hz, m, s."""

    force_limit: float = DEFAULT_FORCE_LIMIT_N
    cutoff_hz: float = FORCE_CUTOFF_HZ  # low-pass on |F|; the teleoperation's filter
    backoff_m: float = 0.03  # how far the spoon backs off along the contact force
    backoff_s: float = 0.3  # the back-off's duration (0.1 m/s)
    recovery_s: float = 2.0  # a second stop this soon after a back-off ends the run as a failure

    def __post_init__(self):
        for name in ("force_limit", "cutoff_hz", "backoff_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                if name == "force_limit":
                    raise UserError(f"--force-limit must be a positive finite number of newtons (got {value}); "
                                    "e.g. --force-limit 150 (UR's default)")
                raise UserError(f"SafetyConfig.{name} must be a positive finite number (got {value})")
        for name in ("backoff_m", "recovery_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise UserError(f"SafetyConfig.{name} must be a finite number >= 0 (got {value})")


class ForceGuard:
    """Watches one arm's filtered wrist force; call `update()` after every physics step.

    Args:
        arm: the `UR5Arm` whose F/T sensor is watched (the slave).
        dt: seconds per physics step.
        config: the limit and the reaction.

    Attributes:
        filtered: the low-passed force, world frame, N (3,).
        peak_force: the largest filtered |F| seen, N.
        time_above_limit: seconds of filtered |F| above the limit.
        stops: one dict per protective stop: t (s), force_n (filtered |F|), force (3,) N, tcp (3,) m.
        failed: set by the caller when the run ends as a failure because of a stop.
    """

    def __init__(self, arm, dt: float, config: SafetyConfig | None = None):
        self.arm, self.dt = arm, dt
        self.config = config or SafetyConfig()
        self._low_pass = LowPass(self.config.cutoff_hz)
        self.reset()

    def reset(self) -> None:
        """Forget the filter state, the peak and the stops."""
        self._low_pass.reset()
        self.peak_force = 0.0
        self.time_above_limit = 0.0
        self.stops: list[dict] = []
        self.failed = False

    @property
    def filtered(self) -> np.ndarray:
        """The low-passed force now, world frame, N (3,)."""
        return self._low_pass.value

    @property
    def magnitude(self) -> float:
        """The filtered |F| now, N."""
        return float(np.linalg.norm(self.filtered))

    def update(self, force: np.ndarray | None = None) -> bool:
        """Filter one physics step's force (world frame, N; None: read the arm's sensor); True above the limit."""
        f = self.arm.ft_world()[:3] if force is None else np.asarray(force, dtype=float)[:3]
        self._low_pass.update(f, self.dt)
        magnitude = self.magnitude
        self.peak_force = max(self.peak_force, magnitude)
        above = magnitude > self.config.force_limit
        if above:
            self.time_above_limit += self.dt
        return above

    def record_stop(self, t: float) -> dict:
        """Log a protective stop at time t (s): the force that tripped it and where the spoon was."""
        event = {"t": round(float(t), 4), "force_n": round(self.magnitude, 2),
                 "force": self.filtered.round(2).tolist(), "tcp": self.arm.tcp_pose()[0].round(4).tolist()}
        self.stops.append(event)
        return event

    def backoff_target(self, q: np.ndarray) -> np.ndarray:
        """Joint angles (rad) that move the TCP `backoff_m` along the filtered contact force from q.

        The force is the one the world exerts on the spoon, so it points out of what the spoon pressed
        into: moving along it backs off along the contact normal. One damped least-squares step on the
        TCP's linear Jacobian (orientation left free); a few centimetres is well within its accuracy.
        """
        q = np.asarray(q, dtype=float)
        norm = self.magnitude
        direction = self.filtered / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
        J = self.arm.tcp_jacobian(q)[:3]
        dq = J.T @ np.linalg.solve(J @ J.T + 0.02**2 * np.eye(3), self.config.backoff_m * direction)
        return np.clip(q + dq, self.arm.LOWER, self.arm.UPPER)

    def summary(self) -> dict:
        """What a run log records: force_limit (N), peak_force (N), time_above_limit (s), protective_stops
        (the events), stopped (whether a stop ended the run)."""
        return {"force_limit": self.config.force_limit, "peak_force": round(self.peak_force, 2),
                "time_above_limit": round(self.time_above_limit, 4), "protective_stops": list(self.stops),
                "stopped": self.failed}
