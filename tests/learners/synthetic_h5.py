"""Tiny synthetic episodes in the documented HDF5 layout, written with h5py directly (independently of
learners.synthetic, so the reader is checked against docs/episode_format.md, not against its own writer)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

SIZE = 130
PERIOD = 20
COLOURS = {"yellow": (230, 200, 40), "green": (40, 170, 70), "red": (200, 40, 40)}
CENTRES = {"s1": (45, 45), "s4": (85, 85), "s7": (45, 85), "grid_0_0": (65, 40)}


def disk_frames(frames: int, position: str = "s1", bowl: str = "yellow", phase: float = 0.0,
                background: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """A coloured bowl disk and a dark spoon disk circling it: RGB (T,130,130,3) uint8, depth (T,130,130) m."""
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    cx, cy = CENTRES.get(position, (65, 65))
    rgb = np.full((frames, SIZE, SIZE, 3), background, np.uint8)
    depth = np.full((frames, SIZE, SIZE), 1.0, np.float32)
    bowl_mask = (xx - cx) ** 2 + (yy - cy) ** 2 < 20**2
    rgb[:, bowl_mask] = COLOURS[bowl]
    depth[:, bowl_mask] = 0.93
    for t in range(frames):
        a = 2 * np.pi * t / PERIOD + phase
        spoon = (xx - cx - 22 * np.cos(a)) ** 2 + (yy - cy - 22 * np.sin(a)) ** 2 < 8**2
        rgb[t, spoon] = (30, 30, 40)
        depth[t, spoon] = 0.85
    depth[:, :3, :3] = 0.0  # a corner without reading
    return rgb, depth


def sinusoid_joints(frames: int, phase: float = 0.0) -> np.ndarray:
    t = np.arange(frames)[:, None]
    amp = np.array([0.5, 0.4, 0.3, 0.6, 0.2, 0.35])
    offset = np.array([0.0, -1.2, 1.5, -1.6, -1.57, 0.0])
    return (offset + amp * np.sin(2 * np.pi * t / PERIOD + phase + np.arange(6) * 0.6)).astype(np.float32)


def write_episodes(path: Path, episodes: list[dict], depth: bool = True, valid: list[str] | None = None) -> Path:
    """``episodes``: dicts with frames, position, bowl, volume, source, phase."""
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        total = 0
        for n, ep in enumerate(episodes):
            frames = ep.get("frames", 20)
            rgb, dep = disk_frames(frames, ep.get("position", "s1"), ep.get("bowl", "yellow"), ep.get("phase", 0.0))
            q = sinusoid_joints(frames, ep.get("phase", 0.0))
            g = data.create_group(f"demo_{n}")
            g.attrs["num_samples"] = frames
            g.attrs["bowl"] = ep.get("bowl", "yellow")
            g.attrs["volume"] = ep.get("volume", "high")
            g.attrs["position"] = ep.get("position", "s1")
            g.attrs["bowl_xy"] = np.array([0.5, 0.1])
            g.attrs["seed"] = n
            g.attrs["source"] = ep.get("source", "teleop")
            g.attrs["success"] = True
            g.attrs["grains_scooped"] = 12
            obs = g.create_group("obs")
            obs.create_dataset("rgb", data=rgb, chunks=(1, SIZE, SIZE, 3), compression="gzip")
            if depth:
                obs.create_dataset("depth", data=dep)
            obs.create_dataset("joint_pos", data=q)
            obs.create_dataset("master_joint_pos", data=q)
            obs.create_dataset("ft", data=np.zeros((frames, 6), np.float32))
            g.create_dataset("actions", data=np.concatenate([q[1:], q[-1:]]))
            total += frames
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps({"env_name": "ScoopCell", "format_version": 1})
        if valid is not None:
            mask = f.create_group("mask")
            mask.create_dataset("valid", data=np.array([v.encode() for v in valid]))
            mask.create_dataset("train", data=np.array([f"demo_{n}".encode() for n in range(len(episodes))
                                                        if f"demo_{n}" not in valid]))
    return path


STANDARD = [
    {"position": p, "bowl": b, "phase": ph, "frames": 20}
    for p in ("s1", "s4") for b in ("yellow", "green") for ph in (0.0, 2.0)
]
