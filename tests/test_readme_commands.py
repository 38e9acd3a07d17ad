"""The README's commands run as written and print the lines the README shows (issues 16 and 32).

Every ```console block of README.md is read as `$ COMMAND` lines, each followed by the lines it prints, and every
command is checked one of three ways:

- cheap ones run here by default: `--version`, `--help`, `scene`, `dataset info | validate | preview | video`
  and the bad-input examples (an output of one `workbench X: error:` line);
- a command the README shows without output (plan-dataset, generate, compare, eval, experiment: its results are
  the README's regenerated sections, tests/test_readme_results.py) must parse as the CLI reads it;
- the transcripts of real runs (teleop, collect, train, run, export / import / view: minutes together) run under
  `-m slow`, in README order in one fresh folder (each reads what the ones before it wrote), and must print what
  the README shows but for what a clock measures (`WALL_CLOCK`).

Each command runs as a user would, in a fresh folder, as a subprocess (`python -m workbench.cli`), without
a display. The cheap commands that read `runs/demo/demos.h5` (the demo's demonstrations) get a stand-in with the
same four episodes (keys, lengths, outcomes) and constant images; under `-m slow` the stand-in's episodes are
checked against a real collection of the demo's (experiment 1, one repetition, seed 0: what `workbench collect
--experiment 1 --repetitions 1` in the README records), which the slow transcripts' `runs/demo2/` reads too.
Tolerances: a scene's build time (the bracketed seconds) is not compared, nor the stand-in's file size; every
other number and word must match.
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
DEMO_EPISODES = [("exp1/s1/green/high/00", 108, 35), ("exp1/s1/green/low/00", 98, 22),
                 ("exp1/s1/yellow/high/00", 96, 39), ("exp1/s1/yellow/low/00", 103, 18)]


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


ALL_COMMANDS = console_commands((ROOT / "README.md").read_text())
README_COMMANDS = [(c, lines) for c, lines in ALL_COMMANDS if cheap(c, lines)]
SHOWN_WITHOUT_OUTPUT = [c for c, lines in ALL_COMMANDS if not lines and not cheap(c, lines)]
TRANSCRIPTS = [(c, lines) for c, lines in ALL_COMMANDS if lines and not cheap(c, lines)]

# What a clock measures in the transcripts (wall time, throughput, the real-time factors, how many cores were
# free), masked on both sides; (command prefix, pattern, replacement). Progress bars go to stderr (not compared),
# so the README shows none in its console blocks.
WALL_CLOCK = [
    ("", r"\[\d+(\.\d+)? s\]", "[T s]"),
    ("workbench collect", r", \d+ s$", ", T s"),
    ("workbench train", r"with \d+ CPU threads? \(.*\)$", "with N CPU threads (free cores)"),
    ("workbench train", r"\d+ images/s", "N images/s"),
    ("workbench train", r"(cpu|cuda), \d+(\.\d+)? s;", r"\1, T s;"),
    ("workbench train", r"\(\d+(\.\d+)? s for ", "(T s for "),
    # A trained model's figures (losses, thresholds, the one-step error) move with the CPU's kernels and the thread
    # count the free cores gave: compared are the crops, episodes, ensemble and which thresholds were calibrated.
    ("workbench train", r"(loss|held-out|error|surprise|feature_novelty|ensemble|force|novelty|mc_variance) "
                        r"\d+(\.\d+)?(e-?\d+)?", r"\1 F"),
    ("workbench run", r"\d+(\.\d+)? ms mean", "T ms mean"),
    ("workbench run", r"real-time factor \d+(\.\d+)?", "real-time factor R"),
    ("workbench run", r"\d+(\.\d+)?x", "Rx"),
    ("workbench run", r"\d+(\.\d+)? s of wall time", "T s of wall time"),
]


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


def test_every_readme_command_is_checked_one_of_three_ways():
    """Cheap ones run, commands shown without output parse, transcripts run under `-m slow`: the three cover every
    `$` line, and the slow runner knows how to run each transcript."""
    assert len(README_COMMANDS) + len(SHOWN_WITHOUT_OUTPUT) + len(TRANSCRIPTS) == len(ALL_COMMANDS)
    assert {c.split()[1] for c in SHOWN_WITHOUT_OUTPUT} >= {"plan-dataset", "generate", "compare", "experiment"}
    assert {c.split()[1] for c, _ in TRANSCRIPTS} >= {"teleop", "collect", "train", "run", "export", "import"}
    assert all(re.match(r"^(workbench |python -c |rerun rrd verify )", c) for c, _ in TRANSCRIPTS), TRANSCRIPTS


@pytest.mark.parametrize("command", SHOWN_WITHOUT_OUTPUT)
def test_a_readme_command_shown_without_output_parses(command):
    from workbench.cli import build_parser

    args = build_parser().parse_args(shlex.split(command)[1:])  # argparse exits (2) on what it cannot read
    assert callable(args.func)


def _clock_masked(line: str, command: str) -> str:
    for prefix, pattern, replacement in WALL_CLOCK:
        if command.startswith(prefix):
            line = re.sub(pattern, replacement, line)
    return line


def _argv(command: str) -> list[str]:
    words = shlex.split(command)
    if words[0] == "workbench":
        return [sys.executable, "-m", "workbench.cli", *words[1:]]
    if words[0] == "python":
        return [sys.executable, *words[1:]]
    return words  # rerun rrd verify: the rerun-sdk's own command line ([dev] extra), which reports on stderr


def _reads_the_demos(command: str) -> bool:
    return "runs/demo/demos.h5" in command or "runs/demo2/demos.h5" in command


@pytest.mark.slow
def test_the_readme_transcripts_print_what_the_readme_shows(tmp_path):
    """Every transcript in README order in one folder, the `dataset` commands on a real collection of the demo's
    demonstrations among them: minutes on 2 cores (collect and the two trainings most). Then the cheap tests'
    stand-in of those demonstrations is checked against the real ones."""
    import shutil

    from learners.data import list_episodes

    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"} | {"OMP_NUM_THREADS": "1"}
    collected = tmp_path / "runs" / "dev" / "exp1.h5"  # the README's `collect --experiment 1 --repetitions 1`
    differ = []
    for command, expected in ALL_COMMANDS:
        if (command, expected) not in TRANSCRIPTS and not _reads_the_demos(command):
            continue
        for demo in ("demo", "demo2"):  # the demo's four demonstrations are that collection (`workbench demo`)
            if f"runs/{demo}/demos.h5" in command and not (tmp_path / "runs" / demo / "demos.h5").exists():
                (tmp_path / "runs" / demo).mkdir(parents=True, exist_ok=True)
                shutil.copy(collected, tmp_path / "runs" / demo / "demos.h5")
        run = subprocess.run(_argv(command), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1800)
        wants_error = len(expected) == 1 and ": error: " in expected[0]
        assert run.returncode == (2 if wants_error else 0), f"{command}\n{run.stdout}{run.stderr}"
        out = run.stderr if wants_error or command.startswith("rerun ") else run.stdout
        printed = [_clock_masked(line, command) for line in out.splitlines() if line.strip()]
        shown = [_clock_masked(line, command) for line in expected]
        if printed != shown:
            differ.append(f"$ {command}\n  README:\n    " + "\n    ".join(shown) + "\n  printed:\n    "
                          + "\n    ".join(printed))
    assert not differ, "\n".join(differ)
    # The cheap tests' stand-in of the demo's demonstrations: the same episodes in the same order (what --episode N
    # picks), lengths and grains as the collection the demo makes (experiment 1, one repetition, seed 0).
    episodes = list_episodes([collected])
    assert [(e.plan_key, e.num_samples, e.grains_scooped) for e in episodes] == DEMO_EPISODES
    assert all(e.success for e in episodes)
