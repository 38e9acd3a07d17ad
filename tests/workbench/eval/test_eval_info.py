"""eval_info: lerobot-eval's fields (n_episodes, pc_success, per-episode rows, eval_s) plus seeds and Wilson."""

from __future__ import annotations

import json

import pytest

from workbench.eval.eval_info import eval_info, write_eval_info


def _rows():
    rows = []
    for policy, wins in (("learned", [1, 0, 1, 1]), ("planner", [1, 1, 1, 1])):
        for i, won in enumerate(wins):
            rows.append({"policy": policy, "position": f"s{1 + i % 2}", "trial": i // 2, "seed": 1000 * (i // 2) + i,
                         "success": bool(won), "grains": 10 * won, "duration": 12.0, "real_time_factor": 0.5})
    return rows


def test_eval_info_has_lerobot_evals_fields_with_seeds_and_wilson_intervals(tmp_path):
    info = eval_info(_rows(), eval_s=30.0)
    overall = info["overall"]
    assert overall["n_episodes"] == 8 and overall["pc_success"] == pytest.approx(87.5)
    assert overall["seeds"] == [0, 1, 1002, 1003]
    lo, hi = overall["pc_success_wilson95"]
    assert lo == pytest.approx(52.9, abs=0.1) and hi == pytest.approx(97.8, abs=0.1)
    assert overall["eval_s"] == 30.0 and overall["eval_ep_s"] == pytest.approx(3.75)
    assert overall["episodes_wall_s"] == pytest.approx(8 * 24.0)
    assert info["per_group"]["learned"]["pc_success"] == 75.0 and info["per_group"]["planner"]["n_episodes"] == 4
    assert info["per_group"]["planner"]["pc_success_wilson95"][1] == 100.0
    first = info["per_episode"][0]
    assert first == {"episode_ix": 0, "success": True, "seed": 0, "policy": "learned", "position": "s1", "trial": 0,
                     "grains": 10, "duration": 12.0}
    # without a wall time: the runs' own (a resumed evaluation reran none of them)
    assert eval_info(_rows())["overall"]["eval_s"] == pytest.approx(192.0)
    path = write_eval_info(tmp_path, info)
    assert json.loads(path.read_text())["overall"]["n_episodes"] == 8
