"""`workbench dataset info|validate|preview|consolidate` on real HDF5 files built from synthetic episodes."""

from __future__ import annotations

import json

import h5py
import imageio.v3 as iio
import numpy as np
import pytest

from learners.episodes.inspect import format_summary, summarize, validate
from learners.episodes.spec import make_env_args
from learners.episodes.store import EpisodeStore, actions_from_joint_pos
from workbench.cli import main

ENV = make_env_args(rate_hz=10.0)

# key, source, position, bowl, volume, success, grains, T
PLAN = [
    ("exp2/s1/yellow/high/00", "scripted", "s1", "yellow", "high", True, 40, 10),
    ("exp2/s1/yellow/high/01", "scripted", "s1", "yellow", "high", False, 3, 12),
    ("exp2/s2/green/low/00", "scripted", "s2", "green", "low", True, 25, 8),
    ("teleop/s2/green/low/00", "teleop", "s2", "green", "low", True, 32, 14),
]


def _episode(T: int, seed: int):
    rng = np.random.default_rng(seed)
    joint_pos = np.cumsum(rng.normal(scale=0.05, size=(T, 6)), axis=0).astype(np.float32)
    obs = {"rgb": rng.integers(0, 256, size=(T, 130, 130, 3), dtype=np.uint8),
           "depth": rng.uniform(1.4, 1.7, size=(T, 130, 130)).astype(np.float32),
           "joint_pos": joint_pos, "master_joint_pos": joint_pos.copy(),
           "ft": rng.normal(size=(T, 6)).astype(np.float32)}
    return obs, actions_from_joint_pos(joint_pos)


@pytest.fixture
def dataset(tmp_path):
    path = tmp_path / "demos.h5"
    store = EpisodeStore(path, ENV)
    for i, (key, source, position, bowl, volume, success, grains, T) in enumerate(PLAN):
        obs, actions = _episode(T, i)
        store.put(key, obs, actions, dict(bowl=bowl, volume=volume, position=position, bowl_xy=(0.5, 0.0),
                                          seed=i, source=source, success=success, grains_scooped=grains))
    store.consolidate(remove_parts=True)
    return path


def test_info_numbers_are_right(dataset, capsys):
    s = summarize(dataset)
    assert (s.episodes, s.frames, s.frames_min, s.frames_max) == (4, 44, 8, 14)
    assert s.sources == {"scripted": 3, "teleop": 1}
    assert s.positions == {"s1": 2, "s2": 2}
    assert s.bowl_volume == {"green/low": {"episodes": 2, "successes": 2, "mean_grains": 28.5},
                             "yellow/high": {"episodes": 2, "successes": 1, "mean_grains": 21.5}}
    assert s.success_rate == 0.75 and s.mean_grains == 25.0
    assert s.file_bytes == dataset.stat().st_size and s.bytes_per_frame == s.file_bytes / 44
    assert s.env_args["rate_hz"] == 10.0

    assert main(["dataset", "info", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert out == format_summary(s) + "\n"
    assert "4 episodes, 44 frames (11.0 per episode, min 8, max 14)" in out
    assert "sources: scripted 3, teleop 1" in out and "positions: s1 2, s2 2" in out
    assert "yellow/high" in out and "1 (50%)" in out and "3 (75%)" in out and "25.0" in out
    assert main(["dataset", "info", str(dataset), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["success_rate"] == 0.75


def test_a_valid_file_validates(dataset, capsys):
    report = validate(dataset)
    assert report.ok and report.episodes == 4 and report.frames == 44 and not report.warnings
    assert main(["dataset", "validate", str(dataset)]) == 0
    assert capsys.readouterr().out.strip() == f"{dataset}: valid (4 episodes, 44 frames)"


def test_validate_rejects_a_truncated_file_with_one_clear_line(dataset, capsys):
    data = dataset.read_bytes()
    dataset.write_bytes(data[: len(data) // 2])
    assert main(["dataset", "validate", str(dataset)]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"{dataset}: invalid: truncated or corrupt HDF5 file")
    assert main(["dataset", "info", str(dataset)]) == 2  # info: a one-line error too
    assert "truncated or corrupt" in capsys.readouterr().err


def test_validate_names_the_episode_and_field_of_a_wrong_shape(dataset, capsys):
    with h5py.File(dataset, "a") as f:
        obs = f["data/demo_2/obs"]
        T = obs["depth"].shape[0]
        del obs["depth"]
        obs["depth"] = np.ones((T, 130, 131), np.float32)
    assert main(["dataset", "validate", str(dataset)]) == 1
    err = capsys.readouterr().err
    assert f"{dataset}: invalid: 1 problem" in err
    assert "demo_2 [exp2/s2/green/low/00]: obs/depth: shape (8, 130, 131), expected (T, 130, 130)" in err


def _edit(path, fn):
    with h5py.File(path, "a") as f:
        fn(f)


@pytest.mark.parametrize("corrupt, expected", [
    (lambda f: f["data/demo_1"].attrs.__setitem__("bowl", "red"),
     "demo_1 [exp2/s1/yellow/high/01]: attribute 'bowl' is 'red'"),
    (lambda f: f["data/demo_0"].attrs.__delitem__("success"), "demo_0 [exp2/s1/yellow/high/00]: attribute 'success'"),
    (lambda f: f["data/demo_3"].attrs.__setitem__("num_samples", 99), "attribute 'num_samples' is 99 but the arrays"),
    (lambda f: f["data"].attrs.__setitem__("total", 7), "data: attribute 'total' is 7 but the episodes hold 44"),
    (lambda f: f["data"].attrs.__setitem__("env_args", "{not json"), "data: data.attrs['env_args'] is not JSON"),
    (lambda f: f["data/demo_0/obs/ft"].__setitem__((3, 2), np.nan), "demo_0 [exp2/s1/yellow/high/00]: obs/ft: "
                                                                     "non-finite value at frame 3"),
    (lambda f: f["data/demo_1/obs/depth"].__setitem__((5, 0, 0), -1.0), "obs/depth: negative depth at frame 5"),
    (lambda f: f["data/demo_2"].__delitem__("actions"), "demo_2 [exp2/s2/green/low/00]: actions: missing"),
    (lambda f: (f["data/demo_2/obs"].__delitem__("ft"), f["data/demo_2/obs"].create_dataset(
        "ft", data=np.zeros((7, 6), np.float32))), "T differs between fields"),
    (lambda f: f["data/demo_3/obs"].create_dataset("joint_vel", data=np.zeros((14, 6), np.float32)),
     "obs/joint_vel: not a documented observation"),
    (lambda f: f["data"].move("demo_3", "demo_7"), "not numbered demo_0..demo_3 (missing demo_3"),
    (lambda f: f["data/demo_1"].attrs.__setitem__("key", "exp2/s1/yellow/high/00"), "is also the key of demo_0"),
    (lambda f: f["data/demo_0/obs/rgb"].__setitem__((0,), 0) or f["data/demo_0"].attrs.__setitem__("seed", 1.5),
     "attribute 'seed' is 1.5: expected an integer"),
])
def test_validate_names_each_kind_of_fault(dataset, corrupt, expected):
    _edit(dataset, corrupt)
    report = validate(dataset)
    assert not report.ok
    assert any(expected in p for p in report.problems), report.problems


def test_validate_names_the_field_whose_bytes_were_corrupted(dataset):
    with h5py.File(dataset, "r") as f:
        offset = f["data/demo_1/obs/joint_pos"].id.get_chunk_info(0).byte_offset
    data = bytearray(dataset.read_bytes())
    data[offset + 7] ^= 0xFF  # one flipped byte in an uncompressed array: caught by the fletcher32 checksum
    dataset.write_bytes(bytes(data))
    report = validate(dataset)
    assert report.problems == ["demo_1 [exp2/s1/yellow/high/01]: obs/joint_pos: unreadable data, the file is "
                               "corrupt (checksum or decompression failed)"]


def test_validate_warns_when_actions_are_not_the_next_pose(tmp_path):
    obs, actions = _episode(5, 0)
    actions[0, 0] = 5.0  # recorded so: the episode's digest covers it, only the warning remains
    store = EpisodeStore(tmp_path / "odd.h5", ENV)
    store.put("odd", obs, actions, dict(bowl="green", volume="low", position="s1", bowl_xy=(0.5, 0.0), seed=0,
                                        source="scripted", success=True, grains_scooped=1))
    store.consolidate()
    report = validate(tmp_path / "odd.h5")
    assert report.ok and report.warnings and "demo_0" in report.warnings[0]
    _edit(tmp_path / "odd.h5", lambda f: f["data/demo_0/actions"].__setitem__((0, 0), 6.0))  # edited afterwards
    assert "demo_0 [odd]: actions: differs from the episode's digest (the file is corrupt)" in validate(
        tmp_path / "odd.h5").problems


def test_validate_rejects_files_that_are_not_episode_files(tmp_path, capsys):
    (tmp_path / "a.h5").write_bytes(b"\0" * 100)
    with h5py.File(tmp_path / "b.h5", "w") as f:
        f["x"] = 1
    assert main(["dataset", "validate", str(tmp_path / "a.h5")]) == 1
    assert "not an HDF5 file" in capsys.readouterr().err
    assert main(["dataset", "validate", str(tmp_path / "b.h5")]) == 1
    assert "no /data group" in capsys.readouterr().err
    assert main(["dataset", "validate", str(tmp_path / "c.h5")]) == 1
    assert "no such file" in capsys.readouterr().err


def test_preview_writes_a_contact_sheet(dataset, tmp_path, capsys):
    out = tmp_path / "sheet.png"
    assert main(["dataset", "preview", str(dataset), "--episode", "3", "--out", str(out), "--frames", "5"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    image = iio.imread(out)
    assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 600
    assert main(["dataset", "preview", str(dataset), "--episode", "4", "--out", str(out)]) == 2
    assert "episode 4 is not in" in capsys.readouterr().err
    assert main(["dataset", "preview", str(dataset), "--out", str(tmp_path / "sheet.png" / "x.png")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_consolidate_builds_the_file_from_a_killed_collection_parts(tmp_path, capsys):
    path = tmp_path / "demos.h5"
    store = EpisodeStore(path, ENV)
    for i in range(2):
        obs, actions = _episode(6, i)
        store.put(f"k/{i}", obs, actions, dict(bowl="yellow", volume="low", position="xy", bowl_xy=(0.45, -0.05),
                                               seed=i, source="teleop", success=False, grains_scooped=0))
    assert main(["dataset", "info", str(path)]) == 2
    assert "holds 2 recorded episodes: build it with `workbench dataset consolidate" in capsys.readouterr().err
    assert main(["dataset", "consolidate", str(path)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {path}: 2 episodes"
    assert validate(path).ok
