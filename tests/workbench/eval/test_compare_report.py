"""`compare`'s statistics and files: Wilson intervals, grains spread, fallbacks by reason, --seeds cases, the
heatmap's panel per policy, the Ray backend's refusal. The scoops are stubs (rows written like run_case's)."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from workbench.cli import main
from workbench.eval import evaluation
from workbench.eval.evaluation import make_cases
from workbench.eval.heatmap import heatmap_figure
from workbench.eval.report import fallback_reasons, summarize
from workbench.eval.stats import wilson_interval


def test_wilson_interval_matches_the_hand_computed_values():
    # 8 of 10, z = 1.96: centre (0.8 + 1.96^2 / 20) / (1 + 1.96^2 / 10) = 0.99208 / 1.38415 = 0.71674; half-width
    # 1.96 sqrt(0.8 * 0.2 / 10 + 1.96^2 / 400) / 1.38415 = 1.96 * 0.16001 / 1.38415 = 0.22658: (0.4902, 0.9433).
    lo, hi = wilson_interval(8, 10)
    assert (lo, hi) == (pytest.approx(0.4902, abs=1e-4), pytest.approx(0.9433, abs=1e-4))
    # 10 of 10: (1 + 0.19208) / 1.38415 = 0.86124, half 1.96 * 0.098 / 1.38415 = 0.13877: not the zero-width (1, 1).
    assert wilson_interval(10, 10) == (pytest.approx(0.7225, abs=1e-4), 1.0)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_wilson_interval_from_scipy_gives_the_hand_written_formulas_numbers():
    """scipy's interval against the formula the report computed before it used scipy, for every k of n <= 40."""
    z = 1.959963984540054  # the standard normal's 97.5 % quantile

    def hand_written(k: int, n: int) -> tuple[float, float]:
        p, z2 = k / n, z * z
        centre = (p + z2 / (2 * n)) / (1.0 + z2 / n)
        half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1.0 + z2 / n)
        return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))

    for n in range(1, 41):
        for k in range(n + 1):
            assert wilson_interval(k, n) == pytest.approx(hand_written(k, n), abs=1e-15, rel=0), (k, n)


def _row(policy, position, trial, success, grains, switches=(), **extra) -> dict:
    return {"policy": policy, "position": position, "trial": trial, "success": success, "grains": grains,
            "duration": 10.0, "learned_share": 0.5, "fallbacks": sum(s["to_policy"] == "planner" for s in switches),
            "switches": list(switches), "bowl": "yellow", "volume": "high", "seed": trial, **extra}


def _switch(kind, signal="", to="planner"):
    return {"t": 0.3, "from_policy": "learned", "to_policy": to, "reason": f"{kind} {signal}", "kind": kind,
            "signal": signal}


def test_summary_has_intervals_grain_spread_and_fallback_reasons():
    rows = [_row("hybrid", "s1", 0, True, 10, [_switch("confidence", "novelty")]),
            _row("hybrid", "s1", 1, True, 20, [_switch("confidence", "novelty")]),
            _row("hybrid", "s1", 2, True, 30, [_switch("force")]),
            _row("hybrid", "s1", 3, False, 0, [_switch("protective_stop"), _switch("planner_failure", to="none")]),
            _row("planner", "s1", 0, False, 1, planner_failure="no bowl found")]
    s = summarize(rows)["hybrid"]["s1"]
    assert (s["trials"], s["successes"], s["success_rate"]) == (4, 3, 0.75)
    assert s["success_ci95"] == list(wilson_interval(3, 4))
    assert s["grains"] == 15.0  # the mean over every run, the failure's 0 included
    assert s["grains_success_median"] == 20.0 and s["grains_success_iqr"] == [15.0, 25.0]
    assert s["fallback_reasons"] == {"confidence: novelty": 2, "force": 1, "planner failure": 1,
                                     "protective stop": 1}
    assert s["fallbacks"] == 4
    planner = summarize(rows)["planner"]["all"]
    assert planner["grains_success_median"] is None and planner["fallback_reasons"] == {"planner failure": 1}
    unclassified = {"t": 0, "from_policy": "learned", "to_policy": "planner", "reason": "x"}  # a policy without kinds
    assert fallback_reasons([_row("mixed", "s1", 0, True, 5, [unclassified])]) == {"other": 1}


def test_the_heatmap_has_a_panel_per_policy_and_gate():
    rows = [_row(p, pos, 0, ok, 5) for p in ("learned", "planner", "hybrid", "hybrid-placement")
            for pos, ok in (("grid_0_0", p != "learned"), ("s1", True))]
    fig = heatmap_figure(rows)
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible() and ax.get_title()]
    assert titles == ["hybrid (confidence gate): 2/2 succeeded", "hybrid (placement gate): 2/2 succeeded",
                      "learned: 1/2 succeeded", "planner: 2/2 succeeded"]
    colourbar = [ax for ax in fig.axes if ax.get_ylabel().startswith("grid cell: share")]
    assert len(colourbar) == 1
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "grey grid cell: not run" in labels and "named position: not run" in labels
    assert heatmap_figure([]) is None
    grains = heatmap_figure([_row("learned", "grid_0_0", 0, False, 0), _row("learned", "s1", 0, True, 5),
                             _row("planner", "grid_0_0", 0, True, 12)], metric="grains")
    titles = [ax.get_title() for ax in grains.axes if ax.get_visible() and ax.get_title()]
    assert titles == ["learned: 2.5 grains a scoop", "planner: 12.0 grains a scoop"]  # a failure's 0 counts
    assert "s1: 5" in [t.get_text() for t in grains.axes[0].texts]  # a named position's value, written
    assert any(ax.get_ylabel().startswith("grains in the spoon per scoop") for ax in grains.axes)
    with pytest.raises(ValueError, match="success or grains"):
        heatmap_figure(rows, metric="speed")
    # A free placement is drawn where it is, in its run's colour, and explained.
    placed = heatmap_figure([_row("learned", "xy_0.532_-0.083", 0, True, 5), _row("learned", "s1", 0, False, 0)])
    squares = [c for c in placed.axes[0].collections if c.get_paths() and len(c.get_offsets()) == 1
               and tuple(np.round(c.get_offsets()[0], 3)) == (0.532, -0.083)]
    assert len(squares) == 1
    legend = [t.get_text() for t in placed.legends[0].get_texts()]
    assert "free placement (xy_X_Y): its mean, on the cells' scale" in legend


@pytest.fixture
def stub_runs(monkeypatch):
    """Replace the scoop by a row written like run_case's: the hybrid succeeds, the planner fails at s2."""
    ran = []

    def fake_run_case(case, out_dir, stamp=None):
        ran.append(case)
        ok = not (case.policy == "planner" and case.position == "s2")
        switches = [_switch("confidence", "surprise")] if case.policy.startswith("hybrid") else []
        row = {**asdict(case), "success": ok, "grains": 10 + case.trial if ok else 0, "spilled": 0, "duration": 1.0,
               "learned_share": 0.5, "fallbacks": len(switches), "switches": switches, "latency_ms": 1.0,
               "real_time_factor": 1.0, "bowl_xy": [0.5, 0.0], "stamp": stamp}
        if case.policy.startswith("hybrid"):
            row["gate"] = {"mode": "confidence", "margin": 2.0, "persistence": 3, "signals": None,
                           "source": "default"}
        (Path(out_dir) / "cases" / f"{case.name}.json").write_text(json.dumps(row))
        return row

    monkeypatch.setattr(evaluation, "run_case", fake_run_case)
    monkeypatch.setattr(evaluation, "can_share_cells", lambda: False)  # every case through the stub
    return ran


def _checkpoints(tmp_path: Path) -> Path:
    import torch

    from learners.checkpoint import FORMAT, state_fingerprint

    fingerprints = {}
    for kind, value in (("dcae", 1.0), ("lstm", 2.0)):
        state = {"w": torch.full((3,), value)}
        payload = {"format": FORMAT, "format_version": 1, "kind": kind, "config": {}, "state_dict": state,
                   "fingerprint": state_fingerprint(state), "normalisation": {}, "calibration": {}, "provenance": {},
                   "training": {}, "versions": {}}
        if kind == "lstm":
            payload["dcae"] = {"path": "DCAE.pt", "fingerprint": fingerprints["dcae"]}
        fingerprints[kind] = payload["fingerprint"]
        torch.save(payload, tmp_path / f"{kind}.pt")
    return tmp_path / "lstm.pt"


def test_seeds_make_independent_cases_the_same_for_every_policy():
    cases = make_cases(["learned", "hybrid-both"], ["s1", "grid_3_7", "grid4x4_1_2", "xy_0.51_0"], 3, base_seed=5)
    assert len(cases) == 2 * 4 * 3 and len({c.name for c in cases}) == len(cases)
    seeds = {(c.position, c.trial): c.seed for c in cases if c.policy == "learned"}
    assert seeds == {(c.position, c.trial): c.seed for c in cases if c.policy == "hybrid-both"}  # paired
    assert sorted(seeds.values()) == sorted(5 + 1000 * k + i for i in range(4) for k in range(3))
    assert cases[0].cell_kwargs() == {"bowl": "yellow", "volume": "high", "seed": 5, "position": "s1"}
    assert make_cases(["learned"], ["grid4x4_1_2"], 1)[0].cell_kwargs()["bowl_xy"] == (0.475, 0.025)
    with pytest.raises(ValueError, match="unknown position 'grid_x'"):
        make_cases(["learned"], ["grid_x"], 1)
    with pytest.raises(ValueError, match="positions repeat"):
        make_cases(["learned"], ["s1", "s1"], 1)


def test_compare_seeds_report_and_results(tmp_path, stub_runs, capsys):
    lstm = _checkpoints(tmp_path)
    out = tmp_path / "cmp"
    assert main(["compare", "--policies", "planner,hybrid,hybrid-placement", "--positions", "s1,s2", "--seeds", "3",
                 "--workers", "1", "--lstm", str(lstm), "--out", str(out)]) == 0
    assert len(stub_runs) == 3 * 2 * 3
    assert {c.trial for c in stub_runs} == {0, 1, 2}
    printed = capsys.readouterr().out
    assert "note: hybrid confidence gate: margin 2x, persistence 3" in printed
    assert f"{'planner':16s} success 3/6 = 50 % (95 % 19-81 %)" in printed  # names padded to hybrid-placement
    results = json.loads((out / "results.json").read_text())
    planner = results["summary"]["planner"]
    assert planner["s2"]["successes"] == 0 and planner["s2"]["success_ci95"] == pytest.approx([0.0, 0.5615], abs=1e-4)
    assert planner["s1"]["grains_success_median"] == 11.0 and planner["s1"]["grains_success_iqr"] == [10.5, 11.5]
    assert results["summary"]["hybrid"]["all"]["fallback_reasons"] == {"confidence: surprise": 6}
    assert set(results["gates"]) == {"hybrid", "hybrid-placement"}
    info = json.loads((out / "eval_info.json").read_text())  # lerobot-eval's eval_info, also in results.json
    assert info == results["eval_info"] and info["overall"]["n_episodes"] == 18 and len(info["per_episode"]) == 18
    assert info["per_group"]["planner"]["pc_success"] == 50.0 and info["overall"]["eval_s"] > 0
    assert info["per_group"]["planner"]["seeds"] == sorted({c.seed for c in stub_runs if c.policy == "planner"})
    report = (out / "report.md").read_text()
    assert "| planner | **all** | 6 | 3/6 = 50 % | 19–81 % | 5.5 / 11 [10.5–11.5] |" in report
    assert "| hybrid | **all** | 6 | 6/6 = 100 % | 61–100 % |" in report and "confidence: surprise 6" in report
    assert (out / "heatmap.png").stat().st_size > 0
    stamp = json.loads((out / "cases" / "hybrid-placement__s1__00.json").read_text())["stamp"]
    assert stamp["gate"] == {"mode": "placement"}
    hybrid = json.loads((out / "cases" / "hybrid__s1__00.json").read_text())["stamp"]
    assert hybrid["gate"] == {"mode": "confidence", "margin": 2.0, "persistence": 3, "signals": None}
    # The old flag still works, and resumes the same cases.
    assert main(["compare", "--policies", "planner", "--positions", "s1,s2", "--trials", "3", "--workers", "1",
                 "--out", str(out)]) == 0 and len(stub_runs) == 18


def test_a_gate_selected_on_compared_positions_is_flagged_and_ray_absent_is_one_line(tmp_path, stub_runs, capsys):
    from learners.checkpoint import read_checkpoint
    from workbench.execution.gate import settings_path

    lstm = _checkpoints(tmp_path)
    settings_path(lstm).write_text(json.dumps({
        "format": "scoop-workbench/gate", "lstm_fingerprint": read_checkpoint(lstm, "lstm")["fingerprint"],
        "margin": 3.0, "persistence": 2, "signals": ["novelty"], "validation": {"positions": ["s2", "xy_0.51_0"]}}))
    out = tmp_path / "cmp"
    assert main(["compare", "--policies", "hybrid", "--positions", "s1,s2", "--seeds", "1", "--workers", "1",
                 "--lstm", str(lstm), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "the gate was selected on s2, which this comparison runs too" in printed
    assert "the gate was selected on s2" in (out / "report.md").read_text()
    stamp = json.loads((out / "cases" / "hybrid__s1__00.json").read_text())["stamp"]
    assert stamp["gate"] == {"mode": "confidence", "margin": 3.0, "persistence": 2, "signals": ["novelty"]}
    try:
        import ray  # noqa: F401
    except ImportError:
        assert main(["compare", "--policies", "planner", "--positions", "s3", "--backend", "ray",
                     "--out", str(tmp_path / "ray")]) == 2
        err = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
        assert len(err) == 1 and "pip install 'scoop-workbench[ray]'" in err[0]
        assert not (tmp_path / "ray" / "cases").exists()


def test_reach_and_yield_pair_each_policy_with_the_planner_and_the_learned_yield():
    from workbench.eval.report import mixing_goals

    at_s1, away = {"bowl_xy": [0.5, 0.0]}, {"bowl_xy": [0.41, -0.09]}
    learned_at_s1 = [_row("learned", "s1", k, True, grains, **at_s1) for k, grains in enumerate((30, 20, 25, 25, 25))]
    rows = [*learned_at_s1, _row("learned", "grid_0_0", 0, True, 90, **away),  # away from s1: not the learned yield
            _row("planner", "s1", 0, True, 10, **at_s1), _row("planner", "s1", 1, False, 2, **at_s1),
            _row("planner", "grid_0_0", 0, True, 12, **away),
            _row("mixed", "s1", 0, True, 24, **at_s1), _row("mixed", "s1", 1, True, 16, **at_s1),
            _row("mixed", "grid_0_0", 0, False, 0, **away)]
    goals = mixing_goals(rows, [(0.5, 0.0)])
    mixed = goals["mixed"]
    assert mixed["learned_grains_at_demonstrated"] == 25.0 and mixed["learned_successes_at_demonstrated"] == 5
    assert mixed["grains_per_success"] == 20.0 and mixed["grains_ratio"] == pytest.approx(0.8)
    assert mixed["success_rate"] == pytest.approx(2 / 3) and mixed["planner_success_rate"] == pytest.approx(2 / 3)
    assert (mixed["won_vs_planner"], mixed["lost_vs_planner"]) == (1, 1)  # s1 seed 1 won, grid_0_0 lost
    assert mixing_goals(rows, None)["mixed"]["grains_ratio"] is None  # no demonstrated positions: no yield
    # Fewer learned successes than MIN_YIELD_SUCCESSES (one scoop's grains) are no yardstick: no ratio, and the
    # report says how many there were.
    from workbench.eval.report import MIN_YIELD_SUCCESSES, _goal_lines

    few = mixing_goals(rows[MIN_YIELD_SUCCESSES - 1:], [(0.5, 0.0)])
    assert few["mixed"]["grains_ratio"] is None and few["mixed"]["learned_successes_at_demonstrated"] == 1
    assert "succeeded 1 time at its demonstrated positions, fewer than the 5" in "\n".join(_goal_lines(few))


def test_failures_say_where_and_why_each_policy_fails():
    from workbench.eval.report import failures

    rows = [_row("learned", "grid_0_0", 0, False, 0), _row("learned", "s1", 0, False, 3, protective_stops=2),
            _row("learned", "s2", 0, False, 2), _row("learned", "s3", 0, True, 9),
            _row("planner", "s2", 0, False, 0, planner_failure="no bowl found")]
    f = failures(rows)
    assert f["learned"]["causes"] == {"missed": 1, "protective stop": 1, "too few grains": 1}
    assert f["learned"]["cells"] == ["s1", "s2", "grid_0_0"]  # named positions first, then the grid
    assert f["learned"]["by_scene"] == {"yellow/high": [3, 4]}
    assert f["planner"]["causes"] == {"planner failure": 1}


def test_the_payload_check_is_scored_against_the_learned_outcome_of_the_same_case():
    from workbench.eval.report import payload_checks

    grain = 0.0044
    learned = [_row("learned", "grid_1_1", k, ok, g) for k, (ok, g) in enumerate([(True, 20), (False, 3), (False, 0),
                                                                                  (True, 6)])]
    # Weighed at the learned scoop's end: 20 grains pass; 3 grains and a stuck spoon (2 N) are caught; a success
    # that weighed 4 grains (6 after the lift: grains still settling into the spoon) is sent to the planner
    # needlessly, yet weighs more than either failure: the ranking is perfect. A hybrid run that was not weighed
    # (handed over earlier) is not paired.
    hybrid = [_row("hybrid-payload", "grid_1_1", k, True, 20, payload_n=w)
              for k, w in enumerate([20 * grain, 3 * grain, 2.0, 4 * grain])]
    rows = learned + hybrid + [_row("hybrid", "grid_1_1", 0, True, 20), _row("planner", "grid_1_1", 0, True, 14)]
    (check,) = payload_checks(rows).values()
    assert check == {"weighed": 4, "learned_failures": 2, "caught": 2, "needless": 1, "auroc": 1.0}
    assert payload_checks(hybrid) == {}  # no learned runs to score against
