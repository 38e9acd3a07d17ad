"""HDF5 episode files -> a LeRobot dataset (v3.0 layout), with pyarrow and the project's video writer.

    result = export_lerobot(["runs/demo/demos.h5"], "runs/demo_lerobot")   # `workbench export lerobot`
    print(result.episodes, result.frames, result.files)

Every input is validated first (`learners.episodes.inspect.validate`: an invalid file is refused with the
validator's message naming the episode and field). The dataset is written into a temporary folder beside
`out` and renamed into place at the end, so an interrupted export leaves nothing partial. Column by column
mapping: docs/interop.md.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.data.lerobot_names import task_of
from workbench.errors import UserError
from workbench.interop import lerobot_format as fmt
from workbench.interop.stats import aggregate, image_stats, numeric_stats, to_json
from workbench.text import plural

# yuv420p keeps colour at half resolution, which on 130x130 crops of coloured bowls caps the PSNR at ~34.6 dB
# whatever the quality (measured on runs/demo2: 34.4 dB at quality 7, 34.6 dB at 10). Stored at 2x
# (nearest-neighbour), the chroma keeps every crop pixel: 44.8 dB after a 2x2 box downscale, at quality 7
# (imageio-ffmpeg's 0-10 scale, libx264 crf 15), 170 kB per 109-frame episode.
VIDEO_SCALE = 2
VIDEO_QUALITY = 7.0
# A keyframe every 2 frames, as LeRobot encodes (`encode_video_frames(g=2)`): its loader decodes a frame by
# seeking to the keyframe before it, so random access (a DataLoader's shuffled frames) decodes at most one
# frame more. x264's default (250) left 3 keyframes in 405 frames. The cost in size: docs/interop.md.
VIDEO_KEYFRAME_INTERVAL = 2
VECTORS = {  # feature -> (obs key or "actions", names)
    fmt.STATE: ("joint_pos", fmt.JOINT_NAMES),
    fmt.ACTION: ("actions", fmt.JOINT_NAMES),
    fmt.MASTER_STATE: ("master_joint_pos", fmt.JOINT_NAMES),
    fmt.FORCE: ("ft", fmt.WRENCH_NAMES),
    fmt.REFLECTED_FORCE: ("reflected_force", fmt.WRENCH_NAMES),
}


@dataclass
class ExportResult:
    out: Path
    episodes: int
    frames: int
    seconds: float
    files: list[str] = field(default_factory=list)  # dataset-relative paths of the data and video files


def depth_column(pa, depth_m: np.ndarray):
    """Depth crops (T, H, W) metres as the column of a float32 [H, W, 1] feature: nested lists, the storage of
    the `datasets.Array3D` that LeRobot's `get_hf_features_from_features` makes of the feature."""
    T, H, W = depth_m.shape
    values = pa.array(np.ascontiguousarray(depth_m, dtype=np.float32).reshape(-1), pa.float32())
    pixels = pa.ListArray.from_arrays(pa.array(np.arange(T * H * W + 1, dtype=np.int32)), values)
    rows = pa.ListArray.from_arrays(pa.array(np.arange(0, T * H * W + 1, W, dtype=np.int32)), pixels)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, T * H + 1, H, dtype=np.int32)), rows)


def _validate_inputs(paths: Sequence[Path]) -> None:
    from learners.episodes.inspect import validate

    for path in paths:
        if not path.is_file():
            raise UserError(f"{path} does not exist: give an HDF5 episode file (workbench collect / teleop write them)")
        report = validate(path)
        if not report.ok:
            more = len(report.problems) - 1
            tail = f" (and {plural(more, 'more problem')}: `workbench dataset validate {path}` lists them)"
            raise UserError(f"{path}: invalid: {report.problems[0]}" + (tail if more else ""))


def _read_file_meta(path: Path) -> tuple[dict[str, Any], list[str], dict[str, list[str]]]:
    """env_args, demo names in order and /mask/* lists of one episode file."""
    from learners.episodes.read import demo_names, open_episode_file, read_env_args, text

    with open_episode_file(path) as f:
        masks = {name: [str(text(n)) for n in f["mask"][name][()]] for name in f["mask"]} if "mask" in f else {}
        return read_env_args(f["data"]), demo_names(f["data"]), masks


def _fixed_list(pa, values: np.ndarray, dtype):
    values = np.ascontiguousarray(values)
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), type=dtype), values.shape[1])


class _RollingFiles:
    """A sequence of chunk-XXX/file-YYY files of one kind, rolled over at episode boundaries when full."""

    def __init__(self, root: Path, limit_mb: float, path_of):
        self.root, self.limit_mb, self.path_of = root, limit_mb, path_of
        self.limit_bytes = limit_mb * 1024 * 1024
        self.chunk, self.file = 0, 0
        self.frames_in_file = 0
        self.paths: list[str] = []

    @property
    def rel(self) -> str:
        return self.path_of(self.chunk, self.file)

    def full(self) -> bool:
        path = self.root / self.rel
        return self.frames_in_file > 0 and path.exists() and path.stat().st_size >= self.limit_bytes

    def roll(self) -> None:
        self.chunk, self.file = fmt.next_file(self.chunk, self.file)
        self.frames_in_file = 0


def export_lerobot(inputs: Sequence[str | os.PathLike], out: str | os.PathLike, fps: int | None = None,
                   overwrite: bool = False, progress: bool = True, video_scale: int = VIDEO_SCALE,
                   keyframe_interval: int = VIDEO_KEYFRAME_INTERVAL,
                   data_file_size_mb: float = fmt.DEFAULT_DATA_FILE_SIZE_IN_MB,
                   video_file_size_mb: float = fmt.DEFAULT_VIDEO_FILE_SIZE_IN_MB, depth: bool = True) -> ExportResult:
    """Write the episodes of `inputs` (in order) as one LeRobot v3.0 dataset in the folder `out`.

    Args:
        inputs: HDF5 episode files (docs/episode_format.md).
        out: the dataset folder; an existing non-empty one is refused unless `overwrite`.
        fps: frames per second (default: the first file's recording rate, `env_args["rate_hz"]`).
        progress: a progress bar over episodes on stderr.
        video_scale: the RGB video's enlargement of the crops (nearest-neighbour; see `VIDEO_SCALE`).
        keyframe_interval: at most this many frames between the video's keyframes (`VIDEO_KEYFRAME_INTERVAL`).
        data_file_size_mb, video_file_size_mb: LeRobot's file size limits (a new file-NNN starts past them).
        depth: write `observation.depth` (the default). False leaves it out (feature, column, stats): LeRobot's
            policies do not read it, but its loader decodes every column of every frame it queries (datasets'
            custom format), so ACT's 100-frame action chunk decodes 100 depth maps per sample: measured on
            runs/demo_ss, 6-9 s a sample with depth, 0.03 s without (docs/interop.md). Import then gives
            depth 0 (no reading).
    Raises:
        UserError: an invalid input (the validator's message), a refused `out`, a bad fps.
    """
    from tqdm import tqdm

    from learners.episodes.read import open_episode_file
    from learners.episodes.spec import read_episode

    pa, pq = fmt.require_pyarrow()
    started = time.perf_counter()
    inputs = [Path(p) for p in inputs]
    if not inputs:
        raise UserError("give at least one HDF5 episode file to export")
    out = fmt.check_out_dir(out, overwrite)
    _validate_inputs(inputs)
    metas = [_read_file_meta(p) for p in inputs]
    if fps is None:
        fps = int(round(float(metas[0][0].get("rate_hz", 10.0))))
    if not (isinstance(fps, int) and fps > 0):
        raise UserError(f"--fps must be a positive whole number of frames per second (got {fps})")
    if not (isinstance(video_scale, int) and 1 <= video_scale <= 4):
        raise UserError(f"--video-scale must be 1, 2, 3 or 4 (got {video_scale})")
    with_reflected = False
    for path, (_, names, _) in zip(inputs, metas, strict=True):
        with open_episode_file(path) as f:
            with_reflected |= any("reflected_force" in f["data"][n]["obs"] for n in names)
    vectors = {k: v for k, v in VECTORS.items() if k != fmt.REFLECTED_FORCE or with_reflected}

    with fmt.staged_dir(out) as root:
        sink = _Sink(root, pa, pq, fps, video_scale, data_file_size_mb, video_file_size_mb, keyframe_interval,
                     depth)
        files_meta = []
        bar = tqdm(total=sum(len(names) for _, names, _ in metas), desc=f"export lerobot -> {out}", unit="episode",
                   disable=not progress, leave=False)
        try:
            for path, (env_args, names, masks) in zip(inputs, metas, strict=True):
                first = len(sink.rows)
                keys = {}
                with open_episode_file(path) as f:
                    for name in names:
                        episode = read_episode(f["data"][name])
                        keys[name] = episode.attrs.key
                        sink.add(episode, vectors, f"{path.name}:{name}")
                        bar.update(1)
                        bar.set_postfix_str(f"{sink.index} frames")
                files_meta.append({"file": path.name, "env_args": env_args, "episodes": [first, len(sink.rows)],
                                   "masks": {m: [keys[n] for n in listed if n in keys] for m, listed in masks.items()}})
        finally:
            bar.close()
            sink.close()
        if not sink.rows:
            raise UserError(f"{', '.join(map(str, inputs))}: no episodes to export")
        _write_meta(root, pa, pq, sink, vectors, files_meta)
    return ExportResult(out=out, episodes=len(sink.rows), frames=sink.index, seconds=time.perf_counter() - started,
                        files=sink.data.paths + sink.video.paths)


class _Sink:
    """The frames and episode rows of a dataset being written: the data parquet and RGB video files (rolled over
    at episode boundaries past their size limits), the episodes' rows, tasks and stats."""

    def __init__(self, root: Path, pa, pq, fps: int, video_scale: int, data_mb: float, video_mb: float,
                 keyframe_interval: int = VIDEO_KEYFRAME_INTERVAL, depth: bool = True):
        self.root, self.pa, self.pq, self.fps, self.video_scale = root, pa, pq, fps, video_scale
        self.with_depth = depth
        self.keyframe_interval = keyframe_interval
        self.data = _RollingFiles(root, data_mb, fmt.data_path)
        self.video = _RollingFiles(root, video_mb, lambda c, f: fmt.video_path(fmt.RGB_KEY, c, f))
        self.writer = None  # pq.ParquetWriter of the current data file
        self.video_writer = None  # VideoWriter of the current video file
        self.index = 0  # frames written so far (LeRobot's global `index`)
        self.rows: list[dict[str, Any]] = []
        self.tasks: dict[str, int] = {}
        self.stats: dict[str, list[dict[str, np.ndarray]]] = {}
        self.shapes: tuple[tuple[int, int], tuple[int, int] | None] | None = None  # video (h, w), depth (h, w)

    def _open_files(self) -> None:
        from workbench.viz.video import VideoWriter

        if self.data.full():
            self.writer.close()
            self.writer = None
            self.data.roll()
        if self.video.full():
            self.video_writer.close()
            self.video_writer = None
            self.video.roll()
        if self.video_writer is None:
            (self.root / self.video.rel).parent.mkdir(parents=True, exist_ok=True)
            self.video_writer = VideoWriter(self.root / self.video.rel, fps=self.fps, quality=VIDEO_QUALITY,
                                            keyframe_interval=self.keyframe_interval)
            self.video.paths.append(self.video.rel)

    def add(self, episode, vectors: dict[str, tuple[str, list[str]]], source: str) -> None:
        pa, T, fps, ep_index, attrs = self.pa, episode.num_samples, self.fps, len(self.rows), episode.attrs
        rgb, depth = episode.obs["rgb"], episode.obs["depth"]
        if self.shapes is None:
            self.shapes = (tuple(n * self.video_scale for n in rgb.shape[1:3]),
                           tuple(depth.shape[1:3]) if self.with_depth else None)
        self._open_files()
        task = task_of(attrs.bowl, attrs.volume)
        task_index = self.tasks.setdefault(task, len(self.tasks))
        arrays = {key: (episode.actions if src == "actions" else episode.obs.get(src, np.zeros((T, 6), np.float32)))
                  for key, (src, _) in vectors.items()}
        frame_index = np.arange(T, dtype=np.int64)
        counters = {"timestamp": (frame_index / fps).astype(np.float32), "frame_index": frame_index,
                    "episode_index": np.full(T, ep_index, np.int64),
                    "index": np.arange(self.index, self.index + T, dtype=np.int64),
                    "task_index": np.full(T, task_index, np.int64)}
        last = frame_index == T - 1
        outcome = {fmt.REWARD: (last & attrs.success).astype(np.float32), fmt.DONE: last,
                   fmt.NEXT_SUCCESS: last & attrs.success}
        columns = {key: _fixed_list(pa, arr.astype(np.float32), pa.float32()) for key, arr in arrays.items()}
        depth = np.asarray(depth, dtype=np.float32)
        if self.with_depth:
            columns[fmt.DEPTH_KEY] = depth_column(pa, depth)
        columns.update({key: pa.array(values) for key, values in counters.items()})
        columns.update({key: pa.array(values) for key, values in outcome.items()})
        columns.update({name: pa.array([getattr(attrs, name)] * T, pa.bool_() if name == "success" else pa.string())
                        for name in fmt.EPISODE_COLUMNS})
        table = pa.table(columns)
        if self.writer is None:
            (self.root / self.data.rel).parent.mkdir(parents=True, exist_ok=True)
            self.writer = self.pq.ParquetWriter(self.root / self.data.rel, table.schema, compression="snappy")
            self.data.paths.append(self.data.rel)
        self.writer.write_table(table)
        from_ts = self.video.frames_in_file / fps
        k = self.video_scale
        for frame in rgb:
            self.video_writer.append(frame.repeat(k, 0).repeat(k, 1) if k > 1 else frame)

        # LeRobot's compute_episode_stats over the values as its writer holds them: float32 vectors and depth,
        # int64 counters, float64 timestamps (frame_index / fps), the video's frames as stored (enlarged).
        ep_stats = {key: numeric_stats(arr.astype(np.float32)) for key, arr in arrays.items()}
        ep_stats[fmt.RGB_KEY] = image_stats(rgb, scale=k)  # per channel, [0, 1], (3, 1, 1)
        if self.with_depth:
            ep_stats[fmt.DEPTH_KEY] = numeric_stats(depth[..., None])  # metres, (1,)
        ep_stats.update({key: numeric_stats(values)
                         for key, values in {**counters, "timestamp": frame_index / fps, **outcome}.items()})
        ep_stats["success"] = numeric_stats(np.full(T, attrs.success))
        for key, s in ep_stats.items():
            self.stats.setdefault(key, []).append(s)
        video = f"videos/{fmt.RGB_KEY}"
        self.rows.append({
            "episode_index": ep_index, "tasks": [task], "length": T,
            "data/chunk_index": self.data.chunk, "data/file_index": self.data.file,
            "dataset_from_index": self.index, "dataset_to_index": self.index + T,
            f"{video}/chunk_index": self.video.chunk, f"{video}/file_index": self.video.file,
            f"{video}/from_timestamp": from_ts, f"{video}/to_timestamp": from_ts + T / fps,
            "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
            **{f"stats/{key}/{name}": v.tolist() for key, s in ep_stats.items() for name, v in s.items()},
            "bowl": attrs.bowl, "volume": attrs.volume, "position": attrs.position, "bowl_xy": list(attrs.bowl_xy),
            "seed": attrs.seed, "key": attrs.key, "source": attrs.source, "success": attrs.success,
            "grains_scooped": attrs.grains_scooped,
            "workbench/attrs": json.dumps(_attrs_json(attrs), sort_keys=True),
            "workbench/obs": sorted(episode.obs),
            "workbench/trajectory": None if episode.trajectory is None else json.dumps(
                {k: np.asarray(v).tolist() for k, v in episode.trajectory.items()}),
            "workbench/source": source,
        })
        self.index += T
        self.data.frames_in_file += T
        self.video.frames_in_file += T

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self.video_writer is not None:
            self.video_writer.close()
            self.video_writer = None


def _attrs_json(attrs) -> dict[str, Any]:
    """The episode's attributes as JSON, exactly (floats round-trip through Python's repr)."""
    out = {name: getattr(attrs, name) for name in ("bowl", "volume", "position", "seed", "key", "source", "success",
                                                  "grains_scooped")}
    out["bowl_xy"] = list(attrs.bowl_xy)
    out["extra"] = {k: list(v) if isinstance(v, tuple) else v for k, v in attrs.extra.items()}
    return out


def _features(vectors: dict[str, tuple[str, list[str]]], fps: int, video_hw: tuple[int, int],
              depth_hw: tuple[int, int] | None) -> dict[str, Any]:
    h, w = (int(v) for v in video_hw)
    features: dict[str, Any] = {key: {"dtype": "float32", "shape": [6], "names": list(names)}
                                for key, (_, names) in vectors.items()}
    features[fmt.RGB_KEY] = {
        "dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
        "info": {"video.height": h, "video.width": w, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                 "video.is_depth_map": False, "video.fps": fps, "video.channels": 3, "has_audio": False},
    }
    if depth_hw is not None:
        features[fmt.DEPTH_KEY] = {
            "dtype": "float32", "shape": [*depth_hw, 1], "names": ["height", "width", "channels"],
            "info": {"unit": "m", "no_reading": 0.0, "is_depth_map": True},
        }
    features[fmt.REWARD] = {"dtype": "float32", "shape": [1], "names": None}
    features[fmt.DONE] = {"dtype": "bool", "shape": [1], "names": None}
    features[fmt.NEXT_SUCCESS] = {"dtype": "bool", "shape": [1], "names": None}
    features.update({k: dict(v) for k, v in fmt.DEFAULT_FEATURES.items()})
    for name in ("bowl", "volume", "position"):
        features[name] = {"dtype": "string", "shape": [1], "names": None}
    features["success"] = {"dtype": "bool", "shape": [1], "names": None}
    return features


def _write_meta(root: Path, pa, pq, sink: _Sink, vectors, files_meta) -> None:
    info = {
        "codebase_version": fmt.CODEBASE_VERSION,
        "robot_type": fmt.ROBOT_TYPE,
        "total_episodes": len(sink.rows),
        "total_frames": int(sink.index),
        "total_tasks": len(sink.tasks),
        "chunks_size": fmt.DEFAULT_CHUNK_SIZE,
        "data_files_size_in_mb": sink.data.limit_mb,
        "video_files_size_in_mb": sink.video.limit_mb,
        "fps": sink.fps,
        "splits": {"train": f"0:{len(sink.rows)}"},
        "data_path": fmt.DEFAULT_DATA_PATH,
        "video_path": fmt.DEFAULT_VIDEO_PATH,
        "features": _features(vectors, sink.fps, *sink.shapes),
    }
    fmt.write_json(info, root / fmt.INFO_PATH)
    fmt.write_json({key: to_json(aggregate(per)) for key, per in sink.stats.items()}, root / fmt.STATS_PATH)
    write_tasks(root, pa, pq, sink.tasks)
    episodes = root / fmt.DEFAULT_EPISODES_PATH.format(chunk_index=0, file_index=0)
    episodes.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(sink.rows), episodes)
    mapping = {key: "actions" if src == "actions" else f"obs/{src}" for key, (src, _) in vectors.items()}
    mapping[fmt.RGB_KEY] = "obs/rgb"
    if sink.with_depth:
        mapping[fmt.DEPTH_KEY] = "obs/depth"
    fmt.write_json({"exported_by": "workbench export lerobot", "files": files_meta, "features": mapping,
                    "video_scale": sink.video_scale, **({"depth_unit": "m"} if sink.with_depth else {})},
                   root / fmt.WORKBENCH_META_PATH)


def write_tasks(root: Path, pa, pq, tasks: dict[str, int]) -> None:
    """meta/tasks.parquet as LeRobot writes it (`pd.DataFrame({"task_index": ...}, index=tasks).to_parquet`): a
    `task_index` column and the task strings as the pandas index, with the pandas metadata that restores it."""
    names = list(tasks)
    table = pa.table({"task_index": pa.array([tasks[n] for n in names], pa.int64()),
                      "__index_level_0__": pa.array(names, pa.string())})
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    path = root / fmt.DEFAULT_TASKS_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


__all__ = ["ExportResult", "depth_column", "export_lerobot", "task_of", "write_tasks"]
