"""`--force-limit` (the protective stop's limit: `run`, `compare`, `teleop`) and `--executor` (`run`, `compare`)."""

from __future__ import annotations

import argparse

from workbench.sim.safety import SafetyConfig


def add_force_limit(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--force-limit", type=float, default=SafetyConfig.force_limit, metavar="N",
                        help="protective stop: the slave's filtered wrist force limit (default %(default)g N, "
                             "UR's default; docs/execution.md)")


def safety_from_args(args: argparse.Namespace) -> SafetyConfig:
    """The `SafetyConfig` the flags name (a bad limit is a one-line UserError naming --force-limit)."""
    return SafetyConfig(force_limit=args.force_limit)


def add_executor(parser: argparse.ArgumentParser) -> None:
    from workbench.execution.loop_config import EXECUTORS, LoopConfig

    parser.add_argument("--executor", choices=EXECUTORS, default=LoopConfig.executor,
                        help="how targets reach the slave: bilateral (the default: through the force-reflecting "
                             "teleoperation controller, the policy in the operator's place, as the demonstrations "
                             "were made) or servo (the stiff joint servo stepped at --tick-hz, the executor of "
                             "results before 2026-12-22); docs/execution.md")
