"""Help text shared by the subcommands: a usage example in every command's help (argparse epilog).

    sub.add_parser("scene", help=..., description=..., **examples("workbench scene --out runs/scene"))

argparse wraps an epilog into one paragraph, which would run the example commands together; the
formatter here wraps prose as usual and keeps the indented example lines as written.
"""

from __future__ import annotations

import argparse


class ExampleFormatter(argparse.HelpFormatter):
    """Wraps description and epilog text, but keeps lines indented by two spaces (commands) as they are."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        lines = []
        for line in text.splitlines():
            if line.startswith("  ") or not line.strip():
                lines.append(indent + line)
            else:
                lines.append(super()._fill_text(line, width, indent))
        return "\n".join(lines)


def examples(*commands: str) -> dict:
    """`add_parser` keywords for an epilog listing `commands`, one per line; a line starting with '#' is a
    comment shown as written after the command above it."""
    lines = ["examples:"] + [f"  {c}" if not c.startswith("#") else f"    {c}" for c in commands]
    return {"epilog": "\n".join(lines), "formatter_class": ExampleFormatter}
