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


def _scoop_ticks(lowest_z: float, press_n: float, n: int = 60) -> list[dict]:
    """A learned run's ticks as `workbench eval confidence` records them: the spoon going down from 15 cm to
    `lowest_z` by the middle of the run and back up, pressing `press_n` N at the bottom."""
    out = []
    for k in range(n):
        depth = 1.0 - abs(2.0 * k / (n - 1) - 1.0)  # 0 -> 1 -> 0
        z = 0.15 - depth * (0.15 - lowest_z)
        out.append({"t": k * 0.2, "tip": [0.5, 0.0, z],
                    "signals": {"novelty": 0.01, "ensemble": 1e-4, "feature_novelty": 0.1, "force": press_n * depth,
                                **({"surprise": 0.002} if k else {})}})
    return out


@pytest.fixture
def scoop_ticks():
    """`scoop_ticks(lowest_z, press_n)`: a recorded run's ticks (see `_scoop_ticks`), for the risk model's tests."""
    return _scoop_ticks
