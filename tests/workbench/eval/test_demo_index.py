"""The demo's index: a resumed run says it resumed and keeps the first run's time; each video says which of
the report's runs it is (issue 16, items 4 and 6). No simulation: the index and its wording only."""

from __future__ import annotations

import json

from workbench.eval.demo import _describe, _write_index, report_row
from workbench.eval.evaluation import make_cases

SUMMARY = {"learned": {"all": {"success_rate": 1.0, "grains": 34.0, "learned_share": 1.0, "fallbacks": 0}}}


def test_a_rerun_keeps_the_first_runs_time_and_says_it_resumed(tmp_path):
    index = _write_index(tmp_path, SUMMARY, [], 174.0)
    assert "Finished in 174 s." in index.read_text()
    _write_index(tmp_path, SUMMARY, [], 2.0)
    text = index.read_text()
    assert ("Finished in 176 s over 2 sessions: the first took 174 s; this one resumed from the finished steps "
            "and took 2 s.") in text
    sessions = json.loads((tmp_path / "provenance.json").read_text())["sessions"]
    assert [s["seconds"] for s in sessions] == [174.0, 2.0] and all("commit" in s for s in sessions)


def test_a_video_names_the_reports_case_and_says_when_its_outcome_differs(tmp_path):
    row = {"success": True, "grains": 34}
    what = "learned at s1, yellow/high, seed 0"
    assert _describe(what, {"success": True, "grains": 34}, row) == f"{what}: the report's run (success, 34 grains)"
    other = _describe(what, {"success": False, "grains": 2}, row)
    assert other == (f"{what}: the report's case run again, with another outcome (failure, 2 grains; the report: "
                     f"success, 34 grains)")
    index = _write_index(tmp_path, SUMMARY, [(tmp_path / "learned_s1.mp4", other)], 10.0).read_text()
    assert f"- `learned_s1.mp4`: video of {other}; the bar is the slave's contact force" in index


def test_the_index_gives_each_policys_successes_per_position(tmp_path):
    summary = {"learned": {"s1": {"successes": 4, "trials": 4}, "s2": {"successes": 0, "trials": 1},
                           "all": {"success_rate": 0.8, "grains": 20.0, "learned_share": 1.0, "fallbacks": 0}}}
    text = _write_index(tmp_path, summary, [], 10.0).read_text()
    assert "| learned | 80 % | s1 4/4, s2 0/1 | 20.0 | 100 % | 0 |" in text


def test_a_video_is_judged_against_its_own_trials_row():
    # The demo runs the learned policy at s1 over four trials; its video films trial 0. Keyed by policy and position
    # alone, the index compared the video with trial 3's row and called the report's own run "another outcome".
    cases = make_cases(["learned"], ["s1"], 4)
    rows = [{"policy": c.policy, "position": c.position, "trial": c.trial, "grains": 40 - 3 * c.trial} for c in cases]
    assert report_row(rows, cases[0])["grains"] == 40
    assert report_row(rows, cases[3])["grains"] == 31
