"""A LeRobot dataset (v3.0 layout) -> an HDF5 episode file, so data recorded elsewhere trains the DCAE + LSTM.

    result = import_lerobot("runs/demo_lerobot", "runs/demo_back.h5")     # `workbench import lerobot`

Reads ours (`workbench export lerobot`: joints, actions, forces, depth and attributes come back exactly, the RGB
crops within video compression; depth within 0.05 mm from exports before it was metres, whose 16-bit depth PNGs
are still read) and any LeRobot dataset with `observation.state` of 6 joints,
an `action` of 6 and one camera (`observation.images.*`, a video or an image feature): the camera is
centre-cropped to a square and resized to the 130x130 crop. What a foreign dataset lacks is filled in and
documented in docs/interop.md (no depth: 0 = no reading; no wrist wrench: zeros; no master: a copy of the
state; attributes: the defaults of `FOREIGN_ATTRS`). Written through `EpisodeStore` into a temporary file
renamed into place, so the result passes `workbench dataset validate` and an interrupted import leaves nothing.
Reading the dataset's features, tables and frames is `workbench.interop.lerobot_read`.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learners.episodes.spec import CROP_SIZE, DOF
from workbench.errors import UserError
from workbench.interop import lerobot_format as fmt
from workbench.interop.lerobot_read import (
    Frames,
    Layout,
    camera_frames,
    depth_frames,
    episode_rows,
    layout_of,
    to_crop,
    vectors,
)

# Attributes of an episode from a foreign dataset (its success from a `next.success` / `success` column when
# it has one): a demonstration recorded elsewhere, of no bowl of this cell.
FOREIGN_ATTRS = {"bowl": "yellow", "volume": "high", "position": "xy", "bowl_xy": (0.5, 0.0), "source": "teleop",
                 "grains_scooped": 0}
SUCCESS_COLUMNS = ("next.success", "success")


@dataclass
class ImportResult:
    out: Path
    episodes: int
    frames: int
    camera: str
    camera_shape: tuple[int, ...]
    foreign: bool
    seconds: float


# --- the import --------------------------------------------------------------------------------------------

def _attrs(row: dict[str, Any], table, dataset_name: str) -> tuple[dict[str, Any], bool]:
    """The episode's attributes and whether they are ours (exact) rather than the foreign defaults."""
    if row.get("workbench/attrs"):
        attrs = json.loads(row["workbench/attrs"])
        attrs["extra"] = {k: tuple(v) if isinstance(v, list) else v for k, v in attrs.get("extra", {}).items()}
        attrs["bowl_xy"] = tuple(attrs["bowl_xy"])
        return attrs, True
    success = True
    for name in SUCCESS_COLUMNS:
        if name in table.column_names:
            success = bool(table.column(name).to_pylist()[-1])
            break
    tasks = row.get("tasks") or []
    extra = {"lerobot_dataset": dataset_name, "lerobot_episode_index": int(row["episode_index"])}
    if tasks:
        extra["lerobot_task"] = str(tasks[0])
    return {**FOREIGN_ATTRS, "key": f"lerobot/{dataset_name}/{int(row['episode_index']):06d}",
            "seed": int(row["episode_index"]), "success": success, "extra": extra}, False


def check_out_file(out: str | os.PathLike, overwrite: bool) -> Path:
    out = Path(out)
    if out.is_dir():
        raise UserError(f"--out {out} is a folder: give a file name, e.g. {out / 'imported.h5'}")
    if out.exists() and not overwrite:
        raise UserError(f"--out {out} exists: choose another file, or pass --overwrite to replace it")
    if out.suffix.lower() not in (".h5", ".hdf5"):
        raise UserError(f"--out {out}: write the episode file as .h5 (e.g. {out.with_suffix('.h5')})")
    return out


@contextlib.contextmanager
def _staged_file(out: Path):
    """A temporary episode file beside `out` (with its .parts/), renamed onto `out` on success, removed on failure."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fmt.remove_stale(out, ".importing.h5")  # and its .parts/ (the name starts the same)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.importing.h5")
    parts = tmp.with_name(tmp.name + ".parts")
    try:
        yield tmp
        os.replace(tmp, out)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        shutil.rmtree(parts, ignore_errors=True)


def import_lerobot(src: str | os.PathLike, out: str | os.PathLike, overwrite: bool = False,
                   camera: str | None = None, progress: bool = True,
                   episodes: Sequence[int] | None = None) -> ImportResult:
    """Read the LeRobot v3.0 dataset in the folder `src` into the HDF5 episode file `out`.

    Args:
        src: the dataset folder (meta/info.json, meta/episodes/, data/, videos/).
        out: the episode file to write (.h5); an existing one is refused unless `overwrite`.
        camera: the camera feature to use (default: ours, `observation.images.kinect`, else the first camera).
        progress: a progress bar over episodes on stderr.
        episodes: the episode indices to import (default: all).
    Raises:
        UserError: not a v3.0 dataset, a missing state / action / camera (named), damaged files, bad values.
    """
    from tqdm import tqdm

    from learners.episodes.spec import make_env_args
    from learners.episodes.store import EpisodeStore

    pa, pq = fmt.require_pyarrow()
    started = time.perf_counter()
    root = Path(src)
    if not root.is_dir():
        what = "is a file, not a folder" if root.exists() else "does not exist"
        raise UserError(f"{root} {what}: give a LeRobot dataset folder (with meta/info.json)")
    out = check_out_file(out, overwrite)
    info = fmt.load_json(root / fmt.INFO_PATH)
    version = info.get("codebase_version")
    if version != fmt.CODEBASE_VERSION:
        raise UserError(f"{root}: codebase_version is {version!r}; this reads LeRobot's {fmt.CODEBASE_VERSION} layout "
                        f"(convert older datasets with lerobot's convert_dataset_v21_to_v30)")
    if not (isinstance(info.get("fps"), (int, float)) and info["fps"] > 0):
        raise UserError(f"{root / fmt.INFO_PATH}: fps is {info.get('fps')!r}, expected a positive number")
    layout = layout_of(info, root, camera)
    ours = (root / fmt.WORKBENCH_META_PATH).is_file()
    meta = fmt.load_json(root / fmt.WORKBENCH_META_PATH) if ours else {}
    files = meta.get("files", [])
    env_args = _env_args(files, root, info, layout, make_env_args)
    rows = episode_rows(root, pa, pq)
    if episodes is not None:
        missing = sorted(set(episodes) - {r["episode_index"] for r in rows})
        if missing:
            raise UserError(f"episode {missing[0]} is not in {root}: it has {len(rows)} episodes "
                            f"({rows[0]['episode_index']}..{rows[-1]['episode_index']})")
        rows = [r for r in rows if r["episode_index"] in set(episodes)]
    frames = Frames(root, pq, info)
    total = 0
    with _staged_file(out) as tmp:
        store = EpisodeStore(tmp, env_args)
        bar = tqdm(total=len(rows), desc=f"import lerobot -> {out}", unit="episode", disable=not progress,
                   leave=False)
        try:
            for row, rgb in camera_frames(root, info, layout, rows, frames):
                total += _put_episode(store, row, rgb, frames.episode(row), layout, root.name)
                bar.update(1)
        finally:
            bar.close()
        store.consolidate(remove_parts=True)
        _write_masks(tmp, files)
    return ImportResult(out=out, episodes=len(rows), frames=total, camera=layout.camera,
                        camera_shape=layout.camera_shape, foreign=not ours, seconds=time.perf_counter() - started)


def _env_args(files: list[dict], root: Path, info: dict, layout: Layout, make_env_args) -> dict[str, Any]:
    envs = [json.dumps(f.get("env_args", {}), sort_keys=True) for f in files]
    if envs:
        if len(set(envs)) > 1:
            raise UserError(f"{root} was exported from {len(files)} files with different env_args "
                            f"({', '.join(f['file'] for f in files)}): export them one by one to import them")
        return json.loads(envs[0])
    return make_env_args(rate_hz=float(info["fps"]), imported_from={
        "format": "lerobot", "codebase_version": info.get("codebase_version"), "dataset": root.name,
        "robot_type": info.get("robot_type"), "camera": layout.camera, "camera_shape": list(layout.camera_shape)})


def _put_episode(store, row: dict, rgb: np.ndarray, table, layout: Layout, dataset_name: str) -> int:
    from learners.episodes.spec import EpisodeAttrs

    T = table.num_rows
    state = vectors(table, layout.state)
    attrs, ours = _attrs(row, table, dataset_name)
    obs = {
        "rgb": np.stack([to_crop(image) for image in rgb]).astype(np.uint8),
        "depth": depth_frames(table, layout) if layout.depth else np.zeros((T, CROP_SIZE, CROP_SIZE), np.float32),
        "joint_pos": state,
        "master_joint_pos": vectors(table, layout.master) if layout.master else state.copy(),
        "ft": vectors(table, layout.force) if layout.force else np.zeros((T, DOF), np.float32),
    }
    had = set(row.get("workbench/obs") or ([] if ours else ["reflected_force"]))
    if layout.reflected and "reflected_force" in had:
        obs["reflected_force"] = vectors(table, layout.reflected)
    trajectory = None
    if row.get("workbench/trajectory"):
        trajectory = {k: np.asarray(v, dtype=np.float64) for k, v in json.loads(row["workbench/trajectory"]).items()}
    key = attrs.pop("key")
    try:
        store.put(key, obs, vectors(table, layout.action), EpisodeAttrs(key=key, **attrs), trajectory)
    except ValueError as err:
        raise UserError(f"episode {row['episode_index']}: {err}") from None
    return T


def _write_masks(path: Path, files: list[dict]) -> None:
    """/mask/* of the exported file(s) again (listed by episode key: the demo names may differ after the trip)."""
    from learners.episodes.masks import write_masks
    from learners.episodes.read import demo_names, open_episode_file, text

    masks: dict[str, list[str]] = {}
    for f in files:
        for mask, keys in f.get("masks", {}).items():
            masks.setdefault(mask, []).extend(keys)
    if not masks:
        return
    with open_episode_file(path) as h5:
        by_key = {text(h5["data"][n].attrs["key"]): n for n in demo_names(h5["data"])}
    write_masks(path, {mask: [by_key[k] for k in keys if k in by_key] for mask, keys in masks.items()})


__all__ = ["FOREIGN_ATTRS", "ImportResult", "check_out_file", "import_lerobot"]
