"""Generated demonstrations (`workbench generate`, issue 30's cost goal: 1,000 in <= 60 min on 2 cores).

Figures, each against a baseline measured in the same run:

- the bilateral controller's reading of one arm (twice a physics step): `UR5Arm.wrench_at_tcp`, one query of
  the sensor's link, against the composition it replaced (`ft_world`, `ft_origin`, `tcp_pose`, `np.cross`),
  the numbers checked equal;
- seconds a generated demonstration attempt at `--slowdown 1.25` against the same tasks at 1.75 (the data of
  record's), each task at both in turn in one process (the shared host's speed drifts over minutes), and what that
  makes 1,000 on 2 workers against the goal (3.6 s a demonstration: 1,000 in 60 min); the kept share, grains and
  frames of each.

Needs a demonstrations file (`WORKBENCH_BENCH_DEMOS`, default runs/paper_phase/demos.h5, the paper-scale
scripted demonstrations); the generation figure is skipped without one.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
DEMOS = Path(os.environ.get("WORKBENCH_BENCH_DEMOS", "runs/paper_phase/demos.h5"))
GOAL_S = 3.6  # 60 min / 1,000


def composed_wrench(arm) -> np.ndarray:
    """The reading as the controller made it before `wrench_at_tcp` (2026-12-24)."""
    w = arm.ft_world()
    torque = w[3:] + np.cross(arm.ft_origin() - arm.tcp_pose()[0], w[:3])
    return np.concatenate([w[:3], torque])


def _sensing(calls: int) -> list[dict]:
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(volume="low"), settle=False) as cell:
        cell.step(10)
        arm = cell.slave
        if not np.array_equal(arm.wrench_at_tcp(), composed_wrench(arm)):
            raise AssertionError("wrench_at_tcp differs from the composed reading")
        timings = {}
        for name, read in (("composed", composed_wrench), ("wrench_at_tcp", type(arm).wrench_at_tcp)):
            start = time.perf_counter()
            for _ in range(calls):
                read(arm)
            timings[name] = (time.perf_counter() - start) / calls * 1e6
    return [{"figure": "one arm's F/T reading about the TCP (bilateral controller, twice a physics step)",
             "value": round(timings["wrench_at_tcp"], 1), "unit": "us", "baseline": round(timings["composed"], 1),
             "ratio": round(timings["composed"] / timings["wrench_at_tcp"], 2), "goal": "faster, same numbers",
             "met": timings["wrench_at_tcp"] < timings["composed"], "notes": f"{calls} calls each"}]


def _alternating(positions: list[str], out: Path, slowdowns: tuple[float, float]) -> dict[float, list]:
    """Each task generated at both `slowdowns` in turn, in one process (`GenerateWorker.run`, what every worker of
    `workbench generate` runs): the host's speed drifts over minutes, alternating cancels it. {slowdown: results}."""
    from workbench.data.generate_cell import GenerateWorker
    from workbench.data.generate_config import GenerateConfig

    workers = {x: GenerateWorker(GenerateConfig(sources=(str(DEMOS),), out=str(out / f"sd{x}.h5"),
                                                positions=tuple(positions), seed=7, slowdown=x)) for x in slowdowns}
    results: dict[float, list] = {x: [] for x in slowdowns}
    try:
        for k, task in enumerate(workers[slowdowns[0]].config.tasks()):
            for x in (slowdowns if k % 2 == 0 else slowdowns[::-1]):
                results[x].append(workers[x].run(task))
    finally:
        for worker in workers.values():
            worker.close()
    return results


def same_episodes(a: Path, b: Path) -> bool:
    """Whether two episode files hold the same datasets, equal bit for bit (bench_ray.py uses it too)."""
    import h5py

    def datasets(path: Path) -> dict:
        out = {}
        with h5py.File(path, "r") as f:
            f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
        return out

    x, y = datasets(a), datasets(b)
    return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)


def _throughput(quick: bool) -> list[dict]:
    if not DEMOS.exists():
        return [{"figure": "seconds a generated demonstration attempt", "value": None, "unit": "s",
                 "notes": f"skipped: no {DEMOS} (set WORKBENCH_BENCH_DEMOS)"}]
    positions = ["grid_3_4"] if quick else ["grid_3_4", "grid_7_7", "grid_2_2"]
    with tempfile.TemporaryDirectory() as tmp:
        results = _alternating(positions, Path(tmp), (1.25, 1.75))
    mean = {x: float(np.mean([r.seconds for r in rs])) for x, rs in results.items()}
    kept = {x: f"{sum(r.status == 'kept' for r in rs)}/{len(rs)} kept, "
               f"{np.mean([r.grains for r in rs if r.status == 'kept'] or [0]):.1f} grains a kept scoop, "
               f"{np.mean([r.frames for r in rs]):.0f} frames" for x, rs in results.items()}
    per_demo = mean[1.25] / 2  # 2 workers, one a core
    return [{"figure": "seconds a generated demonstration attempt, 1 process, --slowdown 1.25 (baseline: 1.75)",
             "value": round(mean[1.25], 2), "unit": "s", "baseline": round(mean[1.75], 2),
             "ratio": round(mean[1.75] / mean[1.25], 3), "goal": f"<= {2 * GOAL_S} s (1,000 in 60 min on 2 workers)",
             "met": per_demo <= GOAL_S,
             "notes": f"{len(results[1.25])} tasks at {', '.join(positions)}, each at both in turn; 1,000 on 2 workers "
                      f"in ~{per_demo * 1000 / 60:.0f} min (at 1.75: ~{mean[1.75] / 2 * 1000 / 60:.0f}); "
                      f"1.25: {kept[1.25]}; 1.75: {kept[1.75]}"}]


def run(quick: bool) -> list[dict]:
    return _sensing(2000 if quick else 20000) + _throughput(quick)
