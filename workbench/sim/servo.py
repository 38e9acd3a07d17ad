"""The slave's joint-target servo: the control ticks inside one prediction period of the execution loop.

A policy (or an env's caller) names a joint target once per prediction period (default 10 Hz); every
control tick (default 30 Hz) the servo commands a target interpolated linearly from where the last
period left off towards it, limited to 180 deg/s, and steps the physics. The rates come from
`workbench.execution.loop.LoopConfig`; the servo takes them as numbers so the simulation package
needs nothing from the execution package. `ScoopEnv.step` and `run_episode` both drive it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class JointServo:
    """Drives `cell.slave` towards joint targets at the control rate.

    Args:
        cell: a built `ScoopCell`.
        tick_hz: control ticks per second (a whole multiple of `policy_hz`).
        policy_hz: joint targets (prediction periods) per second.

    Attributes:
        steps_per_tick: physics steps per control tick.
        tick_dt: seconds per control tick (a whole number of physics steps).
        ticks_per_period: control ticks per prediction period.
        tick: control ticks run since `reset()`.
        max_target_step: largest commanded joint change in one tick since `reset()`, rad.
    """

    def __init__(self, cell, tick_hz: float, policy_hz: float):
        self.cell = cell
        self.arm = cell.slave
        dt = cell.config.physics.time_step
        self.steps_per_tick = max(1, int(round(1.0 / (tick_hz * dt))))
        self.tick_dt = self.steps_per_tick * dt
        self.ticks_per_period = int(round(tick_hz / policy_hz))
        self.max_step = self.arm.MAX_VELOCITY * self.tick_dt  # rad per tick at 180 deg/s
        self.reset()

    def reset(self) -> None:
        """Start from the arm's current joint angles, at t = 0."""
        self.command = self.arm.get_q()
        self.segment_start, self.goal = self.command.copy(), self.command.copy()
        self.tick = 0
        self.max_target_step = 0.0

    @property
    def t(self) -> float:
        """Seconds since `reset()`: control ticks run x tick_dt."""
        return self.tick * self.tick_dt

    def set_goal(self, joint_target) -> np.ndarray:
        """The target of the next period, clipped to the joint limits (rad, (6,)); returns the clipped goal."""
        target = np.asarray(joint_target, dtype=float).reshape(-1)
        if target.shape != (6,):
            raise ValueError(f"a joint target has 6 angles (rad), got shape {np.shape(joint_target)}")
        self.segment_start = self.command.copy()
        self.goal = np.clip(target, self.arm.LOWER, self.arm.UPPER)
        return self.goal

    def run_period(self, max_ticks: int | None = None, on_tick: Callable[[float], None] | None = None) -> int:
        """Run one prediction period's ticks (at most `max_ticks`); `on_tick(t)` after each, with t the
        tick's start time (s). Returns the ticks run."""
        n = self.ticks_per_period if max_ticks is None else max(0, min(self.ticks_per_period, max_ticks))
        arm = self.arm
        for phase_k in range(n):
            t = self.t
            # Linear interpolation to the goal over one prediction period, then the speed limit.
            alpha = (phase_k + 1) / self.ticks_per_period
            desired = self.segment_start + alpha * (self.goal - self.segment_start)
            step = np.clip(desired - self.command, -self.max_step, self.max_step)
            self.max_target_step = max(self.max_target_step, float(np.abs(step).max()))
            self.command = np.clip(self.command + step, arm.LOWER, arm.UPPER)
            arm.command(self.command, step / self.tick_dt)
            self.cell.step(self.steps_per_tick)
            self.tick += 1
            if on_tick is not None:
                on_tick(t)
        return n
