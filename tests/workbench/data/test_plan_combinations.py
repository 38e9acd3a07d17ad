"""plan-dataset over several bowls and volumes: one combination per cell, spread evenly over the grid;
the episodes record it; resuming with the same flags works, other flags are refused naming the flag; a
report written before there could be several still resumes."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import h5py
import numpy as np
import pytest

from workbench.cli import main
from workbench.data.plan_combinations import combination_index, combinations
from workbench.data.plan_config import PlanDatasetConfig
from workbench.data.plan_dataset import run_dataset

ALL4 = [("yellow", "high"), ("yellow", "low"), ("green", "high"), ("green", "low")]


def _grid(g: int, n: int) -> np.ndarray:
    return np.array([[combination_index(i, j, n) for j in range(g)] for i in range(g)])


@pytest.mark.parametrize("g, expected", [(10, [25, 25, 25, 25]), (5, [7, 6, 6, 6])])
def test_four_combinations_are_balanced_and_spread_over_the_grid(g, expected):
    a = _grid(g, 4)
    counts = np.bincount(a.ravel(), minlength=4)
    assert sorted(counts.tolist(), reverse=True) == expected  # 25 % +- one cell
    assert np.abs(counts - g * g / 4).max() <= 1
    for k in range(g):  # every row and every column holds every combination
        assert set(a[k]) == set(a[:, k]) == {0, 1, 2, 3}
    assert not (a[1:] == a[:-1]).any() and not (a[:, 1:] == a[:, :-1]).any()  # no neighbours alike
    h = g // 2
    for quarter in (a[:h, :h], a[:h, h:], a[h:, :h], a[h:, h:]):  # not clustered: every quarter has each
        assert set(quarter.ravel()) == {0, 1, 2, 3}


def test_every_grid_size_is_balanced_within_one_cell():
    for g in range(1, 41):
        for n in (1, 2, 4):
            counts = np.bincount(_grid(g, n).ravel(), minlength=n)
            assert counts.max() - counts.min() <= 1, (g, n, counts)
    assert (_grid(4, 2) == np.indices((4, 4)).sum(0) % 2).all()  # two: a checkerboard


def test_the_config_assigns_one_combination_per_cell(tmp_path):
    out = str(tmp_path / "P.h5")
    both = PlanDatasetConfig(out=out, bowl="both", volume="both",
                             extra_positions=tuple((f"e{k}", 0.5, 0.0) for k in range(5)))
    assert both.combinations() == ALL4 == combinations("both", "both")
    grid = [p for p, _, _ in both.tasks()][:100]
    assert len(both.tasks()) == 105  # the total stays grid² (+ extras): one combination per cell
    assert Counter(both.combination(p) for p in grid) == {c: 25 for c in ALL4}
    assert [both.combination(f"e{k}") for k in range(5)] == [*ALL4, ALL4[0]]  # extras cycle
    part = PlanDatasetConfig(out=out, bowl="both", volume="both", cells=((3, 7), (9, 0)))
    assert [part.combination(p) for p, _, _ in part.tasks()] == [both.combination("grid_3_7"),
                                                                 both.combination("grid_9_0")]
    low = PlanDatasetConfig(out=out, grid=2, bowl="both", volume="low")
    assert [low.combination(p) for p, _, _ in low.tasks()] == [("yellow", "low"), ("green", "low"),
                                                               ("green", "low"), ("yellow", "low")]
    default = PlanDatasetConfig(out=out)
    assert default.combination("grid_0_1") == default.combination("warmup") == ("yellow", "high")
    with pytest.raises(ValueError, match="neither a cell"):
        both.combination("grid2x2_0_0")  # another grid's cell
    with pytest.raises(ValueError, match="bowl must be one of"):
        PlanDatasetConfig(out=out, bowl="red")


def test_a_report_of_the_single_bowl_code_still_resumes(tmp_path):
    """The report as the code before `both` wrote it (default bowl and volume, one failed cell)."""
    out = tmp_path / "P.h5"
    old = {"config": {"out": str(out), "grid": 1, "poses": 2, "rotations": 1, "rotation_step": 0.2617993877991494,
                      "bowl": "yellow", "volume": "high", "seed": 0, "vary": True, "hold_seconds": 0.1,
                      "extra_positions": [["far", 0.35, -1.25]], "cells": [], "rotation_angles": [0.0]},
           "cells": {"far": {"position": "far", "status": "ik", "reason": "out of reach", "kept": 0,
                             "rejected": {"ik": 2}, "success": False, "grains_scooped": 0, "plan_seconds": 0.0,
                             "seconds": 1.0, "skipped": False}}}
    Path(str(out) + ".report.json").write_text(json.dumps(old))
    config = PlanDatasetConfig(out=str(out), grid=1, cells=(), poses=2, rotations=1, extra_positions=(("far", 0.35,
                                                                                                         -1.25),))
    report = run_dataset(config, progress=False)
    assert report["cells"]["far"]["skipped"] and report["cells"]["far"]["bowl"] == "yellow"
    assert report["combinations"] == {"yellow/high": {"cells": 1, "cells_ok": 0}}
    with pytest.raises(ValueError, match=r'bowl: was "yellow", now "both".*--bowl'):
        run_dataset(PlanDatasetConfig(**{**config.__dict__, "bowl": "both"}), progress=False)


def test_one_planner_per_bowl(tmp_path):
    from workbench.data.plan_cell import CellWorker

    worker = CellWorker(PlanDatasetConfig(out=str(tmp_path / "P.h5"), grid=2, bowl="both"))
    try:
        green, yellow = worker.planner("green"), worker.planner("yellow")
        assert (green.bowl, yellow.bowl) == ("green", "yellow") and green.shape != yellow.shape
        assert worker.planner("green") is green
    finally:
        worker.close()


def test_both_bowls_and_volumes_on_a_2x2_grid_then_resume(tmp_path, capsys):
    from learners.episodes.inspect import validate
    from learners.episodes.summary import format_summary, summarize

    out = tmp_path / "P.h5"
    args = ["plan-dataset", "--out", str(out), "--grid", "2", "--poses", "2", "--rotations", "1", "--no-progress"]
    assert main([*args, "--bowl", "both", "--volume", "both"]) == 0
    printed = capsys.readouterr().out
    assert "cells by bowl/volume: green/high 1/1 ok, green/low 1/1 ok, yellow/high 1/1 ok, yellow/low 1/1 ok" \
        in printed, printed
    assert validate(out).ok
    config = PlanDatasetConfig(out=str(out), grid=2, poses=2, rotations=1, bowl="both", volume="both")
    with h5py.File(out, "r") as f:
        recorded = {str(d.attrs["position"]): (str(d.attrs["bowl"]), str(d.attrs["volume"]))
                    for n, d in f["data"].items() if n.startswith("demo_")}
    assert recorded == {p: config.combination(p) for p, _, _ in config.tasks()}
    assert sorted(recorded.values()) == sorted(ALL4)
    summary = summarize(out)
    assert sorted(summary.bowl_volume) == ["green/high", "green/low", "yellow/high", "yellow/low"]
    assert all(g["episodes"] == 1 for g in summary.bowl_volume.values())
    assert "green/low" in format_summary(summary)

    assert main([*args, "--bowl", "both", "--volume", "both"]) == 0  # resumed: nothing left to do
    assert "this run: 0 images" in capsys.readouterr().out
    assert main([*args, "--volume", "both"]) == 2  # --bowl yellow now: refused by the report
    err = capsys.readouterr().err
    assert 'bowl: was "both", now "yellow"' in err and "--bowl" in err
    Path(str(out) + ".report.json").unlink()  # no report: the episodes' own bowl/volume say it
    assert main([*args, "--bowl", "both"]) == 2  # --volume high: the low cells differ
    assert 'volume: was "low", now "high"' in capsys.readouterr().err
