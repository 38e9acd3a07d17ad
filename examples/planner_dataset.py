"""User story: generate a planner dataset (the paper's experiment-3 augmentation) on a small grid.

    python examples/planner_dataset.py runs/example_planned

The full set is `workbench plan-dataset --grid 10 --poses 45 --rotations 3 --out PLANNED.h5 --workers 2`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from learners.episodes.summary import format_summary, summarize
from workbench.data.plan_config import PlanDatasetConfig
from workbench.data.plan_dataset import run_dataset
from workbench.viz.preview import preview


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    path = out / "planned.h5"
    report = run_dataset(PlanDatasetConfig(out=str(path), grid=3, poses=9, rotations=3, seed=0), workers=2)
    print(format_summary(summarize(path)))
    print(f"report: {path}.report.json ({report.get('images_in_file')} images)")
    print(f"wrote {preview(path, 0, out / 'episode0.png')}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/example_planned"))
