"""The LeRobot dataset layout (v3.0) as this workbench writes and reads it: paths, feature names, helpers.

The layout is LeRobot's (`lerobot/datasets/utils.py` of lerobot 0.4.4: `INFO_PATH`, `STATS_PATH`,
`DEFAULT_TASKS_PATH`, `DEFAULT_EPISODES_PATH`, `DEFAULT_DATA_PATH`, `DEFAULT_VIDEO_PATH`,
`create_empty_dataset_info`), written with pyarrow and `workbench.viz.video.VideoWriter` instead of
lerobot itself (lerobot 0.4.4 needs torch < 2.11, which this project's torch pin excludes). docs/interop.md
maps every column to the episode format.

    DIR/meta/info.json                                       codebase_version, fps, features, totals, paths
    DIR/meta/stats.json                                      min / max / mean / std / count / q01..q99 per feature
    DIR/meta/tasks.parquet                                   task strings (the pandas index) -> task_index
    DIR/meta/episodes/chunk-000/file-000.parquet             one row per episode: lengths, file indices, stats
    DIR/data/chunk-000/file-000.parquet                      one row per frame
    DIR/videos/observation.images.kinect/chunk-000/file-000.mp4   the RGB crops, H.264 yuv420p
    DIR/meta/workbench.json                                  ours: the HDF5's env_args and masks, for the way back
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

from learners.episodes.store import pid_alive

# The names a running policy shares with the export (workbench/data/lerobot_names.py), re-exported here.
from workbench.data.lerobot_names import (  # noqa: F401
    ACTION,
    DEPTH_KEY,
    FORCE,
    MASTER_STATE,
    REFLECTED_FORCE,
    RGB_KEY,
    ROBOT_TYPE,
    STATE,
    task_of,
)
from workbench.errors import UserError

CODEBASE_VERSION = "v3.0"

# lerobot/datasets/utils.py (0.4.4), verbatim.
DEFAULT_CHUNK_SIZE = 1000  # max files per chunk folder
DEFAULT_DATA_FILE_SIZE_IN_MB = 100
DEFAULT_VIDEO_FILE_SIZE_IN_MB = 200
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
EPISODES_DIR = "meta/episodes"
CHUNK_FILE_PATTERN = "chunk-{chunk_index:03d}/file-{file_index:03d}"
DEFAULT_TASKS_PATH = "meta/tasks.parquet"
DEFAULT_EPISODES_PATH = EPISODES_DIR + "/" + CHUNK_FILE_PATTERN + ".parquet"
DEFAULT_DATA_PATH = "data/" + CHUNK_FILE_PATTERN + ".parquet"
DEFAULT_VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE_PATTERN + ".mp4"
DEFAULT_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # lerobot/datasets/compute_stats.py: q01 q10 q50 q90 q99

# Ours, beside LeRobot's files (LeRobot ignores other files under meta/).
WORKBENCH_META_PATH = "meta/workbench.json"

# obs/depth in exports before: a 16-bit PNG image feature in units of DEPTH_SCALE_M (still read by the import).
LEGACY_DEPTH_KEY = "observation.images.kinect_depth"
DEPTH_SCALE_M = 1e-4  # one unit of the legacy uint16 depth PNG: 0.1 mm (6.5535 m full scale); 0 = no reading
# lerobot/utils/constants.py (0.4.4): REWARD, DONE; "next.success" as LeRobot's sim datasets and
# lerobot-dataset-viz name it. The cell's reward: 1.0 on the last frame of a successful scoop, else 0.0
# (ScoopEnv.step).
REWARD = "next.reward"
DONE = "next.done"
NEXT_SUCCESS = "next.success"

JOINT_NAMES = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]  # sim.geometry
WRENCH_NAMES = ["fx", "fy", "fz", "tx", "ty", "tz"]
EPISODE_COLUMNS = ("bowl", "volume", "position", "success")  # per-frame copies of the episode's attributes

# LeRobot's default per-frame features (utils.DEFAULT_FEATURES).
DEFAULT_FEATURES: dict[str, dict[str, Any]] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
LEROBOT_HINT = "pip install pyarrow (a dependency of scoop-workbench: `pip install -e .` installs it)"


def require_pyarrow():
    """`pyarrow` and `pyarrow.parquet`, or a one-line UserError naming the install."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise UserError(f"LeRobot datasets need pyarrow, which is not installed: {LEROBOT_HINT}") from None
    return pa, pq


def data_path(chunk_index: int, file_index: int) -> str:
    return DEFAULT_DATA_PATH.format(chunk_index=chunk_index, file_index=file_index)


def video_path(video_key: str, chunk_index: int, file_index: int) -> str:
    return DEFAULT_VIDEO_PATH.format(video_key=video_key, chunk_index=chunk_index, file_index=file_index)


def next_file(chunk_index: int, file_index: int, chunks_size: int = DEFAULT_CHUNK_SIZE) -> tuple[int, int]:
    """The file after (chunk, file): lerobot's `update_chunk_file_indices`."""
    return (chunk_index + 1, 0) if file_index == chunks_size - 1 else (chunk_index, file_index + 1)


def load_json(path: Path) -> dict[str, Any]:
    try:
        value = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{path} is missing: not a LeRobot v3.0 dataset folder") from None
    except (OSError, ValueError) as err:
        raise UserError(f"{path} cannot be read as JSON ({err})") from None
    if not isinstance(value, dict):
        raise UserError(f"{path} is not a JSON object")
    return value


def write_json(value: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=4, ensure_ascii=False) + "\n")


# --- the output folder: refused when non-empty, written to a temporary sibling, renamed at the end ----------

def check_out_dir(out: str | os.PathLike, overwrite: bool) -> Path:
    """`--out DIR` for a dataset: an existing non-empty folder is refused unless `overwrite`; a file is refused."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file, not a folder: give a folder for the dataset")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise UserError(f"--out {out} exists and is not empty: choose another folder, or pass --overwrite to "
                        f"replace it")
    return out


def remove_stale(out: Path, suffix: str) -> None:
    """Delete `.<out name>.<pid><suffix>` temporaries beside `out` left by writers that died (killed with -9:
    no cleanup ran); a live writer's are kept."""
    pattern = re.compile(rf"^\.{re.escape(out.name)}\.(\d+){re.escape(suffix)}")
    for p in out.parent.glob(f".{glob.escape(out.name)}.*"):
        m = pattern.match(p.name)
        if m and not pid_alive(int(m[1])):
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    p.unlink()


@contextlib.contextmanager
def staged_dir(out: Path):
    """Yield a fresh temporary folder beside `out`; on success it replaces `out`, on any error (or Ctrl-C) it is
    deleted, so nothing partial is left where the dataset goes (one left by a killed export is deleted by the
    next)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(out, ".tmp")
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        yield tmp
        if out.exists():
            old = out.with_name(f".{out.name}.{os.getpid()}.old")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


__all__ = [name for name in dir() if name.isupper() and not name.startswith("_")] + [
    "check_out_dir", "data_path", "load_json", "next_file", "remove_stale", "require_pyarrow", "staged_dir",
    "video_path",
    "write_json"]
