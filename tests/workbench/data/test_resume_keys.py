"""Resumes that cannot mix runs: collect, plan-dataset and experiment paper refuse a changed input,
naming the difference; a replayed device log is recorded as `replay` once."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main
from workbench.data.collection import experiment_plan


def _tiny_episode():
    T = 2
    obs = {"rgb": np.zeros((T, 130, 130, 3), np.uint8), "depth": np.zeros((T, 130, 130), np.float32),
           "joint_pos": np.zeros((T, 6), np.float32), "master_joint_pos": np.zeros((T, 6), np.float32),
           "ft": np.zeros((T, 6), np.float32)}
    return obs, np.zeros((T, 6), np.float32)


def _store_plan(out: Path, plan) -> None:
    """Episodes under the plan's keys with the plan's attributes (arrays are placeholders: never read)."""
    from learners.episodes.store import EpisodeStore
    from workbench.data.env_args import env_args_from_cell
    from workbench.sim.cell import CellConfig

    store = EpisodeStore(out, env_args_from_cell(CellConfig(), rate_hz=10.0))
    for p in plan:
        obs, actions = _tiny_episode()
        store.put(p.key, obs, actions, {"bowl": p.bowl, "volume": p.volume, "position": p.position,
                                        "bowl_xy": CellConfig(position=p.position).resolved_bowl_xy,
                                        "seed": p.seed, "source": "scripted", "success": True, "grains_scooped": 9})
    store.consolidate()


def test_collect_refuses_a_file_collected_with_another_seed(tmp_path, capsys):
    out = tmp_path / "demos.h5"
    _store_plan(out, experiment_plan(1, base_seed=0, repetitions=1))
    base = ["collect", "--experiment", "1", "--repetitions", "1", "--out", str(out)]
    assert main(base) == 0  # the same plan: every episode is already there, nothing is recorded
    assert "nothing to record: all 4 demonstrations already there (4/4 successful)" in capsys.readouterr().out
    assert main([*base, "--seed", "5"]) == 2
    err = capsys.readouterr().err
    assert "exp1/s1/yellow/high/00" in err and "seed" in err and "--seed 0" in err
    assert len(err.strip().splitlines()) == 1


def test_collect_names_a_changed_bowl_or_position():
    from learners.episodes.spec import EpisodeAttrs
    from workbench.data.collection import check_recorded

    plan = experiment_plan(2, repetitions=1)[0]
    stored = EpisodeAttrs(bowl="green" if plan.bowl == "yellow" else "yellow", volume=plan.volume,
                          position=plan.position, bowl_xy=(0.9, 0.9), seed=plan.seed, key=plan.key,
                          source="scripted", success=True, grains_scooped=3)
    with pytest.raises(ValueError, match=r"bowl '.*' \(this collection.*bowl_xy"):
        check_recorded(plan, stored, Path("demos.h5"))


FAR = ("far", 0.35, -1.25)  # out of reach: a cell that fails


def test_plan_dataset_does_not_reuse_failed_cells_of_another_configuration(tmp_path):
    from workbench.data.plan_config import PlanDatasetConfig
    from workbench.data.plan_dataset import run_dataset

    out = tmp_path / "P.h5"
    before = PlanDatasetConfig(out=str(out), grid=1, cells=(), poses=2, rotations=1, seed=0, extra_positions=(FAR,))
    report = {"config": {**json.loads(json.dumps(before.__dict__)), "rotation_angles": before.rotation_angles()},
              "cells": {"far": {"position": "far", "status": "ik", "reason": "out of reach", "kept": 0,
                                "rejected": {"ik": 2}, "success": False, "grains_scooped": 0, "plan_seconds": 0.0,
                                "seconds": 1.0, "skipped": False}}}
    Path(str(out) + ".report.json").write_text(json.dumps(report))
    again = run_dataset(before, progress=False)  # the same settings: the failed cell is reused, no work
    assert again["cells"]["far"]["skipped"] and again["cells_failed"] == 1
    for changed, field in ((dict(seed=5), "seed: was 0, now 5"), (dict(poses=3), "poses"),
                           (dict(volume="low"), "volume"), (dict(extra_positions=(("far", 0.35, -1.2),)), "far")):
        config = PlanDatasetConfig(**{**before.__dict__, **changed})
        with pytest.raises(ValueError, match=field):
            run_dataset(config, progress=False)


def test_plan_dataset_refuses_episodes_recorded_with_another_bowl(tmp_path, capsys):
    from learners.episodes.store import EpisodeStore
    from workbench.data.plan_config import PlanDatasetConfig

    out = tmp_path / "P.h5"
    yellow = PlanDatasetConfig(out=str(out), grid=1, poses=2, rotations=1)
    (position, x, y), = yellow.tasks()
    store = EpisodeStore(out, yellow.env_args())
    obs, actions = _tiny_episode()
    store.put(yellow.episode_key(position, 0), obs, actions,
              {"bowl": "yellow", "volume": "high", "position": position, "bowl_xy": (x, y),
               "seed": yellow.cell_seed(position), "source": "planner", "success": True, "grains_scooped": 9,
               "wrist_rotation": 0.0})
    args = ["plan-dataset", "--out", str(out), "--grid", "1", "--poses", "2", "--rotations", "1", "--no-progress"]
    assert main([*args, "--bowl", "green"]) == 2  # no report (deleted, or killed before it): the episode says
    err = capsys.readouterr().err
    assert "bowl: was \"yellow\", now \"green\"" in err and yellow.episode_key(position, 0) in err
    assert main(args) == 0 and "this run: 0 images" in capsys.readouterr().out  # as recorded: reused


def test_the_same_device_log_replayed_twice_is_stored_once_as_replay(tmp_path, capsys):
    import h5py

    from learners.episodes.inspect import validate
    from workbench.teleop.devices import ReplayDevice

    log = tmp_path / "log.json"
    log.write_text(json.dumps({"device": "scripted", "wrenches": [[0, 0, -1.0, 0, 0, 0]] * 6, "buttons": [[]] * 6}))
    out = tmp_path / "demos.h5"
    args = ["teleop", "--device", "replay", "--replay", str(log), "--out", str(out), "--max-seconds", "1"]
    assert main(args) == 0
    capsys.readouterr()
    assert main(args) == 0
    assert "already recorded, skipped" in capsys.readouterr().out
    assert validate(out).ok
    with h5py.File(out) as f:
        assert len(f["data"]) == 1
        demo = f["data/demo_0"]
        assert demo.attrs["source"] == "replay"
        assert demo.attrs["key"].endswith("/log" + ReplayDevice(log).digest[:16])
    # the digest is the log's content: reformatted, the same; one command changed, another
    same = tmp_path / "same.json"
    same.write_text(json.dumps(json.loads(log.read_text()), indent=2))
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"device": "scripted", "wrenches": [[0, 0, -1.5, 0, 0, 0]] * 6, "buttons": [[]] * 6}))
    assert ReplayDevice(same).digest == ReplayDevice(log).digest != ReplayDevice(other).digest


def test_experiment_paper_refuses_a_folder_made_with_another_scale_or_seed(tmp_path):
    from dataclasses import replace

    from workbench.eval.paper import PaperReproduction, Scale

    small = Scale.named("small")
    PaperReproduction(tmp_path, small, seed=0)  # records DIR/paper.json
    PaperReproduction(tmp_path, replace(small, workers=1), seed=0)  # workers change no result: accepted
    with pytest.raises(ValueError, match="seed: was 0, now 3"):
        PaperReproduction(tmp_path, small, seed=3)
    with pytest.raises(ValueError, match="scale.lstm_iterations: was 600, now 3000"):
        PaperReproduction(tmp_path, Scale.named("paper"), seed=0)
    (tmp_path / "paper.json").unlink()  # a folder with models but no record of how they were made
    with pytest.raises(ValueError, match="older workbench"):
        PaperReproduction(tmp_path, small, seed=0)
