"""`workbench eval confidence`: the AUROC, the miss moment, the refusals, the files, one real run.

The command tests replace the scoop by a stub runner writing rows like `record_case`'s (the scoring,
the files and the resume are what they test); the last test runs the real recorder in the simulator
on tiny models trained on synthetic episodes."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main
from workbench.eval import confidence
from workbench.eval.confidence import miss_moment
from workbench.eval.roc import auroc, roc_curve, trapezoid_area
from workbench.sim.geometry import BOWLS


def test_auroc_counts_ties_as_half_and_matches_the_roc_area():
    # failed runs score 0.8, 0.5, 0.5; successful ones 0.5, 0.2. Of the 6 (failed, successful) pairs,
    # 4 are ordered right ((0.8, 0.5), (0.8, 0.2), (0.5, 0.2) twice) and 2 tie ((0.5, 0.5) twice): (4 + 1) / 6.
    scores, failed = [0.8, 0.5, 0.5, 0.5, 0.2], [True, True, True, False, False]
    assert auroc(scores, failed) == pytest.approx(5 / 6)
    fpr, tpr, thresholds = roc_curve(scores, failed)
    assert fpr.tolist() == [0.0, 0.0, 0.5, 1.0]
    assert tpr.tolist() == pytest.approx([0.0, 1 / 3, 1.0, 1.0])
    assert thresholds[1:].tolist() == [0.8, 0.5, 0.2]
    assert trapezoid_area(fpr, tpr) == pytest.approx(5 / 6)
    assert auroc([1, 1, 1], [True, False, True]) == 0.5  # all tied: chance
    assert auroc([0.1, 0.9], [True, False]) == 0.0
    with pytest.raises(ValueError, match="both classes"):
        auroc([0.3, 0.4], [True, True])


def _head(xyz) -> np.ndarray:
    """Head poses (T, 9) of a cup facing up (x, y axes the world's) at positions (T, 3)."""
    xyz = np.asarray(xyz, dtype=float)
    return np.column_stack([xyz, np.tile([1.0, 0.0, 0.0, 0.0, 1.0, 0.0], (len(xyz), 1))])


def test_miss_moment_on_a_scripted_spoon():
    bowl, bowl_xy = BOWLS["yellow"], (0.5, 0.0)  # rim 0.058 m above the table, inner radius 0.068 m
    t = np.round(np.arange(0, 6.0, 0.1), 4)
    z = 0.1505 - 0.02 * t  # down 2 cm/s from 15 cm
    # 9 cm off the axis: the cup (its floor plate reaches 3.2 cm either way, 3 mm down) comes down on the rim.
    # Its plate is below rim + 5 mm (0.063) once the origin is below 0.066 m: t = 4.3 s (z = 0.0645).
    beside = _head(np.column_stack([np.full_like(t, 0.59), np.zeros_like(t), z]))
    assert miss_moment(t, beside, bowl_xy, bowl, failed=True) == (pytest.approx(4.3), "rim")
    assert miss_moment(t, beside, bowl_xy, bowl, failed=False)[1] == "rim"
    # On the axis, down into the bowl and up again: never outside the rim. A successful run has no miss; a
    # failed one gets the moment of its lowest point.
    dip = np.where(t < 3.0, 0.15 - 0.04 * t, 0.03 + 0.04 * (t - 3.0))
    inside = _head(np.column_stack([np.full_like(t, 0.5), np.zeros_like(t), dip]))
    assert miss_moment(t, inside, bowl_xy, bowl, failed=False) == (None, None)
    assert miss_moment(t, inside, bowl_xy, bowl, failed=True) == (pytest.approx(3.0), "lowest")
    # On its side (handle up, the opening facing +x) 5.5 cm off the axis: the floor plate stays inside the rim
    # radius (at most 5.8 cm out), the opening's edge, 18 mm further out (7.3 cm), hangs 3.2 cm below the origin:
    # below rim + 5 mm once the origin is below 9.5 cm.
    side = np.column_stack([np.full(3, 0.555), np.zeros(3), [0.13, 0.11, 0.09],
                            np.tile([0.0, 0.0, -1.0, 0.0, 1.0, 0.0], (3, 1))])
    assert miss_moment([0.0, 0.1, 0.2], side, bowl_xy, bowl, failed=True) == (pytest.approx(0.2), "rim")


# --- the command, on stub runs ----------------------------------------------------------------------
@pytest.fixture
def lstm(tmp_path, stub_checkpoint) -> Path:
    fp = stub_checkpoint(tmp_path / "DCAE.pt", "dcae", 1.0)
    stub_checkpoint(tmp_path / "LSTM.pt", "lstm", 2.0, fp)
    return tmp_path / "LSTM.pt"


def _stub(monkeypatch, failing: set[str]):
    """Replace `record_case`: positions in `failing` fail, their novelty rising by 0.02 a second from 0.005
    (threshold 0.02, crossed at 0.8 s) and the cup dropping beside the bowl at 1.5 s; the others stay at 0.01
    and succeed. Returns the list of cases run."""
    ran = []

    def fake(case, out_dir, stamp=None):
        ran.append(case.name)
        bad = case.position in failing
        t = np.round(np.arange(0.0, 3.0, 0.1), 4)
        novelty = 0.005 + 0.02 * t if bad else np.full_like(t, 0.01)
        head = np.tile([0.5, 0.0, 0.15, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], (len(t), 1))
        if bad:
            head[t >= 1.5, 0], head[t >= 1.5, 2] = 0.6, 0.01
        row = {**asdict(case), "success": not bad, "grains": 0 if bad else 12, "spilled": 0, "duration": 3.0,
               "learned_share": 1.0, "protective_stops": 0, "bowl_xy": [0.5, 0.0],
               "thresholds": {"novelty": 0.02}, "demonstrated_xy": [[0.5, 0.0]],
               "perceived_bowl_xy": [0.56, 0.0] if bad else [0.505, 0.0],
               "ticks": [{"t": float(tt), "tip": [0.5, 0.0, 0.15], "signals": {"novelty": float(v)}}
                         for tt, v in zip(t, novelty, strict=True)],
               "head_track": np.column_stack([t, head]).tolist(), "stamp": stamp}
        (Path(out_dir) / "cases" / f"{case.name}.json").write_text(json.dumps(row))
        return row

    monkeypatch.setattr(confidence, "record_case", fake)
    return ran


def _error(captured) -> str:
    """The one error line the CLI printed (tqdm's bar shares stderr)."""
    lines = [line for line in captured.err.splitlines() if "error:" in line]
    assert len(lines) == 1, captured.err
    return lines[0]


def _eval(out: Path, lstm: Path, positions: str, *extra: str) -> int:
    return main(["eval", "confidence", "--lstm", str(lstm), "--positions", positions, "--grid-step", "0",
                 "--out", str(out), *extra])


def test_every_run_succeeding_is_refused_with_what_to_add(tmp_path, lstm, monkeypatch, capsys):
    ran = _stub(monkeypatch, failing=set())
    out = tmp_path / "conf"
    assert _eval(out, lstm, "s1,s2") == 2
    err = _error(capsys.readouterr())
    assert "all 2 learned runs succeeded" in err
    assert "at least one failing run" in err and "add positions away from the demonstrated ones (s1)" in err
    assert not any((out / name).exists() for name in confidence.OUTPUTS)  # nothing written as if complete
    assert sorted(ran) == ["learned__s1__00", "learned__s2__00"]  # the runs are kept: adding positions resumes


def test_scores_signals_and_the_rule_and_resumes(tmp_path, lstm, monkeypatch, capsys):
    ran = _stub(monkeypatch, failing={"s2", "s4"})
    out = tmp_path / "conf"
    assert _eval(out, lstm, "s1,s2,s3,s4") == 0
    printed = capsys.readouterr().out
    assert "| novelty | signal | 1.00 | 0.02 | 2 of 2 / 0 of 2 | +0.7 (2) |" in printed
    report = json.loads((out / "confidence.json").read_text())
    assert report["window_s"] == 12.0
    assert report["totals"] == {"runs": 4, "failed": 2, "succeeded": 2, "misses": {"rim": 2, "lowest": 0}}
    assert report["eval_info"]["overall"]["pc_success"] == 50.0  # lerobot-eval's fields, also in eval_info.json
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 4
    assert {"command", "commit", "seconds"} <= set(json.loads((out / "provenance.json").read_text())["sessions"][0])
    novelty, rule = report["signals"]
    assert novelty["name"] == "novelty" and novelty["kind"] == "signal" and novelty["auroc"] == 1.0
    assert novelty["lead_time_s"] == {"median": pytest.approx(0.7), "count": 2, "values": [0.7, 0.7]}
    assert rule["name"] == "placement" and rule["kind"] == "rule" and rule["threshold"] == 0.02
    assert rule["auroc"] == 1.0 and rule["crossings_failed"] == 2 and rule["crossings_succeeded"] == 0
    assert rule["lead_time_s"]["median"] == pytest.approx(1.5)  # crossed at t = 0, missed at 1.5 s
    by_name = {run["name"]: run for run in report["runs"]}
    assert by_name["s2__00"]["miss_kind"] == "rim" and by_name["s1__00"]["miss_t"] is None
    assert (out / "roc.png").stat().st_size > 0 and "| placement | rule |" in (out / "confidence.md").read_text()
    # Over the first 0.5 s novelty still ranks the runs (0.015 against 0.01) but has not crossed yet.
    assert _eval(out, lstm, "s1,s2,s3,s4", "--horizon-s", "0.5") == 0 and len(ran) == 4  # scored again, not rerun
    early = json.loads((out / "confidence.json").read_text())["signals"][0]
    assert early["auroc"] == 1.0 and early["crossings_failed"] == 0 and early["lead_time_s"]["count"] == 0
    capsys.readouterr()
    assert _eval(out, lstm, "s1,s2", "--horizon-s", "13") == 2
    assert "--horizon-s must be in (0, 12] s" in _error(capsys.readouterr())
    assert (out / "confidence.json").exists()  # refused before anything was removed


def test_case_files_of_another_evaluation_are_refused(tmp_path, lstm, monkeypatch, capsys):
    _stub(monkeypatch, failing={"s2"})
    out = tmp_path / "conf"
    assert _eval(out, lstm, "s1,s2") == 0
    row = json.loads((out / "cases" / "learned__s1__00.json").read_text())
    del row["stamp"]["evaluation"]  # as `compare` stamps its learned cases
    (out / "cases" / "learned__s1__00.json").write_text(json.dumps(row))
    capsys.readouterr()
    assert _eval(out, lstm, "s1,s2") == 2
    assert "evaluation: was absent" in _error(capsys.readouterr())


def test_a_missing_or_mismatched_checkpoint_is_one_line(tmp_path, lstm, capsys, stub_checkpoint):
    assert _eval(tmp_path / "a", tmp_path / "nope.pt", "s1") == 2
    assert "--lstm" in _error(capsys.readouterr())
    other = tmp_path / "OTHER.pt"
    stub_checkpoint(other, "dcae", 5.0)
    assert _eval(tmp_path / "b", lstm, "s1", "--dcae", str(other)) == 2
    assert "pass the DCAE it was trained with" in _error(capsys.readouterr())
    assert not (tmp_path / "b" / "cases").exists()


# --- one real run -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def synthetic_models(tmp_path_factory):
    """A DCAE and an LSTM trained for seconds on synthetic episodes (not the cell's images: the runs fail)."""
    from learners.data import EpisodeFilter
    from learners.jobs import CalibrationConfig, train_dcae_job, train_lstm_job
    from learners.lstm import LSTMConfig
    from learners.synthetic import STANDARD, write_episodes
    from learners.train import DCAETrainConfig, LSTMTrainConfig

    root = tmp_path_factory.mktemp("synthetic_models")
    data = write_episodes(root / "episodes.h5", STANDARD)
    calib = CalibrationConfig(holdout=0.25, mc_samples=4, figure_images=2)
    teleop = [EpisodeFilter(sources=("teleop",))]
    train_dcae_job([data], teleop, "rgb", root / "DCAE.pt", calibration=calib,
                   train_config=DCAETrainConfig(epochs=1, batch_size=16, progress=False, device="cpu"))
    train_lstm_job([data], teleop, root / "DCAE.pt", root / "LSTM.pt", calibration=calib,
                   model_config=LSTMConfig(hidden_size=16, num_layers=1, window=8),
                   train_config=LSTMTrainConfig(iterations=20, batch_size=8, progress=False, device="cpu"))
    return root


def test_real_runs_record_every_signal_and_refuse_without_a_success(tmp_path, synthetic_models):
    out = tmp_path / "conf"
    with pytest.raises(confidence.UserError, match="all 2 learned runs failed: .* add the positions the LSTM was "
                                                   r"demonstrated at \(\(0.450, -0.050\) m, \(0.500, 0.100\) m\)"):
        confidence.evaluate_confidence(synthetic_models / "LSTM.pt", None, ["s1", "grid_9_0"], out,
                                       run_horizon_s=1.0)
    assert not (out / "confidence.json").exists()
    row = json.loads((out / "cases" / "learned__grid_9_0__00.json").read_text())
    assert row["stamp"]["evaluation"] == "confidence" and row["stamp"]["horizon_s"] == 1.0
    ticks = row["ticks"]
    assert len(ticks) == 11 and [tick["t"] for tick in ticks[:3]] == [0.0, 0.1, 0.2]
    # Whatever the predictor emits (other signals may join), plus the wrist force; surprise from the second tick.
    assert set(ticks[0]["signals"]) >= {"novelty", "mc_variance", "force"} and "surprise" not in ticks[0]["signals"]
    assert set(ticks[1]["signals"]) >= {"novelty", "mc_variance", "force", "surprise"}
    assert set(row["thresholds"]) >= {"novelty", "mc_variance", "surprise"} and len(ticks[0]["tip"]) == 3
    assert len(row["head_track"]) == 31 and len(row["head_track"][0]) == 10  # 30 Hz, t + the head frame
    truth = np.array(row["bowl_xy"])
    assert np.hypot(*(np.array(row["perceived_bowl_xy"]) - truth)) < 0.01  # the placement rule's eyes
    summary = confidence.run_summary(row, window_s=1.0)
    assert summary["failed"] and summary["miss_kind"] in ("rim", "lowest")
    assert summary["values"]["placement"] > 0.02  # grid cell (9, 0) is far from both demonstrations
