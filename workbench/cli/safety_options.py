"""`--force-limit`: the protective stop's limit, shared by `run`, `compare` and `teleop`."""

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
