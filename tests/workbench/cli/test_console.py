"""Library code logs, a command shows it: the messages reach stdout as plain lines only while a command runs,
and a program using the library can capture or silence them."""

from __future__ import annotations

import logging

from workbench.cli.console import console_logging


def test_a_command_shows_the_library_loggers_lines_on_stdout_as_they_were_printed(capsys):
    workbench_log, learners_log = logging.getLogger("workbench.data.recording"), logging.getLogger("learners.dcae_run")
    before = logging.getLogger("workbench").level, logging.getLogger("learners").level
    with console_logging():
        workbench_log.info("[1/1] teleop/s1/yellow/high/seed0: recording ...")
        learners_log.warning("DCAE: resuming after epoch 2 of dcae.state")
        workbench_log.debug("not shown")
    workbench_log.info("after the command: not on the console")
    assert capsys.readouterr().out == ("[1/1] teleop/s1/yellow/high/seed0: recording ...\n"
                                       "DCAE: resuming after epoch 2 of dcae.state\n")
    assert (logging.getLogger("workbench").level, logging.getLogger("learners").level) == before


def test_library_code_logs_instead_of_printing(tmp_path, capsys, caplog):
    from workbench.eval.paper import PaperReproduction, Scale

    run = PaperReproduction(tmp_path, Scale.named("small"), seed=0)
    with caplog.at_level(logging.INFO, logger="workbench"):
        run.say("1/5 demonstrations")
    assert capsys.readouterr().out == ""
    assert [r.getMessage() for r in caplog.records] == ["[paper/small] 1/5 demonstrations"]
