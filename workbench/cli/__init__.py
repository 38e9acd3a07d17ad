"""The `workbench` console script: one subcommand per user story.

Each subcommand lives in `workbench/cli/<name>.py` and exposes `register(subparsers)`, which
adds its parser and sets `func`. Heavy imports (PyBullet, torch, OMPL) happen inside `func`, so
`workbench --help` is instant. While `func` runs, the library's log messages are shown on stdout
(`workbench.cli.console`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from workbench.cli import paths
from workbench.cli.console import console_logging
from workbench.cli.help import examples
from workbench.errors import UserError

VERBOSE_HELP = "show PyBullet's own messages (build time, EGL device, ...), silenced by default"

# Order is the table of contents printed by `workbench --help`.
COMMAND_MODULES = [
    "scene",
    "teleop",
    "collect",
    "dataset",
    "export",
    "import_",
    "view",
    "train",
    "eval",
    "plan_dataset",
    "generate",
    "run",
    "compare",
    "experiment",
    "demo",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="workbench",
        description="Scoop Workbench: teach, plan, learn and execute robot scooping in PyBullet. "
                    "`workbench COMMAND --help` shows a command's options and an example.",
        **examples("workbench demo --out runs/demo",
                   "# the whole story on a small default (a few minutes on 2 CPU cores)",
                   "workbench scene --bowl green --position s4 --out runs/scene"),
    )
    parser.add_argument("--version", action="version", version=version_line(),
                        help="print the workbench's version and exit")
    parser.add_argument("--verbose", action="store_true", help=VERBOSE_HELP)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"workbench.cli.{name}")
        module.register(sub)
    _add_verbose_to_commands(parser)
    return parser


def version_line() -> str:
    """`workbench --version`: the installed distribution's version (the package's own when not installed),
    the same on every machine (the README shows it)."""
    from importlib.metadata import PackageNotFoundError, version

    from workbench import __version__

    try:
        installed = version("scoop-workbench")
    except PackageNotFoundError:
        installed = __version__
    return f"workbench {installed}"


def _add_verbose_to_commands(parser: argparse.ArgumentParser) -> None:
    """--verbose also after a command (`workbench scene --verbose`, `workbench train dcae --verbose`).
    SUPPRESS keeps a command's default from overwriting a global `workbench --verbose`."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                command.add_argument("--verbose", action="store_true", default=argparse.SUPPRESS, help=VERBOSE_HELP)
                _add_verbose_to_commands(command)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    if args.verbose:
        from workbench.sim.quiet import VERBOSE_ENV

        os.environ[VERBOSE_ENV] = "1"  # in the environment, so worker processes inherit it
    paths.forget_created()
    try:
        with console_logging():
            result = args.func(args)
    except UserError as err:
        # Bad input, with a message that names the fix. Anything else is a bug: its traceback shows.
        print(f"workbench {args.command}: error: {err}", file=sys.stderr)
        paths.remove_empty_created()
        return 2
    except KeyboardInterrupt:
        print(f"workbench {args.command}: interrupted; rerun the same command to resume.", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `workbench dataset info F | head` closed the pipe: no traceback for that
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit's flush finds no pipe
        return 1
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
