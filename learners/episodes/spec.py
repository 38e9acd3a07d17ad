"""The episode format in code: names, dtypes, shapes and attribute values of docs/episode_format.md.

One place that both the writer (`learners.episodes.store`) and the checker (`learners.episodes.inspect`)
read, so the two cannot drift apart. Plain numpy and h5py; no PyBullet.

    attrs = EpisodeAttrs(bowl="green", volume="low", position="s4", bowl_xy=(0.47, 0.052), seed=3,
                         key="exp2/s4/green/low/03", source="scripted", success=True, grains_scooped=41)
    problems = array_problems(obs, actions)     # [] when every field has its documented dtype/shape
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

FORMAT_VERSION = 1
ROBOMIMIC_GYM_TYPE = 2  # robomimic.envs.env_base.EnvType.GYM_TYPE (1: robosuite, 2: gym, 3: iGibson MoMaRT)
# The cell's vocabulary, owned here because episodes are validated without the simulator.
BOWL_NAMES = ("yellow", "green")
VOLUMES = ("high", "low")
ENV_NAME = "ScoopCell"
DEFAULT_RATE_HZ = 10.0
CROP_SIZE = 130
DOF = 6

# replay: a device log played back; generated: a recorded scoop moved to another bowl and executed
# (`workbench generate`)
SOURCES = ("teleop", "scripted", "planner", "replay", "generated")
POSITION_RE = re.compile(r"^(s[1-7]|grid(\d+x\d+)?_\d+_\d+|xy)$")  # gridNxN_I_J: a cell of an N x N grid

# name -> (dtype, per-frame shape); every array has a leading T axis.
OBS_SPEC: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "rgb": (np.dtype(np.uint8), (CROP_SIZE, CROP_SIZE, 3)),
    "depth": (np.dtype(np.float32), (CROP_SIZE, CROP_SIZE)),
    "joint_pos": (np.dtype(np.float32), (DOF,)),
    "master_joint_pos": (np.dtype(np.float32), (DOF,)),
    "ft": (np.dtype(np.float32), (DOF,)),
}
# Optional observations: checked when present. `reflected_force`: the wrench fed back to the master
# (N, N m, world frame), recorded by teleoperation.
OPTIONAL_OBS_SPEC: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "reflected_force": (np.dtype(np.float32), (DOF,)),
}
ACTIONS_SPEC: tuple[np.dtype, tuple[int, ...]] = (np.dtype(np.float32), (DOF,))
IMAGE_KEYS = ("rgb", "depth")
# Optional planner trajectory: name -> per-sample shape; float64 (seconds, rad, rad/s, rad/s^2).
TRAJECTORY_SPEC: dict[str, tuple[int, ...]] = {"t": (), "q": (DOF,), "qd": (DOF,), "qdd": (DOF,)}


def _text(value: Any) -> Any:
    """h5py may hand back bytes for strings written by other tools."""
    return value.decode("utf-8") if isinstance(value, bytes) else value


def show(value: Any) -> str:
    """repr() for messages, without numpy 2's "np.int64(7)" wrapping."""
    if isinstance(value, np.generic):
        value = value.item()
    elif isinstance(value, np.ndarray):
        value = value.tolist()
    return repr(value)


def _plain(value: Any) -> Any:
    """numpy scalars -> Python scalars, 1-D arrays -> tuples (comparable, hashable)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return tuple(value.tolist())
    return value


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def attr_problems(attrs: Mapping[str, Any]) -> list[str]:
    """What is wrong with one episode's attributes (empty list: nothing). `num_samples` is not checked
    here (it depends on the arrays); every other documented attribute must be present and valid."""
    problems = []
    get = {k: _text(v) for k, v in attrs.items()}
    missing = [name for name in ATTR_NAMES if name not in get]
    problems += [f"attribute {name!r} is missing" for name in missing]
    checks = {
        "bowl": (lambda v: v in BOWL_NAMES, f"one of {', '.join(BOWL_NAMES)}"),
        "volume": (lambda v: v in VOLUMES, f"one of {', '.join(VOLUMES)}"),
        "position": (lambda v: isinstance(v, str) and bool(POSITION_RE.match(v)), "'s1'..'s7', 'grid_I_J' or 'xy'"),
        "bowl_xy": (lambda v: np.shape(v) == (2,) and np.issubdtype(np.asarray(v).dtype, np.number)
                    and bool(np.isfinite(np.asarray(v, dtype=float)).all()), "2 finite numbers (metres)"),
        "seed": (_is_int, "an integer"),
        "key": (lambda v: isinstance(v, str) and v.strip() == v and v != "", "a non-empty string"),
        "source": (lambda v: v in SOURCES, f"one of {', '.join(SOURCES)}"),
        "success": (lambda v: isinstance(v, (bool, np.bool_)), "a bool"),
        "grains_scooped": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    }
    for name, (ok, expected) in checks.items():
        if name in get:
            value = get[name]
            try:
                good = ok(value)
            except (TypeError, ValueError):
                good = False
            if not good:
                problems.append(f"attribute {name!r} is {show(value)}: expected {expected}")
    return problems


@dataclass(frozen=True)
class EpisodeAttrs:
    """The documented attributes of one episode (all but `num_samples`, which the writer sets).

    Args:
        bowl: "yellow" | "green".
        volume: "high" | "low".
        position: "s1".."s7", "grid_I_J", or "xy" for a free placement.
        bowl_xy: bowl centre on the table, metres, world frame.
        seed: the cell / operator seed.
        key: the episode's unique name in its collection plan, e.g. "exp2/s3/yellow/high/03".
        source: "teleop" | "scripted" | "planner" | "replay" (a recorded device log played back) | "generated"
            (a recorded scoop moved to another bowl and executed, ``extra["from_episode"]`` naming it).
        success: the scoop outcome (workbench.sim.outcome).
        grains_scooped: grains resting in the spoon after lift-and-hold.
    """

    bowl: str
    volume: str
    position: str
    bowl_xy: tuple[float, float]
    seed: int
    key: str
    source: str
    success: bool
    grains_scooped: int
    extra: dict[str, Any] = field(default_factory=dict, compare=True)

    def __post_init__(self):
        problems = attr_problems({name: getattr(self, name) for name in ATTR_NAMES})
        if problems:
            raise ValueError(f"episode {self.key!r}: " + "; ".join(problems))
        object.__setattr__(self, "bowl_xy", (float(self.bowl_xy[0]), float(self.bowl_xy[1])))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "success", bool(self.success))
        object.__setattr__(self, "grains_scooped", int(self.grains_scooped))
        object.__setattr__(self, "extra", {str(k): _plain(v) for k, v in self.extra.items()})
        for name, value in self.extra.items():
            if name in _RESERVED:
                raise ValueError(f"extra attribute {name!r} is reserved by the episode format")
            if not isinstance(value, (str, int, float, bool, tuple)):
                raise ValueError(f"extra attribute {name!r} is {type(value).__name__}: use str, int, float, bool "
                                 f"or a tuple of them")

    @classmethod
    def from_mapping(cls, attrs: Mapping[str, Any]) -> EpisodeAttrs:
        """From a dict or an h5py AttributeManager. Unknown scalar attributes go to `extra`;
        `num_samples` and the integrity `digest` are ignored. Raises ValueError listing every problem."""
        values = {k: _text(v) for k, v in attrs.items() if k not in ("num_samples", "digest")}
        problems = attr_problems(values)
        if problems:
            raise ValueError(f"episode {values.get('key', '?')!r}: " + "; ".join(problems))
        names = set(ATTR_NAMES)
        extra = {k: _plain(v) for k, v in values.items() if k not in names}
        return cls(**{k: values[k] for k in names}, extra=extra)

    def to_hdf5(self) -> dict[str, Any]:
        """Attribute values with the documented HDF5 types (bowl_xy float64(2), ints int64, bool)."""
        out: dict[str, Any] = dict(self.extra)
        out.update(bowl=self.bowl, volume=self.volume, position=self.position,
                   bowl_xy=np.asarray(self.bowl_xy, dtype=np.float64), seed=np.int64(self.seed), key=self.key,
                   source=self.source, success=np.bool_(self.success), grains_scooped=np.int64(self.grains_scooped))
        return out


ATTR_NAMES = tuple(f.name for f in fields(EpisodeAttrs) if f.name != "extra")
_RESERVED = set(ATTR_NAMES) | {"num_samples", "digest"}  # digest: learners.episodes.digest


def array_problems(obs: Mapping[str, Any], actions: Any, check_values: bool = True) -> list[str]:
    """What is wrong with one episode's arrays: missing/extra keys, dtypes, shapes, a T that differs
    between fields, non-finite values, negative depth. Works on numpy arrays and on h5py datasets
    (with `check_values=False` only the metadata is read)."""
    problems = []
    lengths = {}
    for name, (dtype, shape) in {**OBS_SPEC, **OPTIONAL_OBS_SPEC}.items():
        if name not in obs:
            if name in OBS_SPEC:
                problems.append(f"obs/{name}: missing")
            continue
        arr = obs[name]
        if arr.dtype != dtype:
            problems.append(f"obs/{name}: dtype {arr.dtype}, expected {dtype}")
        if len(arr.shape) != 1 + len(shape) or tuple(arr.shape[1:]) != shape:
            problems.append(f"obs/{name}: shape {tuple(arr.shape)}, expected (T, {', '.join(map(str, shape))})")
        elif arr.shape[0] > 0:
            lengths[f"obs/{name}"] = arr.shape[0]
    problems += [f"obs/{name}: not a documented observation" for name in obs
                 if name not in OBS_SPEC and name not in OPTIONAL_OBS_SPEC]
    if actions is None:
        problems.append("actions: missing")
    else:
        dtype, shape = ACTIONS_SPEC
        if actions.dtype != dtype:
            problems.append(f"actions: dtype {actions.dtype}, expected {dtype}")
        if tuple(actions.shape[1:]) != shape or len(actions.shape) != 2:
            problems.append(f"actions: shape {tuple(actions.shape)}, expected (T, {DOF})")
        else:
            lengths["actions"] = actions.shape[0]
    if not lengths and not problems:
        problems.append("obs: no frames (T = 0)")
    if len(set(lengths.values())) > 1:
        problems.append("T differs between fields: " + ", ".join(f"{k} {v}" for k, v in lengths.items()))
    if check_values and not problems:
        for name in ("depth", "joint_pos", "master_joint_pos", "ft"):
            values = np.asarray(obs[name])
            if not np.isfinite(values).all():
                bad = int(np.argwhere(~np.isfinite(values))[0][0])
                problems.append(f"obs/{name}: non-finite value at frame {bad}")
        depth = np.asarray(obs["depth"])
        if (depth < 0).any():
            problems.append(f"obs/depth: negative depth at frame {int(np.argwhere(depth < 0)[0][0])}")
        if not np.isfinite(np.asarray(actions)).all():
            problems.append("actions: non-finite value")
    return problems


def trajectory_problems(trajectory: Mapping[str, Any]) -> list[str]:
    """What is wrong with an optional planner trajectory {t (K,), q, qd, qdd (K,6)}."""
    problems = []
    lengths = set()
    for name, shape in TRAJECTORY_SPEC.items():
        if name not in trajectory:
            problems.append(f"trajectory/{name}: missing")
            continue
        arr = trajectory[name]
        if tuple(arr.shape[1:]) != shape or len(arr.shape) != 1 + len(shape):
            problems.append(f"trajectory/{name}: shape {tuple(arr.shape)}, expected (K{', 6' if shape else ''})")
            continue
        if not np.issubdtype(arr.dtype, np.floating):
            problems.append(f"trajectory/{name}: dtype {arr.dtype}, expected float64")
        elif not np.isfinite(np.asarray(arr)).all():
            problems.append(f"trajectory/{name}: non-finite value")
        lengths.add(arr.shape[0])
    if len(lengths) > 1:
        problems.append(f"trajectory: K differs between t, q, qd, qdd ({sorted(lengths)})")
    return problems


def env_args_problems(text: Any) -> list[str]:
    """What is wrong with `data.attrs["env_args"]`: it must be JSON of an object with this env name and
    a supported format version."""
    text = _text(text)
    if not isinstance(text, str):
        return [f"data.attrs['env_args'] is {type(text).__name__}, expected a JSON string"]
    try:
        env = json.loads(text)
    except json.JSONDecodeError as err:
        return [f"data.attrs['env_args'] is not JSON ({err})"]
    if not isinstance(env, dict):
        return ["data.attrs['env_args'] is not a JSON object"]
    problems = []
    if env.get("env_name") != ENV_NAME:
        problems.append(f"env_args env_name is {env.get('env_name')!r}, expected {ENV_NAME!r}")
    if env.get("format_version") != FORMAT_VERSION:
        problems.append(f"env_args format_version is {env.get('format_version')!r}, expected {FORMAT_VERSION}")
    return problems


def normalize_env_args(env_args: Mapping[str, Any]) -> dict[str, Any]:
    """A copy with `env_name`, `format_version` and robomimic's `type` and `env_kwargs` filled in; ValueError when
    it is not JSON-serialisable or names another env / format.

    robomimic reads a dataset's env_args as its env_meta: `FileUtils.get_env_metadata_from_dataset` looks into
    `env_kwargs`, `EnvUtils.get_env_type` reads `type` (`ROBOMIMIC_GYM_TYPE`: this is a Gymnasium environment);
    with both, robomimic-style tools read our files' metadata. Filled in from the rest, so files written before
    them compare equal once normalized."""
    env = dict(env_args)
    env.setdefault("env_name", ENV_NAME)
    env.setdefault("format_version", FORMAT_VERSION)
    env.setdefault("type", ROBOMIMIC_GYM_TYPE)
    env.setdefault("env_kwargs", {"renderer": env["renderer"]} if "renderer" in env else {})
    try:
        text = json.dumps(env, sort_keys=True)
    except (TypeError, ValueError) as err:
        raise ValueError(f"env_args must be JSON-serialisable: {err}") from None
    problems = env_args_problems(text)
    if problems:
        raise ValueError("; ".join(problems))
    return json.loads(text)


def env_args_json(env_args: Mapping[str, Any]) -> str:
    """Canonical JSON (sorted keys), so equal env_args compare equal as text."""
    return json.dumps(normalize_env_args(env_args), sort_keys=True)


def make_env_args(rate_hz: float = DEFAULT_RATE_HZ, **extra: Any) -> dict[str, Any]:
    """The env_args of a collection: env name, format version, recording rate (Hz), and `extra` merged in
    (JSON-serialisable). The cell's settings (camera, physics, renderer) come from the workbench side:
    `workbench.data.env_args.env_args_from_cell`."""
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0 (got {rate_hz})")
    env: dict[str, Any] = {"env_name": ENV_NAME, "format_version": FORMAT_VERSION, "rate_hz": float(rate_hz)}
    env.update(extra)
    return normalize_env_args(env)


def actions_from_joint_pos(joint_pos: np.ndarray) -> np.ndarray:
    """The documented actions of an episode: actions[t] = joint_pos[t+1], the last repeating the last pose.

    Args:
        joint_pos: (T, 6) slave joint angles, radians.
    Returns:
        (T, 6) float32 radians.
    """
    joint_pos = np.asarray(joint_pos, dtype=np.float32)
    return np.concatenate([joint_pos[1:], joint_pos[-1:]], axis=0)


@dataclass
class Episode:
    """One episode read back into memory.

    Attributes:
        obs: rgb (T,130,130,3) uint8, depth (T,130,130) float32 m, joint_pos / master_joint_pos (T,6)
            float32 rad, ft (T,6) float32 N and N·m.
        actions: (T,6) float32 rad.
        attrs: the episode attributes.
        trajectory: None, or t (K,) s, q (K,6) rad, qd (K,6) rad/s, qdd (K,6) rad/s².
    """

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    attrs: EpisodeAttrs
    trajectory: dict[str, np.ndarray] | None = None

    @property
    def num_samples(self) -> int:
        return int(self.actions.shape[0])


def read_episode(group) -> Episode:
    """Read an h5py group laid out as `data/demo_N` into memory (no validation beyond the attrs). An episode
    with a `digest` attribute is checked against it: ValueError names the fields that differ."""
    from learners.episodes.digest import DIGEST_ATTR, array_digest, attrs_digests, decode, mismatches

    obs = {name: group["obs"][name][()] for name in group["obs"]}
    trajectory = None
    if "trajectory" in group:
        trajectory = {name: group["trajectory"][name][()] for name in group["trajectory"]}
    attrs = {k: group.attrs[k] for k in group.attrs}
    episode = Episode(obs=obs, actions=group["actions"][()], attrs=EpisodeAttrs.from_mapping(attrs),
                      trajectory=trajectory)
    if DIGEST_ATTR in attrs:
        arrays = {**{f"obs/{k}": v for k, v in obs.items()}, "actions": episode.actions,
                  **{f"trajectory/{k}": v for k, v in (trajectory or {}).items()}}
        computed = {**attrs_digests(attrs), **{k: array_digest(v) for k, v in arrays.items()}}
        bad = mismatches(decode(attrs[DIGEST_ATTR]), computed)
        if bad:
            raise ValueError(f"episode {episode.attrs.key!r}: {', '.join(bad)} differ{'s' * (len(bad) == 1)} from "
                             f"the episode's digest: the file is corrupt")
    return episode


__all__ = [
    "ACTIONS_SPEC", "ATTR_NAMES", "CROP_SIZE", "DEFAULT_RATE_HZ", "DOF", "ENV_NAME", "FORMAT_VERSION", "IMAGE_KEYS",
    "OBS_SPEC", "OPTIONAL_OBS_SPEC", "SOURCES", "TRAJECTORY_SPEC", "Episode", "EpisodeAttrs", "actions_from_joint_pos",
    "array_problems",
    "attr_problems",
    "env_args_json", "env_args_problems", "make_env_args", "normalize_env_args", "read_episode", "show",
    "trajectory_problems",
]
