"""Which bowl and barley volume each cell of the plan dataset gets (`--bowl both`, `--volume both`).

The dataset plans ONE combination of bowl and volume per grid cell, so its size stays the paper's
grid² x poses x rotations (100 x 45 x 3 images "in total" in experiment 3) whatever the number of
combinations; planning every combination in every cell would multiply the physics time and the file by
that number, and change the ratio of planned to demonstrated images the DCAE is trained on. The
combinations are the bowls x volumes asked for, in `BOWL_NAMES` x `VOLUMES` order (bowl-major:
yellow/high, yellow/low, green/high, green/low with both); with n of them grid cell (i, j) gets

    n = 1:  the only one
    n = 2:  (i + j) mod 2             a checkerboard
    n = 4:  (i + floor(5 j / 2)) mod 4

and the k-th extra position (`extra_positions`) gets combination k mod n. The four-way rule is the
(i + 2 j) mod 4 diagonal with j // 2 added: going down a column (i) the combinations follow each other
cyclically, and the columns' offsets floor(5 j / 2) mod 4 run 0, 2, 1, 3, 2, 0, 3, 1, so any four
consecutive cells of a column, and any four consecutive cells of a row starting at an even column, hold
all four combinations, and no two neighbouring cells share one. On every grid from 1x1 to 100x100
(checked) the counts differ by at most one cell and every row and column holds every combination
(min(n, grid) of them): 25 each on the 10x10 grid, 7/6/6/6 on 5x5 (where (i + 2 j) mod 4 alone gives
8/5/7/5), one each on 2x2. The rule depends only on the cell, not on `--cells`, so a partial run and
its resume agree.
"""

from __future__ import annotations

from workbench.errors import UserError
from workbench.sim.layout import BOWL_NAMES, VOLUMES

BOTH = "both"


def combinations(bowl: str, volume: str) -> list[tuple[str, str]]:
    """The (bowl, volume) pairs a dataset plans: `bowl` one of BOWL_NAMES or "both", `volume` one of
    VOLUMES or "both"."""
    if bowl not in (*BOWL_NAMES, BOTH) or volume not in (*VOLUMES, BOTH):
        raise UserError(f"bowl must be one of {(*BOWL_NAMES, BOTH)} and volume one of {(*VOLUMES, BOTH)}, "
                        f"got {bowl!r}, {volume!r}")
    bowls = BOWL_NAMES if bowl == BOTH else (bowl,)
    volumes = VOLUMES if volume == BOTH else (volume,)
    return [(b, v) for b in bowls for v in volumes]


def combination_index(i: int, j: int, n: int) -> int:
    """The index (into `combinations`) of grid cell (i, j)'s combination, of n (see the module docstring)."""
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    if n == 4:
        return (i + (5 * j) // 2) % 4
    return (i + j) % n


def by_combination(cells: dict[str, dict]) -> dict[str, dict[str, int]]:
    """The report's table: cells and ok cells by "bowl/volume", from the report's per-cell entries."""
    out: dict[str, dict[str, int]] = {}
    for cell in cells.values():
        row = out.setdefault(f"{cell['bowl']}/{cell['volume']}", {"cells": 0, "cells_ok": 0})
        row["cells"] += 1
        row["cells_ok"] += cell["status"] == "ok"
    return dict(sorted(out.items()))
