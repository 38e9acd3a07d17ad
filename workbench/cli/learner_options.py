"""`--learner` (`run`, `compare`): which kind of LSTM the run expects, checked against the checkpoint before any
work, so a force-aware run on a checkpoint without the force (or the paper's row on a force-aware one) is refused
with one line instead of running the wrong learner.

The checkpoint decides what the learned policy reads and predicts (its `LSTMConfig`); `--learner` only says what
the user means to run: `paper` (features + joints, the paper's), `clock` (the paper's + the steps since the scoop
began, `train lstm --phase`), `force-aware` (the contact force predicted, read too unless trained with
`--force-output-only`; `train lstm --force`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.errors import UserError

LEARNERS = ("paper", "clock", "force-aware")
_TRAIN_FLAGS = {"paper": "", "clock": " --phase", "force-aware": " --force"}


def add_learner(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--learner", choices=LEARNERS,
                        help="refuse an --lstm checkpoint that is not this kind of learner: paper (features + "
                             "joints), clock (+ the steps since the scoop began, train lstm --phase), force-aware "
                             "(the contact force predicted, train lstm --force); default: whatever --lstm is")


def learner_kind(config) -> str:
    """The kind of an `LSTMConfig`: force-aware (any force), else clock (a phase input), else paper."""
    if config.force_dim:
        return "force-aware"
    return "clock" if config.phase_input else "paper"


def describe_learner(config) -> str:
    """An `LSTMConfig` in the words of `train lstm`'s flags."""
    parts = []
    if config.force_dim:
        parts.append("the contact force predicted, not read" if not config.force_input
                     else "the contact force in input and output")
    if config.phase_input:
        parts.append("a clock")
    if config.joint_target != "absolute":
        parts.append(f"joint {config.joint_target}s")
    if config.chunk > 1:
        parts.append(f"chunks of {config.chunk}")
    return "the paper's LSTM" + (f" with {', '.join(parts)}" if parts else "")


def check_learner(wanted: str | None, lstm: Path | None) -> None:
    """Refuse (UserError, one line) an LSTM checkpoint that is not the `--learner` kind asked for."""
    if wanted is None or lstm is None:
        return
    from learners.checkpoint import read_checkpoint
    from learners.configs import LSTMConfig

    config = LSTMConfig.from_dict(read_checkpoint(lstm, "lstm")["config"])
    kind = learner_kind(config)
    if kind != wanted:
        raise UserError(f"--learner {wanted}: {lstm} is a {kind} LSTM ({describe_learner(config)}): pass an LSTM "
                        f"trained with `workbench train lstm{_TRAIN_FLAGS[wanted]}`, or leave --learner out")
