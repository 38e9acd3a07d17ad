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

from workbench.sim.safety import ForceGuard, SafetyConfig


class JointServo:
    """Drives `cell.slave` towards joint targets at the control rate.

    Args:
        cell: a built `ScoopCell`.
        tick_hz: control ticks per second (a whole multiple of `policy_hz`).
        policy_hz: joint targets (prediction periods) per second.
        safety: the protective stop's limit and reaction (default `SafetyConfig()`: 150 N).

    Attributes:
        steps_per_tick: physics steps per control tick.
        tick_dt: seconds per control tick (a whole number of physics steps).
        ticks_per_period: control ticks per prediction period.
        tick: control ticks run since `reset()`.
        max_target_step: largest commanded joint change in one tick since `reset()`, rad.
        guard: the `ForceGuard` on the slave's wrist (its stops, peak force, time above the limit).
        last_stop: the stop the last `run_period` ran into (None: none).
    """

    def __init__(self, cell, tick_hz: float, policy_hz: float, safety: SafetyConfig | None = None):
        self.cell = cell
        self.arm = cell.slave
        dt = cell.config.physics.time_step
        self.steps_per_tick = max(1, int(round(1.0 / (tick_hz * dt))))
        self.tick_dt = self.steps_per_tick * dt
        self.ticks_per_period = int(round(tick_hz / policy_hz))
        self.max_step = self.arm.MAX_VELOCITY * self.tick_dt  # rad per tick at 180 deg/s
        self.guard = ForceGuard(self.arm, dt, safety)
        # Videos show this guard's filtered force, the one the protective stop acts on (the raw wrist
        # reading holds the arm's inertia: hundreds of newtons in one tick of a fast move).
        cell.force_guard = self.guard
        self.reset()

    def reset(self) -> None:
        """Start from the arm's current joint angles, at t = 0."""
        self.command = self.arm.get_q()
        self.segment_start, self.goal = self.command.copy(), self.command.copy()
        self.tick = 0
        self.max_target_step = 0.0
        self.guard.reset()
        self.last_stop: dict | None = None
        self._resumed_at = -np.inf  # when the last back-off ended, s

    @property
    def t(self) -> float:
        """Seconds since `reset()`: control ticks run x tick_dt."""
        return self.tick * self.tick_dt

    def set_goal(self, joint_target, contact_force=None) -> np.ndarray:
        """The target of the next period, clipped to the joint limits (rad, (6,)); returns the clipped goal.
        `contact_force` (a force-aware policy's expected contact force) means nothing to a stiff position servo:
        the bilateral executor uses it."""
        target = np.asarray(joint_target, dtype=float).reshape(-1)
        if target.shape != (6,):
            raise ValueError(f"a joint target has 6 angles (rad), got shape {np.shape(joint_target)}")
        if not np.all(np.isfinite(target)):  # np.clip keeps a NaN: the arm would be commanded to NaN
            raise ValueError(f"a joint target must be finite angles (rad), got {np.round(target, 4).tolist()}")
        self.segment_start = self.command.copy()
        self.goal = np.clip(target, self.arm.LOWER, self.arm.UPPER)
        return self.goal

    def run_period(self, max_ticks: int | None = None, on_tick: Callable[[float], None] | None = None) -> int:
        """Run one prediction period's ticks (at most `max_ticks`); `on_tick(t)` after each, with t the
        tick's start time (s). Returns the ticks run. A protective stop ends the period early, after its
        hold and back-off (their ticks included; `last_stop` is the event)."""
        n = self.ticks_per_period if max_ticks is None else max(0, min(self.ticks_per_period, max_ticks))
        self.last_stop = None
        for phase_k in range(n):
            t = self.t
            # Linear interpolation to the goal over one prediction period, then the speed limit.
            alpha = (phase_k + 1) / self.ticks_per_period
            step = self._command_toward(self.segment_start + alpha * (self.goal - self.segment_start))
            self.max_target_step = max(self.max_target_step, float(np.abs(step).max()))
            tripped = self._step_physics(t)
            self.tick += 1
            if on_tick is not None:
                on_tick(t)
            if tripped:
                return phase_k + 1 + self._back_off(on_tick)
        return n

    def _command_toward(self, desired: np.ndarray) -> np.ndarray:
        """One tick's servo command towards `desired` (rad): at most 180 deg/s, inside the joint limits;
        returns the step taken (rad)."""
        step = np.clip(desired - self.command, -self.max_step, self.max_step)
        self.command = np.clip(self.command + step, self.arm.LOWER, self.arm.UPPER)
        self.arm.command(self.command, step / self.tick_dt)
        return step

    def _step_physics(self, t: float) -> bool:
        """One tick's physics steps, the guard fed after each; on a trip the rest of the tick holds."""
        dt = self.cell.config.physics.time_step
        for k in range(self.steps_per_tick):
            self.cell.step(1)
            if self.guard.update():
                self.last_stop = self.guard.record_stop(t + (k + 1) * dt)
                if self.last_stop["t"] - self._resumed_at < self.guard.config.recovery_s:
                    self.guard.failed = True
                self.command = self.arm.get_q()  # hold: stop where the arm is, within this tick
                self.arm.command(self.command, np.zeros(6))
                for _ in range(self.steps_per_tick - k - 1):
                    self.cell.step(1)
                    self.guard.update()
                return True
        return False

    def _back_off(self, on_tick: Callable[[float], None] | None) -> int:
        """Move the spoon `backoff_m` along the contact force over `backoff_s`, then hold; returns the ticks."""
        cfg = self.guard.config
        start = self.command.copy()
        target = self.guard.backoff_target(start)
        ticks = max(1, int(round(cfg.backoff_s / self.tick_dt)))
        for k in range(ticks):
            t = self.t
            self._command_toward(start + (k + 1) / ticks * (target - start))
            for _ in range(self.steps_per_tick):
                self.cell.step(1)
                self.guard.update()  # no second trip while backing off: the motion is already away
            self.tick += 1
            if on_tick is not None:
                on_tick(t)
        self.arm.command(self.command, np.zeros(6))
        self.segment_start, self.goal = self.command.copy(), self.command.copy()
        self._resumed_at = self.t
        return ticks
