"""The planned augmentation dataset: shapes and attributes, parallel = serial, resume after a kill,
an unreachable cell reported without stopping the run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from learners.episodes.inspect import validate
from workbench.data.plan_config import PlanDatasetConfig
from workbench.data.plan_dataset import run_dataset
from workbench.sim.layout import position_xy

POSES, ROTATIONS = 4, 2
FAR = ("far", 0.35, -1.25)  # on the table, 1.3 m from the slave's base: out of reach


def small_config(out: Path, **kw) -> PlanDatasetConfig:
    return PlanDatasetConfig(out=str(out), grid=2, poses=POSES, rotations=ROTATIONS, seed=5, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A 2x2 grid plus one unreachable placement, two worker processes."""
    out = tmp_path_factory.mktemp("planned") / "PLANNED.h5"
    report = run_dataset(small_config(out, extra_positions=(FAR,)), workers=2, progress=False)
    return out, report


def _episodes(path: Path) -> dict[str, dict]:
    with h5py.File(path, "r") as f:
        return {f["data"][n].attrs["key"]: {"attrs": dict(f["data"][n].attrs),
                                            "joint_pos": f["data"][n]["obs/joint_pos"][()],
                                            "rgb_sum": int(f["data"][n]["obs/rgb"][()].sum(dtype=np.int64)),
                                            "q": f["data"][n]["trajectory/q"][()]}
                for n in f["data"] if n.startswith("demo_")}


def test_small_grid_has_the_documented_shapes_and_attributes(reference):
    out, report = reference
    assert validate(out).ok, validate(out).format()
    episodes = _episodes(out)
    assert len(episodes) == 4 * ROTATIONS
    with h5py.File(out, "r") as f:
        data = f["data"]
        env = json.loads(data.attrs["env_args"])
        assert env["source"] == "planner" and env["poses"] == POSES and len(env["rotations"]) == ROTATIONS
        total = 0
        for name in data:
            demo = data[name]
            T = int(demo.attrs["num_samples"])
            total += T
            assert 1 <= T <= POSES
            assert demo["obs/rgb"].shape == (T, 130, 130, 3) and demo["obs/rgb"].dtype == np.uint8
            assert demo["obs/depth"].shape == (T, 130, 130) and demo["obs/depth"].dtype == np.float32
            assert demo["obs/joint_pos"].shape == (T, 6) and demo["actions"].shape == (T, 6)
            np.testing.assert_array_equal(demo["obs/master_joint_pos"][()], demo["obs/joint_pos"][()])
            np.testing.assert_array_equal(demo["actions"][:-1], demo["obs/joint_pos"][1:])
            assert demo.attrs["source"] == "planner"
            # the position's name says where the bowl was (the 2x2 grid's names are not the 10x10 grid's)
            np.testing.assert_allclose(position_xy(demo.attrs["position"]), demo.attrs["bowl_xy"], atol=1e-6)
            K = demo["trajectory/t"].shape[0]
            assert K > 100 and demo["trajectory/q"].shape == (K, 6)
            rot = float(demo.attrs["wrist_rotation"])
            # frames are poses along the planned trajectory with the wrist turned by `rot`
            q = demo["trajectory/q"][()]
            for frame in demo["obs/joint_pos"][()]:
                unrotated = frame.astype(float) - np.array([0, 0, 0, 0, 0, rot])
                assert np.abs(q - unrotated).max(axis=1).min() < 0.06
        assert total == int(data.attrs["total"]) == report["images_in_file"]
    assert report["nominal_images"] == 5 * POSES * ROTATIONS
    kept = report["images_in_file"]
    assert kept + sum(report["rejected_images"].values()) == report["nominal_images"]
    assert report["scoop_success_this_run"] >= 3


def test_unreachable_cell_is_reported_not_fatal(reference):
    out, report = reference
    far = report["cells"]["far"]
    assert far["status"] == "ik" and "unreachable" in far["reason"]
    assert far["rejected"] == {"ik": POSES * ROTATIONS} and far["kept"] == 0
    assert report["cells_ok"] == 4 and report["cells_failed"] == 1
    assert not any(k.startswith("planner/far/") for k in _episodes(out))
    assert Path(str(out) + ".report.json").is_file()


def test_killed_run_resumes_to_the_same_dataset(reference, tmp_path):
    ref_out, _ = reference
    out = tmp_path / "PLANNED.h5"
    cmd = [sys.executable, "-m", "workbench.cli", "plan-dataset", "--out", str(out), "--grid", "2",
           "--poses", str(POSES), "--rotations", str(ROTATIONS), "--seed", "5", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    parts = Path(str(out) + ".parts")
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if parts.is_dir() and len([p for p in parts.iterdir() if p.suffix == ".h5"]) >= ROTATIONS:
                break
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not out.exists(), "the run finished before it was killed"
    done_before = {p.name for p in parts.iterdir() if p.suffix == ".h5"}
    assert len(done_before) >= ROTATIONS

    report = run_dataset(small_config(out), workers=1, progress=False)
    skipped = [p for p, c in report["cells"].items() if c["skipped"]]
    assert skipped, "the cells finished before the kill were not skipped"
    assert report["cells_ok"] == 4
    resumed, ref = _episodes(out), _episodes(ref_out)
    assert set(resumed) == set(ref)
    for key, episode in resumed.items():  # deterministic by seed, whatever the worker count or kills
        np.testing.assert_array_equal(episode["joint_pos"], ref[key]["joint_pos"])
        np.testing.assert_array_equal(episode["q"], ref[key]["q"])
        assert episode["rgb_sum"] == ref[key]["rgb_sum"]
        assert episode["attrs"]["grains_scooped"] == ref[key]["attrs"]["grains_scooped"]


def test_a_cell_that_cannot_be_built_is_reported_and_a_bug_in_one_propagates(tmp_path, monkeypatch):
    from workbench.data.plan_cell import CellWorker
    from workbench.planning.scoop import ScoopParams

    worker = CellWorker(PlanDatasetConfig(out=str(tmp_path / "P.h5"), grid=1, poses=2, rotations=1,
                                          extra_positions=(("off", 5.0, 5.0),)))
    try:
        off = worker.run(("off", 5.0, 5.0))  # CellConfig refuses a bowl off the table: no cell, no planner
        assert (off.status, off.rejected, off.kept) == ("cell", {"cell": 2}, 0) and "off the table" in off.reason

        def broken(self, rng):
            raise TypeError("a bug, not a cell's outcome")

        monkeypatch.setattr(ScoopParams, "varied", broken)
        with pytest.raises(TypeError, match="a bug"):
            worker.run(worker.config.tasks()[0])
    finally:
        worker.close()


def test_config_errors_say_what_to_change(tmp_path):
    with pytest.raises(ValueError, match="poses and rotations"):
        PlanDatasetConfig(out=str(tmp_path / "x.h5"), poses=0)
    with pytest.raises(ValueError, match="outside the 2x2 grid"):
        PlanDatasetConfig(out=str(tmp_path / "x.h5"), grid=2, cells=((2, 0),))
    cfg = PlanDatasetConfig(out=str(tmp_path / "x.h5"), rotations=3)
    assert cfg.rotation_angles() == [0.0, cfg.rotation_step, -cfg.rotation_step]
    assert len(cfg.tasks()) == 100


def test_ray_backend_or_a_clear_error(tmp_path):
    config = PlanDatasetConfig(out=str(tmp_path / "R.h5"), grid=2, poses=2, rotations=1, cells=((1, 1),))
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match=r"pip install 'scoop-workbench\[ray\]'"):
            run_dataset(config, workers=1, backend="ray", progress=False)
        return
    report = run_dataset(config, workers=1, backend="ray", progress=False)
    assert report["cells_ok"] == 1 and report["episodes"] == 1
