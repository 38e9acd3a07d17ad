"""A LeRobot dataset recorded elsewhere (other camera name and size, no forces, no depth) imports and resizes;
one without a 6-joint state, an action or a camera is refused naming what is missing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from learners.episodes.inspect import validate
from learners.episodes.read import demo_names, open_episode_file, read_env_args
from learners.episodes.spec import read_episode
from workbench.errors import UserError
from workbench.interop.lerobot_import import FOREIGN_ATTRS, import_lerobot
from workbench.viz.video import VideoWriter

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

FPS = 15
LENGTHS = (8, 6)
H, W = 96, 128  # not square, not 130


def _frame(ep: int, t: int) -> np.ndarray:
    """A colour gradient with a bright square moving along: recognisable after the resize."""
    image = np.zeros((H, W, 3), np.uint8)
    image[..., 0] = np.linspace(0, 255, W)[None, :]
    image[..., 1] = 60 + 80 * ep
    image[20:40, 40 + 5 * t:60 + 5 * t] = 255
    return image


def write_foreign(root: Path, state_dim: int = 6, with_action: bool = True, with_camera: bool = True) -> Path:
    """A hand-made v3.0 dataset as another robot's recorder would write it: plain list columns, a 'top' camera."""
    features = {"observation.state": {"dtype": "float32", "shape": [state_dim], "names": None},
                "timestamp": {"dtype": "float32", "shape": [1], "names": None},
                "frame_index": {"dtype": "int64", "shape": [1], "names": None},
                "episode_index": {"dtype": "int64", "shape": [1], "names": None},
                "index": {"dtype": "int64", "shape": [1], "names": None},
                "task_index": {"dtype": "int64", "shape": [1], "names": None}}
    if with_action:
        features["action"] = {"dtype": "float32", "shape": [6], "names": None}
    if with_camera:
        features["observation.images.top"] = {"dtype": "video", "shape": [H, W, 3],
                                              "names": ["height", "width", "channels"]}
    info = {"codebase_version": "v3.0", "robot_type": "ur5e", "total_episodes": len(LENGTHS),
            "total_frames": sum(LENGTHS), "total_tasks": 1, "chunks_size": 1000, "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200, "fps": FPS, "splits": {"train": "0:2"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4", "features": features}
    (root / "meta/episodes/chunk-000").mkdir(parents=True)
    (root / "data/chunk-000").mkdir(parents=True)
    (root / "meta/info.json").write_text(json.dumps(info))
    rows, episodes, index = [], [], 0
    video_dir = root / "videos/observation.images.top/chunk-000"
    video_dir.mkdir(parents=True)
    with VideoWriter(video_dir / "file-000.mp4", fps=FPS, quality=8) as video:
        for ep, T in enumerate(LENGTHS):
            for t in range(T):
                rows.append({"observation.state": [0.1 * ep + 0.01 * t + j for j in range(state_dim)],
                             "action": [0.1 * ep + 0.01 * (t + 1) + j for j in range(6)],
                             "timestamp": t / FPS, "frame_index": t, "episode_index": ep, "index": index + t,
                             "task_index": 0, "next.success": t == T - 1})
                video.append(_frame(ep, t))
            episodes.append({"episode_index": ep, "tasks": ["pick the cube"], "length": T, "data/chunk_index": 0,
                             "data/file_index": 0, "dataset_from_index": index, "dataset_to_index": index + T,
                             "videos/observation.images.top/chunk_index": 0,
                             "videos/observation.images.top/file_index": 0,
                             "videos/observation.images.top/from_timestamp": index / FPS,
                             "videos/observation.images.top/to_timestamp": (index + T) / FPS})
            index += T
    if not with_action:
        for r in rows:
            del r["action"]
    pq.write_table(pa.Table.from_pylist(rows), root / "data/chunk-000/file-000.parquet")
    pq.write_table(pa.Table.from_pylist(episodes), root / "meta/episodes/chunk-000/file-000.parquet")
    return root


def test_a_foreign_dataset_imports_resized_with_documented_defaults(tmp_path):
    root = write_foreign(tmp_path / "ur5e_pick")
    result = import_lerobot(root, tmp_path / "ur5e.h5", progress=False)
    assert result.foreign and result.camera == "observation.images.top" and result.camera_shape == (H, W, 3)
    assert validate(tmp_path / "ur5e.h5").ok
    with open_episode_file(tmp_path / "ur5e.h5") as f:
        env = read_env_args(f["data"])
        eps = [read_episode(f["data"][n]) for n in demo_names(f["data"])]
    assert env["rate_hz"] == FPS and env["imported_from"]["camera"] == "observation.images.top"
    assert [e.num_samples for e in eps] == list(LENGTHS)
    for ep, e in enumerate(eps):
        assert e.obs["rgb"].shape == (LENGTHS[ep], 130, 130, 3)
        assert not e.obs["depth"].any() and not e.obs["ft"].any()  # no depth, no wrench: zeros
        np.testing.assert_array_equal(e.obs["master_joint_pos"], e.obs["joint_pos"])
        np.testing.assert_allclose(e.obs["joint_pos"][:, 0], 0.1 * ep + 0.01 * np.arange(LENGTHS[ep]), atol=1e-6)
        np.testing.assert_allclose(e.actions[:, 0], 0.1 * ep + 0.01 * np.arange(1, LENGTHS[ep] + 1), atol=1e-6)
        assert e.attrs.bowl == FOREIGN_ATTRS["bowl"] and e.attrs.success
        assert e.attrs.key == f"lerobot/ur5e_pick/{ep:06d}" and e.attrs.extra["lerobot_task"] == "pick the cube"
        # the frames are the episode's own, in order: the green level tells the episode, the square moves right
        assert abs(float(np.median(e.obs["rgb"][..., 1])) - (60 + 80 * ep)) < 6
        square = [np.argwhere(e.obs["rgb"][t, 10:45, :, 2] > 200)[:, 1].mean() for t in range(LENGTHS[ep])]
        assert all(b > a for a, b in zip(square, square[1:], strict=False))


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"state_dim": 7}, r"'observation.state' has shape \[7\], expected \[6\]"),
    ({"with_action": False}, r"no 'action' feature"),
    ({"with_camera": False}, r"no camera"),
])
def test_a_dataset_without_state_action_or_camera_is_refused_naming_it(tmp_path, kwargs, message):
    root = write_foreign(tmp_path / "ds", **kwargs)
    with pytest.raises(UserError, match=message):
        import_lerobot(root, tmp_path / "out.h5", progress=False)
    assert not (tmp_path / "out.h5").exists()


def test_a_folder_that_is_no_dataset_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="meta/info.json is missing"):
        import_lerobot(tmp_path / "empty", tmp_path / "out.h5", progress=False)
