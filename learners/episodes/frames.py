"""Recording one episode's frames at a fixed rate and turning them into the documented arrays.

    buf = FrameBuffer(rate_hz=10.0)
    ...  # buf.add(rgb, depth, joint_pos, master_joint_pos, ft, t=t) whenever buf.due(t)
    obs, actions = buf.to_episode()    # actions[t] = joint_pos[t+1] (the last action repeats)
"""

from __future__ import annotations

import numpy as np

from learners.episodes.errors import UserError
from learners.episodes.spec import DEFAULT_RATE_HZ, OBS_SPEC, actions_from_joint_pos


class FrameBuffer:
    """The frames of one episode, recorded at a fixed rate.

    Args:
        rate_hz: recording rate in Hz (the paper's 10 Hz gives ~120 frames per scoop).

    Call `due(t)` with the simulation time (seconds) every control step and `add(...)` when it is true;
    or call `add` at your own schedule and leave `t` out.
    """

    def __init__(self, rate_hz: float = DEFAULT_RATE_HZ):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0 (got {rate_hz})")
        self.rate_hz = float(rate_hz)
        self._frames: dict[str, list[np.ndarray]] = {name: [] for name in OBS_SPEC}
        self._times: list[float] = []

    @property
    def period(self) -> float:
        """Seconds between frames."""
        return 1.0 / self.rate_hz

    def __len__(self) -> int:
        return len(self._frames["rgb"])

    @property
    def times(self) -> np.ndarray:
        """(T,) float64 seconds at which the frames were added (NaN where `add` got no `t`)."""
        return np.asarray(self._times, dtype=np.float64)

    def due(self, t: float) -> bool:
        """True when a frame is due at simulation time `t` (seconds): the first call, and then once per
        period after the last recorded frame's slot (a late frame does not cause a burst of catch-up
        frames)."""
        if not self._times:
            return True
        if not np.isfinite(self._times[-1]):
            raise ValueError("due() needs frames added with their time: pass t= to add()")
        t0 = self._times[0]
        slot = np.floor((self._times[-1] - t0) * self.rate_hz + 1e-6)
        return t >= t0 + (slot + 1) * self.period - 1e-9

    def add(self, rgb: np.ndarray, depth: np.ndarray, joint_pos: np.ndarray, master_joint_pos: np.ndarray,
            ft: np.ndarray, t: float | None = None) -> None:
        """Append one frame (copied).

        Args:
            rgb: (130,130,3) uint8 Kinect crop.
            depth: (130,130) metres, 0 = no reading.
            joint_pos: (6,) slave joint angles, radians.
            master_joint_pos: (6,) master joint angles, radians.
            ft: (6,) slave wrist wrench (Fx,Fy,Fz N; Tx,Ty,Tz N·m).
            t: simulation time in seconds (for `due`); None when you schedule frames yourself.
        Raises:
            ValueError naming the field with a wrong shape or dtype, or a non-finite value.
        """
        given = {"rgb": rgb, "depth": depth, "joint_pos": joint_pos, "master_joint_pos": master_joint_pos, "ft": ft}
        frame = {}
        for name, (dtype, shape) in OBS_SPEC.items():
            arr = np.asarray(given[name])
            if arr.shape != shape:
                raise ValueError(f"frame {len(self)}: {name} has shape {arr.shape}, expected {shape}")
            if name == "rgb":
                if arr.dtype != np.uint8:
                    raise ValueError(f"frame {len(self)}: rgb is {arr.dtype}, expected uint8 (0-255)")
            elif not np.isfinite(arr).all():
                raise ValueError(f"frame {len(self)}: {name} has a non-finite value")
            frame[name] = np.array(arr, dtype=dtype, copy=True)
        if (frame["depth"] < 0).any():
            raise ValueError(f"frame {len(self)}: depth has a negative value (0 means no reading)")
        for name, arr in frame.items():
            self._frames[name].append(arr)
        self._times.append(float("nan") if t is None else float(t))

    def clear(self) -> None:
        """Drop every frame (start a new episode)."""
        for frames in self._frames.values():
            frames.clear()
        self._times.clear()

    def to_episode(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The episode's arrays: obs {rgb (T,130,130,3) uint8, depth (T,130,130) float32, joint_pos,
        master_joint_pos, ft (T,6) float32} and actions (T,6) float32 = joint_pos[t+1], the last
        repeating the last pose. Raises ValueError when no frame was added."""
        if not len(self):
            raise UserError("no frames were recorded: add at least one frame before to_episode()")
        obs = {name: np.stack(frames) for name, frames in self._frames.items()}
        return obs, actions_from_joint_pos(obs["joint_pos"])


__all__ = ["FrameBuffer"]
