"""ScoopEnv: Gymnasium's conformance checker, the registry, determinism and the scored end of an episode."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import workbench  # noqa: F401 - registers scoop_workbench/Scoop-v0
from workbench.execution.env import ENV_ID, ScoopEnv
from workbench.sim.arm import READY_Q
from workbench.sim.cell import CellConfig, ScoopCell

FAST = {"bowl": "green", "volume": "low", "bowl_xy": (0.5, 0.0), "renderer": "tiny"}


# Gymnasium's advice for learning agents (a normalised action box), not an API error: this env's action is a
# joint target in radians (make_rl_env rescales it; the test below). Any other warning fails the test.
@pytest.mark.filterwarnings("error", "ignore:.*symmetric and normalized space")
def test_check_env_passes_through_the_registry():
    env = gymnasium.make(ENV_ID, max_seconds=0.5, **FAST)  # 5 steps: check_env never reaches the horizon
    try:
        assert isinstance(env.unwrapped, ScoopEnv)
        check_env(env.unwrapped)  # render modes too, through env.spec
    finally:
        env.close()


@pytest.mark.filterwarnings("error")
def test_the_rl_form_passes_gymnasiums_and_stable_baselines3s_checks_without_a_warning():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from workbench.execution.rl import make_rl_env

    env = make_rl_env(max_seconds=0.5, **FAST)
    try:
        # Gymnasium's checker is for the raw env (the test above); SB3's takes the wrapped one an agent trains on.
        sb3_check_env(env)  # warnings are errors here: a normalised action box, finite bounds, uint8 images
        assert env.action_space.low.tolist() == [-1.0] * 6 and env.action_space.high.tolist() == [1.0] * 6
        obs, _ = env.reset(seed=2)
        assert obs["depth"].shape == (130, 130, 1) and obs["depth"].dtype == np.uint8
        assert 100 < np.median(obs["depth"]) < 200  # the table at ~1.57 m: level ~146 of the 1-2 m window
        _, _, _, _, info = env.step(np.ones(6, np.float32))  # +1: every joint's upper limit
        np.testing.assert_allclose(info["joint_target"], env.unwrapped.action_space.high, rtol=1e-6)
    finally:
        env.close()


def test_make_with_the_issue_arguments_builds_that_cell_and_renders():
    env = gymnasium.make(ENV_ID, bowl="green", volume="low", bowl_xy=(0.5, 0.0), render_mode="rgb_array",
                         renderer="tiny")
    try:
        obs, info = env.reset(seed=1)
        assert info["bowl_xy"] == [0.5, 0.0] and info["seed"] == 1 and info["t"] == 0.0
        assert obs["rgb"].shape == (130, 130, 3) and obs["rgb"].dtype == np.uint8
        assert obs["depth"].dtype == np.float32 and obs["depth"].max() > 1.0  # the table, > 1 m away
        np.testing.assert_allclose(obs["joint_pos"], READY_Q, atol=1e-3)
        frame = env.render()
        assert frame.shape == (480, 640, 3) and frame.std() > 10  # a picture, not a blank
    finally:
        env.close()


def test_same_seed_same_first_observation_as_the_cell_itself():
    env = ScoopEnv(**FAST)
    try:
        a, _ = env.reset(seed=7)
        b, _ = env.reset(seed=7)
        c, _ = env.reset(seed=8)
    finally:
        env.close()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["depth"], c["depth"])  # other grains, other noise
    with ScoopCell(CellConfig(seed=7, **FAST)) as cell:
        rgb, depth = cell.camera.capture()
    np.testing.assert_array_equal(a["rgb"], rgb)
    np.testing.assert_array_equal(a["depth"], depth)


@pytest.mark.parametrize("executor", ["bilateral", "servo"])
def test_targets_are_clipped_and_speed_limited_and_the_horizon_scores_the_scoop(executor):
    from workbench.execution.loop import LoopConfig

    env = ScoopEnv(max_seconds=0.2, loop=LoopConfig(executor=executor), **FAST)  # two steps of 0.1 s
    try:
        obs, _ = env.reset(seed=0)
        target = np.asarray(obs["joint_pos"], dtype=float).copy()
        target[0] += 10.0  # far outside the base joint's +-2 pi, and far beyond 180 deg/s
        obs, reward, terminated, truncated, info = env.step(target)
        assert not truncated and not terminated and reward == 0.0 and "is_success" not in info
        assert info["joint_target"][0] == pytest.approx(env.cell.slave.UPPER[0], abs=1e-6)
        moved = obs["joint_pos"][0] - READY_Q[0]
        assert moved <= np.pi * 0.1 + 1e-3  # at most 180 deg/s for 0.1 s
        # The stiff servo turns the base at full speed; the bilateral executor's hand pushes the spoon toward the
        # far pose with at most 20 N, as a person would, and the base has barely begun to turn.
        assert moved > (0.05 if executor == "servo" else 0.0)
        for bad in (np.full(6, np.nan), [0.0, 0.0, 0.0, 0.0, 0.0, np.inf]):  # refused, and the step not taken
            with pytest.raises(ValueError, match="must be finite"):
                env.step(bad)
        obs, reward, terminated, truncated, info = env.step(target)
        assert truncated and not terminated
        assert info["t"] == pytest.approx(0.2)
        assert info["grains_total"] == 160 and info["grains_in_spoon"] == 0 and info["is_success"] is False
        assert info["grains_in_bowl"] + info["grains_spilled"] == 160 and reward == 0.0
        with pytest.raises(gymnasium.error.ResetNeeded, match="reset"):
            env.step(target)
    finally:
        env.close()
        env.close()  # twice is allowed


def test_bad_arguments_fail_at_construction_with_the_fix():
    with pytest.raises(ValueError, match="bowl"):
        ScoopEnv(bowl="blue")
    with pytest.raises(ValueError, match="render_mode"):
        ScoopEnv(render_mode="human")
    env = ScoopEnv(**FAST)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(6))


def test_a_fresh_interpreter_makes_the_env_after_importing_workbench():
    code = ("import gymnasium, workbench; env = gymnasium.make('scoop_workbench/Scoop-v0', bowl='green', "
            "volume='low', bowl_xy=(0.5, 0.0)); print(type(env.unwrapped).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ScoopEnv")


def test_depth_levels_keep_the_order_of_the_metres_and_the_missing_readings():
    from workbench.execution.rl import DepthImage, depth_to_uint8

    metres = np.array([[0.0, 0.5, 1.0, 1.0039, 1.5, 1.99, 2.0, 4.5]], np.float32)
    assert depth_to_uint8(metres)[0, :, 0].tolist() == [0, 1, 1, 2, 128, 252, 255, 255]
    with pytest.raises(ValueError, match="0 < near < far"):
        DepthImage(ScoopEnv(**FAST), window=(2.0, 1.0))
