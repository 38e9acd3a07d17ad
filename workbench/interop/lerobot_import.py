"""A LeRobot dataset (v3.0 layout) -> an HDF5 episode file, so data recorded elsewhere trains the DCAE + LSTM.

    result = import_lerobot("runs/demo_lerobot", "runs/demo_back.h5")     # `workbench import lerobot`

Reads ours (`workbench export lerobot`: joints, actions, forces and attributes come back exactly, the RGB crops
within video compression, depth within 0.05 mm) and any LeRobot dataset with `observation.state` of 6 joints,
an `action` of 6 and one camera (`observation.images.*`, a video or an image feature): the camera is
centre-cropped to a square and resized to the 130x130 crop. What a foreign dataset lacks is filled in and
documented in docs/interop.md (no depth: 0 = no reading; no wrist wrench: zeros; no master: a copy of the
state; attributes: the defaults of `FOREIGN_ATTRS`). Written through `EpisodeStore` into a temporary file
renamed into place, so the result passes `workbench dataset validate` and an interrupted import leaves nothing.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learners.episodes.spec import CROP_SIZE, DOF
from workbench.errors import UserError
from workbench.interop import lerobot_format as fmt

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


@dataclass
class _Layout:
    """What the importer takes from a dataset's features."""

    state: str
    action: str
    camera: str
    camera_dtype: str  # "video" | "image"
    camera_shape: tuple[int, ...]
    depth: str | None
    master: str | None
    force: str | None
    reflected: str | None


def _vector_feature(features: dict[str, Any], name: str, what: str, root: Path) -> str:
    ft = features.get(name)
    if ft is None:
        raise UserError(f"{root}: the dataset has no {name!r} feature ({what}); it has {', '.join(sorted(features))}")
    if list(ft.get("shape", [])) != [DOF]:
        raise UserError(f"{root}: feature {name!r} has shape {ft.get('shape')}, expected [{DOF}] ({what})")
    return name


def layout_of(info: dict[str, Any], root: Path, camera: str | None = None) -> _Layout:
    """The features to read, or a UserError naming the one that is missing."""
    features = info.get("features")
    if not isinstance(features, dict):
        raise UserError(f"{root / fmt.INFO_PATH} has no 'features' object: not a LeRobot dataset")
    state = _vector_feature(features, fmt.STATE, f"the state of {DOF} joints", root)
    action = _vector_feature(features, fmt.ACTION, f"an action of {DOF} joint targets", root)
    cameras = [k for k, ft in features.items() if ft.get("dtype") in ("video", "image") and k != fmt.DEPTH_KEY
               and list(ft.get("shape", []))[-1:] == [3]]
    if camera is None:
        if not cameras:
            raise UserError(f"{root}: the dataset has no camera (an 'observation.images.*' video or image feature "
                            f"with 3 channels); it has {', '.join(sorted(features))}")
        camera = fmt.RGB_KEY if fmt.RGB_KEY in cameras else sorted(cameras)[0]
    elif camera not in cameras:
        raise UserError(f"--camera {camera}: not a camera of {root} (cameras: {', '.join(cameras) or 'none'})")
    optional = {key: (key if key in features and list(features[key].get("shape", [])) == [DOF] else None)
                for key in (fmt.MASTER_STATE, fmt.FORCE, fmt.REFLECTED_FORCE)}
    return _Layout(state=state, action=action, camera=camera, camera_dtype=features[camera]["dtype"],
                   camera_shape=tuple(features[camera]["shape"]),
                   depth=fmt.DEPTH_KEY if features.get(fmt.DEPTH_KEY, {}).get("dtype") == "image" else None,
                   master=optional[fmt.MASTER_STATE], force=optional[fmt.FORCE],
                   reflected=optional[fmt.REFLECTED_FORCE])


# --- images ------------------------------------------------------------------------------------------------

def to_crop(image: np.ndarray, size: int = CROP_SIZE) -> np.ndarray:
    """An (H, W, 3) uint8 image as the (size, size, 3) crop: centre-cropped to a square, then resized (area
    averaging when shrinking, bilinear when enlarging); an image of that size already is returned as it is."""
    from PIL import Image

    h, w = image.shape[:2]
    if (h, w) == (size, size):
        return image
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    square = Image.fromarray(np.ascontiguousarray(image[top:top + side, left:left + side]))
    resample = Image.Resampling.BOX if side >= size else Image.Resampling.BILINEAR
    return np.asarray(square.resize((size, size), resample))


def decode_depth_png(data: bytes, size: int = CROP_SIZE) -> np.ndarray:
    """A 16-bit depth PNG of `workbench export lerobot` back to (size, size) float32 metres."""
    from PIL import Image

    image = Image.open(io.BytesIO(data))
    units = np.asarray(image, dtype=np.uint16) if image.mode != "I" else np.asarray(image).astype(np.uint16)
    if units.shape != (size, size):
        units = np.asarray(Image.fromarray(units).resize((size, size), Image.Resampling.NEAREST))
    return (units.astype(np.float64) * fmt.DEPTH_SCALE_M).astype(np.float32)


def decode_rgb(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def video_frames(path: Path) -> Iterator[np.ndarray]:
    """Decode an mp4 (any codec the bundled ffmpeg reads) frame by frame as (H, W, 3) uint8."""
    import imageio_ffmpeg

    if not path.is_file():
        raise UserError(f"{path} is missing: the dataset's episodes point at it")
    gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    try:
        meta = next(gen)
        w, h = meta["size"]
        for raw in gen:
            yield np.frombuffer(raw, np.uint8).reshape(h, w, 3)
    except RuntimeError as err:
        raise UserError(f"{path} cannot be decoded ({str(err).splitlines()[0]})") from None
    finally:
        gen.close()


# --- the dataset's tables ----------------------------------------------------------------------------------

def _read_tables(root: Path, pq, folder: str) -> list:
    paths = sorted((root / folder).glob("chunk-*/file-*.parquet"))
    if not paths:
        raise UserError(f"{root}: no {folder}/chunk-*/file-*.parquet files: not a LeRobot v3.0 dataset")
    tables = []
    for p in paths:
        try:
            tables.append(pq.read_table(p))
        except (OSError, ValueError) as err:
            raise UserError(f"{p} cannot be read as parquet ({err})") from None
    return tables


def _column(table, name: str) -> list:
    return table.column(name).to_pylist() if name in table.column_names else [None] * table.num_rows


def _episode_rows(root: Path, pa, pq) -> list[dict[str, Any]]:
    tables = _read_tables(root, pq, fmt.EPISODES_DIR)
    keep = [n for n in tables[0].column_names if not n.startswith("stats/")]
    rows = []
    for t in tables:
        rows += t.select([n for n in keep if n in t.column_names]).to_pylist()
    for name in ("episode_index", "length"):
        if any(name not in r for r in rows):
            raise UserError(f"{root / fmt.EPISODES_DIR}: episodes have no {name!r} column: not a LeRobot v3.0 dataset")
    return sorted(rows, key=lambda r: r["episode_index"])


class _Frames:
    """The per-frame rows of one data file, by episode (loaded once per file)."""

    def __init__(self, root: Path, pq, info: dict[str, Any]):
        self.root, self.pq, self.info = root, pq, info
        self._cache: tuple[str, dict[int, Any]] | None = None

    def episode(self, row: dict[str, Any]):
        rel = info_path(self.info, "data_path", row.get("data/chunk_index", 0), row.get("data/file_index", 0))
        if self._cache is None or self._cache[0] != rel:
            path = self.root / rel
            if not path.is_file():
                raise UserError(f"{path} is missing: episode {row['episode_index']} points at it")
            table = self.pq.read_table(path)
            import pyarrow.compute as pc

            by_episode = {}
            ep = table.column("episode_index")
            for value in pc.unique(ep).to_pylist():
                part = table.filter(pc.equal(ep, value))
                if "frame_index" in part.column_names:
                    part = part.sort_by("frame_index")
                by_episode[value] = part
            self._cache = (rel, by_episode)
        part = self._cache[1].get(row["episode_index"])
        if part is None or part.num_rows != row["length"]:
            raise UserError(f"{self.root / rel}: episode {row['episode_index']} has "
                            f"{0 if part is None else part.num_rows} frames there, its metadata says {row['length']}")
        return part


def info_path(info: dict[str, Any], key: str, chunk: int, file: int, video_key: str | None = None) -> str:
    template = info.get(key) or (fmt.DEFAULT_DATA_PATH if key == "data_path" else fmt.DEFAULT_VIDEO_PATH)
    kwargs = {"chunk_index": chunk, "file_index": file}
    if video_key is not None:
        kwargs["video_key"] = video_key
    return template.format(**kwargs)


def _vectors(table, name: str) -> np.ndarray:
    column = table.column(name).combine_chunks()
    values = column.flatten().to_numpy(zero_copy_only=False)
    return np.asarray(values, dtype=np.float32).reshape(table.num_rows, -1)


def _camera_frames(root: Path, info, layout: _Layout, rows, frames: _Frames) -> Iterator[tuple[dict, np.ndarray]]:
    """(episode row, its camera frames (T, H, W, 3) uint8) for every episode, video files decoded sequentially."""
    if layout.camera_dtype == "image":
        for row in rows:
            table = frames.episode(row)
            yield row, np.stack([decode_rgb(v["bytes"]) for v in table.column(layout.camera).to_pylist()])
        return
    fps = float(info["fps"])
    prefix = f"videos/{layout.camera}"
    by_file: dict[tuple[int, int], list[dict]] = {}
    for row in rows:
        if row.get(f"{prefix}/chunk_index") is None:
            raise UserError(f"{root / fmt.EPISODES_DIR}: episode {row['episode_index']} has no {prefix}/chunk_index: "
                            f"its video cannot be found")
        by_file.setdefault((row[f"{prefix}/chunk_index"], row[f"{prefix}/file_index"]), []).append(row)
    for (chunk, file), file_rows in sorted(by_file.items()):
        file_rows = sorted(file_rows, key=lambda r: r[f"{prefix}/from_timestamp"])
        decoded = video_frames(root / info_path(info, "video_path", chunk, file, layout.camera))
        k = -1
        frame = None
        for row in file_rows:
            table = frames.episode(row)
            stamps = np.asarray(_column(table, "timestamp") if "timestamp" in table.column_names
                                else np.arange(row["length"]) / fps, dtype=np.float64)
            wanted = np.rint((row[f"{prefix}/from_timestamp"] + stamps) * fps).astype(int)
            out = []
            for target in wanted:
                while k < target:
                    frame = next(decoded, None)
                    k += 1
                    if frame is None:
                        raise UserError(f"{root / info_path(info, 'video_path', chunk, file, layout.camera)} ends "
                                        f"at frame {k}, before episode {row['episode_index']}'s frame {target}")
                out.append(frame)
            yield row, np.stack(out)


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
    rows = _episode_rows(root, pa, pq)
    if episodes is not None:
        missing = sorted(set(episodes) - {r["episode_index"] for r in rows})
        if missing:
            raise UserError(f"episode {missing[0]} is not in {root}: it has {len(rows)} episodes "
                            f"({rows[0]['episode_index']}..{rows[-1]['episode_index']})")
        rows = [r for r in rows if r["episode_index"] in set(episodes)]
    frames = _Frames(root, pq, info)
    total = 0
    with _staged_file(out) as tmp:
        store = EpisodeStore(tmp, env_args)
        bar = tqdm(total=len(rows), desc=f"import lerobot -> {out}", unit="episode", disable=not progress,
                   leave=False)
        try:
            for row, rgb in _camera_frames(root, info, layout, rows, frames):
                total += _put_episode(store, row, rgb, frames.episode(row), layout, root.name)
                bar.update(1)
        finally:
            bar.close()
        store.consolidate(remove_parts=True)
        _write_masks(tmp, files)
    return ImportResult(out=out, episodes=len(rows), frames=total, camera=layout.camera,
                        camera_shape=layout.camera_shape, foreign=not ours, seconds=time.perf_counter() - started)


def _env_args(files: list[dict], root: Path, info: dict, layout: _Layout, make_env_args) -> dict[str, Any]:
    envs = [json.dumps(f.get("env_args", {}), sort_keys=True) for f in files]
    if envs:
        if len(set(envs)) > 1:
            raise UserError(f"{root} was exported from {len(files)} files with different env_args "
                            f"({', '.join(f['file'] for f in files)}): export them one by one to import them")
        return json.loads(envs[0])
    return make_env_args(rate_hz=float(info["fps"]), imported_from={
        "format": "lerobot", "codebase_version": info.get("codebase_version"), "dataset": root.name,
        "robot_type": info.get("robot_type"), "camera": layout.camera, "camera_shape": list(layout.camera_shape)})


def _put_episode(store, row: dict, rgb: np.ndarray, table, layout: _Layout, dataset_name: str) -> int:
    from learners.episodes.spec import EpisodeAttrs

    T = table.num_rows
    state = _vectors(table, layout.state)
    attrs, ours = _attrs(row, table, dataset_name)
    obs = {
        "rgb": np.stack([to_crop(image) for image in rgb]).astype(np.uint8),
        "depth": (np.stack([decode_depth_png(v["bytes"]) for v in table.column(layout.depth).to_pylist()])
                  if layout.depth else np.zeros((T, CROP_SIZE, CROP_SIZE), np.float32)),
        "joint_pos": state,
        "master_joint_pos": _vectors(table, layout.master) if layout.master else state.copy(),
        "ft": _vectors(table, layout.force) if layout.force else np.zeros((T, DOF), np.float32),
    }
    had = set(row.get("workbench/obs") or ([] if ours else ["reflected_force"]))
    if layout.reflected and "reflected_force" in had:
        obs["reflected_force"] = _vectors(table, layout.reflected)
    trajectory = None
    if row.get("workbench/trajectory"):
        trajectory = {k: np.asarray(v, dtype=np.float64) for k, v in json.loads(row["workbench/trajectory"]).items()}
    key = attrs.pop("key")
    try:
        store.put(key, obs, _vectors(table, layout.action), EpisodeAttrs(key=key, **attrs), trajectory)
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


__all__ = ["FOREIGN_ATTRS", "ImportResult", "check_out_file", "decode_depth_png", "import_lerobot", "layout_of",
           "to_crop", "video_frames"]
