"""The README's cheap commands run as written and print the lines the README shows (issue 16).

Every ```console block of README.md is read as `$ COMMAND` lines, each followed by the lines it prints. A
command is run here when it is cheap: `--version`, `--help`, `scene`, `dataset info | validate | preview | video`
and the bad-input examples (an output of one `workbench X: error:` line). The others (teleop, collect, train,
run, compare, experiment, demo: minutes each) are transcripts of real runs, and the README's result tables
are regenerated from committed files (tests/test_readme_results.py).

Each command runs as a user would, in a fresh folder, as a subprocess (`python -m workbench.cli`), without
a display. The commands that read `runs/demo/demos.h5` (the demo's demonstrations) get a stand-in with the
same four episodes (keys, lengths, outcomes) and constant images. Tolerances: a scene's build time (the
bracketed seconds) is not compared, nor the stand-in's file size; every other number and word must match.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHEAP = re.compile(r"^workbench (--version|scene |dataset (info|validate|preview|video) )")

# The demo's demonstrations (`workbench dataset info runs/demo/demos.h5` in the README): key, frames, grains.
DEMO_EPISODES = [("exp1/s1/green/high/00", 109, 34), ("exp1/s1/green/low/00", 100, 21),
                 ("exp1/s1/yellow/high/00", 97, 31), ("exp1/s1/yellow/low/00", 104, 17)]


def console_commands(text: str) -> list[tuple[str, list[str]]]:
    """(command, the lines the README shows it printing) for every `$ ` line of every console block."""
    found = []
    for block in re.findall(r"```console\n(.*?)```", text, flags=re.S):
        for chunk in re.split(r"^\$ ", block, flags=re.M)[1:]:
            command, *lines = chunk.rstrip("\n").split("\n")
            found.append((command.split("  #")[0].strip(), lines))
    return found


def cheap(command: str, lines: list[str]) -> bool:
    bad_input = len(lines) == 1 and re.match(r"^workbench [\w-]+: error: ", lines[0]) is not None
    return bool(CHEAP.match(command)) or "--help" in command or bad_input


README_COMMANDS = [(c, lines) for c, lines in console_commands((ROOT / "README.md").read_text()) if cheap(c, lines)]


def _stand_in_demos(path: Path) -> None:
    from learners.episodes.spec import make_env_args
    from learners.episodes.store import EpisodeStore, actions_from_joint_pos

    store = EpisodeStore(path, make_env_args(rate_hz=10.0))
    for key, frames, grains in DEMO_EPISODES:
        _, position, bowl, volume, _ = key.split("/")
        joints = np.zeros((frames, 6), np.float32)
        obs = {"rgb": np.zeros((frames, 130, 130, 3), np.uint8), "depth": np.full((frames, 130, 130), 1.6, np.float32),
               "joint_pos": joints, "master_joint_pos": joints, "ft": np.zeros((frames, 6), np.float32)}
        store.put(key, obs, actions_from_joint_pos(joints), dict(bowl=bowl, volume=volume, position=position,
                  bowl_xy=(0.5, 0.0), seed=0, source="scripted", success=True, grains_scooped=grains))
    store.consolidate(remove_parts=True)


@pytest.fixture(scope="module")
def user_folder(tmp_path_factory) -> Path:
    """A fresh folder holding what the README's cheap commands read (nothing else of a checkout)."""
    folder = tmp_path_factory.mktemp("user")
    (folder / "runs" / "demo").mkdir(parents=True)
    _stand_in_demos(folder / "runs" / "demo" / "demos.h5")
    (folder / "runs" / "demos.h5").write_text("the train example's data: refused before it is read")
    (folder / "runs" / "models").mkdir()  # the train example's --out that is a folder
    return folder


def _masked(line: str, command: str) -> str:
    """The line with what may differ replaced: a scene's build time, the stand-in's file size."""
    if command.startswith("workbench scene"):
        line = re.sub(r"\[\d+(\.\d+)? s\]", "[T s]", line)
    if line.startswith("file size:"):  # the stand-in's constant images compress to almost nothing
        line = "file size: (not compared)"
    return line


def test_the_readme_has_cheap_commands_to_run():
    commands = [c for c, _ in README_COMMANDS]
    assert any(c.startswith("workbench scene") for c in commands)
    assert any(c.startswith("workbench dataset info") for c in commands)
    assert any(c.startswith("workbench --version") for c in commands)
    assert sum(1 for _, lines in README_COMMANDS if len(lines) == 1 and ": error: " in lines[0]) >= 3


@pytest.mark.parametrize(("command", "expected"), README_COMMANDS, ids=[c for c, _ in README_COMMANDS])
def test_a_readme_command_prints_what_the_readme_shows(user_folder, command, expected):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"} | {"OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-m", "workbench.cli", *shlex.split(command)[1:]], cwd=user_folder,
                         env=env, capture_output=True, text=True, timeout=120)
    wants_error = len(expected) == 1 and ": error: " in expected[0]
    assert (run.returncode == 2) if wants_error else (run.returncode == 0), run.stdout + run.stderr
    # Refusals are one line on stderr; results are stdout (progress bars go to stderr and vanish)
    printed = [line for line in (run.stderr if wants_error else run.stdout).splitlines() if line.strip()]
    if "--help" in command:  # the README shows no help text: it must run and end with examples
        assert "examples:" in run.stdout
        return
    assert [_masked(line, command) for line in printed] == [_masked(line, command) for line in expected]
