"""What LeRobot's own code needs of `workbench export lerobot`, checked with pyarrow alone (lerobot 0.4.4 is not
installed here; test_lerobot_loader.py runs lerobot itself where it is). The rules, from lerobot's source:

- `dataset_to_policy_features` (datasets/utils.py): a feature of dtype "image"/"video" is a camera, (H, W, C)
  -> (C, H, W), and ACT / Diffusion Policy feed every camera to a 3-channel backbone; every other
  `observation.*` is a state, `action` the action; the rest (next.*, strings) is not a policy feature.
- `get_hf_features_from_features`: shape (1,) -> a scalar column, 1-D -> a fixed-length list, 3-D -> Array3D.
- `compute_episode_stats` / `aggregate_stats` (datasets/compute_stats.py): stats for every non-string
  feature; `count` of shape (1,); a feature with "image" in its name must have (3, 1, 1) stats; quantiles
  from a 5000-bin histogram; the dataset's stats the count-weighted aggregate of the episodes'.
- utils/constants.py: REWARD "next.reward", DONE "next.done"; video: `encode_video_frames(g=2)`.
"""

from __future__ import annotations

import json
import re
import subprocess

import numpy as np
import pytest

from learners.episodes.read import demo_names, open_episode_file
from learners.episodes.spec import read_episode
from workbench.interop import lerobot_format as fmt
from workbench.interop.lerobot_export import VIDEO_KEYFRAME_INTERVAL, task_of
from workbench.interop.stats import NUM_QUANTILE_BINS, image_stats, numeric_stats, sample_indices

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

QUANTILES = ("q01", "q10", "q50", "q90", "q99")
STATS_KEYS = {"min", "max", "mean", "std", "count", *QUANTILES}
# create_empty_dataset_info's keys (lerobot 0.4.4), which LeRobotDatasetMetadata reads
INFO_KEYS = {"codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
             "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path",
             "features"}


def _meta(root):
    info = json.loads((root / fmt.INFO_PATH).read_text())
    stats = json.loads((root / fmt.STATS_PATH).read_text())
    stats = {k: {s: np.asarray(v) for s, v in ss.items()} for k, ss in stats.items()}
    return info, stats


def _source(tiny_h5):
    with open_episode_file(tiny_h5) as f:
        return [read_episode(f["data"][n]) for n in demo_names(f["data"])]


def test_features_follow_lerobots_rules_so_act_and_diffusion_build(tiny_lerobot):
    info, _ = _meta(tiny_lerobot)
    assert set(info) == INFO_KEYS and info["robot_type"] == "ur5_follower"
    features = info["features"]
    assert not [k for k in features if "/" in k]  # _validate_feature_names
    cameras = {k: ft for k, ft in features.items() if ft["dtype"] in ("image", "video")}
    assert list(cameras) == [fmt.RGB_KEY]  # the depth is not a camera
    for ft in cameras.values():  # (H, W, C) named so, 3 channels: (3, H, W) for the backbone
        assert len(ft["shape"]) == 3 and ft["names"][2] == "channels" and ft["shape"][2] == 3
    assert [k for k in features if "image" in k] == [fmt.RGB_KEY]  # aggregate_stats's (3, 1, 1) rule
    depth = features[fmt.DEPTH_KEY]
    assert depth["dtype"] == "float32" and depth["shape"] == [130, 130, 1] and depth["info"]["unit"] == "m"
    assert features[fmt.REWARD] == {"dtype": "float32", "shape": [1], "names": None}
    assert features[fmt.DONE]["dtype"] == "bool" and features[fmt.NEXT_SUCCESS]["dtype"] == "bool"
    states = [k for k in features if k.startswith("observation") and k not in cameras]
    assert fmt.STATE in states and features[fmt.STATE]["shape"] == [6] and features[fmt.ACTION]["shape"] == [6]


def test_columns_have_the_arrow_types_lerobots_hf_features_read(tiny_lerobot):
    info, _ = _meta(tiny_lerobot)
    schema = pq.read_schema(tiny_lerobot / fmt.data_path(0, 0))
    for key, ft in info["features"].items():
        if ft["dtype"] == "video":
            assert key not in schema.names
            continue
        t = schema.field(key).type
        if ft["dtype"] == "string":
            assert t == pa.string(), key
        elif ft["shape"] == [1]:
            assert t == pa.from_numpy_dtype(np.dtype(ft["dtype"])), key
        elif len(ft["shape"]) == 1:
            assert pa.types.is_fixed_size_list(t) and t.list_size == ft["shape"][0], key
        else:  # datasets.Array3D's storage: list<list<list<value>>>
            for _ in ft["shape"]:
                assert pa.types.is_list(t), key
                t = t.value_type
            assert t == pa.from_numpy_dtype(np.dtype(ft["dtype"])), key
    depth = pq.read_table(tiny_lerobot / fmt.data_path(0, 0), columns=[fmt.DEPTH_KEY]).column(0).combine_chunks()
    assert {len(v) for v in depth[0].as_py()} == {130} and len(depth[0]) == 130 and len(depth[0][0][0]) == 1


def test_depth_is_in_metres_exactly_and_reward_done_success_mark_the_last_frame(tiny_lerobot, tiny_h5):
    data = pq.read_table(tiny_lerobot / fmt.data_path(0, 0))
    episodes = data.column("episode_index").to_numpy()
    depth = np.asarray(data.column(fmt.DEPTH_KEY).combine_chunks().flatten().flatten().flatten().to_numpy(),
                       np.float32).reshape(-1, 130, 130)
    reward, done = data.column(fmt.REWARD).to_numpy(), data.column(fmt.DONE).to_numpy(zero_copy_only=False)
    success = data.column(fmt.NEXT_SUCCESS).to_numpy(zero_copy_only=False)
    for i, ep in enumerate(_source(tiny_h5)):
        rows = episodes == i
        np.testing.assert_array_equal(depth[rows], ep.obs["depth"])
        last = np.arange(ep.num_samples) == ep.num_samples - 1
        np.testing.assert_array_equal(done[rows], last)
        np.testing.assert_array_equal(success[rows], last & ep.attrs.success)
        np.testing.assert_array_equal(reward[rows], (last & ep.attrs.success).astype(np.float32))
    _, stats = _meta(tiny_lerobot)
    assert 0.5 < stats[fmt.DEPTH_KEY]["mean"][0] < 3.0 and stats[fmt.DEPTH_KEY]["max"][0] < 6.5  # metres


def test_tasks_name_the_bowl_and_the_barley_level(tiny_lerobot, tiny_h5):
    tasks = pq.read_table(tiny_lerobot / fmt.DEFAULT_TASKS_PATH).to_pydict()
    by_index = dict(zip(tasks["task_index"], tasks["__index_level_0__"], strict=True))
    data = pq.read_table(tiny_lerobot / fmt.data_path(0, 0), columns=["episode_index", "task_index"]).to_pydict()
    rows = pq.read_table(tiny_lerobot / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    for i, ep in enumerate(_source(tiny_h5)):
        task = task_of(ep.attrs.bowl, ep.attrs.volume)
        assert ep.attrs.bowl in task and f"{ep.attrs.volume} barley level" in task
        assert rows[i]["tasks"] == [task]
        assert {by_index[t] for e, t in zip(data["episode_index"], data["task_index"], strict=True) if e == i} == {task}
    assert sorted(by_index.values()) == sorted({task_of(e.attrs.bowl, e.attrs.volume) for e in _source(tiny_h5)})


def _check_stat(key: str, name: str, value: np.ndarray) -> None:
    """lerobot's `_validate_stat_value` (compute_stats.py)."""
    assert value.ndim >= 1
    if name == "count":
        assert value.shape == (1,), (key, name)
    if "image" in key and name != "count":
        assert value.shape == (3, 1, 1), (key, name, value.shape)


def test_stats_cover_every_non_string_feature_with_lerobots_keys_and_shapes(tiny_lerobot):
    info, stats = _meta(tiny_lerobot)
    features = info["features"]
    assert set(stats) == {k for k, ft in features.items() if ft["dtype"] != "string"}
    for key, s in stats.items():
        assert set(s) == STATS_KEYS, key
        for name, value in s.items():
            _check_stat(key, name, value)
        ft = features[key]
        if ft["dtype"] not in ("image", "video"):
            assert s["mean"].shape == (ft["shape"][-1],), key  # per last axis; (1,) for scalars and depth
        assert np.all(s["min"] - 1e-9 <= s["q01"]) and np.all(s["q99"] <= s["max"] + 1e-9), key  # edges: +-1e-10
    rgb = stats[fmt.RGB_KEY]
    assert np.all((rgb["min"] >= 0) & (rgb["max"] <= 1)) and np.all(rgb["std"] > 0)  # [0, 1], not 0.4.4's overflow


def test_quantiles_are_lerobots_histogram_quantiles_not_numpys():
    # 0..999: 5000 bins over [-1e-10, 999 + 1e-10] hold one value each; LeRobot's quantile q is the upper edge
    # of the bin where the cumulative count reaches q * 1000, the bin of the value q * 1000 - 1.
    values = np.arange(1000, dtype=np.float64)
    edges = np.linspace(-1e-10, 999 + 1e-10, NUM_QUANTILE_BINS + 1)
    stats = numeric_stats(values)
    for name, q in zip(QUANTILES, (0.01, 0.10, 0.50, 0.90, 0.99), strict=True):
        holder = np.searchsorted(edges, q * 1000 - 1, side="right") - 1
        assert stats[name].shape == (1,)
        assert stats[name][0] == pytest.approx(edges[holder + 1], abs=1e-9), name
    for name, q in (("q01", 0.01), ("q10", 0.10), ("q50", 0.50)):  # numpy's linear quantile is another number
        assert abs(stats[name][0] - np.quantile(values, q)) > 0.3, name
    assert stats["count"].tolist() == [1000] and stats["std"][0] == pytest.approx(np.std(values))
    one = numeric_stats(np.array([[1.0, 2.0]], np.float32))  # one frame: every quantile the mean
    assert all(one[q].tolist() == [1.0, 2.0] for q in QUANTILES)
    vectors = numeric_stats(np.stack([values, -values], 1).astype(np.float32))  # per component
    assert vectors["q50"].shape == (2,) and vectors["q50"][0] == pytest.approx(stats["q50"][0], abs=1e-3)
    assert -500 < vectors["q50"][1] < -499.8  # the bin holding -500, the 500th value of -999..0


def test_image_stats_are_lerobots_on_the_stored_frames(tiny_h5):
    rgb = _source(tiny_h5)[0].obs["rgb"]
    rgb = np.concatenate([rgb] * 12)  # 144 frames: LeRobot samples 100 of them
    assert len(sample_indices(144)) == 100 and sample_indices(12) == list(range(12))
    for scale in (1, 2, 3):  # 390 pixels: LeRobot strides by 2 before its stats
        stored = rgb.repeat(scale, 1).repeat(scale, 2)[sample_indices(len(rgb))]
        stride = 2 if scale == 3 else 1
        pixels = stored[:, ::stride, ::stride].reshape(-1, 3).astype(np.float64)  # LeRobot's (N*H*W, C)
        expected = numeric_stats(pixels)
        got = image_stats(rgb, scale=scale)
        assert got["count"].tolist() == [100]
        for name in STATS_KEYS - {"count"}:
            np.testing.assert_allclose(got[name].reshape(3), expected[name] / 255.0, rtol=0, atol=1e-12,
                                       err_msg=f"{name} at scale {scale}")


def test_the_datasets_stats_aggregate_the_episodes_as_lerobot_does(tiny_lerobot):
    _, stats = _meta(tiny_lerobot)
    data = pq.read_table(tiny_lerobot / fmt.data_path(0, 0))
    rows = pq.read_table(tiny_lerobot / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    episodes = data.column("episode_index").to_numpy()
    state = np.asarray(data.column(fmt.STATE).combine_chunks().flatten().to_numpy(), np.float32).reshape(-1, 6)
    for i, row in enumerate(rows):  # an episode's stats: LeRobot's method on its frames as stored
        mine = numeric_stats(state[episodes == i])
        for name in STATS_KEYS:
            np.testing.assert_array_equal(np.asarray(row[f"stats/{fmt.STATE}/{name}"]), mine[name])
    for key, s in stats.items():  # aggregate_feature_stats: count-weighted means and quantiles, pooled variance
        per = [{name: np.asarray(r[f"stats/{key}/{name}"]) for name in STATS_KEYS} for r in rows]
        counts = np.array([p["count"][0] for p in per], np.float64)
        w = (counts / counts.sum()).reshape((-1,) + (1,) * per[0]["mean"].ndim)
        mean = sum(p["mean"] * wi for p, wi in zip(per, w, strict=True))
        var = sum((p["std"] ** 2 + (p["mean"] - mean) ** 2) * wi for p, wi in zip(per, w, strict=True))
        np.testing.assert_allclose(s["mean"], mean, rtol=1e-9, atol=1e-12, err_msg=key)
        np.testing.assert_allclose(s["std"], np.sqrt(var), rtol=1e-7, atol=1e-12, err_msg=key)
        np.testing.assert_allclose(s["q50"], sum(p["q50"] * wi for p, wi in zip(per, w, strict=True)), rtol=1e-9,
                                   atol=1e-12, err_msg=key)
        assert s["count"].tolist() == [int(counts.sum())]


def test_the_video_has_a_keyframe_every_two_frames_as_lerobot_encodes(tiny_lerobot):
    import imageio_ffmpeg

    path = tiny_lerobot / fmt.video_path(fmt.RGB_KEY, 0, 0)
    run = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-skip_frame", "nokey", "-i", str(path),
                          "-f", "null", "-"], capture_output=True, text=True, timeout=60)
    keyframes = int(re.findall(r"frame=\s*(\d+)", run.stderr)[-1])
    frames = json.loads((tiny_lerobot / fmt.INFO_PATH).read_text())["total_frames"]
    assert VIDEO_KEYFRAME_INTERVAL == 2 and keyframes == -(-frames // 2)


def test_an_export_without_depth_leaves_it_out_everywhere_and_still_imports(tiny_h5, tiny_lerobot, tmp_path):
    # depth=False: no observation.depth feature, column, stats or episode stats (LeRobot's loader decodes every
    # column of every frame an action chunk queries, docs/interop.md); the rest as with depth, and it imports
    from workbench.interop.lerobot_export import export_lerobot
    from workbench.interop.lerobot_import import import_lerobot

    out = tmp_path / "nodepth"
    export_lerobot([tiny_h5], out, progress=False, depth=False)
    info, stats = _meta(out)
    with_depth, stats_with = _meta(tiny_lerobot)
    assert fmt.DEPTH_KEY not in info["features"] and fmt.DEPTH_KEY not in stats
    assert {k: v for k, v in with_depth["features"].items() if k != fmt.DEPTH_KEY} == info["features"]
    assert set(stats) == set(stats_with) - {fmt.DEPTH_KEY}
    for key in (fmt.STATE, fmt.ACTION, fmt.RGB_KEY):
        for name in STATS_KEYS:
            np.testing.assert_array_equal(stats[key][name], stats_with[key][name])
    assert fmt.DEPTH_KEY not in pq.read_schema(out / fmt.data_path(0, 0)).names
    episodes = pq.read_table(out / fmt.DEFAULT_EPISODES_PATH.format(chunk_index=0, file_index=0))
    assert not [c for c in episodes.column_names if fmt.DEPTH_KEY in c]
    assert fmt.DEPTH_KEY not in json.loads((out / fmt.WORKBENCH_META_PATH).read_text())["features"]
    result = import_lerobot(out, tmp_path / "back.h5", progress=False)
    assert not result.foreign and result.episodes == 3
    with open_episode_file(tmp_path / "back.h5") as f:
        back = [read_episode(f["data"][n]) for n in demo_names(f["data"])]
    for a, b in zip(_source(tiny_h5), back, strict=True):
        np.testing.assert_array_equal(a.obs["joint_pos"], b.obs["joint_pos"])
        np.testing.assert_array_equal(a.actions, b.actions)
        assert not np.any(b.obs["depth"]) and b.obs["depth"].shape == a.obs["depth"].shape  # 0: no reading
