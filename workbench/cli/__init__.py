"""The `workbench` console script: one subcommand per user story.

Each subcommand lives in `workbench/cli/<name>.py` and exposes `register(subparsers)`, which
adds its parser and sets `func`. Heavy imports (PyBullet, torch, OMPL) happen inside `func`, so
`workbench --help` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Order is the table of contents printed by `workbench --help`.
COMMAND_MODULES = [
    "scene",
    "teleop",
    "collect",
    "dataset",
    "train",
    "plan_dataset",
    "run",
    "compare",
    "experiment",
    "demo",
]


class UserError(Exception):
    """A problem with the user's input: printed as one line, exit status 2, no traceback."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="workbench",
        description="Scoop Workbench: teach, plan, learn and execute robot scooping in PyBullet.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"workbench.cli.{name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        result = args.func(args)
    except (UserError, ValueError, FileNotFoundError) as err:
        # Our own validation raises ValueError / FileNotFoundError with messages that name the fix.
        print(f"workbench {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"workbench {args.command}: interrupted; rerun the same command to resume.", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
