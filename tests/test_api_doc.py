"""docs/api.md's examples run as written: every ```python block, in order, in one namespace.

The last example (a whole planned scoop in the loop, ~9 s) runs with `-m slow`; the scoop itself is
covered by tests/workbench/execution/.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def api_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), flags=re.S)


def _run_blocks(blocks: list[str], cwd: Path, monkeypatch) -> None:
    monkeypatch.chdir(cwd)  # later blocks use the files earlier ones wrote, as a reader following the page would
    namespace: dict = {}
    for k, block in enumerate(blocks):
        exec(compile(block, f"docs/api.md block {k}", "exec"), namespace)  # noqa: S102 - our own documentation


def test_the_api_page_has_the_examples_the_issue_asks_for():
    text = "\n".join(api_blocks())
    for needle in ("ScoopCell(", "gymnasium.make(", "EpisodeStore(", "list_episodes(", "train_dcae_job(",
                   "train_lstm_job(", "run_episode("):
        assert needle in text, f"docs/api.md has no example using {needle}"
    assert "run_episode(" in api_blocks()[-1], "the slow example must stay the last block"


def test_the_api_examples_run(tmp_path, monkeypatch, capsys):
    _run_blocks(api_blocks()[:-1], tmp_path, monkeypatch)
    out = capsys.readouterr().out
    assert "valid (1 episode," in out and "runs/api_lstm.pt" in out


@pytest.mark.slow
def test_every_api_example_runs_including_a_whole_scoop(tmp_path, monkeypatch, capsys):
    _run_blocks(api_blocks(), tmp_path, monkeypatch)
    assert "planner" in capsys.readouterr().out
