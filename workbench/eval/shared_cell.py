"""Every policy of a cell in one settled cell: build the cell and settle its barley once, then run each case
in a forked child that starts from that state, exactly as it stands (the last in the cell itself).

Every policy of a comparison runs at the same cell (bowl, volume, position, seed: `make_cases`), and building
and settling a cell is a sixth of a scoop. A settle is deterministic, so each case run this way starts from the
very state its own fresh cell would have reached: the same memory, PyBullet's contact caches and solver order
included, which a restore from a saved state does not give back (docs/benchmarks.md, "settled barley, cached").
The results are the same bit for bit as a fresh cell per case (tests/workbench/eval/test_shared_cell.py), so
nothing in a case's stamp changes. The policies are built in the parent first, so every child gets them
loaded; what a child changes (its cell, its policy's state) ends with it.

Linux only (fork); elsewhere, and for a lone case, each case builds its own cell (`run_case`).
"""

from __future__ import annotations

import os
import sys

from learners.episodes.child import fork_call
from workbench.eval.evaluation import Case, case_policy, run_case, run_case_in


def can_share_cells() -> bool:
    """True where a settled cell can be forked (Linux: fork is safe with the libraries loaded here)."""
    return hasattr(os, "fork") and sys.platform.startswith("linux")


def cell_groups(cases: list[Case]) -> list[list[Case]]:
    """The cases grouped by the cell they run in (first-seen order, the cases' order inside a group)."""
    groups: dict[tuple, list[Case]] = {}
    for case in cases:
        groups.setdefault(tuple(sorted(case.cell_kwargs().items())), []).append(case)
    return list(groups.values())


def run_case_group(cases: list[Case], out_dir: str, stamps: list[dict | None]) -> list[dict]:
    """`run_case` for every case of one cell (`cell_groups`), that cell settled once; returns their rows."""
    if len(cases) == 1 or not can_share_cells():  # (run_cases gives a lone case to run_case itself)
        return [run_case(case, out_dir, stamp) for case, stamp in zip(cases, stamps, strict=True)]
    from planners.timing import preload
    from workbench.sim.cell import CellConfig, ScoopCell

    preload()  # what the planning policies import on first use: once here, not in every child
    with ScoopCell(CellConfig(**cases[0].cell_kwargs())) as cell:
        for case in cases:
            case_policy(case, cell)  # loaded once, here: every child starts with it
        *forked, last = zip(cases, stamps, strict=True)
        rows = [fork_call(lambda case=case, stamp=stamp: run_case_in(cell, case, out_dir, stamp))
                for case, stamp in forked]
        # The last case runs here, in the cell the others started from: one fork fewer, and what its policy
        # builds on first use (caches, kernels) is then built for the next group's children too.
        return [*rows, run_case_in(cell, last[0], out_dir, last[1])]
