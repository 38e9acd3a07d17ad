"""The one reader of episode files: open a file, list its episodes in order, read attributes and arrays.

Every other reader (`learners.data`, `learners.episodes.inspect`, `learners.episodes.store`) goes through
these functions, so a file is opened, ordered and parsed one way. Plain h5py + numpy; no PyBullet.

    with open_episode_file("demos.h5") as f:
        for name in demo_names(f["data"]):                  # demo_0, demo_1, ..., demo_10 (numeric order)
            attrs = read_attrs(f["data"][name], name)       # EpisodeAttrs, strict: ValueError names the fault
            q = read_obs(f["data"][name], "joint_pos")      # (T, 6) float32 rad
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from learners.episodes.digest import attrs_mismatches, check_seal
from learners.episodes.errors import UserError
from learners.episodes.spec import EpisodeAttrs

DEMO_RE = re.compile(r"^demo_(\d+)$")


# What h5py raises on a damaged file (besides UserError): HDF5 errors, bad links, undecodable values.
DAMAGE_ERRORS = (OSError, KeyError, TypeError, ValueError, RuntimeError, IndexError, AttributeError)

class DatasetError(UserError):
    """The file cannot be read as an episode file at all. `str()` is one line: "PATH: reason"."""

    def __init__(self, path: str | os.PathLike, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


def first_line(err: BaseException) -> str:
    """The gist of an h5py/HDF5 error: its first line without h5py's "Unable to ... (...)" wrapper."""
    text = str(err).strip()
    text = text.splitlines()[0] if text else type(err).__name__
    if "filter returned failure" in text:
        return "checksum or decompression failed"
    m = re.match(r"^Unable to [^(]*\((.*)\)$", text)
    return m[1] if m else text


def text(value: Any) -> Any:
    """h5py may hand back bytes (or 0-d arrays of bytes) for strings written by other tools."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value.item()
    return value.decode("utf-8") if isinstance(value, bytes) else value


def natural_key(name: str) -> list:
    """Natural key order: digit runs compare as numbers, so "s2" sorts before "s10"."""
    return [(0, int(part), "") if part.isdigit() else (1, 0, part) for part in re.split(r"(\d+)", name) if part]


def demo_names(data: h5py.Group) -> list[str]:
    """The `demo_N` names under /data in numeric order (h5py lists them alphabetically: demo_10 < demo_2)."""
    names = [n for n in data if DEMO_RE.match(n)]
    return sorted(names, key=lambda n: int(DEMO_RE.match(n)[1]))


def open_episode_file(path: str | os.PathLike, check_seal_first: bool = True) -> h5py.File:
    """Open an episode file read-only (`check_seal_first=False`: let HDF5 parse a damaged file, as `validate`
    does in a child process to name the damaged fields).

    Raises:
        DatasetError: missing (with a hint when only its `.parts/` shards exist), a folder, not HDF5,
            truncated or corrupt (a sealed file whose bytes differ from its seal: `learners.episodes.digest`),
            or without a `/data` group.
    """
    path = Path(path)
    if not path.exists():
        parts = path.with_name(path.name + ".parts")
        shards = len(list(parts.glob("*.h5"))) if parts.is_dir() else 0
        if shards:
            raise DatasetError(path, f"does not exist yet, but {parts}/ holds {shards} recorded episodes: build "
                                     f"it with `workbench dataset consolidate {path}`")
        raise DatasetError(path, "no such file")
    if path.is_dir():
        raise DatasetError(path, "is a folder, not an episode file: give the path of an .h5 episode file")
    if not h5py.is_hdf5(path):
        raise DatasetError(path, f"not an HDF5 file (no HDF5 signature in its {path.stat().st_size} bytes): move it "
                                 f"away or pick another path")
    damage = check_seal(path) if check_seal_first else None
    if damage not in (None, "unsealed"):  # before libhdf5 parses a damaged structure
        raise DatasetError(path, f"{damage}; `workbench dataset validate {path}` names the episode and field, "
                                 f"rebuild it with `workbench dataset consolidate` if its .parts/ folder is "
                                 f"there, else record it again")
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise DatasetError(path, f"truncated or corrupt HDF5 file ({first_line(err)}); rebuild it with "
                                 f"`workbench dataset consolidate` if its .parts/ folder is there, else record "
                                 f"it again") from None
    if "data" not in f or not isinstance(f["data"], h5py.Group):
        f.close()
        raise DatasetError(path, "HDF5 but not an episode file: it has no /data group")
    return f


def read_env_args(data: h5py.Group) -> dict[str, Any]:
    """`data.attrs["env_args"]` parsed ({} when absent or not a JSON object; `validate` reports why)."""
    try:
        env = json.loads(text(data.attrs.get("env_args", "{}")))
    except (TypeError, ValueError):
        return {}
    return env if isinstance(env, dict) else {}


def read_attrs(group: h5py.Group, where: str = "") -> EpisodeAttrs:
    """One episode's documented attributes, strictly (no defaults).

    Args:
        group: the `data/demo_N` group.
        where: how to name the episode in errors, e.g. "demos.h5:/data/demo_3" (default: the group's name).
    Raises:
        UserError (a ValueError): "<where>: episode '<key>': attribute 'seed' is missing; ..." — every problem at once;
            or the attributes differ from the episode's `digest` (the file is corrupt).
    """
    try:
        attrs = {k: group.attrs[k] for k in group.attrs}
        episode = EpisodeAttrs.from_mapping(attrs)
    except (OSError, KeyError, TypeError, UnicodeError) as err:
        raise UserError(f"{where or group.name}: attributes unreadable, the file is corrupt "
                        f"({first_line(err)})") from None
    except ValueError as err:
        raise UserError(f"{where or group.name}: {err} (docs/episode_format.md lists the attributes)") from None
    bad = attrs_mismatches(attrs)
    if bad:
        raise UserError(f"{where or group.name}: episode {episode.key!r}: {', '.join(bad)} differ from the episode's "
                        f"digest: the file is corrupt (check it with `workbench dataset validate`)")
    return episode


def num_samples(group: h5py.Group) -> int:
    """T of one episode: its `num_samples` attribute, else the length of `actions`."""
    if "num_samples" in group.attrs:
        return int(group.attrs["num_samples"])
    return int(group["actions"].shape[0])


def read_obs(group: h5py.Group, key: str) -> np.ndarray:
    """One observation array of an episode, e.g. "joint_pos" (T, 6) float32 rad. KeyError when absent."""
    return group["obs"][key][()]


__all__ = ["DEMO_RE", "DatasetError", "demo_names", "first_line", "natural_key", "num_samples", "open_episode_file",
           "read_attrs", "read_env_args", "read_obs", "text"]
