"""One episode (or one run log) in the Rerun viewer: crops, joints, forces, the policy in control, the cell in 3D.

    view_episode("runs/demo/demos.h5", episode=0, out="ep.rrd")   # `workbench view ... --out ep.rrd`: a file
    view_episode("runs/demo/demos.h5", episode=0)                  # spawns the viewer

Sources: an HDF5 episode file (`demo_N`), a LeRobot dataset folder (its episode N, read through
`workbench.interop.lerobot_import`), or a run log (`workbench run --log RUN.json`: the slave's joint targets, the
policy in control at each prediction, the confidence ratio and the switches). Entities:

    cell/{slave,master,table,bowl}     the cell's URDFs (rerun's URDF loader); the arms' joints move over time
    kinect/rgb, kinect/depth           the 130x130 crops (depth in metres)
    joints/slave, joints/master        the six joint angles, rad
    force/slave, force/slave_norm      the slave wrist wrench (N, N m) and |F| (N)
    force/reflected                    the wrench reflected to the master (teleoperation)
    policy/in_control, policy/switches the policy per prediction and the hand-overs (run logs)
    episode                            the attributes, as text

Timelines: `time` (seconds since the episode's start) and `frame` (the frame or prediction index).
rerun-sdk is the optional extra `[viewer]`; without it the command says how to install it.

Versions (measured with `rerun rrd verify|print|migrate`, docs/interop.md): a file written by rerun-sdk 0.47.0
fails under 0.26.2, LeRobot 0.4.4's pin (372 errors: components renamed since); one written by 0.26.2, in LeRobot's
environment, verifies under 0.26.2 and reads under 0.47.0 (`rrd print` decodes every chunk; its `verify` wants the
footer later versions write, which `rerun rrd migrate` adds). So for LeRobot's viewer write the file in LeRobot's
environment. rerun-sdk < 0.28 has no URDF loader (`rerun.urdf`): there the recording has everything but the cell
in 3D (`URDF_SINCE`).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import UserError

VIEWER_HINT = "pip install -e '.[viewer]' (or: pip install 'rerun-sdk>=0.28')"
URDF_SINCE = "0.28"  # rerun.urdf (named transform frames): the cell's URDFs in 3D
APPLICATION_ID = "scoop_workbench"
WRENCH = ["fx", "fy", "fz", "tx", "ty", "tz"]


def require_rerun():
    try:
        import rerun as rr
    except ImportError:
        raise UserError(f"workbench view needs rerun-sdk, the optional extra [viewer]: {VIEWER_HINT}") from None
    if not hasattr(rr, "Scalars"):  # rr.Scalars / rr.SeriesLines came in 0.23
        raise UserError(f"workbench view needs rerun-sdk >= 0.23, found {getattr(rr, '__version__', 'unknown')}: "
                        f"{VIEWER_HINT}")
    return rr


def has_urdf_loader() -> bool:
    """Whether this rerun-sdk draws the cell's URDFs (>= `URDF_SINCE`; LeRobot 0.4.4 pins rerun-sdk < 0.27)."""
    try:
        from rerun.urdf import UrdfTree  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class ViewResult:
    source: str  # "episode file" | "lerobot dataset" | "run log"
    frames: int
    out: Path | None
    title: str


def _joint_names() -> list[str]:
    from workbench.sim.geometry import UR5_JOINT_NAMES

    return list(UR5_JOINT_NAMES)


class _Cell:
    """The cell's URDFs in the recording, and the arms' joint transforms."""

    def __init__(self, rec, rr, bowl: str | None, bowl_xy: tuple[float, float] | None):
        self.rec, self.rr = rec, rr
        self.joints: dict[str, list] = {}
        if not has_urdf_loader():  # an older rerun-sdk: no cell in 3D, everything else logged
            return
        from rerun.urdf import UrdfTree

        from workbench.sim.assets import asset_path
        from workbench.sim.geometry import TABLE_CENTER_XY
        from workbench.sim.layout import MASTER_BASE_XY, SLAVE_BASE_XY

        rec.log("cell", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        placements = [("slave", "ur5_slave.urdf", SLAVE_BASE_XY), ("master", "ur5_master.urdf", MASTER_BASE_XY),
                      ("table", "table.urdf", TABLE_CENTER_XY)]
        if bowl is not None:
            placements.append(("bowl", f"bowl_{bowl}.urdf", bowl_xy))
        names = [f"{n}_joint" for n in _joint_names()]
        for name, urdf, xy in placements:
            tree = UrdfTree.from_file_path(asset_path(urdf), f"cell/{name}", frame_prefix=f"{name}/",
                                           static_transform_entity_path=f"cell/{name}/tf_static")
            tree.log_to_recording(rec)
            rec.log(f"cell/{name}/mount", rr.Transform3D(translation=[float(xy[0]), float(xy[1]), 0.0],
                                                         parent_frame="tf#/cell",
                                                         child_frame=f"{name}/{tree.root_link().name}"), static=True)
            if name in ("slave", "master"):
                self.joints[name] = [tree.get_joint_by_name(n) for n in names]

    def pose(self, arm: str, q: np.ndarray) -> None:
        if arm not in self.joints:  # no cell in 3D (an older rerun-sdk)
            return
        for joint, angle in zip(self.joints[arm], np.asarray(q, dtype=float), strict=True):
            self.rec.log(f"cell/{arm}/joints/{joint.name}", joint.compute_transform(float(angle), clamp=False))


def _series(rec, rr, path: str, names: list[str]) -> None:
    rec.log(path, rr.SeriesLines(names=names), static=True)


def _log_episode(rec, rr, episode, rate_hz: float, title: str) -> int:
    attrs = episode.attrs
    obs = episode.obs
    cell = _Cell(rec, rr, attrs.bowl, attrs.bowl_xy)
    joints = _joint_names()
    _series(rec, rr, "joints/slave", joints)
    _series(rec, rr, "joints/master", joints)
    _series(rec, rr, "force/slave", WRENCH)
    _series(rec, rr, "force/slave_norm", ["|F| N"])
    if "reflected_force" in obs:
        _series(rec, rr, "force/reflected", WRENCH)
    info = {"title": title, "key": attrs.key, "source": attrs.source, "bowl": attrs.bowl, "volume": attrs.volume,
            "position": attrs.position, "bowl_xy": list(attrs.bowl_xy), "seed": attrs.seed, "success": attrs.success,
            "grains_scooped": attrs.grains_scooped, **attrs.extra}
    rec.log("episode", rr.TextDocument(json.dumps(info, indent=1, default=str), media_type="text/markdown"),
            static=True)
    T = episode.num_samples
    for i in range(T):
        rec.set_time("frame", sequence=i)
        rec.set_time("time", duration=i / rate_hz)
        rec.log("kinect/rgb", rr.Image(obs["rgb"][i]))
        rec.log("kinect/depth", rr.DepthImage(obs["depth"][i], meter=1.0))
        rec.log("joints/slave", rr.Scalars(obs["joint_pos"][i].astype(np.float64)))
        rec.log("joints/master", rr.Scalars(obs["master_joint_pos"][i].astype(np.float64)))
        rec.log("force/slave", rr.Scalars(obs["ft"][i].astype(np.float64)))
        rec.log("force/slave_norm", rr.Scalars([float(np.linalg.norm(obs["ft"][i][:3]))]))
        if "reflected_force" in obs:
            rec.log("force/reflected", rr.Scalars(obs["reflected_force"][i].astype(np.float64)))
        cell.pose("slave", obs["joint_pos"][i])
        cell.pose("master", obs["master_joint_pos"][i])
    return T


def _log_run(rec, rr, run: dict[str, Any], title: str) -> int:
    """A run log (`workbench run --log`): targets, the policy per prediction, its confidence, the switches."""
    log = run["log"]
    cell = _Cell(rec, rr, None, None)
    _series(rec, rr, "joints/slave", _joint_names())
    policies = sorted({str(e.get("source")) for e in log})
    rec.log("episode", rr.TextDocument(json.dumps({"title": title, "outcome": run.get("outcome"),
                                                   "ticks_by_policy": run.get("ticks_by_policy"),
                                                   "safety": run.get("safety")}, indent=1, default=str)),
            static=True)
    _series(rec, rr, "policy/in_control", ["policy (" + ", ".join(f"{i} {p}" for i, p in enumerate(policies)) + ")"])
    for i, entry in enumerate(log):
        rec.set_time("frame", sequence=i)
        rec.set_time("time", duration=float(entry.get("t", i)))
        target = np.asarray(entry.get("target", []), dtype=float)
        if target.shape == (6,):
            rec.log("joints/slave", rr.Scalars(target))
            cell.pose("slave", target)
        rec.log("policy/in_control", rr.Scalars([float(policies.index(str(entry.get("source"))))]))
        if entry.get("confidence_ratio") is not None:
            rec.log("policy/confidence_ratio", rr.Scalars([float(entry["confidence_ratio"])]))
    for switch in run.get("switches", []):
        rec.set_time("time", duration=float(switch.get("t", 0.0)))
        rec.log("policy/switches", rr.TextLog(f"{switch.get('from_policy')} -> {switch.get('to_policy')}: "
                                              f"{switch.get('reason', '')}", level="WARN"))
    return len(log)


def _read_episode(path: Path, episode: int):
    from learners.episodes.read import demo_names, open_episode_file, read_env_args
    from learners.episodes.spec import read_episode

    with open_episode_file(path) as f:
        names = demo_names(f["data"])
        if not 0 <= episode < len(names):
            raise UserError(f"episode {episode} is not in {path}: it has {len(names)} episodes (0..{len(names) - 1})")
        return read_episode(f["data"][names[episode]]), float(read_env_args(f["data"]).get("rate_hz", 10.0))


def _load(path: Path, episode: int):
    """What to log, read before the recording opens (so a bad episode writes no .rrd): (kind, title, payload)."""
    if path.is_dir():
        from workbench.interop.lerobot_import import import_lerobot

        with tempfile.TemporaryDirectory() as tmp:
            import_lerobot(path, Path(tmp) / "episode.h5", episodes=[episode], progress=False)
            return "lerobot dataset", f"{path.name} episode {episode}", _read_episode(Path(tmp) / "episode.h5", 0)
    if path.suffix.lower() == ".json":
        try:
            run = json.loads(path.read_text())
        except ValueError as err:
            raise UserError(f"{path} is not JSON ({err}): give a `workbench run --log` file") from None
        if not isinstance(run, dict) or not isinstance(run.get("log"), list) or not run["log"]:
            raise UserError(f"{path}: no 'log' list of predictions: give a `workbench run --log RUN.json` file")
        return "run log", path.name, run
    ep, rate = _read_episode(path, episode)
    return "episode file", f"{path.name} demo_{episode} [{ep.attrs.key}]", (ep, rate)


def view_episode(path: str | os.PathLike, episode: int = 0, out: str | os.PathLike | None = None) -> ViewResult:
    """Log episode `episode` of `path` (an .h5 file, a LeRobot dataset folder, or a run log .json) to Rerun:
    into the .rrd file `out`, or, without `out`, to a spawned viewer."""
    rr = require_rerun()
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path} does not exist: give an episode file (.h5), a LeRobot dataset folder or a run log")
    kind, title, payload = _load(path, episode)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{path.name}:{episode}")
    if out is not None:
        rec.save(str(out))
    else:
        rec.spawn()
    try:
        frames = _log_run(rec, rr, payload, title) if kind == "run log" else _log_episode(rec, rr, *payload, title)
    finally:
        rec.flush()
        if out is not None:
            rec.disconnect()
    return ViewResult(source=kind, frames=frames, out=None if out is None else Path(out), title=title)


__all__ = ["URDF_SINCE", "VIEWER_HINT", "ViewResult", "has_urdf_loader", "require_rerun", "view_episode"]
