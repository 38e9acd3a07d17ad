"""The planned augmentation set's cost per grid cell (issue 14), the two-layer crop against the single pass.

Runs a few grid cells of `workbench plan-dataset` (10x10 grid, 45 poses x 3 rotations: 135 crops per
cell) in this process twice, once with the cell's camera drawing the crop in two layers (today) and
once in one pass over every body (before issue 14), alternating cell by cell, and checks that both
store the same images. CPU seconds of this process per cell, so other jobs on the shared cores weigh
less than in wall time; the full set's wall time with 2 workers is extrapolated as 100 cells x the
median cell / 2 (the workers share nothing but the cores).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _cell_cpu(cells: list[tuple[int, int]], layered: bool, out: Path) -> tuple[list[float], dict]:
    import workbench.sim.cell as cell_module
    from learners.episodes.store import EpisodeStore
    from workbench.data.plan_cell import CellWorker
    from workbench.data.plan_config import PlanDatasetConfig

    original = cell_module.ScoopCell.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.camera.layered = layered

    config = PlanDatasetConfig(out=str(out), cells=tuple(cells))
    cell_module.ScoopCell.__init__ = init
    times = []
    try:
        worker = CellWorker(config)
        for task in config.tasks():
            start = time.process_time()
            worker.run(task)
            times.append(time.process_time() - start)
        worker.close()
    finally:
        cell_module.ScoopCell.__init__ = original
    store = EpisodeStore(str(out), config.env_args())
    return times, {key: store.get(key).obs["rgb"] for key in store.keys()}  # noqa: SIM118 - a store, not a dict


def run(quick: bool) -> list[dict]:
    cells = [(2, 3), (7, 6)] if quick else [(0, 0), (2, 3), (5, 5), (7, 6), (9, 9)]
    layered, single, images, differ = [], [], 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for k, cell in enumerate(cells):
            a, img_a = _cell_cpu([cell], True, Path(tmp) / f"layered{k}.h5")
            b, img_b = _cell_cpu([cell], False, Path(tmp) / f"single{k}.h5")
            layered += a
            single += b
            assert img_a.keys() == img_b.keys()
            for key in img_a:
                images += len(img_a[key])
                differ += int((img_a[key] != img_b[key]).any(axis=(1, 2, 3)).sum())
    lay, one = float(np.median(layered)), float(np.median(single))
    minutes = lambda per_cell: 100 * per_cell / 2 / 60  # noqa: E731
    return [{"figure": "planned set, CPU seconds per grid cell (135 crops), one worker", "value": lay, "unit": "s",
             "baseline": one, "ratio": one / lay, "goal": "-", "met": None,
             "notes": f"{len(cells)} cells, {images} images kept by each, {differ} differ; baseline: the "
                      f"single-pass crop, same cells, alternating"},
            {"figure": "planned set, 13,500 images, 2 workers (extrapolated from the cells)", "value": minutes(lay),
             "unit": "min", "baseline": minutes(one), "ratio": one / lay, "goal": "<= 5 min",
             "met": None, "notes": "CPU time, not wall: a lower bound (no start-up, consolidation or two "
                                   "workers contending for the cores); only a full run decides the goal"}]


if __name__ == "__main__":
    for fig in run(quick=False):
        print(fig)
