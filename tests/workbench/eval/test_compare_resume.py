"""`compare` resumes only the cases whose inputs are unchanged: policy, checkpoints, seed, cell, loop.

The first run of each test writes its case files with a stub of `run_case` (the keying is what is
tested); the resumes go through the real command."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

import pytest

from workbench.cli import main
from workbench.eval import evaluation
from workbench.eval.evaluation import make_cases, run_cases


@pytest.fixture
def stub_runs(monkeypatch):
    """Replace the scoop by a row written like run_case's; returns the list of cases run."""
    ran = []

    def fake_run_case(case, out_dir, stamp=None):
        ran.append(case.name)
        row = {**asdict(case), "success": True, "grains": 7, "spilled": 0, "duration": 1.0, "learned_share": 1.0,
               "fallbacks": 0, "switches": [], "latency_ms": 1.0, "real_time_factor": 1.0, "bowl_xy": [0.5, 0.0]}
        if stamp is not None:
            row["stamp"] = stamp
        (Path(out_dir) / "cases" / f"{case.name}.json").write_text(json.dumps(row))
        return row

    monkeypatch.setattr(evaluation, "run_case", fake_run_case)
    monkeypatch.setattr(evaluation, "can_share_cells", lambda: False)  # every case through the stub
    return ran


@pytest.fixture
def models(tmp_path, stub_checkpoint):
    dcae = tmp_path / "DCAE.pt"
    fp = stub_checkpoint(dcae, "dcae", 1.0)
    lstm_a, lstm_b = tmp_path / "A.pt", tmp_path / "B.pt"
    stub_checkpoint(lstm_a, "lstm", 2.0, fp)
    stub_checkpoint(lstm_b, "lstm", 3.0, fp)
    return {"dcae": dcae, "a": lstm_a, "b": lstm_b}


def _compare(out: Path, lstm: Path, *extra: str) -> int:
    return main(["compare", "--policies", "learned", "--positions", "s1", "--trials", "1", "--workers", "1",
                 "--lstm", str(lstm), "--out", str(out), *extra])


def test_compare_refuses_a_folder_run_with_another_lstm_or_seed(tmp_path, models, stub_runs, capsys):
    out = tmp_path / "cmp"
    assert _compare(out, models["a"]) == 0 and stub_runs == ["learned__s1__00"]
    case_file = out / "cases" / "learned__s1__00.json"
    mtime = case_file.stat().st_mtime_ns
    capsys.readouterr()
    assert _compare(out, models["a"]) == 0 and len(stub_runs) == 1  # same inputs: reused, not rerun
    capsys.readouterr()
    assert _compare(out, models["b"]) == 2  # another LSTM
    err = capsys.readouterr().err
    assert "checkpoints.lstm" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert _compare(out, models["a"], "--seed", "5") == 2  # another seed
    assert "case.seed: was 0, now 5" in capsys.readouterr().err
    assert len(stub_runs) == 1 and case_file.stat().st_mtime_ns == mtime  # nothing was rerun or overwritten
    assert _compare(out, models["b"], "--overwrite") == 0 and len(stub_runs) == 2
    stamp = json.loads(case_file.read_text())["stamp"]
    assert stamp["checkpoints"] == evaluation.checkpoint_fingerprints(None, models["b"])


def test_a_text_file_as_lstm_is_refused_before_any_work(tmp_path, models, stub_runs, capsys):
    out = tmp_path / "cmp"
    assert _compare(out, models["a"]) == 0
    text = tmp_path / "notes.txt"
    text.write_text("not a checkpoint\n")
    capsys.readouterr()
    assert _compare(out, text) == 2
    err = capsys.readouterr().err
    assert "not a readable checkpoint" in err and len(err.strip().splitlines()) == 1
    assert _compare(tmp_path / "fresh", text) == 2
    assert not (tmp_path / "fresh" / "cases").exists() and len(stub_runs) == 1  # refused before anything ran


def test_a_planner_case_does_not_depend_on_the_checkpoints_but_a_learned_one_does(models):
    loop = evaluation.LoopConfig()
    planner, learned = make_cases(["planner", "learned"], ["grid_3_7"], 1)
    fa = evaluation.checkpoint_fingerprints(None, models["a"])
    fb = evaluation.checkpoint_fingerprints(models["dcae"], models["b"])
    assert fa["dcae"] == fb["dcae"] and fa["lstm"] != fb["lstm"]
    assert evaluation.case_stamp(planner, loop, 2.0, fa) == evaluation.case_stamp(planner, loop, 2.0, fb)
    assert evaluation.case_stamp(learned, loop, 2.0, fa) != evaluation.case_stamp(learned, loop, 2.0, fb)
    stamp = evaluation.case_stamp(planner, evaluation.LoopConfig(tick_hz=60.0), 2.0, fa)
    assert stamp["loop"]["tick_hz"] == 60.0 and len(stamp["cell"]["bowl_xy"]) == 2


def test_run_cases_reruns_only_the_changed_cases_with_overwrite(tmp_path, models, stub_runs):
    out = tmp_path / "cmp"
    cases = make_cases(["planner", "learned"], ["s1", "s4"], 1)
    run_cases(cases, out, None, models["a"])
    assert len(stub_runs) == 4
    with pytest.raises(ValueError, match="learned__s"):
        run_cases(cases, out, None, models["b"])
    rows = run_cases(cases, out, None, models["b"], overwrite=True)
    assert sorted(stub_runs[4:]) == ["learned__s1__00", "learned__s4__00"]  # the planner cases were kept
    assert len(rows) == 4
    legacy = out / "cases" / "planner__s1__00.json"  # a case file of an older workbench: no stamp
    row = json.loads(legacy.read_text())
    del row["stamp"]
    legacy.write_text(json.dumps(row))
    with pytest.raises(ValueError, match="no stamp"):
        run_cases(cases, out, None, models["b"])
    assert os.path.exists(legacy)


def test_rerun_moves_a_policys_finished_cases_aside_and_runs_them_again(tmp_path, models, stub_runs, capsys):
    out = tmp_path / "cmp"
    assert _compare(out, models["a"]) == 0 and _compare(out, models["a"]) == 0
    assert stub_runs == ["learned__s1__00"]  # the second run reused it
    assert _compare(out, models["a"], "--rerun", "learned") == 0
    assert stub_runs == ["learned__s1__00", "learned__s1__00"]  # run again after a policy's code changed
    kept = list((out / "replaced").glob("*/learned__s1__00.json"))
    assert len(kept) == 1 and json.loads(kept[0].read_text())["policy"] == "learned"  # the old one is kept
    assert "moved 1 finished case of learned" in capsys.readouterr().out
    assert _compare(out, models["a"], "--rerun", "planner") == 2
    assert "--rerun planner: not among the compared policies (learned)" in capsys.readouterr().err
