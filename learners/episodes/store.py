"""Storing finished episodes crash-safely: the one writer of episode files (docs/episode_format.md).

`EpisodeStore` writes each episode first as a small one-episode HDF5 file (a *shard*) in the sidecar
folder `<path>.parts/`, to a temporary name and then `os.replace`d, so a shard is complete or absent;
shards are named after the episode's unique `key`, so worker processes `put` into the same store
concurrently without locks. `consolidate()` (re)builds the single robomimic-layout file `<path>` (sorted by
key) the same way. A collection resumes from either: `has(key)` is true for an episode in either.
Frames are collected by `frames.FrameBuffer`; one episode's datasets are written by `writer.write_episode`.

    store = EpisodeStore("demos.h5", env_args)     # env_args: workbench.data.env_args.env_args_from_cell
    for key, plan in todo:
        if store.has(key):
            continue
        buf = FrameBuffer(rate_hz=10.0)
        ...  # buf.add(rgb, depth, joint_pos, master_joint_pos, ft) whenever buf.due(t)
        obs, actions = buf.to_episode()
        store.put(key, obs, actions, attrs)
    store.consolidate()
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import re
import secrets
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import quote, unquote

import h5py
import numpy as np

from learners.episodes.digest import USERBLOCK, check_seal, seal
from learners.episodes.errors import MissingFileError, UserError
from learners.episodes.frames import FrameBuffer
from learners.episodes.read import DatasetError, demo_names, first_line, natural_key, open_episode_file, text
from learners.episodes.spec import (
    Episode,
    EpisodeAttrs,
    actions_from_joint_pos,
    array_problems,
    env_args_json,
    env_args_problems,
    normalize_env_args,
    read_episode,
    show,
    trajectory_problems,
)
from learners.episodes.writer import GZIP_LEVEL, write_episode

_SHARD_SUFFIX = ".h5"
_TMP_RE = re.compile(r"\.(?P<pid>\d+)\.[0-9a-f]+\.tmp$")  # .<shard name>.<pid>.<token>.tmp
_CONSOLIDATE_TMP_RE = re.compile(r"\.(?P<pid>\d+)\.tmp$")  # <path name>.<pid>.tmp
_MAX_KEY_FILENAME = 200


def _fsync_file(path: Path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every platform can fsync a directory
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (a temporary file's writer that may still be writing)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _open_episode_file(path: Path) -> h5py.File:
    """Open an episode file read-only (`read.open_episode_file`) or raise a one-line UserError; need env_args."""
    try:
        f = open_episode_file(path)
    except DatasetError as err:
        raise UserError(str(err)) from None
    if "env_args" not in f["data"].attrs:
        f.close()
        raise UserError(f"{path} is an HDF5 file but not an episode file (no /data group with env_args): move it "
                         f"away or pick another path")
    return f


class EpisodeStore:
    """Crash-safe, resumable storage of episodes for one episode file.

    Args:
        path: the consolidated episode file, e.g. "demos.h5". Its parent folder must exist. Shards go to
            the sibling folder `<path>.parts/`.
        env_args: the collection's settings (JSON-serialisable; see `spec.make_env_args` and, for a cell,
            `workbench.data.env_args.env_args_from_cell`), stored as `data.attrs["env_args"]`. None: take
            them from an existing `<path>` or shard (needed before `put` or `consolidate`).

    Raises:
        FileNotFoundError: the parent folder does not exist.
        ValueError: `<path>` exists and is not a readable episode file, or it was recorded with other
            env_args.
    """

    def __init__(self, path: str | os.PathLike, env_args: Mapping[str, Any] | None = None):
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise MissingFileError(f"the folder {self.path.parent} for episode file {self.path.name} does not "
                                    f"exist: create it first")
        if self.path.is_dir():
            raise UserError(f"{self.path} is a folder: give the path of an .h5 episode file")
        self.parts_dir = self.path.with_name(self.path.name + ".parts")
        self._env_json = env_args_json(env_args) if env_args is not None else None
        self._consolidated: dict[str, tuple[str, EpisodeAttrs]] = {}  # key -> (demo name, attrs)
        self._stamp: tuple[int, int, int] | None = None  # (inode, mtime ns, size) the index was read from
        self._refresh()

    def _refresh(self) -> None:
        """Re-read the consolidated file's index when it was replaced (e.g. another process consolidated)."""
        try:
            st = self.path.stat()
        except FileNotFoundError:
            self._consolidated, self._stamp = {}, None
            return
        stamp = (st.st_ino, st.st_mtime_ns, st.st_size)
        if stamp != self._stamp:
            self._load_consolidated_index()
            self._stamp = stamp

    # --- reading -----------------------------------------------------------------------------------
    def _load_consolidated_index(self) -> None:
        with _open_episode_file(self.path) as f:
            env_text = text(f["data"].attrs["env_args"])
            problems = env_args_problems(env_text)
            if problems:
                raise UserError(f"{self.path}: {'; '.join(problems)}")
            existing = env_args_json(json.loads(env_text))  # normalized: files from before robomimic's keys match
            if self._env_json is None:
                self._env_json = existing
            elif existing != self._env_json:
                raise UserError(f"{self.path} was recorded with other env_args ({existing}); this collection has "
                                 f"{self._env_json}: write to another path")
            index = {}
            for name in demo_names(f["data"]):
                try:
                    attrs = EpisodeAttrs.from_mapping(f["data"][name].attrs)
                except (ValueError, OSError, KeyError) as err:
                    raise UserError(f"{self.path}: {name} has bad attributes ({err}); it was not written by "
                                     f"learners.episodes.store, so it cannot be resumed into") from None
                if attrs.key in index:
                    raise UserError(f"{self.path}: {name} and {index[attrs.key][0]} share the key {attrs.key!r}")
                index[attrs.key] = (name, attrs)
        self._consolidated = index

    @property
    def env_args(self) -> dict[str, Any] | None:
        """The collection's env_args (None when not given and nothing is stored yet)."""
        if self._env_json is None:
            self._env_json = self._env_from_shards()
        return None if self._env_json is None else json.loads(self._env_json)

    def _env_from_shards(self) -> str | None:
        for key in self._shard_keys():
            with contextlib.suppress(OSError, ValueError), h5py.File(self.shard_path(key), "r") as f:
                return env_args_json(json.loads(f["data"].attrs["env_args"]))
        return None

    def shard_path(self, key: str) -> Path:
        """Where the shard of episode `key` lives: `<path>.parts/<quoted key>.h5`."""
        if not isinstance(key, str) or not key or key.strip() != key:
            raise ValueError(f"episode key {key!r} must be a non-empty string without leading/trailing spaces")
        name = quote(key, safe="-_.,=+@")
        if len(name) > _MAX_KEY_FILENAME:
            raise ValueError(f"episode key {key[:40]!r}... is too long for a file name: keep it under ~"
                             f"{_MAX_KEY_FILENAME // 3} characters")
        if name.startswith("."):
            name = "%2E" + name[1:]
        return self.parts_dir / (name + _SHARD_SUFFIX)

    def _shard_keys(self) -> list[str]:
        if not self.parts_dir.is_dir():
            return []
        return [unquote(p.name[: -len(_SHARD_SUFFIX)]) for p in self.parts_dir.iterdir()
                if p.name.endswith(_SHARD_SUFFIX) and not p.name.startswith(".")]

    def keys(self) -> list[str]:
        """Every recorded episode key (shards and the consolidated file), sorted as `consolidate` orders
        them. Re-reads the parts folder, so it sees other workers' puts."""
        self._refresh()
        return sorted(set(self._shard_keys()) | set(self._consolidated), key=natural_key)

    def __len__(self) -> int:
        return len(self.keys())
    def __contains__(self, key: str) -> bool:
        return self.has(key)

    def has(self, key: str) -> bool:
        """True when episode `key` is recorded (as a shard or in the consolidated file)."""
        if self.shard_path(key).exists():
            return True
        self._refresh()
        return key in self._consolidated

    def get(self, key: str) -> Episode:
        """Read episode `key` back (from its shard, else from the consolidated file). KeyError if absent."""
        shard = self.shard_path(key)
        if shard.exists():
            with h5py.File(shard, "r") as f:
                return read_episode(f["data/demo_0"])
        self._refresh()
        if key in self._consolidated:
            with h5py.File(self.path, "r") as f:
                return read_episode(f["data"][self._consolidated[key][0]])
        raise KeyError(f"episode {key!r} is not in {self.path} or {self.parts_dir}")

    def stored_attrs(self, key: str) -> EpisodeAttrs | None:
        """The attributes episode `key` was recorded with (None if absent), without reading its arrays."""
        shard = self.shard_path(key)
        if shard.exists():
            try:
                with h5py.File(shard, "r") as f:
                    return EpisodeAttrs.from_mapping(f["data/demo_0"].attrs)
            except (OSError, KeyError) as err:
                raise UserError(f"shard {shard} of episode {key!r} cannot be read ({first_line(err)}): "
                                 f"delete it to record that episode again") from None
        self._refresh()
        if key in self._consolidated:
            return self._consolidated[key][1]
        return None

    # --- writing -----------------------------------------------------------------------------------
    def put(self, key: str, obs: Mapping[str, np.ndarray], actions: np.ndarray,
            attrs: Mapping[str, Any] | EpisodeAttrs, trajectory: Mapping[str, np.ndarray] | None = None) -> bool:
        """Store one finished episode as its own shard, atomically.

        Args:
            key: the episode's unique name in the collection plan, e.g. "exp2/s3/yellow/high/03".
            obs: the documented observation arrays (see `FrameBuffer.to_episode`).
            actions: (T,6) float32 radians.
            attrs: the episode attributes (`EpisodeAttrs` or a dict of its fields; `key` may be left
                out, `num_samples` is set here).
            trajectory: optional planner trajectory {t (K,), q, qd, qdd (K,6)} in s, rad, rad/s, rad/s².
        Returns:
            True when written; False when `key` was already recorded with the same attributes (a resumed
            collection re-running a finished episode: nothing is written).
        Raises:
            ValueError: bad arrays or attributes (naming the field), or `key` already recorded with
                different attributes.
        """
        if self._env_json is None:
            raise ValueError("this store has no env_args yet: pass env_args to EpisodeStore(...)")
        if not isinstance(attrs, EpisodeAttrs):
            attrs = EpisodeAttrs.from_mapping({"key": key, **attrs})
        if attrs.key != key:
            raise ValueError(f"attrs['key'] is {attrs.key!r} but the episode is put as {key!r}")
        problems = array_problems(obs, None if actions is None else np.asarray(actions))
        if trajectory is not None:
            problems += trajectory_problems({k: np.asarray(v) for k, v in trajectory.items()})
        if problems:
            raise ValueError(f"episode {key!r}: " + "; ".join(problems))
        stored = self.stored_attrs(key)
        if stored is not None:
            if stored == attrs:
                return False
            diff = [f"{n}: stored {show(getattr(stored, n))}, new {show(getattr(attrs, n))}" for n in
                    ("bowl", "volume", "position", "bowl_xy", "seed", "source", "success", "grains_scooped", "extra")
                    if getattr(stored, n) != getattr(attrs, n)]
            raise UserError(f"episode key {key!r} is already recorded with different attributes ({'; '.join(diff)}):"
                             f" keys must be unique in a collection plan")
        final = self.shard_path(key)
        self.parts_dir.mkdir(exist_ok=True)
        tmp = self.parts_dir / f".{final.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
        try:
            with h5py.File(tmp, "w", userblock_size=USERBLOCK) as f:
                data = f.create_group("data")
                write_episode(data.create_group("demo_0"), obs, np.asarray(actions), attrs, trajectory)
                data.attrs["total"] = np.int64(np.asarray(actions).shape[0])
                data.attrs["env_args"] = self._env_json
            seal(tmp)  # the whole file's SHA-256 in its user block (learners.episodes.digest)
            _fsync_file(tmp)
            os.replace(tmp, final)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        _fsync_dir(self.parts_dir)
        return True

    def remove_stale_temporaries(self) -> list[Path]:
        """Delete temporary files left by writers that died (their process no longer exists): shard
        temporaries in the parts folder and consolidation temporaries `<path>.<pid>.tmp`. Returns the
        deleted paths. Temporaries of live writers are left alone."""
        candidates = [p for p in self.parts_dir.iterdir() if p.name.startswith(".")] if self.parts_dir.is_dir() else []
        candidates += list(self.path.parent.glob(f"{glob.escape(self.path.name)}.*.tmp"))
        removed = []
        for p in candidates:
            m = _TMP_RE.search(p.name) or _CONSOLIDATE_TMP_RE.search(p.name)
            if m and not pid_alive(int(m["pid"])):
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
        return removed

    def consolidate(self, remove_parts: bool = False) -> int:
        """(Re)build `<path>` from the consolidated file's episodes and every shard, atomically.

        Episodes are `demo_0..demo_{N-1}` sorted by key (digit runs as numbers: "s2" < "s10"); a key in
        both a shard and the old file is taken from the shard. `data.attrs["total"]` is the sum of
        `num_samples`; `env_args` is this store's. Optional `/mask/*` lists of the old file are carried
        over with the new demo names. Stale temporaries of dead writers are deleted.

        Args:
            remove_parts: delete the shards that went into the file (and the parts folder when it is left
                empty). Kept by default: they let a later run resume even if `<path>` is lost.
        Returns:
            The number of episodes in `<path>`.
        Raises:
            ValueError: nothing recorded yet, a shard that cannot be read (naming it), or a shard recorded
                with other env_args.
        """
        if self.env_args is None:
            raise UserError(f"nothing to consolidate: {self.path} and {self.parts_dir} hold no episodes")
        self.remove_stale_temporaries()
        self._refresh()
        shard_keys = self._shard_keys()
        keys = sorted(set(shard_keys) | set(self._consolidated), key=natural_key)
        if not keys:
            raise UserError(f"nothing to consolidate: {self.path} and {self.parts_dir} hold no episodes")
        shard_set = set(shard_keys)
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        old = h5py.File(self.path, "r") if self._consolidated else None
        try:
            total = 0
            new_names: dict[str, str] = {}  # old demo name -> new demo name
            with h5py.File(tmp, "w", userblock_size=USERBLOCK) as out:
                data = out.create_group("data")
                for i, key in enumerate(keys):
                    name = f"demo_{i}"
                    if key in shard_set:
                        self._copy_shard(key, data, name)
                    else:
                        old.copy(old["data"][self._consolidated[key][0]], data, name=name)
                    if key in self._consolidated:
                        new_names[self._consolidated[key][0]] = name
                    total += int(data[name].attrs["num_samples"])
                data.attrs["total"] = np.int64(total)
                data.attrs["env_args"] = self._env_json
                if old is not None and "mask" in old:
                    for mask_name, names in old["mask"].items():
                        listed = [str(text(n)) for n in names[()]]
                        kept = [new_names[n] for n in listed if n in new_names]
                        out.create_dataset(f"mask/{mask_name}", data=np.array(kept, dtype="S"))
            seal(tmp)
            _fsync_file(tmp)
            os.replace(tmp, self.path)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        finally:
            if old is not None:
                old.close()
        _fsync_dir(self.path.parent)
        self._refresh()
        if remove_parts:
            for key in shard_keys:
                with contextlib.suppress(FileNotFoundError):
                    self.shard_path(key).unlink()
            with contextlib.suppress(OSError):
                self.parts_dir.rmdir()  # only when empty: a live writer's new shard keeps it
        return len(keys)

    def _copy_shard(self, key: str, data: h5py.Group, name: str) -> None:
        shard = self.shard_path(key)
        if check_seal(shard) not in (None, "unsealed"):  # never seal a damaged shard into the new file
            raise UserError(f"shard {shard} of episode {key!r} is damaged: delete it to record that episode again")
        try:
            with h5py.File(shard, "r") as f:
                env = f["data"].attrs["env_args"]
                if env_args_json(json.loads(env)) != self._env_json:
                    raise UserError(f"shard {shard} was recorded with other env_args ({env}): move it away")
                f.copy(f["data/demo_0"], data, name=name)
        except (OSError, KeyError) as err:
            raise UserError(f"shard {shard} of episode {key!r} cannot be read ({first_line(err)}): "
                             f"delete it to record that episode again") from None


# Re-exported (FrameBuffer, write_episode, ...): `learners.episodes.store` is the one import a recorder needs.
__all__ = ["GZIP_LEVEL", "EpisodeStore", "FrameBuffer", "actions_from_joint_pos", "normalize_env_args",
           "write_episode"]
