"""Planning benchmarks: planned scoops, OMPL vs pybullet-planning, dataset throughput, grid success.

    python benchmarks/run.py --only planning [--quick]
    python benchmarks/bench_planning.py --grid-success --bowl yellow --volume high --out runs/planning

Figures (see benchmarks/run.py for the dict format):
- one planned scoop (IK + OMPL transit + TOPP-RA), median wall time; goal <= 50 ms;
- OMPL RRTConnect (our stack: PyBullet contact queries, OMPL, simplification) against
  pybullet-planning's `plan_joint_motion` (bidirectional RRT in Python with getClosestPoints checks)
  on the same start/goal pairs in the same planning world: success rate, median time, path length;
  goal >= 2x faster at equal or better success;
- dataset images/s on this machine (1 worker process), extrapolated to 13,500 images on 2 cores;
  goal <= 5 min;
- planned-scoop success over grid cells, executed in the cell (quick: a 3x3 subset; full: all 100
  cells, with a per-cell JSON and a heatmap PNG in runs/planning/); goal >= 95 %.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

# One BLAS/OpenMP thread, as in the dataset workers: figures are per process, CPU time = one core.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

NOMINAL_IMAGES = 13_500
OUT_DIR = ROOT / "runs" / "planning"


# --- 1. one planned scoop ----------------------------------------------------------------------------
def bench_scoop_planning(n: int) -> dict:
    from workbench.planning.scoop import ScoopParams, ScoopPlanner
    from workbench.sim.arm import READY_Q
    from workbench.sim.layout import grid_cell_xy

    planner = ScoopPlanner(bowl="yellow")
    rng = np.random.default_rng(0)
    planner.plan(READY_Q, ScoopParams(), surface_z=0.045)  # imports and first-call costs
    times, cpu, parts = [], [], {"ik": [], "planner": [], "timing": []}
    for k in range(n):
        planner.set_bowl(grid_cell_xy(int(rng.integers(10)), int(rng.integers(10))))
        params = ScoopParams().varied(rng)
        t0, c0 = time.perf_counter(), time.process_time()
        plan = planner.plan(READY_Q, params, surface_z=0.045, seed=k)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        for name in parts:
            parts[name].append(plan.timings[name])
    planner.close()
    median = statistics.median(times) * 1000
    split = ", ".join(f"{name} {statistics.median(v) * 1000:.1f}" for name, v in parts.items())
    return {"figure": "planned scoop (IK + OMPL + TOPP-RA), median", "value": round(median, 2), "unit": "ms",
            "goal": "<= 50 ms", "met": median <= 50,
            "notes": f"{n} scoops at random grid cells, varied parameters; median wall ms by stage: {split}; "
                     f"median CPU time {statistics.median(cpu) * 1000:.1f} ms; load average "
                     f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"}


# --- 2. OMPL vs pybullet-planning --------------------------------------------------------------------
def _queries(world, planner, n: int, rng) -> list[tuple[np.ndarray, np.ndarray]]:
    """(start, goal) pairs whose straight joint segment collides: spoon in the bowl <-> ready pose."""
    from planners import is_path_valid
    from workbench.planning.scoop import ScoopParams
    from workbench.sim.arm import READY_Q

    pairs = []
    while len(pairs) < n:
        params = ScoopParams().varied(rng)
        plan = planner.plan(READY_Q, params, surface_z=0.045)
        q_in = plan.joint_waypoints["drag"][-1]
        home = READY_Q + rng.normal(0, 0.15, 6)
        if world.is_valid(home) and not is_path_valid(np.stack([q_in, home]), world.is_valid, 0.02):
            pairs.append((q_in, home) if len(pairs) % 2 else (home, q_in))
    return pairs


def _peer_plan(world, start, goal, timeout: float, resolution: float):
    import pybullet_planning as pp

    # pybullet-planning keeps one module-level client id; point it at the planning world.
    pp.set_client(world.client._client)
    world.set_q(start)
    self_disabled = {(a, b) for a, body, b in world.excluded_pairs if body == world.slave}
    self_disabled |= {(b, a) for a, b in self_disabled}
    extra = {((world.slave, a), (body, b)) for a, body, b in world.excluded_pairs if body != world.slave}
    return pp.plan_joint_motion(world.slave, world.joint_indices, list(goal),
                                obstacles=[world.table, world.bowl, world.master], self_collisions=True,
                                disabled_collisions=self_disabled, extra_disabled_collisions=extra,
                                resolutions=[resolution] * 6, max_time=timeout)


def bench_ompl_vs_peer(n: int, timeout: float = 5.0, resolution: float = 0.01) -> list[dict]:
    from planners import JointLimits, is_path_valid, path_length, plan_joint_path
    from workbench.planning.scoop import ScoopPlanner

    try:
        import pybullet_planning  # noqa: F401
    except ImportError:
        return [{"figure": "OMPL vs pybullet-planning", "value": None, "notes":
                 "pybullet-planning is not installed: pip install 'scoop-workbench[compare]'"}]
    planner = ScoopPlanner(bowl="yellow", bowl_xy=(0.5, 0.0))
    world, limits = planner.world, JointLimits.ur5()
    pairs = _queries(world, planner, n, np.random.default_rng(1))
    ours, peer = [], []
    for k, (start, goal) in enumerate(pairs):
        t0 = time.perf_counter()
        result = plan_joint_path(start, goal, world.is_valid, limits, timeout=timeout, seed=k, max_step=resolution)
        dt = time.perf_counter() - t0
        ok = result.success and is_path_valid(result.path, world.is_valid, resolution / 2)
        ours.append((ok, dt, result.length if ok else math.nan))
        t0 = time.perf_counter()
        path = _peer_plan(world, start, goal, timeout, resolution)
        dt = time.perf_counter() - t0
        ok = path is not None and is_path_valid(np.asarray(path), world.is_valid, resolution / 2)
        peer.append((ok, dt, path_length(np.asarray(path)) if ok else math.nan))
    planner.close()

    def summary(rows):
        good = [r for r in rows if r[0]]
        t = statistics.median([r[1] for r in good]) * 1000 if good else math.nan
        length = statistics.median([r[2] for r in good]) if good else math.nan
        return len(good) / len(rows), t, length

    (s_o, t_o, l_o), (s_p, t_p, l_p) = summary(ours), summary(peer)
    ratio = t_p / t_o if t_o > 0 else math.nan
    notes = (f"{n} queries spoon-in-bowl <-> near-ready pose whose straight segment collides; same planning world, "
             f"resolution {resolution} rad (OMPL: Euclidean step, peer: per-joint step), {timeout} s budget; "
             f"paths re-checked at {resolution / 2} rad in our "
             f"checker; pybullet-planning {s_p:.0%} success, length {l_p:.2f} rad; OMPL length {l_o:.2f} rad")
    return [
        {"figure": "OMPL RRTConnect joint plan, median", "value": round(t_o, 2), "unit": "ms",
         "baseline": round(t_p, 2), "ratio": round(ratio, 2), "goal": ">= 2x faster than pybullet-planning at "
         "equal or better success", "met": bool(ratio >= 2 and s_o >= s_p), "notes": notes},
        {"figure": "OMPL RRTConnect success rate", "value": round(s_o, 3), "unit": "fraction",
         "baseline": round(s_p, 3), "ratio": round(s_o / s_p, 3) if s_p else None, "goal": ">= baseline",
         "met": s_o >= s_p, "notes": "baseline: pybullet-planning plan_joint_motion"},
        {"figure": "OMPL path length, median", "value": round(l_o, 3), "unit": "rad", "baseline": round(l_p, 3),
         "ratio": round(l_o / l_p, 3) if l_p else None, "goal": "-", "met": None,
         "notes": "joint-space Euclidean length; OMPL paths are simplified, the peer's are smoothed by birrt"},
    ]


# --- 3. dataset throughput ---------------------------------------------------------------------------
def bench_dataset(cells: int) -> list[dict]:
    from workbench.data.plan_cell import CellWorker
    from workbench.data.plan_config import PlanDatasetConfig

    with tempfile.TemporaryDirectory() as tmp:
        config = PlanDatasetConfig(out=os.path.join(tmp, "P.h5"), grid=10, poses=45, rotations=3, seed=0)
        worker = CellWorker(config)
        tasks = config.tasks()[:: max(1, 100 // cells)][:cells]
        worker.run(("warmup", 0.5, 0.0))  # imports, first plan
        images, wall0, cpu0 = 0, time.perf_counter(), time.process_time()
        for task in tasks:
            images += worker.run(task).kept
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        worker.close()
    per_wall, per_cpu = images / wall, images / cpu
    minutes_wall = NOMINAL_IMAGES / (2 * per_wall) / 60
    minutes_cpu = NOMINAL_IMAGES / (2 * per_cpu) / 60
    load = os.getloadavg()[0]
    return [
        {"figure": "dataset images/s, one worker process", "value": round(per_wall, 2), "unit": "images/s",
         "goal": "-", "met": None, "notes": f"{cells} grid cells x 45 poses x 3 rotations; {images} images kept; "
         f"CPU-time rate {per_cpu:.1f} images/s; load average {load:.1f} on {os.cpu_count()} cores"},
        {"figure": "13,500-image dataset on 2 cores (extrapolated from wall time)", "value": round(minutes_wall, 2),
         "unit": "min", "goal": "<= 5 min", "met": minutes_wall <= 5,
         "notes": f"2 workers x the 1-worker wall rate; from CPU time (what 2 unshared cores give): "
                  f"{minutes_cpu:.2f} min"},
    ]


# --- 4. grid success ---------------------------------------------------------------------------------
def grid_success(bowl: str = "yellow", volume: str = "high", cells: list[tuple[int, int]] | None = None,
                 seed: int = 0, out_dir: Path | None = None) -> dict:
    """Plan and execute the default scoop at grid cells in the cell; count by `scoop_outcome`.

    Writes `<out_dir>/grid_success_<bowl>_<volume>.json` (per cell) and a heatmap PNG when out_dir is set.
    """
    from workbench.planning.scoop import ScoopParams, ScoopPlanner, ScoopPlanningError, execute, true_barley_surface_z
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.sim.outcome import scoop_outcome

    cells = cells or [(i, j) for i in range(10) for j in range(10)]
    planner = ScoopPlanner(bowl=bowl)
    rows = {}
    for i, j in cells:
        t0 = time.perf_counter()
        with ScoopCell(CellConfig(bowl=bowl, volume=volume, grid_cell=(i, j), seed=seed)) as cell:
            planner.dt = cell.config.physics.time_step
            surface = true_barley_surface_z(cell.grain_positions(), cell.bowl_xy, bowl)
            try:
                plan = planner.plan(cell.slave.get_q(), ScoopParams(), surface_z=surface, bowl_xy=cell.bowl_xy)
            except ScoopPlanningError as err:
                rows[f"{i},{j}"] = {"success": False, "in_spoon": 0, "stage": err.stage, "reason": err.message}
                continue
            tracking = execute(cell, plan.trajectory)
            outcome = scoop_outcome(cell)
        rows[f"{i},{j}"] = {**outcome.to_dict(), "tracking_rad": round(tracking, 4),
                            "seconds": round(time.perf_counter() - t0, 2)}
    planner.close()
    rate = sum(r["success"] for r in rows.values()) / len(rows)
    result = {"bowl": bowl, "volume": volume, "seed": seed, "success_rate": rate, "cells": rows}
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        path = out_dir / f"grid_success_{bowl}_{volume}.json"
        path.write_text(json.dumps(result, indent=1))
        _heatmap(result, out_dir / f"grid_success_{bowl}_{volume}.png")
    return result


def _heatmap(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grains = np.full((10, 10), np.nan)
    for key, row in result["cells"].items():
        i, j = (int(v) for v in key.split(","))
        grains[i, j] = row["in_spoon"]
    fig, ax = plt.subplots(figsize=(5.2, 4.4))
    im = ax.imshow(grains.T, origin="lower", cmap="viridis")
    for key, row in result["cells"].items():
        i, j = (int(v) for v in key.split(","))
        ax.text(i, j, str(row["in_spoon"]), ha="center", va="center", fontsize=7,
                color="white" if row["success"] else "red", fontweight="normal" if row["success"] else "bold")
    ax.set_xlabel("grid i (x: 0.40 -> 0.60 m)")
    ax.set_ylabel("grid j (y: -0.10 -> 0.10 m)")
    ax.set_title(f"grains in spoon, {result['bowl']}/{result['volume']}: "
                 f"{result['success_rate']:.0%} success (red: < 5)", fontsize=9)
    fig.colorbar(im, ax=ax, label="grains in spoon after lift and hold")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def bench_grid_success(quick: bool) -> dict:
    cells = [(i, j) for i in (0, 5, 9) for j in (0, 5, 9)] if quick else None
    result = grid_success("yellow", "high", cells, out_dir=None if quick else OUT_DIR)
    n = len(result["cells"])
    failed = [k for k, r in result["cells"].items() if not r["success"]]
    return {"figure": f"planned scoop success over {n} grid cells (yellow, high)",
            "value": round(result["success_rate"], 3), "unit": "fraction", "goal": ">= 0.95",
            "met": result["success_rate"] >= 0.95,
            "notes": f"executed in the cell, counted by workbench.sim.outcome.scoop_outcome; failed cells: "
                     f"{failed or 'none'}" + ("" if quick else f"; per cell and heatmap in {OUT_DIR}")}


def run(quick: bool) -> list[dict]:
    figures = [bench_scoop_planning(10 if quick else 40)]
    figures += bench_ompl_vs_peer(4 if quick else 20)
    figures += bench_dataset(1 if quick else 4)
    figures.append(bench_grid_success(quick))
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--grid-success", action="store_true", help="only the per-cell success over the grid")
    parser.add_argument("--bowl", default="yellow")
    parser.add_argument("--volume", default="high")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=OUT_DIR)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    if args.grid_success:
        result = grid_success(args.bowl, args.volume, seed=args.seed, out_dir=args.out)
        failed = [k for k, r in result["cells"].items() if not r["success"]]
        print(f"{args.bowl}/{args.volume}: success {result['success_rate']:.1%} over {len(result['cells'])} cells; "
              f"failed: {failed or 'none'}; wrote {args.out}")
        return 0
    for fig in run(args.quick):
        print(json.dumps(fig))
    return 0


if __name__ == "__main__":
    sys.exit(main())
