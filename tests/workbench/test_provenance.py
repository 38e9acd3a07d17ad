"""provenance.json: a session records the commit it started on, and where HEAD went while it ran."""

from __future__ import annotations

import json

from workbench import provenance


def test_a_session_keeps_its_starting_commit_and_says_where_head_moved(tmp_path, monkeypatch):
    states = iter([{"commit": "b" * 40, "dirty": False}, {"commit": "b" * 40, "dirty": False}])
    monkeypatch.setattr(provenance, "git_state", lambda root=None: next(states))
    started = {"commit": "a" * 40, "dirty": False}  # taken when the command began
    provenance.append_session(tmp_path, 12.0, started, cases=3)
    provenance.append_session(tmp_path, 1.0, {"commit": "b" * 40, "dirty": False})
    sessions = json.loads((tmp_path / provenance.PROVENANCE).read_text())["sessions"]
    assert sessions[0]["commit"] == "a" * 40 and sessions[0]["commit_at_end"] == "b" * 40
    assert sessions[1]["commit"] == "b" * 40 and "commit_at_end" not in sessions[1]
    assert sessions[0]["seconds"] == 12.0
