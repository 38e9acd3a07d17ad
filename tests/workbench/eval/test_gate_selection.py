"""`workbench eval gate`: replaying recorded signals through the gate, choosing margin and persistence, the
files and the saved gate file. The command tests replace the learned runs by a stub writing rows like
`confidence.record_case`'s."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from learners.confidence import Calibration, HandoverGate, Threshold
from workbench.cli import main
from workbench.eval import confidence, gate
from workbench.execution.gate import load_settings, settings_path

THRESHOLDS = {"novelty": 0.02, "surprise": 0.01, "force": 50.0}


def _row(novelty_ratios, surprise_ratios, success: bool, name: str = "s1") -> dict:
    ticks = []
    for k, (n, s) in enumerate(zip(novelty_ratios, surprise_ratios, strict=True)):
        signals = {"novelty": n * THRESHOLDS["novelty"], "mc_variance": 9.0, "force": 1.0}
        if k:  # surprise is absent at the first tick, as the predictor emits it
            signals["surprise"] = s * THRESHOLDS["surprise"]
        ticks.append({"t": round(0.1 * k, 4), "signals": signals})
    return {"position": name, "trial": 0, "success": success, "grains": 12 if success else 0,
            "thresholds": THRESHOLDS, "ticks": ticks}


def test_the_replay_hands_over_where_the_handover_gate_does():
    rng = np.random.default_rng(0)
    calibration = Calibration((Threshold("novelty", 0.02, 0.01, 0.99, 0.9, 10), Threshold("surprise", 0.01, 0.005,
                                                                                            0.99, 0.9, 10)))
    for _ in range(40):
        row = _row(rng.uniform(0, 4, 30), rng.uniform(0, 4, 30), True)
        margin, persistence = float(rng.choice([1.0, 2.0, 3.0])), int(rng.integers(1, 4))
        handover = HandoverGate(None, patience=None, margin=margin, persistence=persistence)
        expected = next((k for k, tick in enumerate(row["ticks"])
                         if not handover.update(calibration.assess({s: v for s, v in tick["signals"].items()
                                                                    if s in ("novelty", "surprise")}))), None)
        got = gate.first_hand_over(gate.ratio_series(row, ("novelty", "surprise")), margin, persistence)
        assert got == expected


def test_margin_and_persistence_separate_failures_from_successes():
    # Successful runs: novelty calm (0.5x) with one 5x spike; failures: novelty 2.6x for 4 ticks from t = 0.5 s.
    # Surprise says nothing (1.5x everywhere). Persistence 1 hands the spiky successes over; 2 separates for every
    # margin in [1, 2.5] (2.6x is above them, the calm 0.5x below): the middle of that range is chosen.
    calm = [0.5, 0.5, 5.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    bad = [0.5, 0.5, 0.5, 0.5, 0.5, 2.6, 2.6, 2.6, 2.6, 0.5]
    flat = [1.5] * 10
    rows = [_row(calm, flat, True, "a"), _row(calm, flat, True, "b"), _row(bad, flat, False, "c"),
            _row(bad, flat, False, "d"), _row(calm, flat, False, "e")]  # e: a failure no signal shows
    best = gate.best_for_set(rows, ("novelty",))
    assert (best["persistence"], best["balanced_accuracy"], best["tpr"], best["tnr"]) == (2, pytest.approx(5 / 6),
                                                                                          pytest.approx(2 / 3), 1.0)
    assert best["tied_margins"] == [1.0, 1.25, 1.5, 1.75, 2.0, 2.5] and best["margin"] == 1.5
    assert best["hand_over_t"] == [None, None, pytest.approx(0.6), pytest.approx(0.6), None]
    chosen = gate.select_gate(rows)
    assert gate.loop_signals(rows) == ("novelty", "surprise")  # not mc_variance (uncalibrated here) nor force
    assert chosen["chosen"]["signals"] == ["novelty"]  # surprise adds nothing: the smaller set wins the tie
    assert [s["signals"] for s in chosen["sets"]][-1] == ["surprise"]


def test_default_validation_positions_avoid_the_comparisons():
    from workbench.eval.evaluation import grid_positions, make_cases
    from workbench.sim.cell import CellConfig
    from workbench.sim.layout import NAMED_POSITIONS

    positions = gate.default_validation_positions([(0.5, 0.0)])
    assert len(positions) == 20 and "xy_0.51_0" in positions and "xy_0.5_-0.01" in positions
    compared = {tuple(CellConfig(**c.cell_kwargs()).resolved_bowl_xy)
                for c in make_cases(["learned"], list(NAMED_POSITIONS) + grid_positions(1), 1)}
    for case in make_cases(["learned"], positions, 1):
        xy = np.array(CellConfig(**case.cell_kwargs()).resolved_bowl_xy)
        assert min(np.hypot(*(xy - np.array(other))) for other in compared) >= 0.005 - 1e-9, case.position


# --- the command, on stub runs ----------------------------------------------------------------------
@pytest.fixture
def lstm(tmp_path, stub_checkpoint) -> Path:
    demonstrated = {"bowl_xy": [[0.5, 0.0]]}  # the hybrid's demonstrated positions come from the provenance
    fp = stub_checkpoint(tmp_path / "DCAE.pt", "dcae", 1.0, provenance=demonstrated)
    stub_checkpoint(tmp_path / "LSTM.pt", "lstm", 2.0, fp, provenance=demonstrated)
    return tmp_path / "LSTM.pt"


@pytest.fixture
def stub(monkeypatch):
    """Learned runs fail away from the demonstration (novelty 3x from the third tick), succeed 1 cm from it."""
    ran = []

    def fake(case, out_dir, stamp=None):
        ran.append(case.position)
        ok = case.position.startswith("xy_")
        row = {**asdict(case), **_row([0.5, 0.5] + [0.5 if ok else 3.0] * 8, [0.5] * 10, ok, case.position),
               "demonstrated_xy": [[0.5, 0.0]], "perceived_bowl_xy": None, "stamp": stamp}
        (Path(out_dir) / "cases" / f"{case.name}.json").write_text(json.dumps(row))
        return row

    monkeypatch.setattr(confidence, "record_case", fake)
    return ran


def test_the_command_chooses_writes_and_saves(tmp_path, lstm, stub, capsys):
    out = tmp_path / "gate"
    assert main(["eval", "gate", "--lstm", str(lstm), "--out", str(out)]) == 0
    assert len(stub) == 20 and "grid4x4_0_0" in stub and "xy_0.49_0" in stub  # the default validation set
    printed = capsys.readouterr().out
    assert "Chosen: novelty, margin" in printed and "not saved: add --save" in printed
    report = json.loads((out / "gate.json").read_text())
    assert report["validation"]["positions"] == stub and report["validation"]["failed"] == 16
    assert report["eval_info"]["overall"]["n_episodes"] == 20 and report["eval_info"]["overall"]["pc_success"] == 20.0
    assert (out / "eval_info.json").is_file()
    assert report["chosen"]["balanced_accuracy"] == 1.0 and report["chosen"]["persistence"] == 1
    assert not settings_path(lstm).exists()
    assert main(["eval", "gate", "--lstm", str(lstm), "--out", str(out), "--save"]) == 0
    assert len(stub) == 20  # resumed: every run reused
    sessions = json.loads((out / "provenance.json").read_text())["sessions"]  # each run's command, commit, machine
    assert len(sessions) == 2 and all({"command", "commit", "machine", "seconds"} <= set(s) for s in sessions)
    settings = load_settings(lstm, json.loads((out / "gate.json").read_text())["lstm_fingerprint"])
    assert settings.signals == ("novelty",) and settings.persistence == 1
    assert settings.margin == report["chosen"]["margin"] and settings.selected_on[0] == "grid4x4_0_0"
    capsys.readouterr()
    assert main(["eval", "gate", "--lstm", str(lstm), "--out", str(tmp_path / "g2"), "--positions", "grid4x4_0_0"]) == 2
    assert "all 1 learned validation runs failed: choosing a gate needs succeeding runs" in capsys.readouterr().err


def test_a_hand_over_after_the_spoon_misses_the_bowl_does_not_count():
    from workbench.sim.geometry import BOWLS

    # One failed run whose novelty rises at 0.6 s, after its spoon came down beside the bowl at 0.3 s (a head
    # pose on the table 10 cm from the bowl's axis): handing it over then saves nothing.
    shape = BOWLS["yellow"]
    above, beside = [0.5, 0.0, 0.3], [0.6, 0.0, shape.floor + 0.005]
    level = [1.0, 0.0, 0.0, 0.0, 0.0, -1.0]  # the head's x axis and z axis (the cup facing up)
    track = [[round(0.1 * k, 4), *(beside if k >= 3 else above), *level] for k in range(10)]
    late = [0.5] * 6 + [3.0] * 4
    row = {**_row(late, [1.5] * 10, False, "late"), "bowl": "yellow", "bowl_xy": [0.5, 0.0], "head_track": track}
    assert gate.deadline(row) == pytest.approx(0.3)
    assert gate.deadline({**row, "success": True}) == float("inf")
    ok = _row([0.5] * 10, [1.5] * 10, True, "ok")
    scored = gate.best_for_set([row, ok], ("novelty",))
    assert scored["tpr"] == 0.0  # the gate fires at 0.6 s, too late
    early = {**row, "ticks": _row([3.0] * 10, [1.5] * 10, False)["ticks"]}
    assert gate.best_for_set([early, ok], ("novelty",))["tpr"] == 1.0  # at 0 s: in time


def test_mc_variance_is_a_gate_signal_where_it_is_calibrated():
    # Failures: MC-dropout variance 3x its threshold from the fourth tick; successes calm. Novelty and surprise flat.
    rows = []
    for k, success in enumerate((True, True, False, False)):
        row = _row([0.5] * 10, [1.5] * 10, success, f"p{k}")
        row["thresholds"] = {**THRESHOLDS, "mc_variance": 1.0}
        for i, tick in enumerate(row["ticks"]):
            tick["signals"]["mc_variance"] = 3.0 if not success and i >= 3 else 0.4
        rows.append(row)
    assert "mc_variance" in gate.loop_signals(rows)
    chosen = gate.select_gate(rows)["chosen"]
    assert chosen["signals"] == ["mc_variance"] and chosen["balanced_accuracy"] == 1.0


def test_a_floor_on_the_runs_kept_trades_caught_failures_for_the_learners_share():
    # Failures: novelty 1.5x from the fourth tick; four successes calm (0.5x), two with the failures' very signal.
    # A margin up to 1.5 catches both failures and hands two of six successes over (TNR 0.67); a larger one keeps
    # every success and catches none. With --min-kept 0.8 only the second kind is a candidate.
    calm, bad = [0.5] * 10, [0.5] * 3 + [1.5] * 7
    stretch = bad
    flat = [0.1] * 10
    rows = [_row(calm, flat, True, f"c{k}") for k in range(4)] + [_row(stretch, flat, True, f"s{k}") for k in range(2)]
    rows += [_row(bad, flat, False, f"f{k}") for k in range(2)]
    free = gate.select_gate(rows)["chosen"]
    assert free["tpr"] == 1.0 and free["tnr"] == pytest.approx(4 / 6)
    floored = gate.select_gate(rows, min_kept=0.8)["chosen"]
    assert floored["tnr"] >= 0.8 and floored["tpr"] == 0.0
    with pytest.raises(Exception, match="no gate leaves 100% .*lower --min-kept"):
        gate.select_gate(rows, margins=(0.05,), min_kept=1.0)  # every signal above 0.05x: all handed over
