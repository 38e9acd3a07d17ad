"""What the `FILE.parts/` shards beside a consolidated episode file hold, in one line for the user.

Every finished episode is first an atomic shard in `FILE.parts/` (that is what lets a killed collection
resume); consolidation copies them into FILE and keeps them, which doubles the space (half of the demo's
33 MB). The commands that consolidate, and the demo's index, say so with `parts_note`.
"""

from __future__ import annotations

from pathlib import Path


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB"):
        if n < 1000:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


def parts_note(path: str | Path, flag: bool = True) -> str | None:
    """One line about the shards beside `path` (None when there are none); `flag`: the command that wrote
    them has `--remove-parts` too."""
    parts = Path(f"{path}.parts")
    files = [p for p in parts.iterdir() if p.is_file() and not p.name.startswith(".")] if parts.is_dir() else []
    if not files:
        return None
    size = sum(p.stat().st_size for p in files)
    return (f"note: {parts}/ keeps {len(files)} of its episodes as shards too "
            f"({_size(size)}, to rebuild a lost file); `workbench dataset consolidate {path} --remove-parts` "
            f"deletes them{' (or --remove-parts on this command)' if flag else ''}")
