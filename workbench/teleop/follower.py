"""Executing a motion as the demonstrations were made: the policy takes the operator's place at the master.

The demonstrations were recorded through the bilateral controller: an operator pushes the master's
handle with a bounded, compliant hand (`HandGains`: 700 N/m, at most 20 N), the master's admittance
turns the push (less the slave's reflected contact force) into the shared joint reference, and both
arms track it. So the operator set the spoon's depth by force: pushing until the bowl pushed back.

`BilateralServo` executes a policy's joint targets the same way. Every physics step (240 Hz) it moves
the target linearly along the prediction period (no 30 Hz steps for the servo to dash to and stop at),
turns it into the spoon's target pose by forward kinematics, and a `TargetHand` pushes the master's
handle toward it with the demonstrator's bounded spring-damper, watching the slave's spoon as the
operator does, plus the push that keeps a moving target's pace in free motion (the admittance's own
damping times the target's velocity: without it the spoon lags the motion by D v / K, ~6 mm at
0.1 m/s, on top of the lag the recorded motion already holds). In contact the reflected force stops
the master where the bounded push and the contact balance, as it stopped the demonstrator; the
controller's protective stop (`workbench.sim.safety`) stands behind it. The servo has `JointServo`'s
interface, so `run_episode` and `ScoopEnv` drive either (`LoopConfig.executor`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from workbench.sim.safety import SafetyConfig
from workbench.sim.servo import JointServo
from workbench.teleop.bilateral import BilateralConfig, BilateralController
from workbench.teleop.devices import (
    DEMONSTRATOR_HAND,
    DONE,
    Device,
    DeviceCommand,
    HandGains,
    OperatorView,
    hand_wrench,
    rotation_vector,
)
from workbench.teleop.session import operator_view


def admittance_pace(bilateral: BilateralConfig) -> tuple[float, float]:
    """The pace feed-forward that keeps a moving target's pace in free motion: the admittance's own damping
    (translational N s/m, rotational N m s/rad)."""
    return bilateral.damping, bilateral.angular_damping


class TargetHand(Device):
    """A hand on the master's handle that brings the slave's spoon to a joint target's pose.

    Args:
        slave: the slave `UR5Arm` (its forward kinematics turns a joint target into the spoon's pose).
        dt: seconds per physics step (the target's velocity is its change over one step).
        gains: the hand's spring-damper and bounds (default: the scripted demonstrator's).
        pace: (translational N s/m, rotational N m s/rad) feed-forward on the target's velocity; the
            admittance's free-motion damping keeps the spoon on a moving target; (0, 0) turns it off.
    """

    name = "target"

    def __init__(self, slave, dt: float, gains: HandGains = DEMONSTRATOR_HAND, pace: tuple[float, float] = (0.0, 0.0)):
        self.slave, self.dt, self.gains, self.pace = slave, dt, gains, pace
        self.pose: np.ndarray | None = None
        self.velocity = np.zeros(6)
        self.counter_force = np.zeros(3)  # N, world frame: the push against an expected contact force

    def expect(self, contact_force: np.ndarray | None) -> None:
        """Push against the contact force the target expects (N, world frame; None: none), as the demonstrator
        pushed against what they felt: where the contact is not there yet, the spoon keeps going until it is."""
        self.counter_force = np.zeros(3) if contact_force is None else -np.asarray(contact_force, dtype=float)[:3]

    def aim(self, q: np.ndarray) -> None:
        """This physics step's joint target (rad, (6,))."""
        pose = self.slave.tcp_matrix_at(q)
        if self.pose is not None:
            linear = (pose[:3, 3] - self.pose[:3, 3]) / self.dt
            angular = rotation_vector(pose[:3, :3] @ self.pose[:3, :3].T) / self.dt
            self.velocity = np.concatenate([linear, angular])
        self.pose = pose

    def hold(self) -> None:
        """The target stops moving (a protective stop, or the end of a motion)."""
        self.velocity = np.zeros(6)

    def read(self, view: OperatorView) -> DeviceCommand:
        if self.pose is None:
            return DeviceCommand.idle()
        feedforward = np.concatenate([self.pace[0] * self.velocity[:3] + self.counter_force,
                                      self.pace[1] * self.velocity[3:]])
        return DeviceCommand(hand_wrench(view, self.pose[:3, 3], self.pose[:3, :3], self.gains, feedforward))


class TrajectoryOperator(Device):
    """An operator that moves the master's handle along a timed joint trajectory (`planners.Trajectory`): at
    each physics step a `TargetHand` pushes toward the spoon's pose at the trajectory's time, then holds its last
    pose for `hold_s` and presses DONE, as the demonstrator ends a scoop holding the spoon still. Recorded with
    `workbench.teleop.session.record_demonstration`, a planned or retargeted motion becomes a demonstration made
    the way teleoperated ones are: through the force-reflecting controller, the depth set where the bounded
    push meets the bowl (`workbench generate`).

    Args:
        slave: the slave `UR5Arm` (forward kinematics of the trajectory's joints).
        trajectory: the motion, its time 0 the demonstration's start; its first sample should be the slave's
            joints then (the hand pulls there otherwise).
        dt: seconds per physics step; hold_s: the closing hold, s.
        gains, pace: the hand's, as `TargetHand` (default the demonstrator's, with the admittance's damping as
            the pace feed-forward, as `BilateralServo`).
    """

    name = "trajectory"

    def __init__(self, slave, trajectory, dt: float, hold_s: float = 1.0, gains: HandGains = DEMONSTRATOR_HAND,
                 pace: tuple[float, float] | None = None):
        if hold_s < 0:
            raise ValueError(f"hold_s must be >= 0 (got {hold_s})")
        self.trajectory, self.hold_s = trajectory, hold_s
        self.hand = TargetHand(slave, dt, gains, admittance_pace(BilateralConfig()) if pace is None else pace)

    def read(self, view: OperatorView) -> DeviceCommand:
        end = self.trajectory.duration
        if view.t > end + self.hold_s:
            return DeviceCommand(np.zeros(6), frozenset({DONE}))
        self.hand.aim(self.trajectory.sample(min(view.t, end)))
        if view.t >= end:
            self.hand.hold()
        return self.hand.read(view)


class BilateralServo(JointServo):
    """`JointServo`'s interface over the bilateral controller, with a `TargetHand` at the master.

    Args:
        cell: a built `ScoopCell` (the master is set to the slave's joints at `reset()`).
        tick_hz, policy_hz: as `JointServo` (ticks are when `on_tick` runs; targets move every physics step).
        safety: the protective stop (`BilateralController`'s guard; a second stop inside `recovery_s` of a
            back-off ends the run, as `JointServo`'s).
        bilateral: the controller's gains (default `BilateralConfig()`, the teaching's); its `safety` is
            replaced by `safety`.
        gains: the hand's (default the demonstrator's).
        pace: feed the target's velocity forward (the admittance's damping); False: spring and damper alone.

    Attributes (beyond `JointServo`'s): controller, hand.
    """

    def __init__(self, cell, tick_hz: float, policy_hz: float, safety: SafetyConfig | None = None,
                 bilateral: BilateralConfig | None = None, gains: HandGains = DEMONSTRATOR_HAND, pace: bool = True):
        self._bilateral = replace(bilateral or BilateralConfig(), safety=safety or SafetyConfig())
        self._gains = gains
        b = self._bilateral
        self._pace = admittance_pace(b) if pace else (0.0, 0.0)
        super().__init__(cell, tick_hz, policy_hz, safety=safety)

    def reset(self) -> None:
        """A fresh controller from the slave's current joints (the master is put there), then `JointServo.reset`."""
        self.cell.master.reset_q(self.arm.get_q())
        self.controller = BilateralController(self.cell, self._bilateral)
        self.hand = TargetHand(self.arm, self.cell.config.physics.time_step, self._gains, self._pace)
        self.guard = self.controller.guard  # the controller's protective stop is the one watched and reported
        self.cell.force_guard = self.guard
        super().reset()

    def set_goal(self, joint_target, contact_force=None) -> np.ndarray:
        """As `JointServo.set_goal`; `contact_force` (3,) N, world frame: the hand pushes against it
        (`TargetHand.expect`)."""
        goal = super().set_goal(joint_target)
        self.hand.expect(contact_force)
        return goal

    def run_period(self, max_ticks: int | None = None, on_tick: Callable[[float], None] | None = None) -> int:
        """As `JointServo.run_period`: the period's ticks, ended early by a protective stop after its hold and
        back-off (their ticks included)."""
        n = self.ticks_per_period if max_ticks is None else max(0, min(self.ticks_per_period, max_ticks))
        self.last_stop = None
        steps = self.ticks_per_period * self.steps_per_tick
        stops = len(self.guard.stops)
        for phase_k in range(n):
            t, reference = self.t, self.controller.q_cmd.copy()
            for k in range(self.steps_per_tick):
                alpha = (phase_k * self.steps_per_tick + k + 1) / steps
                self.hand.aim(self.segment_start + alpha * (self.goal - self.segment_start))
                self._step()
            self.command = self.segment_start + (phase_k + 1) / self.ticks_per_period * (self.goal - self.segment_start)
            self.max_target_step = max(self.max_target_step, float(np.abs(self.controller.q_cmd - reference).max()))
            self.tick += 1
            if on_tick is not None:
                on_tick(t)
            if len(self.guard.stops) > stops:
                return phase_k + 1 + self._after_stop(on_tick)
        return n

    def _step(self) -> None:
        view = operator_view(self.cell, self.controller, self.t)
        command = self.hand.read(view)
        self.controller.step(command)
        self.hand.feedback(self.controller.reflected_wrench)
        self.cell.step(1)

    def _after_stop(self, on_tick: Callable[[float], None] | None) -> int:
        """The controller holds and backs off by itself: run its ticks, judge the recovery window, hold there."""
        self.last_stop = self.guard.stops[-1]
        if self.last_stop["t"] - self._resumed_at < self.guard.config.recovery_s:
            self.guard.failed = True
        ticks = 0
        self.hand.hold()
        while self.controller.protective_stopped:
            t = self.t
            for _ in range(self.steps_per_tick):
                self._step()
            self.tick += 1
            ticks += 1
            if on_tick is not None:
                on_tick(t)
        held = self.controller.q_cmd.copy()
        self.hand.aim(held)
        self.hand.hold()
        self.hand.expect(None)  # pressing on against what tripped the stop would trip it again
        self.command = held
        self.segment_start, self.goal = held.copy(), held.copy()
        self._resumed_at = self.t
        return ticks
