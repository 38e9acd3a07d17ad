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
    assert "(4 already there)" in capsys.readouterr().out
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
