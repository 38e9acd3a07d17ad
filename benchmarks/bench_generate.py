"""Generated demonstrations (`workbench generate`, issue 30's cost goal: 1,000 in <= 60 min on 2 cores).

Figures, each against a baseline measured in the same run:

- the bilateral controller's reading of one arm (twice a physics step): `UR5Arm.wrench_at_tcp`, one query of
  the sensor's link, against the composition it replaced (`ft_world`, `ft_origin`, `tcp_pose`, `np.cross`),
  the numbers checked equal;
- seconds a generated demonstration with 2 workers (`run_generate`, the whole command's path) at `--slowdown 1.25`
  against the same tasks at 1.75 (the data of record's), and against the goal: 3.6 s (1,000 in 60 min); the kept
  share and grains of each.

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


def _generate(positions: list[str], out: Path, slowdown: float, workers: int = 2) -> tuple[float, dict]:
    """Seconds to generate 4 demonstrations at each of `positions`, and the report."""
    from workbench.data.generate import run_generate
    from workbench.data.generate_config import GenerateConfig

    start = time.perf_counter()
    report = run_generate(GenerateConfig(sources=(str(DEMOS),), out=str(out), positions=tuple(positions), seed=7,
                                         slowdown=slowdown), workers=workers, progress=False)
    return time.perf_counter() - start, report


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
        return [{"figure": "seconds a generated demonstration, 2 workers", "value": None, "unit": "s",
                 "notes": f"skipped: no {DEMOS} (set WORKBENCH_BENCH_DEMOS)"}]
    positions = ["grid_3_4", "grid_7_7"] if quick else ["grid_3_4", "grid_7_7", "grid_2_2", "grid_8_1", "grid_5_8"]
    n = 4 * len(positions)
    with tempfile.TemporaryDirectory() as tmp:
        fast, fast_report = _generate(positions, Path(tmp) / "fast.h5", slowdown=1.25)
        slow, slow_report = _generate(positions, Path(tmp) / "slow.h5", slowdown=1.75)
    fast, slow = fast / n, slow / n
    kept = {name: f"{r['kept']}/{r['attempted']} kept, {r['grains_per_kept']:.1f} grains a kept scoop"
            for name, r in (("1.25", fast_report), ("1.75", slow_report))}
    where = f"{n} demonstrations at {len(positions)} grid cells, 2 workers"
    return [{"figure": "seconds a generated demonstration, 2 workers, --slowdown 1.25 (baseline: 1.75)",
             "value": round(fast, 2), "unit": "s", "baseline": round(slow, 2), "ratio": round(slow / fast, 3),
             "goal": f"<= {GOAL_S} s (1,000 in 60 min)", "met": fast <= GOAL_S,
             "notes": f"{where}; 1,000 in {fast * 1000 / 60:.0f} min (at 1.75: {slow * 1000 / 60:.0f}); "
                      f"1.25: {kept['1.25']}; 1.75: {kept['1.75']}"}]


def run(quick: bool) -> list[dict]:
    return _sensing(2000 if quick else 20000) + _throughput(quick)
