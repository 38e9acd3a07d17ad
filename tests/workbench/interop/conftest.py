"""Tiny episode files and LeRobot datasets for the interop tests (a few frames each: fast)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from learners.episodes.spec import actions_from_joint_pos, make_env_args
from learners.episodes.store import EpisodeStore
from learners.synthetic import disk_frames, sinusoid_joints


def write_tiny(path: Path, frames: int = 12) -> Path:
    """Three episodes: teleop with a reflected force and an extra attribute, scripted without, and a planner
    episode with its trajectory; /mask/train and /mask/valid; rgb, depth and forces that are not trivial."""
    store = EpisodeStore(path, make_env_args(rate_hz=10.0, generator="tests.interop"))
    rng = np.random.default_rng(0)
    specs = [("teleop", "s1", "yellow", 0.0), ("scripted", "s4", "green", 1.0), ("planner", "grid_0_0", "yellow", 2.0)]
    for n, (source, position, bowl, phase) in enumerate(specs):
        rgb, depth = disk_frames(frames, position if position != "grid_0_0" else "s7", bowl, phase)
        depth = depth + rng.uniform(0, 0.004, depth.shape).astype(np.float32) * (depth > 0)
        q = sinusoid_joints(frames, phase)
        obs = {"rgb": rgb, "depth": depth, "joint_pos": q, "master_joint_pos": q + np.float32(0.01),
               "ft": rng.normal(0, 3, (frames, 6)).astype(np.float32)}
        if source == "teleop":
            obs["reflected_force"] = rng.normal(0, 1, (frames, 6)).astype(np.float32)
        trajectory = None
        if source == "planner":
            t = np.linspace(0, 1.3, 7)
            trajectory = {"t": t, "q": np.tile(t[:, None], 6) * 0.1, "qd": np.ones((7, 6)) / 3, "qdd": np.zeros((7, 6))}
        attrs = {"bowl": bowl, "volume": "low" if n == 1 else "high", "position": position,
                 "bowl_xy": (0.41 + 0.013 * n, -0.09 + 1 / 3), "seed": 1000 + n, "source": source,
                 "success": n != 1, "grains_scooped": 7 * n}
        if n == 0:
            attrs["operator"] = "alice"
        store.put(f"tiny/{position}/{n:02d}", obs, actions_from_joint_pos(q), attrs, trajectory)
    store.consolidate(remove_parts=True)
    import h5py

    from learners.episodes.digest import seal

    with h5py.File(path, "a") as f:
        f.create_dataset("mask/train", data=np.array([b"demo_0", b"demo_2"]))
        f.create_dataset("mask/valid", data=np.array([b"demo_1"]))
    seal(path)
    return path


@pytest.fixture(scope="session")
def tiny_h5(tmp_path_factory) -> Path:
    return write_tiny(tmp_path_factory.mktemp("interop") / "tiny.h5")


@pytest.fixture(scope="session")
def tiny_lerobot(tmp_path_factory, tiny_h5) -> Path:
    from workbench.interop.lerobot_export import export_lerobot

    out = tmp_path_factory.mktemp("interop_lerobot") / "tiny_lerobot"
    export_lerobot([tiny_h5], out, progress=False)
    return out
