"""The paper's demonstration sets: plans, a small collection, resuming after a kill, the CLI."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time

import h5py
import pytest

from learners.episodes.inspect import validate
from workbench.cli import main
from workbench.data.collection import collect, collection_report_path, experiment_plan
from workbench.resume import read_report


def test_experiment_plans_match_the_paper():
    one, two = experiment_plan(1), experiment_plan(2)
    assert len(one) == 20 and {p.position for p in one} == {"s1"}
    assert len(two) == 140 and len({p.position for p in two}) == 7
    assert len({p.key for p in two}) == 140 and len({p.seed for p in two}) == 140
    assert experiment_plan(2)[17] == two[17]  # deterministic
    assert experiment_plan(2, base_seed=1)[17].seed != two[17].seed
    with pytest.raises(ValueError, match="use 1"):
        experiment_plan(3)
    with pytest.raises(ValueError, match="unknown position"):
        experiment_plan(2, positions=["s9"])


def _low_volume_plan(n):
    return [p for p in experiment_plan(1) if p.volume == "low"][:n]


def _collect_in_child(plan, out):
    collect(plan, out)


def test_a_killed_collection_resumes_with_nothing_lost(tmp_path):
    out = tmp_path / "demos.h5"
    plan = _low_volume_plan(2)
    child = mp.get_context("spawn").Process(target=_collect_in_child, args=(plan, out))
    child.start()
    parts = tmp_path / "demos.h5.parts"
    deadline = time.time() + 300
    while time.time() < deadline and not (parts.exists() and any(p.suffix == ".h5" for p in parts.iterdir())):
        time.sleep(0.2)
    os.kill(child.pid, signal.SIGKILL)  # mid-way through the second demonstration
    child.join()
    first = [p for p in parts.iterdir() if p.suffix == ".h5"]
    assert len(first) == 1
    mtime = first[0].stat().st_mtime_ns
    summary = collect(plan, out)
    assert summary.skipped == 1 and summary.recorded == 1
    assert first[0].stat().st_mtime_ns == mtime  # the finished episode was not recorded again
    assert validate(out).ok
    with h5py.File(out) as f:
        assert len(f["data"]) == 2
        assert sorted(f["data"][d].attrs["key"] for d in f["data"]) == sorted(p.key for p in plan)
        for d in f["data"].values():
            assert d.attrs["source"] == "scripted" and d["obs/rgb"].shape[1:] == (130, 130, 3)
    # The report holds both sittings' demonstrations, the killed one's too, with the per-step peak force.
    report = read_report(collection_report_path(out))
    assert sorted(report["episodes"]) == sorted(p.key for p in plan)
    peaks = [e["peak_force"] for e in report["episodes"].values()]
    assert all(p > 0 for p in peaks) and report["peak_force"]["largest"] == max(peaks)


def test_teleop_command_records_a_scripted_demo_with_video(tmp_path, capsys):
    out, video = tmp_path / "demos.h5", tmp_path / "demo.mp4"
    code = main(["teleop", "--device", "scripted", "--out", str(out), "--record", str(video), "--volume", "low",
                 "--position", "s3", "--seed", "4", "--max-seconds", "5"])  # 5 s reach the barley: half the cost
    assert code == 0
    text = capsys.readouterr().out
    assert "wrote video" in text and "grains in the spoon" in text
    assert video.stat().st_size > 10_000
    assert validate(out).ok
    with h5py.File(out) as f:
        demo = f["data/demo_0"]
        reflected = demo["obs/reflected_force"][()]
        assert reflected.shape == (demo.attrs["num_samples"], 6)
        assert abs(reflected[:, 2]).max() > 0.5  # the operator felt the barley and the bowl


def test_teleop_command_rejects_impossible_combinations(tmp_path, capsys):
    assert main(["teleop", "--device", "keyboard", "--headless", "--out", str(tmp_path / "x.h5")]) == 2
    assert "PyBullet window" in capsys.readouterr().err
    assert main(["teleop", "--device", "replay", "--out", str(tmp_path / "x.h5")]) == 2
    assert "--replay LOG.json" in capsys.readouterr().err
    (tmp_path / "a_file").write_text("")  # a missing folder is created (workbench/cli/paths.py); a file is no folder
    assert main(["teleop", "--out", str(tmp_path / "a_file" / "x.h5")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("position", ["s1", "s2", "s3", "s4", "s5", "s6", "s7"])
def test_scripted_operator_scoops_every_bowl_and_volume_at_every_position(cell_factory, position):
    from workbench.teleop.scripted import ScriptedOperator
    from workbench.teleop.session import record_demonstration

    failures = []
    for k, (bowl, volume) in enumerate([("yellow", "high"), ("yellow", "low"), ("green", "high"), ("green", "low")]):
        cell = cell_factory(bowl=bowl, volume=volume, position=position, seed=k)
        demo = record_demonstration(cell, ScriptedOperator.for_cell(cell, k))
        if not demo.outcome.success:
            failures.append((bowl, volume, demo.outcome.in_spoon))
    assert not failures
