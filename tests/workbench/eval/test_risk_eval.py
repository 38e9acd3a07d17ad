"""`workbench eval risk` on recorded rollouts (synthetic case files in `eval confidence`'s layout): the fit, its
threshold, the file beside the LSTM, the replay `eval confidence` scores, and the refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.errors import UserError
from workbench.eval import risk as risk_eval
from workbench.execution import risk_file

FINGERPRINT = "ab" * 32


def _rollouts(folder, positions, scoop_ticks, seed: int = 0, fingerprint: str = FINGERPRINT):
    """Four runs a position; one in four shallow and light (fails)."""
    rng = np.random.default_rng(seed)
    (folder / "cases").mkdir(parents=True)
    for p, position in enumerate(positions):
        for trial in range(4):
            failed = (p + trial) % 4 == 0
            ticks = scoop_ticks(rng.uniform(0.022, 0.03) if failed else rng.uniform(0.010, 0.016),
                                rng.uniform(0.5, 1.5) if failed else rng.uniform(2.0, 6.0))
            row = {"position": position, "trial": trial, "success": not failed, "perceived_bowl_xy": [0.5, 0.0],
                   "thresholds": {"novelty": 0.05}, "ticks": ticks, "stamp": {"checkpoints": {"lstm": fingerprint}}}
            (folder / "cases" / f"learned__{position}__{trial:02d}.json").write_text(json.dumps(row))
    return folder


def test_train_risk_chooses_by_cross_validation_and_calibrates_on_validation(tmp_path, scoop_ticks):
    train = _rollouts(tmp_path / "train", [f"grid_{i}_0" for i in range(10)], scoop_ticks)
    val = _rollouts(tmp_path / "val", [f"xy_0.{i}_0" for i in range(4)], scoop_ticks, seed=1)
    model, report = risk_eval.train_risk("lstm.pt", [train], val, FINGERPRINT, 12.0)
    assert len(report["cross_validation"]) == len(risk_eval.CANDIDATES)
    assert report["chosen"]["cv_auroc"] == max(c["cv_auroc"] for c in report["cross_validation"]) > 0.9
    assert report["validation"]["auroc"] == 1.0 and report["validation"]["handed_over_failed"] == 4
    assert report["validation"]["handed_over_succeeded"] <= 1  # the 0.95 quantile of 12 succeeding runs
    assert "| 0 | 0.01 |" in risk_eval.markdown(report)
    lstm = tmp_path / "lstm.pt"
    risk_file.risk_path(lstm).write_text(json.dumps(model.to_dict()))
    loaded = risk_file.load_risk(lstm, FINGERPRINT)
    rows = risk_eval.add_risk(risk_eval.read_rollouts([val]), loaded, 12.0)
    assert all("risk" in tick["signals"] for row in rows for tick in row["ticks"])
    assert rows[0]["thresholds"]["risk"] == model.threshold
    assert risk_file.risk_stamp(lstm, FINGERPRINT)["threshold"] == model.threshold
    with pytest.raises(UserError, match="other LSTM weights"):
        risk_file.load_risk(lstm, "cd" * 32)


def test_rollouts_that_cannot_train_a_risk_model_are_refused(tmp_path, scoop_ticks):
    train = _rollouts(tmp_path / "train", ["grid_0_0", "grid_1_0"], scoop_ticks)
    with pytest.raises(UserError, match="share positions"):
        risk_eval.train_risk("lstm.pt", [train], train, FINGERPRINT, 12.0)
    with pytest.raises(UserError, match="holds no recorded runs"):
        risk_eval.read_rollouts([tmp_path])
    other = _rollouts(tmp_path / "other", ["grid_2_0"], scoop_ticks, fingerprint="cd" * 32)
    with pytest.raises(UserError, match="other LSTM weights"):
        risk_eval.read_rollouts([other], FINGERPRINT)
    with pytest.raises(UserError, match="hybrid-risk needs"):
        risk_file.risk_stamp(tmp_path / "none.pt", FINGERPRINT)


def test_the_hybrids_spoon_tip_is_the_one_eval_confidence_records(cell_factory):
    """The risk model is fitted on recorded tips (the cell's spoon head) and run online on forward kinematics of the
    observed joints: the two must be the same point."""
    from workbench.eval.confidence import _head_pose
    from workbench.execution.hybrid import HybridPolicy
    from workbench.sim import geometry

    cell = cell_factory(settle=False)
    q = np.array([0.3, -1.2, 1.6, -1.9, -1.57, 0.2])
    cell.slave.reset_q(q)
    pose = np.array(_head_pose(cell))
    recorded = pose[:3] + geometry.SPOON_CUP_HALF_LENGTH * pose[3:6]
    hybrid = HybridPolicy.__new__(HybridPolicy)  # only the kinematics: no learner, no planner
    hybrid._kinematics = None
    try:
        np.testing.assert_allclose(hybrid._spoon_tip(cell.slave.get_q()), recorded, atol=1e-6)
    finally:
        hybrid._kinematics.close()


def test_the_cli_refuses_a_missing_checkpoint_or_rollouts_folder_in_one_line(tmp_path, capsys):
    from workbench.cli import main

    args = ["eval", "risk", "--rollouts", str(tmp_path), "--validation", str(tmp_path / "none"), "--out",
            str(tmp_path / "out")]
    assert main([*args, "--lstm", str(tmp_path / "missing.pt")]) == 2
    assert "missing.pt" in capsys.readouterr().err
    lstm = tmp_path / "lstm.pt"
    lstm.write_bytes(b"")
    assert main([*args, "--lstm", str(lstm)]) == 2
    err = capsys.readouterr().err
    assert "none is not a folder" in err and "workbench eval confidence" in err and "Traceback" not in err
