"""Every result committed under docs/results/ says where it came from and what it shows (issue 32).

The rule (docs/results/README.md states it too):

- every folder directly under docs/results/ has a README.md saying what it shows (and, for a historical one,
  what superseded it), and a row in docs/results/README.md's table;
- every file under docs/results/ but a README.md is covered by a provenance.json: in its own folder or the
  nearest folder above it that has one (below docs/results/ itself). A folder of sub-results (compare/,
  execution/) has its provenance in each sub-folder; a run copied whole (demo/) in its top folder;
- every provenance.json names, for each session (each command that made part of the folder), the command, the
  commit of the code it ran and the machine; one written after the run says so ("reconstructed" or a "note");
- a sub-folder without a README.md of its own is named in the README.md of the nearest folder above it;
- committed checkpoints are .safetensors (a file that runs no code on load and carries its fingerprint), and
  they load.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
PROVENANCE, README = "provenance.json", "README.md"
COMMIT = re.compile(r"[0-9a-f]{7,40}")


def _folders() -> list[Path]:
    return sorted(p for p in RESULTS.iterdir() if p.is_dir())


def _covering(path: Path) -> Path | None:
    """The provenance.json of `path`'s folder or the nearest folder above it, below docs/results/."""
    for folder in path.parents:
        if folder == RESULTS:
            return None
        if (folder / PROVENANCE).is_file():
            return folder / PROVENANCE


def test_every_results_folder_has_a_readme():
    folders = _folders()
    assert folders, "docs/results/ holds no results"
    missing = [f.name for f in folders if not (f / README).is_file()]
    assert not missing, f"docs/results/ folders without a README.md saying what they show: {missing}"


def test_the_index_lists_every_folder():
    index = (RESULTS / README).read_text()
    unlisted = [f.name for f in _folders() if f"`{f.name}/`" not in index]
    assert not unlisted, f"docs/results/README.md's table lists no row for {unlisted}: add one (what, status)"


def test_every_result_file_is_covered_by_a_provenance():
    files = [p for p in RESULTS.rglob("*")
             if p.is_file() and p.parent != RESULTS and p.name not in (PROVENANCE, README)]
    uncovered = sorted({p.parent.relative_to(RESULTS).as_posix() for p in files if _covering(p) is None})
    assert not uncovered, (f"folders under docs/results/ whose files no provenance.json covers (in the folder or "
                           f"one above it): {uncovered}; write one (workbench.provenance's format)")


@pytest.mark.parametrize("path", sorted(RESULTS.rglob(PROVENANCE)),
                         ids=lambda p: p.parent.relative_to(RESULTS).as_posix())
def test_a_provenance_names_command_commit_and_machine(path):
    prov = json.loads(path.read_text())
    sessions = prov.get("sessions")
    assert isinstance(sessions, list) and sessions, f"{path}: no sessions (the commands that made the folder)"
    for k, s in enumerate(sessions):
        where = f"{path.relative_to(ROOT)}, session {k + 1}"
        assert isinstance(s.get("command"), str) and s["command"].strip(), f"{where}: no command"
        assert isinstance(s.get("commit"), str) and COMMIT.fullmatch(s["commit"]), f"{where}: no commit"
        assert isinstance(s.get("machine"), str) and s["machine"].strip(), f"{where}: no machine"
    if any("commit_source" in s or "machine_source" in s for s in sessions):
        assert prov.get("reconstructed"), f"{path}: a reconstructed provenance says how it was reconstructed"


def test_a_sub_folder_without_a_readme_is_named_in_the_one_above():
    unnamed = []
    for folder in sorted(p for p in RESULTS.rglob("*") if p.is_dir() and p.parent != RESULTS):
        if (folder / README).is_file():
            continue
        above = next(f for f in folder.parents if (f / README).is_file())
        if folder.name not in (above / README).read_text():
            unnamed.append(folder.relative_to(RESULTS).as_posix())
    assert not unnamed, f"sub-folders that neither have a README.md nor are named in the one above: {unnamed}"


def test_committed_checkpoints_are_safetensors_whose_weights_match_their_fingerprint():
    from learners.checkpoint import read_checkpoint
    from learners.checkpoint_file import is_safetensors

    assert not sorted(RESULTS.rglob("*.pt")), "commit checkpoints as .safetensors (python tools/convert_checkpoint.py)"
    for path in sorted(RESULTS.rglob("*.safetensors")):
        assert is_safetensors(path), path
        kind = "lstm" if path.name.startswith("lstm") else "dcae"
        assert len(read_checkpoint(path, kind)["fingerprint"]) == 64  # read_checkpoint checks the weights against it
