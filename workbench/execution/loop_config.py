"""The execution loop's configuration: its rates, horizon, protective stop and executor, and the executor it names.

Its own module so that the env (`workbench.execution.env`) and the loop that drives it
(`workbench.execution.loop`) share it without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass

from workbench.errors import UserError
from workbench.sim.safety import SafetyConfig

EXECUTORS = ("bilateral", "servo")


@dataclass(frozen=True)
class LoopConfig:
    """Rates (Hz) and limits of the loop; `safety`: the protective stop (force limit, N, and its reaction).

    `executor`: how a target reaches the slave. "bilateral" (the default): as the demonstrations were made,
    the target pushing the master's handle through the force-reflecting bilateral controller, moved every
    physics step (`workbench.teleop.follower.BilateralServo`); "servo": the stiff joint servo, the target
    stepped every control tick (`workbench.sim.servo.JointServo`, how every run before 2026-12-22 executed).
    """

    tick_hz: float = 30.0
    policy_hz: float = 10.0
    max_seconds: float = 15.0
    safety: SafetyConfig = SafetyConfig()
    executor: str = "bilateral"

    def __post_init__(self):
        if self.executor not in EXECUTORS:
            raise UserError(f"executor {self.executor!r} is unknown: use {' or '.join(EXECUTORS)}")
        if self.tick_hz <= 0 or self.policy_hz <= 0 or self.policy_hz > self.tick_hz:
            raise UserError(f"rates must satisfy 0 < policy_hz ({self.policy_hz}) <= tick_hz ({self.tick_hz})")
        ratio = self.tick_hz / self.policy_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise UserError(f"tick_hz ({self.tick_hz}) must be a whole multiple of policy_hz ({self.policy_hz})")
        if self.max_seconds <= 0:
            raise UserError(f"max_seconds must be positive (got {self.max_seconds})")


def make_servo(cell, config: LoopConfig):
    """The slave's servo for `config.executor` (a `JointServo` or its bilateral subclass)."""
    if config.executor == "bilateral":
        from workbench.teleop.follower import BilateralServo

        return BilateralServo(cell, config.tick_hz, config.policy_hz, safety=config.safety)
    from workbench.sim.servo import JointServo

    return JointServo(cell, config.tick_hz, config.policy_hz, safety=config.safety)
