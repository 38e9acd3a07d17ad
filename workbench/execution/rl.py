"""ScoopEnv in the form reinforcement-learning libraries expect: actions in [-1, 1], depth as an 8-bit image.

    import workbench
    from workbench.execution.rl import make_rl_env
    env = make_rl_env(bowl="green", volume="low", bowl_xy=(0.5, 0.0))      # gymnasium.make's arguments
    from stable_baselines3 import PPO
    PPO("MultiInputPolicy", env)   # rgb and depth go through its CNN, joint_pos and ft through its MLP

`ScoopEnv` itself speaks the robot's units (a joint target in radians, depth in metres), which is what the
project's policies and the LeRobot export use. Stable-Baselines3 and Gymnasium's checker advise more: a
symmetric, normalised action box (`gymnasium.wrappers.RescaleAction` to [-1, 1]: -1 and 1 are each joint's
limits), and images as uint8 (H, W, C) in [0, 255] (its CNN divides by 255). `DepthImage` turns the
depth crop into one such channel over `DEPTH_WINDOW_M`: level 1 at its near end, 255 at its far end (3.9 mm a
level, finer than the Kinect's own 3 mm-at-1.5 m quantisation only by a little), 0 where the Kinect has no
reading, as in metres. The crop sees the table at ~1.57 m and the bowl and barley nearer; the arm nearer
than 1 m saturates at 1.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from workbench.execution.registration import ENV_ID

DEPTH_WINDOW_M = (1.0, 2.0)


def depth_to_uint8(depth_m: np.ndarray, window: tuple[float, float] = DEPTH_WINDOW_M) -> np.ndarray:
    """Depth (H, W) metres -> (H, W, 1) uint8: 1..255 over `window`, 0 = no reading (0 m)."""
    near, far = window
    levels = 1.0 + np.clip((np.asarray(depth_m, dtype=np.float64) - near) / (far - near), 0.0, 1.0) * 254.0
    out = np.where(np.asarray(depth_m) > 0, np.rint(levels), 0).astype(np.uint8)
    return out[..., None]


class DepthImage(gymnasium.ObservationWrapper):
    """The observation's depth (H, W) float32 metres as an (H, W, 1) uint8 image (`depth_to_uint8`)."""

    def __init__(self, env: gymnasium.Env, window: tuple[float, float] = DEPTH_WINDOW_M):
        super().__init__(env)
        if not 0 < window[0] < window[1]:
            raise ValueError(f"the depth window must be 0 < near < far metres (got {window})")
        self.window = window
        h, w = env.observation_space["depth"].shape
        self.observation_space = spaces.Dict({**env.observation_space.spaces,
                                              "depth": spaces.Box(0, 255, shape=(h, w, 1), dtype=np.uint8)})

    def observation(self, observation: dict) -> dict:
        return {**observation, "depth": depth_to_uint8(observation["depth"], self.window)}


def make_rl_env(**kwargs) -> gymnasium.Env:
    """`gymnasium.make("scoop_workbench/Scoop-v0", **kwargs)` with actions rescaled to [-1, 1] (each joint's
    limits at the ends) and depth as an 8-bit image channel."""
    from gymnasium.wrappers import RescaleAction

    env = DepthImage(gymnasium.make(ENV_ID, **kwargs))
    box = env.action_space
    return RescaleAction(env, np.full(box.shape, -1.0, box.dtype), np.full(box.shape, 1.0, box.dtype))
