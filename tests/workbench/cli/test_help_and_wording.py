"""Help, version and the wording of printed lines (issue 16, items 6-8): every option says what it does,
every command shows an example, counts are plural only when they should be, no "-0.000", and training
says how many threads it uses and why."""

from __future__ import annotations

import argparse
import os

import pytest

from workbench.cli import build_parser, main
from workbench.text import fixed, plural, xy_m


def _commands(parser: argparse.ArgumentParser, name: str = "workbench"):
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, child in action.choices.items():
                yield from _commands(child, f"{name} {sub}")


def test_every_option_has_help_and_every_command_an_example():
    missing_help, missing_example = [], []
    for name, parser in _commands(build_parser()):
        missing_help += [f"{name} {a.option_strings or a.dest}" for a in parser._actions
                         if not a.help and not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]
        if not (parser.epilog and "workbench " in parser.epilog):
            missing_example.append(name)
    assert not missing_help, missing_help
    assert not missing_example, missing_example


def test_examples_in_help_are_kept_on_their_own_lines(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    assert "examples:\n  workbench run --policy planner --position s4 --record runs/run_p4/p4.mp4\n" in out


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.startswith("workbench 0.")


def test_counts_and_numbers_read_as_written():
    assert plural(1, "episode") == "1 episode" and plural(0, "episode") == "0 episodes"
    assert plural(2, "trial") == "2 trials"
    assert fixed(-0.0001, 3) == "0.000" and fixed(-0.01, 3) == "-0.010" and fixed(0.5, 1) == "0.5"
    assert xy_m([0.46999836854876614, 0.05199161371590141]) == "(0.470, 0.052) m"
    assert xy_m([0.44, -7e-18]) == "(0.440, 0.000) m"


def test_a_finished_collection_rerun_says_so():
    from workbench.data.collection import CollectionSummary

    rerun = CollectionSummary(recorded=0, skipped=4, successes=0, frames=0, seconds=1.0, per_position={},
                              skipped_successes=4)
    assert rerun.format() == "nothing to record: all 4 demonstrations already there (4/4 successful)"
    one = CollectionSummary(recorded=1, skipped=0, successes=1, frames=100, seconds=20.0, per_position={"s1": (1, 1)})
    assert one.format().splitlines()[0] == "recorded 1 demonstration, 1/1 successful, 100 frames, 20 s"


def test_the_thread_count_is_the_free_cores_and_training_says_it(monkeypatch):
    import workbench.cores as cores

    monkeypatch.setattr(cores, "busy_cores", lambda: 1.1)
    monkeypatch.setattr(cores.os, "sched_getaffinity", lambda pid: {0, 1})
    assert cores.free_cores() == (2, 1)
    assert cores.thread_line("cpu", 1, cores.free_cores()) == "training on cpu with 1 CPU thread (1 of 2 cores free)"
    assert cores.thread_line("cpu", 2) == "training on cpu with 2 CPU threads (--threads)"
    monkeypatch.setattr(cores, "busy_cores", lambda: 7.5)
    assert cores.free_cores() == (2, 1)  # never below one
    monkeypatch.setattr(cores, "busy_cores", lambda: 0.2)
    monkeypatch.setattr(cores.os, "getloadavg", lambda: (2.0, 2.0, 2.0))  # a lagging load average is not read
    assert cores.free_cores() == (2, 2)
    monkeypatch.setattr(cores, "busy_cores", lambda: None)  # no /proc/stat: the load average
    assert cores.free_cores() == (2, 1)


def test_busy_cores_reads_the_machine_now():
    import workbench.cores as cores

    busy = cores.busy_cores(0.05)
    if busy is None:
        pytest.skip("no /proc/stat here")
    assert 0.0 <= busy <= (os.cpu_count() or 1) + 1e-6


def test_a_bad_thread_count_is_refused_before_training(capsys, tmp_path):
    data = tmp_path / "d.h5"
    data.write_bytes(b"x")
    assert main(["train", "dcae", "--data", str(data), "--out", str(tmp_path / "m.pt"), "--threads", "0"]) == 2
    assert "--threads must be at least 1" in capsys.readouterr().err
