"""`env_args` <-> `CellConfig`, and an episode's attributes: the workbench side of the episode contract.

An episode file's `data.attrs["env_args"]` holds what every episode of a collection shares (the camera,
the physics, the renderer, the recording rate); each episode's attributes hold what is its own (bowl,
volume, bowl_xy, seed). Together they rebuild the cell an episode was recorded in
(robomimic's `create_env_from_metadata`):

    env = env_args_from_cell(cell.config, rate_hz=10.0)          # -> EpisodeStore(path, env)
    attrs = episode_attrs(cell.config, outcome, "scripted")       # -> store.put(key, obs, actions, attrs)
    config = cell_config_from_env_args(env, episode.attrs)        # the same cell, the same first frame

`learners.episodes` (numpy + h5py) keeps only the generic part (env name, format version, JSON).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, fields
from typing import Any

from learners.episodes.spec import DEFAULT_RATE_HZ, EpisodeAttrs, env_args_problems, make_env_args
from workbench.errors import UserError
from workbench.sim.camera import CameraCalibration, KinectConfig
from workbench.sim.cell import CellConfig, PhysicsConfig
from workbench.sim.outcome import ScoopOutcome


def env_args_from_cell(config: CellConfig, rate_hz: float = DEFAULT_RATE_HZ, **extra: Any) -> dict[str, Any]:
    """The env_args of a collection recorded in cells like `config`: env name, format version, the
    recording rate (Hz), the camera, physics and renderer settings. `extra` (JSON-serialisable) is merged
    in. Bowl, volume, position and seed are per-episode attributes, not env_args."""
    return make_env_args(rate_hz=rate_hz, camera=asdict(config.camera), physics=asdict(config.physics),
                         renderer=config.renderer, **extra)


def episode_attrs(config: CellConfig, outcome: ScoopOutcome, source: str, position: str | None = None,
                  **extra: Any) -> dict[str, Any]:
    """The attributes of an episode recorded in `config`'s cell (docs/episode_format.md; the store adds its
    key): bowl, volume, position, bowl_xy, seed, `source` and the scoop's outcome. `position` defaults to
    `config.position_name`; the plan dataset places the bowl by `bowl_xy` and names it by its grid cell.
    `extra` (scalars or tuples) are a collection's own attributes, e.g. the plan dataset's wrist rotation."""
    return {"bowl": config.bowl, "volume": config.volume,
            "position": config.position_name if position is None else position,
            "bowl_xy": config.resolved_bowl_xy, "seed": config.seed, "source": source,
            "success": bool(outcome.success), "grains_scooped": int(outcome.in_spoon), **extra}


def _dataclass_from(cls, values: Any, what: str):
    """`cls(**values)` with JSON lists turned back into tuples; unknown keys are an error naming them."""
    if not isinstance(values, Mapping):
        raise UserError(f"env_args {what} is {type(values).__name__}, expected an object of {cls.__name__} fields")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise UserError(f"env_args {what} has unknown fields {', '.join(unknown)}: it was written by another "
                        f"version of the workbench")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def cell_config_from_env_args(env_args: Mapping[str, Any], attrs: EpisodeAttrs) -> CellConfig:
    """The `CellConfig` an episode was recorded in: camera, physics and renderer from the file's
    `env_args` (defaults where a collection did not record them), bowl, volume, bowl_xy and seed from the
    episode's attributes. The bowl is placed by `bowl_xy` (metres), so the name of the position does not
    matter.

    Raises:
        UserError: env_args of another env or format version, or with fields this workbench does not know.
    """
    problems = env_args_problems(json.dumps(dict(env_args), sort_keys=True))
    if problems:
        raise UserError("; ".join(problems))
    kwargs: dict[str, Any] = _camera_kwargs(env_args)
    if "physics" in env_args:
        kwargs["physics"] = physics_from_env_args(env_args["physics"])
    return CellConfig(bowl=attrs.bowl, volume=attrs.volume, bowl_xy=attrs.bowl_xy, seed=attrs.seed, **kwargs)


def physics_from_env_args(values: Mapping[str, Any]) -> PhysicsConfig:
    """The recorded physics. A recording made before grain freezing has no `freeze_radius`: it ran with
    every grain dynamic, so it reads as 0 (not today's default), and a rebuilt cell gives its grains."""
    if isinstance(values, Mapping) and "freeze_radius" not in values:
        values = {**values, "freeze_radius": 0.0}
    return _dataclass_from(PhysicsConfig, values, "physics")


def _camera_kwargs(env_args: Mapping[str, Any]) -> dict[str, Any]:
    kwargs: dict[str, Any] = {}
    if "camera" in env_args:
        kwargs["camera"] = _dataclass_from(KinectConfig, env_args["camera"], "camera")
    if "renderer" in env_args:
        kwargs["renderer"] = str(env_args["renderer"])
    return kwargs


def camera_calibration_from_env_args(env_args: Mapping[str, Any]) -> CameraCalibration:
    """The calibration of the camera a collection was recorded with (the default Kinect where it recorded none)."""
    kwargs = _camera_kwargs(env_args)
    return CameraCalibration.build(kwargs.get("camera", KinectConfig()), kwargs.get("renderer", "auto"))


__all__ = ["camera_calibration_from_env_args", "cell_config_from_env_args", "env_args_from_cell",
           "physics_from_env_args"]
