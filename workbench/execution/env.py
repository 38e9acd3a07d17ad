"""`ScoopEnv`: the scooping cell behind Gymnasium's API, registered as `scoop_workbench/Scoop-v0`.

    import gymnasium, workbench  # importing workbench registers the id (Gymnasium >= 1.0 loads no plugins)
    env = gymnasium.make("scoop_workbench/Scoop-v0", bowl="green", volume="low", bowl_xy=(0.5, 0.0))
    obs, info = env.reset(seed=3)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    info["is_success"], info["grains_in_spoon"]

One `step` is one prediction period of the execution loop (`LoopConfig.policy_hz`, default 10 Hz): the
joint target is clipped to the UR5's limits and reaches the slave through the loop's executor
(`LoopConfig.executor`: the bilateral controller by default, or the stiff joint servo), with its
protective stop (`workbench.sim.safety`: above `LoopConfig.safety.force_limit` the arm holds, backs off,
and a second stop within the recovery window terminates the episode as a failure). At the horizon
(`max_seconds`) the episode is truncated and the scoop is scored by lifting, holding and counting grains
(`workbench.sim.outcome.scoop_outcome`); `finish()` scores it earlier.

The one rollout path: `workbench.execution.loop.run_episode` drives a policy through this env
(`ScoopEnv.around(cell)` wraps a cell a caller built; `apply` and `run_period` are `step`'s two halves, so
the loop can log the target and stop on a finished policy between them), so `run`, `compare`, `eval`,
the demo and this Gymnasium API step, stop and score a scoop in the same code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from learners.episodes.spec import CROP_SIZE
from workbench.errors import UserError
from workbench.execution.loop_config import LoopConfig, make_servo
from workbench.execution.registration import ENV_ID
from workbench.sim.camera import KinectConfig
from workbench.sim.cell import CellConfig, ScoopCell
from workbench.sim.geometry import UR5_LIMIT_LOWER, UR5_LIMIT_UPPER
from workbench.sim.outcome import scoop_outcome

# The observation's finite bounds (Gymnasium's checker, and every RL library, advise against infinite ones): depth
# up to the Kinect's far plane; the wrench within a UR-class wrist F/T's rated range (Robotiq FT 300-S: +-300 N,
# +-30 N m), beyond which the reading saturates as the sensor's own does. The protective stop reads the
# unclipped wrench; only this API's observation is clipped.
DEPTH_MAX_M = KinectConfig().far
FT_RANGE = np.array([300.0, 300.0, 300.0, 30.0, 30.0, 30.0], dtype=np.float32)


class ScoopEnv(gymnasium.Env):
    """The scooping cell as a Gymnasium environment: observe the Kinect crop, the slave's joints and
    wrist wrench; act with a joint target.

    Observation (`spaces.Dict`):
        rgb: (130,130,3) uint8 Kinect crop.
        depth: (130,130) float32 Kinect depth crop, metres (0 = no reading), at most `DEPTH_MAX_M` (4.5).
        joint_pos: (6,) float32 slave joint angles, rad, within the UR5 limits.
        ft: (6,) float32 wrist wrench, gravity-compensated, sensor frame (N, N m), within `FT_RANGE`.
    For RL libraries (actions in [-1, 1], depth as a uint8 image): `workbench.execution.rl.make_rl_env`.
    Action: (6,) float32 slave joint target, rad, a Box over the UR5 limits (clipped to them, and
        approached at no more than 180 deg/s); a NaN or infinite angle is refused (ValueError).
    Reward: 1.0 on the step that ends the episode when the scoop succeeds (at least
        `SUCCESS_MIN_GRAINS` grains in the spoon after lift-and-hold), else 0.0: the paper's success.
    Episode end: `truncated` at the horizon (`max_seconds`); `terminated` when a protective stop ends
        the run (a second stop inside the recovery window; scored, never a success).

    Args:
        bowl, volume, position, grid_cell, bowl_xy, seed, renderer: as in
            `workbench.sim.cell.CellConfig` (give at most one of position, grid_cell, bowl_xy).
        max_seconds: the horizon, simulated seconds (default `LoopConfig.max_seconds`).
        loop: the rates (default `LoopConfig()`; its `max_seconds` is the default horizon).
        cell_config: a whole `CellConfig` instead of the keyword arguments above.
        render_mode: None or "rgb_array" (`render()` returns the third-person overview).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, bowl: str = "yellow", volume: str = "high", position: str | None = None,
                 grid_cell: tuple[int, int] | None = None, bowl_xy: tuple[float, float] | None = None,
                 seed: int = 0, renderer: str = "auto", max_seconds: float | None = None, loop=None,
                 cell_config=None, render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise UserError(f"render_mode {render_mode!r} is unknown: use None or 'rgb_array'")
        self.loop = loop or LoopConfig()
        self.max_seconds = float(self.loop.max_seconds if max_seconds is None else max_seconds)
        if self.max_seconds <= 0:
            raise UserError(f"max_seconds must be positive (got {self.max_seconds})")
        self.cell_config = cell_config or CellConfig(bowl=bowl, volume=volume, position=position,
                                                     grid_cell=grid_cell, bowl_xy=bowl_xy, seed=seed,
                                                     renderer=renderer)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.loop.policy_hz}
        lower = np.array(UR5_LIMIT_LOWER, dtype=np.float32)
        upper = np.array(UR5_LIMIT_UPPER, dtype=np.float32)
        self.action_space = spaces.Box(lower, upper, shape=(6,), dtype=np.float32)
        self.observation_space = spaces.Dict({
            "rgb": spaces.Box(0, 255, shape=(CROP_SIZE, CROP_SIZE, 3), dtype=np.uint8),
            "depth": spaces.Box(0.0, DEPTH_MAX_M, shape=(CROP_SIZE, CROP_SIZE), dtype=np.float32),
            "joint_pos": spaces.Box(lower, upper, shape=(6,), dtype=np.float32),
            "ft": spaces.Box(-FT_RANGE, FT_RANGE, shape=(6,), dtype=np.float32),
        })
        self.cell = None  # built by reset()
        self._servo = None
        self._n_ticks = 0
        self._resets = 0
        self._outcome = None
        self._owns_cell = True

    @classmethod
    def around(cls, cell: ScoopCell, loop: LoopConfig | None = None, max_seconds: float | None = None) -> ScoopEnv:
        """The env of a cell a caller built and keeps (its renderer, its settled barley): no reset needed,
        and `close()` leaves the cell open. `run_episode`'s view of the cell it was given."""
        env = cls(cell_config=cell.config, loop=loop, max_seconds=max_seconds)
        env._attach(cell)
        env._owns_cell = False
        return env

    # --- Gymnasium's API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Build a fresh cell (barley poured and settled, arms at the ready pose) and observe it.

        Args:
            seed: the cell's seed (grain jitter, depth noise): the same seed gives the same first
                observation. None: the constructor's seed on the first reset, later a seed drawn from
                `np_random` (so a seeded reset makes the resets after it repeatable too).
            options: unused (accepted for the API).

        Returns:
            observation: the Dict described in the class docstring.
            info: `t` (0.0 s), `seed` (the cell's), `bowl_xy` ([x, y] m, the true bowl position).
        """
        super().reset(seed=seed)
        if seed is not None:
            cell_seed = int(seed)
        elif self._resets == 0:
            cell_seed = self.cell_config.seed
        else:
            cell_seed = int(self.np_random.integers(2**31 - 1))
        self._resets += 1
        self._build(replace(self.cell_config, seed=cell_seed))
        return self._observe(), self._info()

    def step(self, action) -> tuple[dict, float, bool, bool, dict]:
        """Run one prediction period towards the joint target `action` (rad, (6,)).

        Returns:
            observation: the Dict after the period (at the horizon: before the lift-and-hold).
            reward: 1.0 at the end of a successful scoop, else 0.0.
            terminated: True when a protective stop ends the episode (then scored as a failure).
            truncated: True on the step that reaches `max_seconds`; the episode is then scored.
            info: `t` (s since reset), `joint_target` (the clipped target, rad), `peak_force` (N, the
                filtered wrist force so far), `protective_stop` (the stop this step ran into, or None);
                on the last step also
                `is_success`, `grains_in_spoon`, `grains_in_bowl`, `grains_spilled`, `grains_total`.
        """
        goal = self.apply(action)
        self.run_period()
        terminated = self.failed
        truncated = not terminated and self._servo.tick >= self._n_ticks
        observation, info = self._observe(), self._info()
        info["joint_target"] = goal.astype(np.float32)
        info["peak_force"] = self._servo.guard.peak_force
        info["protective_stop"] = self._servo.last_stop
        reward = 0.0
        if terminated or truncated:
            info.update(self.finish())
            reward = 1.0 if info["is_success"] else 0.0
        return observation, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The third-person overview of the cell, (480,640,3) uint8, in render_mode "rgb_array"; else None."""
        if self.render_mode != "rgb_array":
            return None
        if self.cell is None:
            raise gymnasium.error.ResetNeeded("call reset() before render()")
        return self.cell.overview_image()

    def close(self) -> None:
        """Disconnect the cell's physics world (safe to call twice)."""
        if self.cell is not None:
            if self._owns_cell:
                self.cell.close()
            self.cell = None

    # --- step's two halves (the loop's API) -------------------------------------------------------
    def apply(self, joint_target, contact_force=None) -> np.ndarray:
        """Aim the executor at `joint_target` (rad; `contact_force`: the force the policy expects, for the
        bilateral executor's hand); returns the clipped target. Raises ValueError on a NaN or infinite angle."""
        self._require_running()
        return self._servo.set_goal(joint_target, contact_force)

    def run_period(self, on_tick: Callable[[float], None] | None = None) -> None:
        """Run one prediction period towards the target (to the horizon at most); `on_tick(t)` after each
        control tick. A protective stop that ends the run sets `failed`."""
        self._require_running()
        self._servo.run_period(max_ticks=self._n_ticks - self._servo.tick, on_tick=on_tick)

    @property
    def running(self) -> bool:
        """Time is left and no protective stop ended the run."""
        return self._servo.tick < self._n_ticks and not self.failed

    @property
    def failed(self) -> bool:
        """A second protective stop inside the recovery window ended the run (scored a failure)."""
        return self._servo.guard.failed

    @property
    def t(self) -> float:
        """Simulated seconds since the episode began."""
        return self._servo.t

    @property
    def servo(self):
        """The executor (`JointServo` or `BilateralServo`): its guard holds the protective stop's record."""
        return self._servo

    # --- the end of an episode ---------------------------------------------------------------------
    def finish(self) -> dict:
        """Score the scoop now: lift the spoon 5 cm, hold 1 s, count the grains. Ends the episode (step
        then needs a reset); called by `step` at the horizon.

        Returns:
            is_success (bool), grains_in_spoon, grains_in_bowl, grains_spilled, grains_total (int).
        """
        self._require_running()
        self._outcome = scoop_outcome(self.cell)
        if self.failed:  # a protective stop ended the run
            self._outcome = replace(self._outcome, success=False)
        o = self._outcome
        return {"is_success": bool(o.success), "grains_in_spoon": o.in_spoon, "grains_in_bowl": o.in_bowl,
                "grains_spilled": o.spilled, "grains_total": o.total}

    @property
    def outcome(self):
        """The `ScoopOutcome` of the finished episode (None while it runs)."""
        return self._outcome

    # --- internals ---------------------------------------------------------------------------------
    def _build(self, config) -> None:
        self.close()
        self._owns_cell = True
        self._attach(ScoopCell(config))

    def _attach(self, cell: ScoopCell) -> None:
        self.cell = cell
        self._servo = make_servo(self.cell, self.loop)
        self._n_ticks = max(1, int(self.max_seconds / self._servo.tick_dt))
        self._outcome = None

    def _require_running(self) -> None:
        if self.cell is None:
            raise gymnasium.error.ResetNeeded("call reset() before step() or finish()")
        if self._outcome is not None:
            raise gymnasium.error.ResetNeeded("the episode is over (it was scored): call reset()")

    def _observe(self) -> dict[str, np.ndarray]:
        sensed = self.cell.sense()
        arm = self.cell.slave
        # Position control can overshoot a limit by a hair; the space promises the limits.
        joint_pos = np.clip(sensed["joint_pos"], arm.LOWER, arm.UPPER)
        return {"rgb": sensed["rgb"], "depth": np.minimum(sensed["depth"], np.float32(DEPTH_MAX_M)),
                "joint_pos": joint_pos.astype(np.float32),
                "ft": np.clip(sensed["ft"].astype(np.float32), -FT_RANGE, FT_RANGE)}

    def _info(self) -> dict:
        return {"t": self._servo.t, "seed": self.cell.config.seed, "bowl_xy": [float(v) for v in self.cell.bowl_xy]}


__all__ = ["DEPTH_MAX_M", "ENV_ID", "FT_RANGE", "ScoopEnv"]
