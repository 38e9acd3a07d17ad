"""Synthetic episodes in the documented HDF5 layout, for benchmarks and development without the simulator.

Each crop shows a grey table, a coloured disk for the bowl (placed by ``position``) and a small dark
disk for the spoon, which circles as the joints follow sinusoids of one shared phase — enough
structure for the DCAE to compress and for the LSTM to predict. Not a model of the real cell.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np

BOWL_RGB = {"yellow": (230, 200, 40), "green": (40, 170, 70)}
PERIOD = 40  # frames per spoon cycle


def _position_px(position: str, size: int) -> tuple[float, float]:
    if position.startswith("s") and position[1:].isdigit():
        k = int(position[1:]) - 1
        angle = 2 * np.pi * k / 7
        return size / 2 + 0.22 * size * np.cos(angle), size / 2 + 0.22 * size * np.sin(angle)
    if position.startswith("grid_"):
        i, j = (int(v) for v in position.split("_")[1:3])
        return size * (0.2 + 0.06 * i), size * (0.2 + 0.06 * j)
    return size / 2, size / 2


def render(bowl_px: tuple[float, float], bowl: str, spoon_px: np.ndarray, size: int = 130,
           volume: str = "high") -> tuple[np.ndarray, np.ndarray]:
    """Crops for spoon positions ``(T, 2)`` px.

    Returns:
        RGB uint8 ``(T, size, size, 3)`` and depth float32 metres ``(T, size, size)``.
    """
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    t = len(spoon_px)
    rgb = np.full((t, size, size, 3), 128, np.uint8)
    depth = np.full((t, size, size), 1.00, np.float32)
    bowl_mask = (xx - bowl_px[0]) ** 2 + (yy - bowl_px[1]) ** 2 < (0.16 * size) ** 2
    rgb[:, bowl_mask] = BOWL_RGB.get(bowl, (200, 60, 60))
    depth[:, bowl_mask] = 0.93 if volume == "high" else 0.96
    for k, (sx, sy) in enumerate(spoon_px):
        spoon = (xx - sx) ** 2 + (yy - sy) ** 2 < (0.06 * size) ** 2
        rgb[k, spoon] = (30, 30, 40)
        depth[k, spoon] = 0.85
    return rgb, depth


def joint_trajectory(frames: int, phase: float = 0.0) -> np.ndarray:
    """Six sinusoidal joint angles ``(frames, 6)`` radians sharing one phase of period ``PERIOD`` frames."""
    t = np.arange(frames)[:, None]
    amp = np.array([0.5, 0.4, 0.3, 0.6, 0.2, 0.35])
    offset = np.array([0.0, -1.2, 1.5, -1.6, -1.57, 0.0])
    shift = np.array([0.0, 0.7, 1.4, 2.1, 2.8, 3.5])
    return (offset + amp * np.sin(2 * np.pi * t / PERIOD + phase + shift)).astype(np.float32)


def synthetic_episode(frames: int = 120, position: str = "s1", bowl: str = "yellow", volume: str = "high",
                      phase: float = 0.0, size: int = 130) -> dict[str, np.ndarray]:
    """``{"rgb", "depth", "joint_pos"}`` arrays of one episode."""
    q = joint_trajectory(frames, phase)
    bx, by = _position_px(position, size)
    angle = 2 * np.pi * np.arange(frames) / PERIOD + phase
    spoon = np.stack([bx + 0.18 * size * np.cos(angle), by + 0.18 * size * np.sin(angle)], axis=1)
    rgb, depth = render((bx, by), bowl, spoon, size, volume)
    return {"rgb": rgb, "depth": depth, "joint_pos": q}


def write_synthetic_episodes(path: str | os.PathLike, episodes: Sequence[dict], size: int = 130) -> Path:
    """Write episodes (dicts of ``synthetic_episode`` keyword arguments plus ``source``) to one HDF5 file."""
    path = Path(path)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        total = 0
        for n, spec in enumerate(episodes):
            spec = dict(spec)
            source = spec.pop("source", "teleop")
            arrays = synthetic_episode(size=size, **spec)
            q = arrays["joint_pos"]
            g = data.create_group(f"demo_{n}")
            g.attrs.update(num_samples=len(q), bowl=spec.get("bowl", "yellow"), volume=spec.get("volume", "high"),
                           position=spec.get("position", "s1"), bowl_xy=np.zeros(2), seed=n, source=source,
                           success=True, grains_scooped=10)
            obs = g.create_group("obs")
            # Stored as learners.episodes.store stores them: gzip 4, one chunk per frame, checksummed.
            for name, shuffle in (("rgb", True), ("depth", False)):
                obs.create_dataset(name, data=arrays[name], chunks=(1, *arrays[name].shape[1:]),
                                   compression="gzip", compression_opts=4, shuffle=shuffle, fletcher32=True)
            obs["joint_pos"] = q
            obs["master_joint_pos"] = q
            obs["ft"] = np.zeros((len(q), 6), np.float32)
            g["actions"] = np.concatenate([q[1:], q[-1:]])
            total += len(q)
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps({"env_name": "Synthetic", "format_version": 1})
    return path
