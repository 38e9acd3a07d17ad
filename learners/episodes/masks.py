"""robomimic's filter keys: `/mask/train`, `/mask/valid` (arrays of episode names as bytes) in an episode file.

A split is made the way robomimic's `scripts/split_train_val.py` makes it (a `val_ratio` of the demos, at
least one, drawn at random), with the seed given; `learners.data.split_episodes` then holds out `/mask/valid`.
The file is rewritten atomically (a sealed copy with the masks, `os.replace`d), so a killed split leaves the
old file whole.

    masks = split_masks(demo_names, valid_fraction=0.1, seed=0)   # {"train": [...], "valid": [...]}
    write_masks("demos.h5", masks)
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import h5py
import numpy as np

from learners.episodes.digest import seal
from learners.episodes.errors import UserError
from learners.episodes.read import demo_names, open_episode_file, text


def split_masks(names: Sequence[str], valid_fraction: float = 0.1, seed: int = 0) -> dict[str, list[str]]:
    """{"train": names, "valid": names}: `round(valid_fraction * n)` episodes (at least 1 when n >= 2 and the
    fraction is > 0, never all) held out, drawn with `seed`; both lists in the order of `names`."""
    if not 0.0 <= valid_fraction < 1.0:
        raise UserError(f"the validation fraction must be in [0, 1), got {valid_fraction}: 0.1 holds out a tenth")
    n = len(names)
    n_valid = min(n - 1, max(1, round(valid_fraction * n))) if valid_fraction > 0 and n >= 2 else 0
    held = set(np.random.default_rng(seed).permutation(n)[:n_valid].tolist())
    return {"train": [m for i, m in enumerate(names) if i not in held],
            "valid": [m for i, m in enumerate(names) if i in held]}


def read_masks(path: str | os.PathLike) -> dict[str, list[str]]:
    """The file's `/mask/*` lists ({} when it has none)."""
    with open_episode_file(path) as f:
        return {k: [str(text(n)) for n in f["mask"][k][()]] for k in f["mask"]} if "mask" in f else {}


def write_masks(path: str | os.PathLike, masks: Mapping[str, Sequence[str]]) -> None:
    """Replace the file's `/mask/*` with `masks` (names of its `demo_N` groups), atomically, and seal it again.

    Raises:
        UserError: a name that is not an episode of the file.
    """
    path = Path(path)
    with open_episode_file(path) as f:
        known = set(demo_names(f["data"]))
    for key, names in masks.items():
        unknown = [n for n in names if n not in known]
        if unknown:
            raise UserError(f"{path}: mask/{key} names {unknown[0]!r}, which is not an episode of the file")
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        shutil.copyfile(path, tmp)
        with h5py.File(tmp, "a") as f:
            if "mask" in f:
                del f["mask"]
            group = f.create_group("mask")
            for key, names in masks.items():
                group.create_dataset(key, data=np.array([n.encode() for n in names], dtype="S"))
        seal(tmp)  # the masks are covered by the seal only (learners.episodes.digest)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


__all__ = ["read_masks", "split_masks", "write_masks"]
