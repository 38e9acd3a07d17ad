"""The `.parts/` shards beside a consolidated episode file: say they are there, remove them on request.

Every finished episode is first an atomic shard in `FILE.parts/` (that is what makes a killed collection
resume); consolidation copies them into FILE and keeps them, so a lost or damaged FILE can be rebuilt.
They double the space (half of the demo's 33 MB), so each command that consolidates says so and offers
`--remove-parts`; the same option of `workbench dataset consolidate` removes them later.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.data.shards import parts_note

REMOVE_PARTS_HELP = ("delete the FILE.parts/ shards once their episodes are in FILE (kept by default: they "
                     "rebuild a lost FILE and let a later run resume)")


def add_remove_parts(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--remove-parts", action="store_true", help=REMOVE_PARTS_HELP)


def shards_line(path: str | Path, removed: bool) -> str | None:
    """After consolidating `path`: what became of its shards (None when there are none to mention)."""
    parts = Path(f"{path}.parts")
    if removed:
        return f"removed the shards in {parts}/" if not parts.exists() else parts_note(path)
    return parts_note(path)
