"""Settled barley, cached: a cell's settled state saved once and restored instead of settling again.

Settling the barley (`ScoopCell.settle`) costs 0.4-2 s of CPU a cell; restoring a saved one ~0.05 s.
Opt in per cell or per process (worker processes inherit the environment):

    ScoopCell(config, settled_cache="runs/settled")   # this folder; False: off; True: the default folder
    WORKBENCH_SETTLED_CACHE=runs/settled workbench compare ...     # every cell of the command and its workers
    WORKBENCH_SETTLED_CACHE=on   # the default folder, $XDG_CACHE_HOME/scoop_workbench/settled (~/.cache/...)
    WORKBENCH_SETTLED_CACHE=off  # (or unset, "", "0"): off, the default

OFF BY DEFAULT, because a cached cell is not the same simulation as one settled with the cache off.
PyBullet's restore (`restoreState` from a `saveBullet` file, the only way to carry a world's state to
another client or process) puts back every grain's pose and velocity and the arms' joints bit for bit, so
the grain poses, the Kinect's images and the joint readings after settling are exactly those of a cell
settled with the cache off. It cannot put back what a run of the engine leaves behind (found by decoding
the `.bullet` files of a settled world and of one restored from it; docs/benchmarks.md, 2026-12-24): the
order of the contact manifolds and broadphase pairs (which the solver follows, and which only the history
of the settle determines), each grain's world-frame inverse inertia (a round-off-level function of its
rotation, rebuilt only by a step; no PyBullet call sets it), the grains' sleep timers, and the contact
caches of a body pair with several manifolds (a grain on two of the bowl's convex slabs: restoreState
copies one into all). From the first step in which the spoon touches the barley the trajectory then
differs from a cache-off run, first in the last bits and soon visibly (other grains in the spoon), as any
round-off change does in a granular pile (benchmarks/bench_settled_cache.py measures where). Turning on
`deterministicOverlappingPairs` (sorted pairs) removes the largest part but not the inertia's.

What the cache does guarantee: with it on, a hit and a miss are the same simulation, bit for bit, in any
process. A miss settles the cell in a scratch world, writes the entry and then restores it into the cell
just as a hit does, so results never depend on whether an entry was there (or which worker wrote it).

The key (`cache_key`) holds everything that decides the settled state: bowl, volume, the bowl's exact
position, seed, every `PhysicsConfig` field, digests of every asset file under urdf/ and of this
package's source (the pour, the grains' constants, the arms' servo gains live there: an edit re-settles),
the pybullet and numpy versions and the machine architecture. The renderer and camera do not enter it
(they do not touch the physics). One file per key, `<bowl>-<volume>-<position>-s<seed>-<digest>.npz`
(~0.38 MB: the compressed `.bullet` world and the cell's own state: `sim_time`, step count, the grain
freezer's state, the wrist F/T readings of the last settling step, the pour generator's state), written
atomically (temp file + os.replace) so parallel workers may share a folder. A file that is unreadable,
truncated, for another key or fails its checksum is ignored and rewritten: the cell settles instead.
Nothing is evicted; the folder may be deleted at any time. A GUI cell (`gui=True`) always settles.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.metadata
import io
import json
import logging
import os
import platform
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.sim.assets import URDF_DIR
from workbench.sim.quiet import quiet_c_output

logger = logging.getLogger(__name__)

ENV_VAR = "WORKBENCH_SETTLED_CACHE"
FORMAT = 1  # bump when the entry's layout or the restore procedure changes
_OFF = ("", "0", "off", "false", "no")
_ON = ("1", "on", "true", "yes")


def default_dir() -> Path:
    """$XDG_CACHE_HOME/scoop_workbench/settled, or ~/.cache/scoop_workbench/settled."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "scoop_workbench" / "settled"


def resolve(setting: bool | str | os.PathLike | None) -> SettledCache | None:
    """The cache a cell uses: `setting` None reads WORKBENCH_SETTLED_CACHE; False / "off" is none;
    True / "on" the default folder; any other string or path that folder."""
    if setting is None:
        setting = os.environ.get(ENV_VAR, "")
    if setting is False:
        return None
    if setting is True:
        return SettledCache(default_dir())
    text = os.fspath(setting)
    if text.strip().lower() in _OFF:
        return None
    if text.strip().lower() in _ON:
        return SettledCache(default_dir())
    return SettledCache(Path(text).expanduser())


@functools.cache
def _assets_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(p for p in URDF_DIR.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
        h.update(path.relative_to(URDF_DIR).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


@functools.cache
def _code_digest() -> str:
    h = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def cache_key(config) -> dict:
    """Everything that decides a `CellConfig`'s settled state, as plain data."""
    x, y = config.resolved_bowl_xy
    return {
        "format": FORMAT,
        "bowl": config.bowl,
        "volume": config.volume,
        "bowl_xy": [float(x).hex(), float(y).hex()],  # exact: 0.47 and 0.4700000000000001 settle apart
        "seed": int(config.seed),
        "physics": {k: (float(v).hex() if isinstance(v, float) else v)
                    for k, v in dataclasses.asdict(config.physics).items()},
        "assets": _assets_digest(),
        "code": _code_digest(),
        "pybullet": _version("pybullet"),
        "numpy": np.__version__,
        "machine": platform.machine(),
    }


def _digest(key: dict) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


@dataclass
class SettledState:
    """A settled cell: the PyBullet world (a `.bullet` file's bytes) and the cell's own state."""

    bullet: bytes
    sim_time: float
    steps: int
    rng_state: dict
    grain_positions: np.ndarray  # (N, 3): checked after the restore
    slave_q: np.ndarray
    master_q: np.ndarray
    slave_ft: np.ndarray  # PyBullet's F/T joint reactions of the last settling step (a restore has none)
    master_ft: np.ndarray
    freezer: dict | None  # {"active", "frozen", "positions"} or None without grain freezing


def capture(cell) -> SettledState:
    """The settled state of `cell` (call right after it settled)."""
    c = cell.client
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "settled.bullet")
        with quiet_c_output():
            c.saveBullet(path)
        bullet = Path(path).read_bytes()
    f = cell.freezer
    return SettledState(
        bullet=bullet, sim_time=float(cell.sim_time), steps=int(cell._steps),
        rng_state=cell.rng.bit_generator.state, grain_positions=cell.grain_positions(),
        slave_q=cell.slave.get_q(), master_q=cell.master.get_q(),
        slave_ft=cell.slave.raw_ft(), master_ft=cell.master.raw_ft(),
        freezer=None if f is None else {"active": bool(f.active), "frozen": f.frozen.copy(),
                                        "positions": f.positions.copy()})


def restore(cell, state: SettledState) -> bool:
    """Put `state` into `cell`, a freshly built, unsettled cell of the same key. False (the world may then
    be half restored: rebuild it) when PyBullet refuses the file or the result is not the saved state."""
    if len(state.grain_positions) != len(cell.grain_ids) or (state.freezer is None) != (cell.freezer is None):
        return False
    c = cell.client
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "settled.bullet")
        Path(path).write_bytes(state.bullet)
        try:
            with quiet_c_output():
                c.restoreState(fileName=path)
        except c.error:
            return False
    if not (np.array_equal(cell.grain_positions(), state.grain_positions)
            and np.array_equal(cell.slave.get_q(), state.slave_q)
            and np.array_equal(cell.master.get_q(), state.master_q)):
        return False
    cell.sim_time = state.sim_time
    cell._steps = state.steps
    cell.rng.bit_generator.state = state.rng_state
    cell.slave.held_ft = np.array(state.slave_ft, dtype=float)
    cell.master.held_ft = np.array(state.master_ft, dtype=float)
    if cell.freezer is not None:
        cell.freezer.active = bool(state.freezer["active"])
        cell.freezer.frozen = np.array(state.freezer["frozen"], dtype=bool)
        cell.freezer.positions = np.array(state.freezer["positions"], dtype=float)
    return True


class SettledCache:
    """One folder of settled cells, one file per `cache_key`."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)

    def path(self, config) -> Path:
        key = cache_key(config)
        return self.directory / (f"{config.bowl}-{config.volume}-{config.position_name}-s{config.seed}-"
                                 f"{_digest(key)[:20]}.npz")

    def load(self, config) -> SettledState | None:
        """The entry for `config`, or None when there is none or it is unusable (said in a warning)."""
        path = self.path(config)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(z["meta"].tobytes().decode())
                bullet = z["bullet"].tobytes()
                arrays = {k: z[k] for k in z.files if k not in ("meta", "bullet")}
            if meta["key"] != cache_key(config):
                raise ValueError("the entry is for another cell or version")
            if hashlib.sha256(bullet).hexdigest() != meta["sha256"]:
                raise ValueError("the world's checksum does not match")
            freezer = None
            if meta["freezer_active"] is not None:
                freezer = {"active": meta["freezer_active"], "frozen": arrays["freezer_frozen"].astype(bool),
                           "positions": arrays["freezer_positions"].astype(float)}
            return SettledState(
                bullet=bullet, sim_time=float(meta["sim_time"]), steps=int(meta["steps"]),
                rng_state=meta["rng_state"], grain_positions=arrays["grain_positions"].astype(float),
                slave_q=arrays["slave_q"].astype(float), master_q=arrays["master_q"].astype(float),
                slave_ft=arrays["slave_ft"].astype(float), master_ft=arrays["master_ft"].astype(float),
                freezer=freezer)
        # What an unreadable entry raises (not a zip, truncated, a member or key missing, not JSON, another
        # layout): settle again. Anything else is a bug and propagates.
        except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile, zlib.error) as exc:
            logger.warning("settled cache: ignoring %s (%s: %s); settling the cell again", path,
                           type(exc).__name__, exc)
            return None

    def store(self, config, state: SettledState) -> Path | None:
        """Write the entry atomically; None (with a warning) when the folder takes no write."""
        path = self.path(config)
        meta = {"key": cache_key(config), "sha256": hashlib.sha256(state.bullet).hexdigest(),
                "sim_time": state.sim_time, "steps": state.steps, "rng_state": state.rng_state,
                "freezer_active": None if state.freezer is None else state.freezer["active"]}
        arrays = {"grain_positions": state.grain_positions, "slave_q": state.slave_q,
                  "master_q": state.master_q, "slave_ft": state.slave_ft, "master_ft": state.master_ft}
        if state.freezer is not None:
            arrays |= {"freezer_frozen": state.freezer["frozen"], "freezer_positions": state.freezer["positions"]}
        buffer = io.BytesIO()
        np.savez_compressed(buffer, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
                            bullet=np.frombuffer(state.bullet, dtype=np.uint8), **arrays)
        tmp = None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=self.directory)
            with os.fdopen(fd, "wb") as fh:
                fh.write(buffer.getvalue())
            os.chmod(tmp, 0o644)  # mkstemp's 0600 would keep a shared folder's entries from the others
            os.replace(tmp, path)
            return path
        except OSError as exc:
            logger.warning("settled cache: cannot write %s (%s); the cell is not cached", path, exc)
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
            return None


__all__ = ["ENV_VAR", "SettledCache", "SettledState", "cache_key", "capture", "default_dir", "resolve", "restore"]
