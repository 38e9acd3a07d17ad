"""Episodes from HDF5 files in the documented layout (docs/episode_format.md), h5py + numpy only.

    infos = list_episodes(["A.h5", "B.h5"])                      # attributes only, cheap
    chosen = select_episodes(infos, [EpisodeFilter(positions=("s1", "s4"))])
    train, held_out = split_episodes(chosen, holdout=0.1, seed=0)
    images = load_images(train, "rgb")                           # uint8 (N, C, H, W), preloaded
    sequences = load_sequences(train, "rgb", images.normaliser)  # per episode: joints + images

Images are kept as uint8 (``C, H, W``) so that a whole paper-scale data set (~30,000 crops) sits in
memory once and is converted to float per batch. RGB maps to [0, 1] by /255; depth (metres) maps
to [0, 1] by a min-max range fitted on the training data (``learners.image_normaliser.ImageNormaliser``),
which travels with the checkpoint. A depth of 0 ("no reading") stays 0.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from learners.episodes.errors import MissingFileError, UserError
from learners.episodes.read import (
    demo_names,
    num_samples,
    open_episode_file,
    read_attrs,
    read_env_args,
    text,
)
from learners.episodes.spec import EpisodeAttrs
from learners.image_normaliser import MODALITIES, ImageNormaliser


def _text(value) -> str:
    return str(text(value))


@dataclass(frozen=True)
class EpisodeInfo:
    """One episode's identity and attributes (no arrays), read strictly through `EpisodeAttrs`.

    Attributes:
        file, name: where it is (``name`` is ``demo_N``).
        num_samples: T, frames.
        position, source, bowl, volume, seed, success, grains_scooped: as in docs/episode_format.md.
        bowl_xy: bowl centre on the table, metres.
        plan_key: the episode's ``key`` attribute (unique in its collection plan).
    """

    file: str
    name: str
    num_samples: int
    position: str
    source: str
    bowl: str
    volume: str
    seed: int
    success: bool
    grains_scooped: int
    bowl_xy: tuple[float, float]
    plan_key: str

    @classmethod
    def from_attrs(cls, file: str, name: str, num_samples: int, attrs: EpisodeAttrs) -> EpisodeInfo:
        return cls(file=file, name=name, num_samples=num_samples, position=attrs.position, source=attrs.source,
                   bowl=attrs.bowl, volume=attrs.volume, seed=attrs.seed, success=attrs.success,
                   grains_scooped=attrs.grains_scooped, bowl_xy=attrs.bowl_xy, plan_key=attrs.key)

    @property
    def uid(self) -> str:
        """``file:demo_N``, unique over files (``plan_key`` is the episode's ``key`` attribute)."""
        return f"{self.file}:{self.name}"


@dataclass(frozen=True)
class EpisodeFilter:
    """Episode attributes to keep; ``None`` means any. Several filters combine with OR."""

    positions: tuple[str, ...] | None = None
    sources: tuple[str, ...] | None = None
    bowls: tuple[str, ...] | None = None
    volumes: tuple[str, ...] | None = None
    success: bool | None = None

    def __post_init__(self) -> None:
        for name in ("positions", "sources", "bowls", "volumes"):
            value = getattr(self, name)
            if isinstance(value, str):
                raise UserError(f"EpisodeFilter.{name} must be a tuple of strings, not the string "
                                 f"{value!r}; write ({value!r},)")
            if value is not None and len(value) == 0:
                raise UserError(f"EpisodeFilter.{name} is empty; pass None to accept any {name[:-1]}")

    def matches(self, info: EpisodeInfo) -> bool:
        return ((self.positions is None or info.position in self.positions)
                and (self.sources is None or info.source in self.sources)
                and (self.bowls is None or info.bowl in self.bowls)
                and (self.volumes is None or info.volume in self.volumes)
                and (self.success is None or info.success == self.success))

    def describe(self) -> str:
        parts = [f"{k}={','.join(v) if isinstance(v, tuple) else v}"
                 for k, v in vars(self).items() if v is not None]
        return " ".join(parts) or "any episode"


def _check_file(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.is_file():
        raise MissingFileError(f"episode file {p} does not exist; record episodes first or fix the path")
    return p


def list_episodes(paths: Iterable[str | os.PathLike]) -> list[EpisodeInfo]:
    """Read every episode's attributes from the given HDF5 files, in file and recording (demo_N) order.

    Raises:
        FileNotFoundError: a file does not exist.
        ValueError: a file is not HDF5, has no ``/data`` group, or an episode lacks a documented attribute
            (the message names the file, the episode and the attribute).
    """
    infos: list[EpisodeInfo] = []
    for path in paths:
        p = _check_file(path)
        with open_episode_file(p) as f:
            data = f["data"]
            for name in demo_names(data):
                attrs = read_attrs(data[name], f"{p}:/data/{name}")
                infos.append(EpisodeInfo.from_attrs(str(p), name, num_samples(data[name]), attrs))
    return infos


def file_env_args(path: str | os.PathLike) -> dict:
    """The file's ``data.attrs["env_args"]`` parsed (``{}`` when absent)."""
    with open_episode_file(path) as f:
        return read_env_args(f["data"])


def select_episodes(infos: Sequence[EpisodeInfo], filters: Sequence[EpisodeFilter]) -> list[EpisodeInfo]:
    """The episodes matching any of ``filters`` (all episodes when ``filters`` is empty).

    Raises:
        ValueError: nothing matches; the message lists the attribute values that are present.
    """
    chosen = [i for i in infos if not filters or any(f.matches(i) for f in filters)]
    if not chosen:
        files = sorted({i.file for i in infos})
        present = {k: sorted({getattr(i, k) for i in infos}) for k in ("position", "source", "bowl", "volume")}
        wanted = " OR ".join(f.describe() for f in filters)
        raise UserError(
            f"no episodes in {', '.join(files) or 'the given files'} match {wanted}; present are "
            + "; ".join(f"{k}s {', '.join(map(str, v)) or '-'}" for k, v in present.items())
            + ". Change the positions, sources or experiment, or add episode files"
        )
    return chosen


def _masks(path: str) -> dict[str, set[str]]:
    with open_episode_file(path) as f:
        if "mask" not in f:
            return {}
        return {k: {_text(n) for n in f["mask"][k][()]} for k in f["mask"]}


def split_episodes(infos: Sequence[EpisodeInfo], holdout: float = 0.1, seed: int = 0,
                   use_masks: bool = True) -> tuple[list[EpisodeInfo], list[EpisodeInfo]]:
    """Split episodes into (train, held out), whole episodes at a time.

    Uses the files' ``/mask/valid`` lists when they hold some but not all of ``infos``; otherwise
    holds out ``round(holdout * n)`` episodes (at least one when there are two or more and
    ``holdout > 0``), drawn with ``seed``.
    """
    if not 0.0 <= holdout < 1.0:
        raise UserError(f"holdout must be in [0, 1), got {holdout}; 0.1 holds out a tenth of the episodes")
    if use_masks:
        valid: set[str] = set()
        for path in sorted({i.file for i in infos}):
            valid |= {f"{path}:{n}" for n in _masks(path).get("valid", set())}
        held = [i for i in infos if i.uid in valid]
        if held and len(held) < len(infos):
            return [i for i in infos if i.uid not in valid], held
    n_hold = 0
    if holdout > 0 and len(infos) >= 2:
        n_hold = min(len(infos) - 1, max(1, round(holdout * len(infos))))
    order = np.random.default_rng(seed).permutation(len(infos))
    held_idx = set(order[:n_hold].tolist())
    return ([i for k, i in enumerate(infos) if k not in held_idx],
            [i for k, i in enumerate(infos) if k in held_idx])


def _read(info: EpisodeInfo, key: str, missing: str | None = None) -> np.ndarray:
    """``obs/<key>`` of one episode; an absent key is a UserError (``missing``, when given, is its whole message)."""
    with open_episode_file(info.file) as f:
        group = f["data"][info.name]["obs"]
        if key not in group and missing is not None:
            raise UserError(missing)
        if key not in group:
            hint = " (record with the depth camera on, or use modality 'rgb')" if key == "depth" else ""
            raise UserError(f"{info.file}:/data/{info.name}/obs has no {key!r}; present: "
                             f"{', '.join(sorted(group))}{hint}")
        try:
            return group[key][()]
        except OSError as err:  # e.g. a failed fletcher32 checksum
            raise UserError(f"{info.file}:/data/{info.name}/obs/{key} cannot be read ({err}); check the file "
                             f"with `workbench dataset validate {info.file}`") from err


def read_raw_images(info: EpisodeInfo, modality: str) -> np.ndarray:
    """One episode's raw crops: RGB uint8 ``(T, H, W, 3)`` or depth float32 metres ``(T, H, W)``."""
    if modality not in MODALITIES:
        raise UserError(f"modality {modality!r} is not one of {', '.join(MODALITIES)}; use modality 'rgb' or 'depth'")
    return _read(info, modality)


def read_joints(info: EpisodeInfo) -> np.ndarray:
    """One episode's slave joint angles, float32 radians ``(T, 6)``."""
    return _read(info, "joint_pos").astype(np.float32)


def read_wrench(info: EpisodeInfo) -> np.ndarray:
    """One episode's slave wrist wrench ``obs/ft``, float32 ``(T, 6)`` (N, N m, sensor frame)."""
    return _read(info, "ft").astype(np.float32)


def read_contact_force(info: EpisodeInfo) -> np.ndarray:
    """One episode's contact force as the master felt it: ``obs/reflected_force``'s force, float32 ``(T, 3)``
    (N, world frame, 5 Hz low-passed). Recorded by teleoperation (scripted or human), not by the planner.

    Raises:
        UserError: the episode has none (a planner or imported episode); the fix names the data.
    """
    missing = (f"{info.file}:{info.name} has no obs/reflected_force, which a force-aware LSTM (--force) reads: "
               f"train it on teleoperated demonstrations (`workbench collect`, `workbench teleop`), or drop --force")
    return _read(info, "reflected_force", missing)[:, :3].astype(np.float32)


@dataclass
class ImageSet:
    """Preloaded crops of some episodes.

    Attributes:
        images: uint8 ``(N, C, H, W)``.
        episode: ``(N,)`` index into ``episodes`` of each image.
        episodes: the episodes the images come from.
        normaliser: how raw crops became ``images``.
    """

    images: np.ndarray
    episode: np.ndarray
    episodes: list[EpisodeInfo]
    normaliser: ImageNormaliser

    def __len__(self) -> int:
        return int(self.images.shape[0])


def _stored_shape(info: EpisodeInfo, modality: str) -> tuple[int, ...]:
    with open_episode_file(info.file) as f:
        obs = f["data"][info.name]["obs"]
        return tuple(obs[modality].shape) if modality in obs else ()


def load_images(infos: Sequence[EpisodeInfo], modality: str,
                normaliser: ImageNormaliser | None = None) -> ImageSet:
    """Read all crops of ``infos`` into one preallocated uint8 array (one episode's raw crops at a time).

    Fits a normaliser on the crops unless one is given (pass the training set's for held-out data);
    for depth that is a first pass over the files.
    """
    if normaliser is None:
        normaliser = ImageNormaliser.fit(modality, (read_raw_images(i, modality) for i in infos)
                                         if modality == "depth" else ())
    if normaliser.modality != modality:
        raise UserError(f"the normaliser is for {normaliser.modality!r} crops, not {modality!r}")
    shapes = [_stored_shape(i, modality) for i in infos]
    sides = {s[1:3] for s in shapes if s}
    if len(sides) > 1:
        raise UserError(f"the episodes hold crops of different sizes {sorted(sides)}; select one camera setup")
    side = next(iter(sides), (130, 130))
    images = np.empty((sum(s[0] for s in shapes if s), normaliser.channels, *side), np.uint8)
    episode = np.empty(len(images), np.int64)
    start = 0
    for k, info in enumerate(infos):
        part = normaliser.to_uint8(read_raw_images(info, modality))  # raises naming a missing modality
        images[start:start + len(part)] = part
        episode[start:start + len(part)] = k
        start += len(part)
    return ImageSet(images=images, episode=episode, episodes=list(infos), normaliser=normaliser)


@dataclass
class EpisodeSequence:
    """One episode as a sequence: joints float32 ``(T, 6)`` rad and uint8 images ``(T, C, H, W)``."""

    info: EpisodeInfo
    joints: np.ndarray
    images: np.ndarray

    def __len__(self) -> int:
        return int(self.joints.shape[0])


def load_sequences(infos: Sequence[EpisodeInfo], modality: str, normaliser: ImageNormaliser) -> list[EpisodeSequence]:
    """Joints and crops of each episode (the DCAE's normaliser maps the crops)."""
    out = []
    for info in infos:
        joints = read_joints(info)
        images = normaliser.to_uint8(read_raw_images(info, modality))
        if len(images) != len(joints):
            raise UserError(f"{info.uid}: {len(images)} crops but {len(joints)} joint samples; "
                             f"the file is inconsistent, re-record the episode")
        out.append(EpisodeSequence(info, joints, images))
    return out


def provenance(train: Sequence[EpisodeInfo], held_out: Sequence[EpisodeInfo] = (),
               selection: str = "") -> dict:
    """What a model was trained on — stored in checkpoints.

    Returns:
        selection; files {path: {bytes, mtime}}; env_args {path: the file's parsed ``env_args``}, the
        settings to rebuild the cell with (``workbench.data.env_args.cell_config_from_env_args``);
        format_version: the episode format of the files (an int, or a sorted list when they differ);
        train/held-out episode uids and frame counts; positions (names), bowl_xy (the training episodes'
        bowl centres in metres, ``[[x, y], ...]`` unique and sorted) and sources.
    """
    files, env_args = {}, {}
    for path in sorted({i.file for i in [*train, *held_out]}):
        st = Path(path).stat()
        key = str(Path(path).resolve())
        files[key] = {"bytes": st.st_size, "mtime": st.st_mtime}
        env_args[key] = file_env_args(path)
    versions = sorted({env.get("format_version") for env in env_args.values()}, key=str)
    return {
        "selection": selection,
        "files": files,
        "env_args": env_args,
        "format_version": versions[0] if len(versions) == 1 else versions,
        "train_episodes": [i.uid for i in train],
        "held_out_episodes": [i.uid for i in held_out],
        "train_frames": int(sum(i.num_samples for i in train)),
        "held_out_frames": int(sum(i.num_samples for i in held_out)),
        "positions": sorted({i.position for i in train}),
        "bowl_xy": [list(xy) for xy in sorted({i.bowl_xy for i in train})],
        "sources": sorted({i.source for i in train}),
    }
