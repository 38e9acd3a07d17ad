"""HDF5 -> LeRobot v3.0 -> HDF5: the layout LeRobot documents, and what comes back (exact, or within the video)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from learners.episodes.inspect import validate
from learners.episodes.read import demo_names, open_episode_file, read_env_args, text
from learners.episodes.spec import read_episode
from workbench.interop import lerobot_format as fmt
from workbench.interop.lerobot_import import import_lerobot
from workbench.interop.lerobot_read import video_frames

pq = pytest.importorskip("pyarrow.parquet")


def _episodes(path):
    with open_episode_file(path) as f:
        eps = [read_episode(f["data"][n]) for n in demo_names(f["data"])]
        masks = {k: [text(n) for n in f["mask"][k][()]] for k in f["mask"]} if "mask" in f else {}
        return eps, read_env_args(f["data"]), masks


def test_the_dataset_has_lerobots_v30_layout(tiny_lerobot, tiny_h5):
    eps, _, _ = _episodes(tiny_h5)
    frames = sum(e.num_samples for e in eps)
    info = json.loads((tiny_lerobot / fmt.INFO_PATH).read_text())
    assert info["codebase_version"] == "v3.0" and info["robot_type"] == "ur5_follower" and info["fps"] == 10
    assert info["total_episodes"] == 3 and info["total_frames"] == frames and info["total_tasks"] == 2
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert {"chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "splits"} <= set(info)
    features = info["features"]
    for key in ("observation.state", "action", "observation.master_state", "observation.force",
                "observation.reflected_force"):
        assert features[key]["dtype"] == "float32" and features[key]["shape"] == [6]
        assert len(features[key]["names"]) == 6
    video = features["observation.images.kinect"]
    assert video["dtype"] == "video" and video["shape"] == [260, 260, 3]
    assert video["info"]["video.codec"] == "h264" and video["info"]["video.pix_fmt"] == "yuv420p"
    assert features["observation.depth"]["dtype"] == "float32" and "observation.images.kinect_depth" not in features

    data = pq.read_table(tiny_lerobot / "data/chunk-000/file-000.parquet")
    assert data.num_rows == frames
    for name in ("observation.state", "action", "observation.master_state", "observation.force", "timestamp",
                 "frame_index", "episode_index", "index", "task_index", "bowl", "volume", "position", "success"):
        assert name in data.column_names, name
    assert data.column("index").to_pylist() == list(range(frames))
    episodes = pq.read_table(tiny_lerobot / "meta/episodes/chunk-000/file-000.parquet")
    assert episodes.num_rows == 3
    for name in ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                 "dataset_to_index", "videos/observation.images.kinect/from_timestamp",
                 "videos/observation.images.kinect/to_timestamp", "stats/observation.state/mean"):
        assert name in episodes.column_names, name
    assert sum(episodes.column("length").to_pylist()) == frames
    tasks = pq.read_table(tiny_lerobot / "meta/tasks.parquet")
    assert tasks.num_rows == 2 and b"pandas" in tasks.schema.metadata
    stats = json.loads((tiny_lerobot / fmt.STATS_PATH).read_text())
    assert {"min", "max", "mean", "std", "count"} <= set(stats["observation.state"])
    assert np.shape(stats["observation.images.kinect"]["mean"]) == (3, 1, 1)
    n_video = sum(1 for _ in video_frames(tiny_lerobot / "videos/observation.images.kinect/chunk-000/file-000.mp4"))
    assert n_video == frames


def test_round_trip_keeps_joints_actions_forces_attrs_exactly_and_rgb_above_35_db(tiny_h5, tiny_lerobot, tmp_path):
    result = import_lerobot(tiny_lerobot, tmp_path / "back.h5", progress=False)
    assert not result.foreign and result.episodes == 3
    assert validate(tmp_path / "back.h5").ok
    before, env_before, masks_before = _episodes(tiny_h5)
    after, env_after, masks_after = _episodes(tmp_path / "back.h5")
    assert env_after == env_before
    assert masks_after == masks_before
    for a, b in zip(before, after, strict=True):
        assert a.attrs == b.attrs
        assert set(a.obs) == set(b.obs)
        for key in ("joint_pos", "master_joint_pos", "ft", "reflected_force"):
            if key in a.obs:
                np.testing.assert_array_equal(a.obs[key], b.obs[key])
        np.testing.assert_array_equal(a.actions, b.actions)
        assert (a.trajectory is None) == (b.trajectory is None)
        if a.trajectory is not None:
            for key in a.trajectory:
                np.testing.assert_array_equal(a.trajectory[key], b.trajectory[key])
        mse = np.mean((a.obs["rgb"].astype(np.float64) - b.obs["rgb"]) ** 2)
        assert 10 * np.log10(255**2 / mse) >= 35.0
        np.testing.assert_array_equal(a.obs["depth"], b.obs["depth"])  # float32 metres: exact


def test_an_existing_out_is_refused_unless_overwrite(tiny_h5, tiny_lerobot, tmp_path):
    from workbench.errors import UserError
    from workbench.interop.lerobot_export import export_lerobot

    with pytest.raises(UserError, match="not empty.*--overwrite"):
        export_lerobot([tiny_h5], tiny_lerobot, progress=False)
    (tmp_path / "back.h5").write_bytes(b"x")
    with pytest.raises(UserError, match="exists.*--overwrite"):
        import_lerobot(tiny_lerobot, tmp_path / "back.h5", progress=False)
    assert import_lerobot(tiny_lerobot, tmp_path / "back.h5", overwrite=True, progress=False).episodes == 3


def test_an_interrupted_export_leaves_nothing(tiny_h5, tmp_path, monkeypatch):
    from workbench.interop import lerobot_export

    calls = []
    real_add = lerobot_export._Sink.add

    def add(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_add(self, *args, **kwargs)

    monkeypatch.setattr(lerobot_export._Sink, "add", add)
    with pytest.raises(KeyboardInterrupt):
        lerobot_export.export_lerobot([tiny_h5], tmp_path / "ds", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_exporting_an_invalid_file_names_the_episode_and_field(tiny_h5, tmp_path):
    import shutil

    import h5py

    from learners.episodes.digest import seal
    from workbench.errors import UserError
    from workbench.interop.lerobot_export import export_lerobot

    bad = tmp_path / "bad.h5"
    shutil.copy(tiny_h5, bad)
    with h5py.File(bad, "a") as f:
        f["data/demo_1"].attrs["volume"] = "medium"
    seal(bad)
    with pytest.raises(UserError, match=r"bad.h5: invalid: demo_1 \[tiny/s1/00\].*volume"):
        export_lerobot([bad], tmp_path / "ds", progress=False)
    assert not (tmp_path / "ds").exists()


def test_the_cli_exports_and_imports(tiny_h5, tmp_path, capsys):
    from workbench.cli import main

    assert main(["export", "lerobot", str(tiny_h5), "--out", str(tmp_path / "ds")]) == 0
    out = capsys.readouterr().out
    assert "LeRobot v3.0 dataset, 3 episodes, 36 frames" in out and "data/chunk-000/file-000.parquet" in out
    assert main(["export", "lerobot", str(tiny_h5), "--out", str(tmp_path / "ds")]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["import", "lerobot", str(tmp_path / "ds"), "--out", str(tmp_path / "back.h5")]) == 0
    assert "3 episodes, 36 frames" in capsys.readouterr().out
    assert main(["export", "lerobot", str(tiny_h5), "--out", str(tmp_path / "nodepth"), "--no-depth"]) == 0
    info = json.loads((tmp_path / "nodepth/meta/info.json").read_text())
    assert "observation.depth" not in info["features"] and "observation.state" in info["features"]


def test_files_roll_over_past_the_size_limits_and_still_come_back(tiny_h5, tmp_path):
    from workbench.interop.lerobot_export import export_lerobot

    result = export_lerobot([tiny_h5], tmp_path / "ds", progress=False, data_file_size_mb=1e-6,
                            video_file_size_mb=1e-6)  # every file is full after one episode
    assert result.files == [f"data/chunk-000/file-00{i}.parquet" for i in range(3)] + [
        f"videos/observation.images.kinect/chunk-000/file-00{i}.mp4" for i in range(3)]
    episodes = pq.read_table(tmp_path / "ds/meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["data/file_index"] for e in episodes] == [0, 1, 2]
    assert [e["videos/observation.images.kinect/from_timestamp"] for e in episodes] == [0.0, 0.0, 0.0]
    assert sum(pq.read_table(tmp_path / "ds" / f).num_rows for f in result.files[:3]) == 36
    import_lerobot(tmp_path / "ds", tmp_path / "back.h5", progress=False)
    before, _, _ = _episodes(tiny_h5)
    after, _, _ = _episodes(tmp_path / "back.h5")
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a.obs["joint_pos"], b.obs["joint_pos"])
        assert np.mean((a.obs["rgb"].astype(np.float64) - b.obs["rgb"]) ** 2) < 255**2 / 10**3.5


def _as_legacy_export(root, out):
    """The dataset as exports before depth became a float feature wrote it: depth a 16-bit PNG image feature
    (units of 0.1 mm) named observation.images.kinect_depth, robot_type bi_ur5, no next.* columns."""
    import io
    import shutil

    import pyarrow as pa
    from PIL import Image

    shutil.copytree(root, out)
    info = json.loads((out / fmt.INFO_PATH).read_text())
    features = info["features"]
    h, w, _ = features.pop(fmt.DEPTH_KEY)["shape"]
    for key in (fmt.REWARD, fmt.DONE, fmt.NEXT_SUCCESS):
        del features[key]
    features[fmt.LEGACY_DEPTH_KEY] = {"dtype": "image", "shape": [h, w, 1], "names": ["height", "width", "channels"],
                                      "info": {"image.format": "png", "image.dtype": "uint16",
                                               "image.depth_scale_m": fmt.DEPTH_SCALE_M}}
    info["robot_type"] = "bi_ur5"
    (out / fmt.INFO_PATH).write_text(json.dumps(info))
    path = out / fmt.data_path(0, 0)
    table = pq.read_table(path)
    depth = np.asarray(table.column(fmt.DEPTH_KEY).combine_chunks().flatten().flatten().flatten().to_numpy(),
                       np.float64).reshape(-1, h, w)
    pngs = []
    for d in depth:
        buffer = io.BytesIO()
        Image.fromarray(np.clip(np.rint(d / fmt.DEPTH_SCALE_M), 0, 65535).astype(np.uint16)).save(buffer, "PNG")
        pngs.append({"bytes": buffer.getvalue(), "path": None})
    table = table.drop_columns([fmt.DEPTH_KEY, fmt.REWARD, fmt.DONE, fmt.NEXT_SUCCESS])
    table = table.append_column(fmt.LEGACY_DEPTH_KEY, pa.array(
        pngs, pa.struct([("bytes", pa.binary()), ("path", pa.string())])))
    pq.write_table(table, path)
    return out


def test_an_export_from_before_depth_was_metres_still_imports(tiny_h5, tiny_lerobot, tmp_path):
    legacy = _as_legacy_export(tiny_lerobot, tmp_path / "legacy")
    result = import_lerobot(legacy, tmp_path / "back.h5", progress=False)
    assert result.episodes == 3 and result.camera == fmt.RGB_KEY  # the 1-channel depth is not taken for a camera
    before, _, _ = _episodes(tiny_h5)
    after, _, _ = _episodes(tmp_path / "back.h5")
    for a, b in zip(before, after, strict=True):
        assert a.attrs == b.attrs
        np.testing.assert_array_equal(a.obs["joint_pos"], b.obs["joint_pos"])
        assert np.abs(a.obs["depth"] - b.obs["depth"]).max() <= 0.5 * fmt.DEPTH_SCALE_M + 1e-7
