"""Shared fixtures. PyBullet runs headless (DIRECT); every cell gets its own client."""

from __future__ import annotations

import os

import pytest

# One torch thread: on 2 cores, two threads made small-model steps far slower.
os.environ.setdefault("OMP_NUM_THREADS", "1")
# The settled-barley cache changes the simulation after settling (workbench/sim/settled_cache.py): tests that
# want it pass `settled_cache=` themselves; a developer's own setting must not reach the others.
os.environ.pop("WORKBENCH_SETTLED_CACHE", None)


@pytest.fixture
def cell_factory():
    """Build cells that are closed after the test: `cell = cell_factory(bowl="green", ...)`."""
    from workbench.sim.cell import CellConfig, ScoopCell

    cells = []

    def make(settle: bool = True, **kwargs):
        cell = ScoopCell(CellConfig(**kwargs), settle=settle)
        cells.append(cell)
        return cell

    yield make
    for cell in cells:
        cell.close()
