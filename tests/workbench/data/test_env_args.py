"""env_args <-> CellConfig both ways, and a cell rebuilt from an episode file shows the recording's first frame."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from learners.episodes.read import open_episode_file, read_attrs, read_env_args, read_obs
from learners.episodes.spec import EpisodeAttrs
from learners.episodes.store import EpisodeStore
from workbench.data.env_args import cell_config_from_env_args, env_args_from_cell, episode_attrs
from workbench.sim.camera import KinectConfig
from workbench.sim.cell import CellConfig, PhysicsConfig, ScoopCell
from workbench.sim.outcome import ScoopOutcome
from workbench.teleop.bilateral import BilateralConfig, BilateralController
from workbench.teleop.scripted import ScriptedOperator
from workbench.teleop.session import record_demonstration

ATTRS = EpisodeAttrs(bowl="green", volume="low", position="s4", bowl_xy=(0.47, 0.05), seed=7, key="k",
                     source="scripted", success=False, grains_scooped=0)


def test_env_args_round_trip_through_json():
    config = CellConfig(camera=KinectConfig(eye=(0.5, 0.1, 1.5), depth_noise=False),
                        physics=PhysicsConfig(solver_iterations=20), renderer="tiny")
    env = json.loads(json.dumps(env_args_from_cell(config, rate_hz=5.0, source="test")))
    assert env["rate_hz"] == 5.0 and env["source"] == "test" and env["env_name"] == "ScoopCell"
    rebuilt = cell_config_from_env_args(env, ATTRS)
    assert rebuilt == replace(config, bowl="green", volume="low", bowl_xy=(0.47, 0.05), seed=7)


def test_episode_attrs_are_the_cells_and_the_outcomes_and_read_back_as_recorded():
    outcome = ScoopOutcome(in_spoon=31, in_bowl=120, spilled=9, total=160, success=True)
    named = episode_attrs(CellConfig(bowl="green", volume="low", position="s4", seed=7), outcome, "scripted")
    assert named == {"bowl": "green", "volume": "low", "position": "s4",
                     "bowl_xy": CellConfig(position="s4").resolved_bowl_xy, "seed": 7, "source": "scripted",
                     "success": True, "grains_scooped": 31}
    placed = CellConfig(bowl="yellow", bowl_xy=(0.47, 0.05), seed=3)  # the plan dataset's: placed, named by its cell
    attrs = episode_attrs(placed, outcome, "planner", position="grid_0_0", wrist_rotation=0.25)
    assert episode_attrs(placed, outcome, "planner")["position"] == "xy"
    read = EpisodeAttrs.from_mapping({"key": "planner/grid_0_0/rot1", **attrs})
    assert (read.position, read.bowl_xy, read.extra) == ("grid_0_0", (0.47, 0.05), {"wrist_rotation": 0.25})
    assert cell_config_from_env_args(env_args_from_cell(placed), read) == placed


def test_a_recording_from_before_grain_freezing_rebuilds_with_every_grain_dynamic():
    env = json.loads(json.dumps(env_args_from_cell(CellConfig())))
    del env["physics"]["freeze_radius"]  # as every collection recorded before the field existed
    assert cell_config_from_env_args(env, ATTRS).physics.freeze_radius == 0.0
    assert CellConfig().physics.freeze_radius > 0  # while today's cells freeze the unreachable grains


def test_env_args_of_another_env_or_version_are_refused():
    env = env_args_from_cell(CellConfig())
    with pytest.raises(ValueError, match="format_version is 99"):
        cell_config_from_env_args({**env, "format_version": 99}, ATTRS)
    with pytest.raises(ValueError, match="camera has unknown fields fov"):
        cell_config_from_env_args({**env, "camera": {**env["camera"], "fov": 60}}, ATTRS)


def test_a_cell_rebuilt_from_the_file_gives_the_recordings_first_frame(tmp_path):
    config = CellConfig(bowl="yellow", volume="low", position="s3", seed=4)
    with ScoopCell(config) as cell:
        demo = record_demonstration(cell, ScriptedOperator.for_cell(cell, 4), record_hz=10.0, max_seconds=0.05)
    path = tmp_path / "one.h5"
    store = EpisodeStore(path, env_args_from_cell(config, rate_hz=10.0))
    store.put("one", demo.obs, demo.actions, {"bowl": "yellow", "volume": "low", "position": "s3",
                                               "bowl_xy": config.resolved_bowl_xy, "seed": 4, "source": "scripted",
                                               "success": demo.outcome.success,
                                               "grains_scooped": demo.outcome.in_spoon})
    store.consolidate(remove_parts=True)
    with open_episode_file(path) as f:
        episode = f["data/demo_0"]
        rebuilt = cell_config_from_env_args(read_env_args(f["data"]), read_attrs(episode))
        first = {k: read_obs(episode, k)[0] for k in ("rgb", "depth", "joint_pos")}
    assert rebuilt.bowl_xy == config.resolved_bowl_xy and rebuilt.position_name == "xy"
    with ScoopCell(rebuilt) as cell:
        bare_q = cell.slave.get_q().astype(np.float32)
        # A session starts by syncing the slave to the master (BilateralController), which moves the settled
        # slave by ~4e-6 rad (2 pixels of the crop): do the same before comparing.
        BilateralController(cell, BilateralConfig())
        rgb, depth = cell.camera.capture()
        joint_pos = cell.slave.get_q().astype(np.float32)
    assert np.abs(bare_q - first["joint_pos"]).max() < 1e-5
    assert np.array_equal(rgb, first["rgb"])
    assert np.array_equal(depth, first["depth"])
    assert np.array_equal(joint_pos, first["joint_pos"])
