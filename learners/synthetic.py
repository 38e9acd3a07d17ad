"""Synthetic episodes in the documented HDF5 layout, for benchmarks, tests and development without the simulator.

Each crop shows a grey table, a coloured disk for the bowl (placed by ``position``) and a small dark
disk for the spoon, which circles as the joints follow sinusoids of one shared phase — enough
structure for the DCAE to compress and for the LSTM to predict. Not a model of the real cell.

Two generators: ``synthetic_episode`` / ``write_synthetic_episodes`` (benchmarks: period 40 frames) and the
smaller ``disk_frames`` / ``sinusoid_joints`` / ``write_episodes`` the learners' tests use (period 20, a
corner without depth reading). Both write through ``learners.episodes.store.EpisodeStore``, so their files
pass ``learners.episodes.inspect.validate``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learners.episodes.masks import write_masks
from learners.episodes.spec import DEFAULT_RATE_HZ, actions_from_joint_pos, make_env_args
from learners.episodes.store import EpisodeStore

BOWL_RGB = {"yellow": (230, 200, 40), "green": (40, 170, 70)}
PERIOD = 40  # frames per spoon cycle
# Stand-in bowl centres (metres) per position name: synthetic, not the cell's layout (learners never
# import the workbench); distinct so that provenance's `bowl_xy` tells positions apart.
BOWL_XY = {"s1": (0.5, 0.1), "s2": (0.55, 0.05), "s3": (0.6, 0.0), "s4": (0.45, -0.05), "s5": (0.5, -0.1),
           "s6": (0.55, -0.15), "s7": (0.6, -0.2), "grid_0_0": (0.4, 0.15)}
ENV_ARGS = make_env_args(rate_hz=DEFAULT_RATE_HZ, generator="learners.synthetic")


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


def store_episodes(path: str | os.PathLike, episodes: Sequence[tuple[Mapping[str, np.ndarray], Mapping[str, Any]]],
                   valid: Sequence[str] | None = None) -> Path:
    """Write episodes through `EpisodeStore` into one consolidated file (demo_N in the given order).

    Args:
        path: the episode file (replaced if it exists; its parent folder must exist).
        episodes: (arrays, attrs) per episode: arrays {rgb (T,H,W,3) uint8, depth (T,H,W) m, joint_pos (T,6)
            rad}; attrs as in `EpisodeAttrs` without ``key`` and ``seed`` (the episode index when left out).
        valid: optional ``/mask/valid`` demo names (the rest go to ``/mask/train``), written by ``write_masks``.
    """
    path = Path(path)
    for old in (path, path.with_name(path.name + ".parts")):
        if old.is_dir():
            for shard in old.iterdir():
                shard.unlink()
            old.rmdir()
        elif old.exists():
            old.unlink()
    store = EpisodeStore(path, ENV_ARGS)
    for n, (arrays, attrs) in enumerate(episodes):
        q = np.asarray(arrays["joint_pos"], np.float32)
        obs = {"rgb": arrays["rgb"], "depth": arrays["depth"], "joint_pos": q, "master_joint_pos": q,
               "ft": np.zeros((len(q), 6), np.float32)}
        store.put(f"synthetic/{n}", obs, actions_from_joint_pos(q), {"seed": n, **attrs})
    store.consolidate(remove_parts=True)
    if valid is not None:
        train = [f"demo_{n}" for n in range(len(episodes)) if f"demo_{n}" not in valid]
        write_masks(path, {"train": train, "valid": list(valid)})
    return path


def _attrs(spec: Mapping[str, Any], grains: int) -> dict[str, Any]:
    position = spec.get("position", "s1")
    return {"bowl": spec.get("bowl", "yellow"), "volume": spec.get("volume", "high"), "position": position,
            "bowl_xy": spec.get("bowl_xy", BOWL_XY.get(position, (0.5, 0.0))), "source": spec.get("source", "teleop"),
            "success": True, "grains_scooped": grains}


def write_synthetic_episodes(path: str | os.PathLike, episodes: Sequence[dict], size: int = 130) -> Path:
    """Write episodes (dicts of ``synthetic_episode`` keyword arguments plus ``source``) to one HDF5 file."""
    out = []
    for spec in episodes:
        spec = dict(spec)
        attrs = _attrs(spec, grains=10)
        spec.pop("source", None)
        out.append((synthetic_episode(size=size, **spec), attrs))
    return store_episodes(path, out)


# --- the learners' test episodes -------------------------------------------------------------------

SIZE = 130
DISK_PERIOD = 20  # frames per spoon cycle of `disk_frames` / `sinusoid_joints`
COLOURS = {"yellow": (230, 200, 40), "green": (40, 170, 70), "red": (200, 40, 40)}
CENTRES = {"s1": (45, 45), "s4": (85, 85), "s7": (45, 85), "grid_0_0": (65, 40)}


def disk_frames(frames: int, position: str = "s1", bowl: str = "yellow", phase: float = 0.0,
                background: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """A coloured bowl disk and a dark spoon disk circling it: RGB (T,130,130,3) uint8, depth (T,130,130) m
    (the top-left 3x3 corner has no reading, 0)."""
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    cx, cy = CENTRES.get(position, (65, 65))
    rgb = np.full((frames, SIZE, SIZE, 3), background, np.uint8)
    depth = np.full((frames, SIZE, SIZE), 1.0, np.float32)
    bowl_mask = (xx - cx) ** 2 + (yy - cy) ** 2 < 20**2
    rgb[:, bowl_mask] = COLOURS[bowl]
    depth[:, bowl_mask] = 0.93
    for t in range(frames):
        a = 2 * np.pi * t / DISK_PERIOD + phase
        spoon = (xx - cx - 22 * np.cos(a)) ** 2 + (yy - cy - 22 * np.sin(a)) ** 2 < 8**2
        rgb[t, spoon] = (30, 30, 40)
        depth[t, spoon] = 0.85
    depth[:, :3, :3] = 0.0  # a corner without reading
    return rgb, depth


def sinusoid_joints(frames: int, phase: float = 0.0) -> np.ndarray:
    """Six sinusoidal joint angles ``(frames, 6)`` float32 radians of period ``DISK_PERIOD`` frames."""
    t = np.arange(frames)[:, None]
    amp = np.array([0.5, 0.4, 0.3, 0.6, 0.2, 0.35])
    offset = np.array([0.0, -1.2, 1.5, -1.6, -1.57, 0.0])
    return (offset + amp * np.sin(2 * np.pi * t / DISK_PERIOD + phase + np.arange(6) * 0.6)).astype(np.float32)


def write_episodes(path: str | os.PathLike, episodes: Sequence[dict], valid: Sequence[str] | None = None) -> Path:
    """``episodes``: dicts with frames (20), position ("s1"), bowl ("yellow"), volume ("high"), source ("teleop"),
    phase (0), optional bowl_xy (metres; default `BOWL_XY[position]`). Every episode succeeds with 12 grains."""
    out = []
    for ep in episodes:
        frames, phase = ep.get("frames", 20), ep.get("phase", 0.0)
        rgb, depth = disk_frames(frames, ep.get("position", "s1"), ep.get("bowl", "yellow"), phase)
        out.append(({"rgb": rgb, "depth": depth, "joint_pos": sinusoid_joints(frames, phase)}, _attrs(ep, grains=12)))
    return store_episodes(path, out, valid=valid)


STANDARD = [
    {"position": p, "bowl": b, "phase": ph, "frames": 20}
    for p in ("s1", "s4") for b in ("yellow", "green") for ph in (0.0, 2.0)
]
