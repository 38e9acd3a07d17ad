"""Reading a LeRobot dataset (v3.0 layout) for `workbench.interop.lerobot_import`: the features it takes,
the episode and frame tables (parquet), the camera's frames (video or image features) and the crops.

    layout = layout_of(info, root)                        # the state, action, camera, optional depth / forces
    depth = depth_frames(table, layout)                   # (T, 130, 130) metres, from either depth feature
    rows = episode_rows(root, pa, pq)                     # meta/episodes/, by episode index
    for row, rgb in camera_frames(root, info, layout, rows, Frames(root, pq, info)):
        ...                                               # (T, H, W, 3) uint8, each video file decoded once
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learners.episodes.spec import CROP_SIZE, DOF
from workbench.errors import UserError
from workbench.interop import lerobot_format as fmt


@dataclass
class Layout:
    """What the importer takes from a dataset's features."""

    state: str
    action: str
    camera: str
    camera_dtype: str  # "video" | "image"
    camera_shape: tuple[int, ...]
    depth: str | None  # observation.depth (metres), or the legacy 16-bit PNG observation.images.kinect_depth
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


def layout_of(info: dict[str, Any], root: Path, camera: str | None = None) -> Layout:
    """The features to read, or a UserError naming the one that is missing."""
    features = info.get("features")
    if not isinstance(features, dict):
        raise UserError(f"{root / fmt.INFO_PATH} has no 'features' object: not a LeRobot dataset")
    state = _vector_feature(features, fmt.STATE, f"the state of {DOF} joints", root)
    action = _vector_feature(features, fmt.ACTION, f"an action of {DOF} joint targets", root)
    cameras = [k for k, ft in features.items() if ft.get("dtype") in ("video", "image")
               and k != fmt.LEGACY_DEPTH_KEY and list(ft.get("shape", []))[-1:] == [3]]
    if camera is None:
        if not cameras:
            raise UserError(f"{root}: the dataset has no camera (an 'observation.images.*' video or image feature "
                            f"with 3 channels); it has {', '.join(sorted(features))}")
        camera = fmt.RGB_KEY if fmt.RGB_KEY in cameras else sorted(cameras)[0]
    elif camera not in cameras:
        raise UserError(f"--camera {camera}: not a camera of {root} (cameras: {', '.join(cameras) or 'none'})")
    optional = {key: (key if key in features and list(features[key].get("shape", [])) == [DOF] else None)
                for key in (fmt.MASTER_STATE, fmt.FORCE, fmt.REFLECTED_FORCE)}
    return Layout(state=state, action=action, camera=camera, camera_dtype=features[camera]["dtype"],
                   camera_shape=tuple(features[camera]["shape"]),
                   depth=_depth_feature(features),
                   master=optional[fmt.MASTER_STATE], force=optional[fmt.FORCE],
                   reflected=optional[fmt.REFLECTED_FORCE])


def _depth_feature(features: dict[str, Any]) -> str | None:
    """The depth feature: ours (float metres, [H, W, 1] or [H, W]), or the 16-bit PNG of older exports."""
    ft = features.get(fmt.DEPTH_KEY, {})
    shape = list(ft.get("shape", []))
    if ft.get("dtype") in ("float32", "float64") and len(shape) in (2, 3) and shape[2:] in ([], [1]):
        return fmt.DEPTH_KEY
    if features.get(fmt.LEGACY_DEPTH_KEY, {}).get("dtype") == "image":
        return fmt.LEGACY_DEPTH_KEY
    return None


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


def depth_crop(depth_m: np.ndarray, size: int = CROP_SIZE) -> np.ndarray:
    """An (H, W) depth map in metres as the (size, size) crop: centre-cropped to a square, then resized by
    nearest neighbour (averaging would invent depths at edges); one of that size already is returned as it is."""
    from PIL import Image

    h, w = depth_m.shape
    if (h, w) == (size, size):
        return depth_m.astype(np.float32, copy=False)
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    square = Image.fromarray(np.ascontiguousarray(depth_m[top:top + side, left:left + side], dtype=np.float32))
    return np.asarray(square.resize((size, size), Image.Resampling.NEAREST), dtype=np.float32)


def depth_frames(table, layout: Layout) -> np.ndarray:
    """An episode's depth crops (T, 130, 130) float32 metres from its frame table: the `observation.depth`
    feature (nested lists of float metres, [H][W][1] or [H][W]), or the legacy 16-bit PNG feature."""
    if layout.depth == fmt.LEGACY_DEPTH_KEY:
        return np.stack([decode_depth_png(v["bytes"]) for v in table.column(layout.depth).to_pylist()])
    if table.num_rows == 0:
        return np.zeros((0, CROP_SIZE, CROP_SIZE), np.float32)
    column = table.column(layout.depth).combine_chunks()
    dims = []
    while (n := _list_size(column)) is not None:
        dims.append(n)
        column = column.flatten()
    maps = np.asarray(column.to_numpy(zero_copy_only=False), dtype=np.float32).reshape(table.num_rows, *dims[:2])
    return np.stack([depth_crop(d) for d in maps])


def _list_size(array) -> int | None:
    """The length of the lists of a list array (its first one), or None for an array of values."""
    import pyarrow as pa

    if pa.types.is_fixed_size_list(array.type):
        return array.type.list_size
    if pa.types.is_list(array.type) or pa.types.is_large_list(array.type):
        return len(array[0])
    return None


def decode_depth_png(data: bytes, size: int = CROP_SIZE) -> np.ndarray:
    """A 16-bit depth PNG of `workbench export lerobot` before depth was a float feature back to (size, size)
    float32 metres."""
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


def episode_rows(root: Path, pa, pq) -> list[dict[str, Any]]:
    tables = _read_tables(root, pq, fmt.EPISODES_DIR)
    keep = [n for n in tables[0].column_names if not n.startswith("stats/")]
    rows = []
    for t in tables:
        rows += t.select([n for n in keep if n in t.column_names]).to_pylist()
    for name in ("episode_index", "length"):
        if any(name not in r for r in rows):
            raise UserError(f"{root / fmt.EPISODES_DIR}: episodes have no {name!r} column: not a LeRobot v3.0 dataset")
    return sorted(rows, key=lambda r: r["episode_index"])


class Frames:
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


def vectors(table, name: str) -> np.ndarray:
    column = table.column(name).combine_chunks()
    values = column.flatten().to_numpy(zero_copy_only=False)
    return np.asarray(values, dtype=np.float32).reshape(table.num_rows, -1)


def camera_frames(root: Path, info, layout: Layout, rows, frames: Frames) -> Iterator[tuple[dict, np.ndarray]]:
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


__all__ = ["Frames", "Layout", "camera_frames", "decode_depth_png", "depth_crop", "depth_frames", "episode_rows",
           "info_path", "layout_of", "to_crop", "vectors", "video_frames"]
