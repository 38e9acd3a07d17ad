"""The protective stop: a policy that drives the spoon into the table is held within a tick, backed off,
logged and scored a failure; the limit and its reaction are validated."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import UserError
from workbench.execution.loop import LoopConfig, run_episode
from workbench.execution.policy import Action, Policy
from workbench.sim.safety import SafetyConfig


class DownIntoTheTable(Policy):
    """Scripted: every prediction tick, a joint target 3 cm below the TCP (0.3 m/s down), via the Jacobian."""

    name = "down"

    def __init__(self, arm):
        super().__init__()
        self.arm = arm

    def reset(self) -> None:
        pass

    def act(self, observation) -> Action:
        q = np.asarray(observation.joint_pos, dtype=float)
        J = self.arm.tcp_jacobian(q)[:3]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), np.array([0.0, 0.0, -0.03]))
        return Action(q + dq, "down", done=observation.t >= 3.0)


def _press(cell_factory, heights=None, **loop):
    # The bowl far from the ready spoon, so the spoon meets the table top under it.
    cell = cell_factory(bowl="yellow", volume="low", position="s4", seed=0)
    hooks = [] if heights is None else [lambda c, _t, _a: heights.append(c.slave.tcp_pose()[0][2])]
    return run_episode(cell, DownIntoTheTable(cell.slave), LoopConfig(max_seconds=3.0, **loop), hooks=hooks), cell


@pytest.fixture
def pressed(cell_factory):
    return _press(cell_factory, executor="servo")


def test_through_the_bilateral_executor_the_table_is_met_with_the_demonstrators_push(cell_factory):
    # The policy's target goes 3 cm a tick into the table; the hand in the operator's place pushes at most 20 N
    # toward it and the reflected force stops the master, as it stopped the demonstrator: no stop is needed.
    heights = []
    result, cell = _press(cell_factory, heights)
    safety = result.safety
    assert not safety["protective_stops"] and not safety["stopped"]
    # It did press: the impact at 0.3 m/s peaks at ~83 N (the demonstrations' largest ~97 N), then the hand's 20 N.
    assert 5.0 < safety["peak_force"] < 0.8 * SafetyConfig().force_limit, safety["peak_force"]
    assert heights[-1] < 0.05 and heights[0] > 0.15  # and the spoon went down onto the table, not held off it


def test_the_bilateral_executors_protective_stop_holds_backs_off_and_fails(cell_factory):
    # Below the hand's push the limit trips: the controller holds and backs off, the policy presses again inside the
    # recovery window, and the run ends a failure, as with the stiff servo.
    result, _ = _press(cell_factory, safety=SafetyConfig(force_limit=8.0))
    safety = result.safety
    stops = safety["protective_stops"]
    assert len(stops) >= 2 and safety["stopped"] and not result.outcome.success
    assert stops[1]["t"] - stops[0]["t"] >= SafetyConfig().backoff_s
    # The impact's filtered force outruns an 8 N limit (as it peaks at ~83 N unstopped): the stop cannot undo it.
    assert safety["peak_force"] < 0.8 * SafetyConfig().force_limit
    assert result.duration < 3.0  # the second stop ended the run


def test_a_policy_driving_into_the_table_is_stopped_backed_off_and_failed(pressed):
    result, cell = pressed
    safety = result.safety
    stops = safety["protective_stops"]
    assert len(stops) >= 1 and stops[0]["force_n"] > 150.0
    assert safety["stopped"] and not result.outcome.success  # the second stop came inside the recovery window
    # Held within one tick of crossing the limit: the filtered force is above it for less than a tick per stop.
    tick_s = 1 / 30
    assert safety["time_above_limit"] <= len(stops) * tick_s
    assert safety["peak_force"] < 2 * 150.0  # without the stop the arm pushes on to over a kilonewton
    assert result.to_dict()["safety"]["protective_stops"] == stops  # in the run's JSON log
    # Backed off: after the first stop the spoon rose (along the table's push) before the policy pressed again.
    z_stop = stops[0]["tcp"][2]
    assert len(stops) >= 2 and stops[1]["t"] - stops[0]["t"] >= SafetyConfig().backoff_s
    assert abs(stops[1]["tcp"][2] - z_stop) < 0.02  # the second press is at the same table top


def test_the_force_limit_is_validated():
    with pytest.raises(UserError, match="force-limit"):
        SafetyConfig(force_limit=0.0)
    with pytest.raises(UserError, match="force-limit"):
        LoopConfig(safety=SafetyConfig(force_limit=float("inf")))


def test_the_env_terminates_a_pressing_episode_as_a_failure():
    from workbench.execution.env import ScoopEnv

    env = ScoopEnv(bowl="yellow", volume="low", position="s4", max_seconds=3.0, loop=LoopConfig(executor="servo"))
    try:
        obs, _ = env.reset(seed=0)
        policy = DownIntoTheTable(env.cell.slave)
        for k in range(30):
            obs, reward, terminated, truncated, info = env.step(policy.act(_Obs(k / 10, obs["joint_pos"])).joint_target)
            if terminated or truncated:
                break
        assert terminated and not truncated and reward == 0.0 and not info["is_success"]
        assert info["protective_stop"]["force_n"] > 150.0 and info["peak_force"] < 300.0
    finally:
        env.close()


class _Obs:
    def __init__(self, t, joint_pos):
        self.t, self.joint_pos = t, joint_pos


def test_teleop_pushing_the_slave_into_the_table_is_stopped(cell_factory):
    from workbench.teleop.bilateral import BilateralController
    from workbench.teleop.devices import DeviceCommand

    cell = cell_factory(volume="low", position="s4", settle=False)  # the table under the ready spoon
    controller = BilateralController(cell)
    z = []
    for _ in range(int(1.5 / cell.config.physics.time_step)):
        controller.step(DeviceCommand(np.array([0.0, 0.0, -250.0, 0, 0, 0])))  # far harder than a scoop's 40 N
        cell.step()
        z.append(cell.slave.tcp_pose()[0][2])
    safety = controller.guard.summary()
    stops = safety["protective_stops"]
    assert len(stops) >= 1 and stops[0]["force_n"] > 150.0
    assert safety["time_above_limit"] <= len(stops) / 30  # under a 30 Hz tick per stop
    assert safety["peak_force"] < 2 * 150.0
    k = int(round(stops[0]["t"] / cell.config.physics.time_step))
    assert max(z[k:k + 100]) > z[k] + 0.02  # backed off (up, along the table's push)


class IntoThePoint(Policy):
    """Scripted: every prediction tick, a joint target 3 cm further toward ``point`` (the TCP's), via the Jacobian,
    and on past it: a policy gone wrong that drives the spoon into whatever is there."""

    name = "into-point"

    def __init__(self, arm, point):
        super().__init__()
        self.arm, self.point = arm, np.asarray(point, dtype=float)

    def reset(self) -> None:
        pass

    def act(self, observation) -> Action:
        q = np.asarray(observation.joint_pos, dtype=float)
        J = self.arm.tcp_jacobian(q)[:3]
        towards = self.point - self.arm.tcp_pose()[0]
        step = 0.03 * towards / max(np.linalg.norm(towards), 1e-9)
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), step)
        return Action(q + dq, "into-point", done=observation.t >= 4.0)


@pytest.mark.parametrize("executor", ["bilateral", "servo"])
def test_a_policy_driving_into_the_bowls_rim_is_held_under_the_limit(cell_factory, executor):
    # The rim is the other hard thing a learned target can dive onto: 2 cm into its near wall, from the ready pose.
    from workbench.sim.geometry import BOWLS

    cell = cell_factory(bowl="yellow", volume="high", position="s1", seed=0)
    shape = BOWLS["yellow"]
    x, y = cell.config.resolved_bowl_xy
    rim = np.array([x - shape.top_radius - shape.wall / 2, y, shape.floor + shape.depth - 0.02])
    result = run_episode(cell, IntoThePoint(cell.slave, rim), LoopConfig(max_seconds=4.0, executor=executor))
    safety = result.safety
    assert safety["peak_force"] > 5.0, safety  # it did meet the rim (or the bowl) hard
    limit = SafetyConfig().force_limit
    if executor == "bilateral":  # every learned and planned run of record: the hand's push, held under the limit
        assert safety["peak_force"] < 1.1 * limit and not safety["protective_stops"], safety
    else:  # the paper's stiff servo meets the rim at the policy's 0.9 m/s: the impact's impulse outruns a
        # reactive stop by ~20 % (180 N, as the table's in the test above), and the stop ends the run
        assert safety["protective_stops"] and safety["stopped"] and not result.outcome.success
        assert safety["peak_force"] < 2 * limit, safety
