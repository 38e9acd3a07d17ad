"""The replay policy: a recorded episode's motion, open loop, through the execution path every policy takes.

robomimic's `playback_dataset.py` check: a dataset's motion, replayed in its own world, must reproduce it.
If it does not, the executor breaks even a perfect motion, and no learner can succeed through it.

    motion = load_recorded_motion("runs/demo/demos.h5", episode=0)   # demo_0: its joints, rate, world
    with ScoopCell(motion.cell_config) as cell:
        result = run_episode(cell, ReplayPolicy(motion))
    result.outcome.in_spoon, motion.grains_scooped                     # replayed against recorded

The recorded joints (`obs/joint_pos`, or `obs/master_joint_pos`: the master's, which the slave was held
back from in contact) are sampled at the file's rate; the policy's target at time t is the recording
interpolated at t + one prediction period, the frame the recording reached next. It reads no image.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import UserError
from workbench.execution.policy import Action, Observation, Policy

REPLAY_SIGNALS = ("joint_pos", "master_joint_pos")


@dataclass(frozen=True)
class RecordedMotion:
    """One episode's timed joint motion and the world it was recorded in.

    Attributes:
        joints: (T, 6) recorded joint angles, rad, one row per frame.
        rate_hz: frames per second.
        cell_config: the episode's world (bowl, volume, bowl_xy, seed; the file's camera and physics).
        name: the episode's group ("demo_3"); key, source: its attributes.
        success, grains_scooped: the recorded outcome.
        signal: which recorded joints (`REPLAY_SIGNALS`).
        position: the episode's position name ("s4"; the world places the bowl by its bowl_xy).
    """

    joints: np.ndarray
    rate_hz: float
    cell_config: object
    name: str
    key: str
    source: str
    success: bool
    grains_scooped: int
    signal: str = "joint_pos"
    position: str = "xy"

    @property
    def duration(self) -> float:
        return (len(self.joints) - 1) / self.rate_hz


def load_recorded_motion(path: str | Path, episode: int | str, signal: str = "joint_pos") -> RecordedMotion:
    """Episode `episode` (its index N, its group name demo_N, or its key) of an HDF5 episode file, ready to replay.

    Raises:
        UserError: no such episode, a planner file (its frames are sampled poses, not a timed motion), or an
            unknown signal; DatasetError: not an episode file.
    """
    from learners.episodes.read import demo_names, open_episode_file, read_attrs, read_env_args, read_obs
    from workbench.data.env_args import cell_config_from_env_args

    if signal not in REPLAY_SIGNALS:
        raise UserError(f"replay signal {signal!r} is unknown: use {' or '.join(REPLAY_SIGNALS)}")
    with open_episode_file(path) as f:
        names = demo_names(f["data"])
        name = _episode_name(f["data"], names, episode, path)
        group = f["data"][name]
        attrs = read_attrs(group, f"{path}:{name}")
        if attrs.source == "planner":
            raise UserError(f"{path}:{name} is a planner episode: its frames are sampled arm poses, not a timed "
                            f"recording, so there is no motion to replay; replay a demonstration file "
                            f"(`workbench collect`, `workbench teleop`)")
        env_args = read_env_args(f["data"])
        joints = np.asarray(read_obs(group, signal), dtype=np.float64)
        rate = float(env_args.get("rate_hz", 10.0))
    return RecordedMotion(joints=joints, rate_hz=rate, cell_config=cell_config_from_env_args(env_args, attrs),
                          name=name, key=attrs.key, source=attrs.source, success=bool(attrs.success),
                          grains_scooped=int(attrs.grains_scooped), signal=signal, position=attrs.position)


def _episode_name(data, names: list[str], episode: int | str, path) -> str:
    if str(episode) in names:  # its group name, "demo_3"
        return str(episode)
    if isinstance(episode, int) or str(episode).isdigit():
        name = f"demo_{int(episode)}"
        if name in names:
            return name
        raise UserError(f"{path} has no episode {episode}: it holds {len(names)} (demo_0 .. demo_{len(names) - 1}); "
                        f"`workbench dataset info {path}` lists them")
    for name in names:
        if data[name].attrs.get("key") == episode:
            return name
    raise UserError(f"{path} has no episode with key {episode!r}; `workbench dataset info {path}` lists them")


class ReplayPolicy(Policy):
    """Plays a `RecordedMotion` open loop: at time t the target is the recording at t + `period_s`.

    Args:
        motion: the recording.
        period_s: the loop's prediction period (1 / `LoopConfig.policy_hz`).
    """

    name = "replay"

    def __init__(self, motion: RecordedMotion, period_s: float = 0.1):
        super().__init__()
        if period_s <= 0:
            raise UserError(f"period_s must be positive (got {period_s})")
        self.motion, self.period_s = motion, period_s
        self._times = np.arange(len(motion.joints)) / motion.rate_hz

    def reset(self) -> None:
        self.switches = []

    def wants_images(self) -> bool:
        return False

    def act(self, observation: Observation) -> Action:
        t = observation.t + self.period_s
        joints = self.motion.joints
        target = np.array([np.interp(t, self._times, joints[:, j]) for j in range(joints.shape[1])])
        return Action(target, self.name, done=observation.t >= self.motion.duration)
