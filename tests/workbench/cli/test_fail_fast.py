"""Every command checks its output paths, inputs, devices, the display and its numbers before any work, and
refuses with one line and exit status 2 (issue 15, "fail fast").

The heavy entry points (building a cell, collecting, planning, training, comparing) are replaced by a sentinel
that raises `WorkStarted`: a check that comes too late shows up as that exception, not as minutes of work.
Unwritable places are paths under /proc and files where a folder is expected: they refuse root too (the suite
runs as root in CI, and root writes through permission bits).
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from workbench.cli import main
from workbench.errors import UserError

UNWRITABLE_DIR = "/proc"  # exists, is a folder, and takes no new file, not even from root


class WorkStarted(Exception):
    """Raised by the stand-ins for the commands' work: the checks should have refused before."""


def _sentinel(*args, **kwargs):
    raise WorkStarted()


WORK = [("workbench.sim.cell", "ScoopCell.__init__"), ("workbench.eval.evaluation", "run_cases"),
        ("workbench.data.collection", "collect"), ("workbench.data.plan_dataset", "run_dataset"),
        ("workbench.eval.paper", "PaperReproduction.run"), ("workbench.eval.demo", "run_demo"),
        ("learners.jobs", "train_dcae_job"), ("learners.jobs", "train_lstm_job"),
        ("workbench.viz.preview", "preview")]


@pytest.fixture(autouse=True)
def no_work(monkeypatch, tmp_path):
    """Replace the commands' work by `_sentinel`, and run in an empty folder (run.json lands there)."""
    for module_name, attr in WORK:
        target = importlib.import_module(module_name)
        *owners, name = attr.split(".")
        for owner in owners:
            target = getattr(target, owner)
        monkeypatch.setattr(target, name, _sentinel)
    monkeypatch.chdir(tmp_path)


def refused(capsys, argv: list[str], *needles: str) -> str:
    """`workbench argv` exits 2 with one line on stderr containing every needle; returns that line."""
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith(f"workbench {argv[0]}: error: "), err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture
def a_file(tmp_path) -> Path:
    path = tmp_path / "a_file"
    path.write_text("keep me")
    return path


DIR_COMMANDS = [["scene", "--volume", "low"], ["compare", "--policies", "planner", "--positions", "s1"],
                ["experiment", "paper", "--device", "cpu"], ["demo", "--device", "cpu"]]


@pytest.mark.parametrize("command", DIR_COMMANDS, ids=lambda c: c[0])
def test_an_output_folder_that_is_a_file_is_refused(capsys, a_file, command):
    refused(capsys, [*command, "--out", str(a_file)], "is a file, not a folder")
    assert a_file.read_text() == "keep me"


@pytest.mark.parametrize("command", DIR_COMMANDS, ids=lambda c: c[0])
def test_an_unwritable_output_folder_is_refused(capsys, command):
    refused(capsys, [*command, "--out", UNWRITABLE_DIR], "cannot write in /proc")


def _file_commands(tmp_path: Path) -> dict[str, list[str]]:
    data = tmp_path / "data.h5"
    data.write_bytes(b"not read: the command is refused first")
    return {
        "teleop": ["teleop", "--out"], "collect": ["collect", "--experiment", "1", "--out"],
        "plan-dataset": ["plan-dataset", "--out"],
        "train-dcae": ["train", "dcae", "--data", str(data), "--device", "cpu", "--out"],
        "run-log": ["run", "--policy", "planner", "--log"], "run-record": ["run", "--policy", "planner", "--record"],
        "teleop-record": ["teleop", "--out", str(tmp_path / "demos.h5"), "--record"],
        "teleop-device-log": ["teleop", "--out", str(tmp_path / "demos.h5"), "--device-log"],
        "preview": ["dataset", "preview", str(data), "--out"],
    }


FILE_FLAGS = ["teleop", "collect", "plan-dataset", "train-dcae", "run-log", "run-record", "teleop-record",
              "teleop-device-log", "preview"]


@pytest.mark.parametrize("which", FILE_FLAGS)
def test_an_output_file_that_is_a_folder_is_refused(capsys, tmp_path, which):
    folder = tmp_path / "folder"
    folder.mkdir()
    refused(capsys, [*_file_commands(tmp_path)[which], str(folder)], "is a folder: give a file name")
    assert list(folder.iterdir()) == []  # no temporary left behind (train dcae left a 13 MB one)


@pytest.mark.parametrize("which", FILE_FLAGS)
def test_an_output_file_in_an_unwritable_place_is_refused(capsys, tmp_path, a_file, which):
    command = _file_commands(tmp_path)[which]
    name = "out.png" if which == "preview" else "out.h5"
    refused(capsys, [*command, f"{UNWRITABLE_DIR}/{name}"], "cannot write in /proc")
    refused(capsys, [*command, str(a_file / name)], f"{a_file} is a file, not a folder")


@pytest.mark.parametrize("which", ["teleop", "collect", "plan-dataset", "run-log", "run-record", "train-dcae",
                                   "teleop-record", "teleop-device-log"])
def test_missing_parent_folders_are_created_before_the_work(tmp_path, which):
    # One rule everywhere: --out DIR/new/x creates DIR/new (scene, train and demo did; the rest said
    # "create it first", and run --log found out only after the whole scoop).
    target = tmp_path / "new" / "deeper" / "out.h5"
    with pytest.raises(WorkStarted):
        main([*_file_commands(tmp_path)[which], str(target)])
    assert target.parent.is_dir() and not target.exists()


def test_a_read_only_folder_is_refused_when_permissions_apply(capsys, tmp_path):
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        try:  # an actual write: os.access says yes to root whatever the bits
            (folder / "probe").write_text("")
        except OSError:
            pass
        else:
            pytest.skip("this user writes through permission bits (root): the /proc cases cover it")
        refused(capsys, ["scene", "--out", str(folder)], "cannot write in")
        refused(capsys, ["collect", "--experiment", "1", "--out", str(folder / "x.h5")], "cannot write in")
    finally:
        folder.chmod(0o700)


# --- the display ----------------------------------------------------------------------------------------

DISPLAY_COMMANDS = [["teleop", "--device", "keyboard"], ["teleop", "--device", "spacemouse"],
                    ["teleop", "--gui"], ["scene", "--gui"], ["run", "--policy", "planner", "--gui"]]


@pytest.mark.parametrize("display", [None, ":97"], ids=["unset", "no-server"])
@pytest.mark.parametrize("command", DISPLAY_COMMANDS, ids=" ".join)
def test_a_window_without_a_display_is_one_line_naming_the_way_out(capsys, monkeypatch, tmp_path, command, display):
    if display is None:
        monkeypatch.delenv("DISPLAY", raising=False)
    else:
        assert not Path("/tmp/.X11-unix/X97").exists()
        monkeypatch.setenv("DISPLAY", display)
    if sys.platform != "linux":
        pytest.skip("only X11 needs DISPLAY")
    argv = [*command, "--out", str(tmp_path / "demos.h5")] if command[0] == "teleop" else command
    err = refused(capsys, argv, "needs a display", "xvfb-run")
    if "--device" in command:
        assert "--device scripted" in err


def test_keyboard_teleop_without_a_display_refuses_instead_of_hanging(tmp_path):
    # In a fresh interpreter with the real PyBullet: it used to hang forever after "cannot connect to X server".
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    # The timeout is the hang guard (TimeoutExpired fails the test); how fast it returns is not asserted here,
    # as a wall-clock bound flakes on a loaded machine.
    done = subprocess.run([sys.executable, "-m", "workbench.cli", "teleop", "--device", "keyboard",
                           "--out", str(tmp_path / "demos.h5")], capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "--device scripted" in done.stderr, done.stderr


# --- devices and values ---------------------------------------------------------------------------------

@pytest.mark.parametrize("command", [["train", "dcae", "--data", "DATA", "--out", "m.pt"],
                                     ["train", "lstm", "--data", "DATA", "--dcae", "DATA", "--out", "m.pt"],
                                     ["experiment", "paper", "--out", "e"], ["demo", "--out", "d"]],
                         ids=lambda c: c[0])
@pytest.mark.parametrize("device", ["tpu", "cuda", "cuda:7"])
def test_an_unavailable_training_device_is_refused_before_the_work(capsys, tmp_path, command, device):
    import torch

    if torch.cuda.device_count() > (7 if device == "cuda:7" else 0 if device == "cuda" else 10**6):
        pytest.skip(f"this machine has {device}")
    data = tmp_path / "data.h5"
    data.write_bytes(b"")
    argv = [str(data) if a == "DATA" else a for a in command]
    refused(capsys, [*argv, "--device", device], f"--device {device!r}" if device == "tpu" else f"--device {device}")
    assert not (tmp_path / "e").exists() and not (tmp_path / "d").exists()


@pytest.mark.parametrize("argv, needle", [
    (["run", "--policy", "planner", "--max-seconds", "inf"], "--max-seconds must be a finite number"),
    (["run", "--policy", "planner", "--tick-hz", "nan"], "--tick-hz must be a finite number"),
    (["run", "--policy", "planner", "--policy-hz", "0"], "--policy-hz must be greater than 0"),
    (["teleop", "--out", "d.h5", "--max-seconds", "0"], "--max-seconds must be at least 0.1"),
    (["teleop", "--out", "d.h5", "--rate", "inf"], "--rate must be a finite number"),
    (["collect", "--experiment", "1", "--out", "d.h5", "--positions", ","], "--positions ',' names nothing"),
    (["compare", "--policies", ",", "--out", "c"], "--policies ',' names nothing"),
    (["train", "dcae", "--data", "d.h5", "--out", "m.pt", "--lr", "nan"], "--lr must be a finite number"),
    (["plan-dataset", "--out", "p.h5", "--rotation-step", "inf"], "--rotation-step must be a finite number"),
    (["scene", "--bowl-xy", "0.0,-0.85", "--out", "s"], "collides with the master's base"),
], ids=lambda v: v if isinstance(v, str) else " ".join(v[:3]))
def test_non_finite_empty_and_impossible_values_are_refused(capsys, argv, needle):
    refused(capsys, argv, needle)
    assert list(Path.cwd().iterdir()) == []  # nothing written, not even an empty folder


def test_an_empty_position_list_leaves_the_last_report_alone(capsys, tmp_path):
    out = tmp_path / "compare"
    out.mkdir()
    (out / "report.md").write_text("12 scoops")
    refused(capsys, ["compare", "--policies", "planner", "--positions", ",", "--out", str(out)],
            "--positions ',' names nothing")
    assert (out / "report.md").read_text() == "12 scoops" and sorted(os.listdir(out)) == ["report.md"]


def test_a_bowl_inside_the_masters_base_is_refused_by_the_config():
    from workbench.sim.cell import CellConfig
    from workbench.sim.layout import MASTER_BASE_XY

    with pytest.raises(UserError, match="master's base"):
        CellConfig(bowl_xy=MASTER_BASE_XY)
    CellConfig(bowl_xy=(MASTER_BASE_XY[0] + 0.45, MASTER_BASE_XY[1] + 0.3))  # clear of it: accepted


@pytest.mark.parametrize("argv", [["run", "--policy", "learned", "--lstm", "MODELS"],
                                  ["run", "--policy", "planner", "--dcae", "MODELS"],
                                  ["compare", "--lstm", "MODELS", "--out", "c"],
                                  ["train", "lstm", "--data", "D", "--dcae", "MODELS", "--out", "m.pt"]],
                         ids=lambda a: " ".join(a[:2]))
def test_a_folder_given_as_a_checkpoint_says_it_is_a_folder(capsys, tmp_path, argv):
    (tmp_path / "MODELS").mkdir()
    (tmp_path / "D").write_bytes(b"")
    refused(capsys, argv, "MODELS is a folder, not a file")


def test_reading_a_folder_as_a_checkpoint_says_it_is_a_folder(tmp_path):
    from learners.checkpoint import read_checkpoint

    with pytest.raises(UserError, match="is a folder, not a file"):
        read_checkpoint(tmp_path, "lstm")


def test_a_missing_recorded_dcae_names_the_flag(monkeypatch, tmp_path):
    import learners.predictor

    class Lstm:  # only what load_predictor reads before it looks for the DCAE
        dcae = {"path": str(tmp_path / "gone" / "DCAE.pt")}

    monkeypatch.setattr(learners.predictor, "load_lstm", lambda path: Lstm())
    with pytest.raises(UserError, match="--dcae DCAE.pt") as err:
        learners.predictor.load_predictor(tmp_path / "LSTM.pt")
    assert "gone/DCAE.pt" in str(err.value)


# --- dataset preview ------------------------------------------------------------------------------------

@pytest.fixture
def episode_file(tmp_path) -> Path:
    from learners.synthetic import write_episodes

    return write_episodes(tmp_path / "episodes.h5", [{"frames": 4}])


def test_preview_prints_the_path_it_wrote(capsys, monkeypatch, tmp_path, episode_file):
    monkeypatch.undo()  # the real preview (it is quick: 2 frames)
    monkeypatch.chdir(tmp_path)
    assert main(["dataset", "preview", str(episode_file), "--frames", "2", "--out", str(tmp_path / "sheet")]) == 0
    assert capsys.readouterr().out == f"wrote {tmp_path / 'sheet.png'}\n" and (tmp_path / "sheet.png").is_file()


def test_preview_of_an_episode_with_a_failed_checksum_is_one_line(capsys, monkeypatch, tmp_path, episode_file):
    import h5py

    monkeypatch.undo()
    monkeypatch.chdir(tmp_path)
    with h5py.File(episode_file, "r") as f:
        info = f["data/demo_0/obs/rgb"].id.get_chunk_info(1)  # frame 1's compressed chunk
    raw = bytearray(episode_file.read_bytes())
    raw[info.byte_offset + info.size // 2] ^= 0xFF
    episode_file.write_bytes(bytes(raw))
    # The readers' own one line (a failed digest) or the CLI's (h5py's failed checksum): either names validate.
    refused(capsys, ["dataset", "preview", str(episode_file), "--out", str(tmp_path / "sheet.png")],
            str(episode_file), "dataset validate")
    assert not (tmp_path / "sheet.png").exists()


@pytest.mark.parametrize("argv", [["run", "--policy", "planner"], ["collect", "--experiment", "1", "--out", "d.h5"],
                                  ["plan-dataset", "--out", "p.h5"], ["compare", "--policies", "planner", "--out", "c"],
                                  ["train", "dcae", "--data", "d.h5", "--out", "m.pt"]],
                         ids=lambda v: " ".join(v[:2]))
def test_a_negative_seed_is_refused_before_any_work(capsys, argv):
    # numpy's generators refuse it, but only deep inside the first worker (a traceback after the set-up)
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--seed", "-1"])
    assert exit_.value.code == 2
    assert "--seed: seeds are non-negative integers, got -1" in capsys.readouterr().err
    assert list(Path.cwd().iterdir()) == []


def test_a_negative_seed_is_refused_by_the_cell_config():
    from workbench.sim.cell import CellConfig

    with pytest.raises(UserError, match="non-negative integer"):
        CellConfig(seed=-1)


def test_a_refusal_after_the_output_folder_was_made_removes_it_again(capsys, tmp_path):
    # `eval gate` checks its margins after --out; the folders it created for it are empty and go again,
    # while a folder that was there before stays
    out = tmp_path / "new" / "gate"
    refused(capsys, ["eval", "gate", "--lstm", __file__, "--positions", "s1", "--margins", "-1", "--out", str(out)],
            "--margins must be positive")
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    refused(capsys, ["eval", "gate", "--lstm", __file__, "--positions", "s1", "--margins", "-1", "--out", str(kept)],
            "--margins must be positive")
    assert kept.is_dir()
