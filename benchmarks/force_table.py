"""Peak wrist force of executed scoops: learned, hybrid and planner at demonstrated and far bowl positions.

    python benchmarks/force_table.py --dcae DCAE.pt --lstm LSTM.pt [--policies learned,hybrid,planner]
        [--positions s1,xy_0.45_0,grid_9_0,s4] [--seed 0] [--max-seconds 13]

The meter is independent of the loop's own protective stop: it wraps `cell.step` so that the slave's
gravity-compensated wrist force (`UR5Arm.ft_world`) is read after every physics step (240 Hz) and
low-passed at 5 Hz (the teleoperation's filter), and reports the peak of the filtered |F|, the time it
spends above 150 N, and the run's protective stops (from `RunResult`, where the tree has them). It
uses only `workbench.sim.cell`, `workbench.execution.build` and `workbench.execution.loop`, so it runs
unchanged on trees from before the protective stop (run it from that tree's root) for the "before"
figures. A position is a name (s1..s4, grid_I_J) or xy_X_Y (bowl_xy in metres).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

LIMIT_N = 150.0
CUTOFF_HZ = 5.0


class ForceMeter:
    """Filtered |F| of the slave's wrist after every physics step of `cell`."""

    def __init__(self, cell):
        self.cell, self.peak, self.above_s, self.raw_peak = cell, 0.0, 0.0, 0.0
        dt = cell.config.physics.time_step
        self.dt, self.alpha = dt, dt / (1.0 / (2 * math.pi * CUTOFF_HZ) + dt)
        self.filtered = np.zeros(3)
        self.active = True
        step = cell.step

        def metered_step(n: int = 1) -> None:
            for _ in range(n):
                step(1)
                if self.active:
                    self._measure()

        cell.step = metered_step

    def _measure(self) -> None:
        f = self.cell.slave.ft_world()[:3]
        self.raw_peak = max(self.raw_peak, float(np.linalg.norm(f)))
        self.filtered += self.alpha * (f - self.filtered)
        magnitude = float(np.linalg.norm(self.filtered))
        self.peak = max(self.peak, magnitude)
        self.above_s += self.dt if magnitude > LIMIT_N else 0.0


def cell_kwargs(position: str) -> dict:
    if position.startswith("xy_"):
        x, y = position[3:].split("_")
        return {"bowl_xy": (float(x), float(y))}
    if position.startswith("grid_"):
        i, j = position[5:].split("_")
        return {"grid_cell": (int(i), int(j))}
    return {"position": position}


def measure(policy_name: str, position: str, dcae, lstm, seed: int, max_seconds: float) -> dict:
    from workbench.execution.build import make_policy
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(bowl="green", volume="high", seed=seed, **cell_kwargs(position))) as cell:
        meter = ForceMeter(cell)
        policy = make_policy(policy_name, cell.camera, dcae, lstm if policy_name != "planner" else None)
        start = time.perf_counter()
        try:
            result = run_episode(cell, policy, LoopConfig(max_seconds=max_seconds))
        finally:
            policy.close()
    safety = getattr(result, "safety", None) or {}
    return {"policy": policy_name, "position": position, "peak_n": meter.peak, "raw_peak_n": meter.raw_peak,
            "above_s": meter.above_s, "stops": len(safety["protective_stops"]) if safety else "-",
            "success": result.outcome.success, "grains": result.outcome.in_spoon,
            "wall_s": time.perf_counter() - start}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dcae", default=None)
    parser.add_argument("--lstm", required=True)
    parser.add_argument("--policies", default="learned,hybrid,planner")
    parser.add_argument("--positions", default="s1,xy_0.45_0,grid_9_0,s4")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-seconds", type=float, default=13.0)
    args = parser.parse_args(argv)
    print("| policy | position | peak filtered |F| N | time > 150 N s | protective stops | success | grains |"
          " raw peak N |")
    print("|---|---|---|---|---|---|---|---|")
    for policy in args.policies.split(","):
        for position in args.positions.split(","):
            r = measure(policy, position, args.dcae, args.lstm, args.seed, args.max_seconds)
            print(f"| {r['policy']} | {r['position']} | {r['peak_n']:.0f} | {r['above_s']:.2f} | {r['stops']} |"
                  f" {'yes' if r['success'] else 'no'} | {r['grains']} | {r['raw_peak_n']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
