"""The closed loop of a whole high-volume scoop (issue 14, item 2), against all grains dynamic in the same run.

What `workbench run --policy planner --volume high` does after its imports: build the cell, pour and settle
the 320 grains, perceive, plan and follow the scoop in the real-time loop, then lift and hold for the
outcome. The figure is simulated seconds over wall seconds for all of it; the baseline is the same scoop
with `PhysicsConfig.all_grains_dynamic()` (the physics before grain freezing), rounds alternating so the
machine's drift falls on both. The whole command (interpreter start and imports too) is what
`workbench run` prints as `real time: N.NNx for the whole command`.

`python benchmarks/bench_closed_loop.py --rounds 3` runs it alone; `benchmarks/run.py --only closed_loop`
runs the quick form (1 round).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def whole_scoop(physics) -> dict:
    """One planner scoop at s1, yellow bowl, high volume: simulated and wall seconds, grains, phases."""
    from workbench.execution.build import make_policy
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.sim.cell import CellConfig, ScoopCell

    start = time.perf_counter()
    with ScoopCell(CellConfig(volume="high", position="s1", physics=physics)) as cell:
        settled = time.perf_counter()
        policy = make_policy("planner", cell.camera, None, None)
        try:
            result = run_episode(cell, policy, LoopConfig())
        finally:
            policy.close()
        simulated = cell.sim_time
    wall = time.perf_counter() - start
    return {"simulated_s": simulated, "wall_s": wall, "settle_wall_s": settled - start,
            "grains": result.outcome.in_spoon, "success": result.outcome.success}


def compare(rounds: int) -> dict[str, list[dict]]:
    from workbench.sim.cell import PhysicsConfig

    variants = {"all_dynamic": PhysicsConfig.all_grains_dynamic(), "current": PhysicsConfig()}
    whole_scoop(variants["current"])  # warm-up: imports, TOPP-RA, the planner's collision world
    runs: dict[str, list[dict]] = {name: [] for name in variants}
    for _ in range(rounds):
        for name, physics in variants.items():
            runs[name].append(whole_scoop(physics))
    return runs


def _factor(runs: list[dict]) -> float:
    return sum(r["simulated_s"] for r in runs) / sum(r["wall_s"] for r in runs)


def line(name: str, runs: list[dict]) -> str:
    walls = sorted(r["wall_s"] for r in runs)
    return (f"{name:12s} {_factor(runs):.2f}x real time over {len(runs)} scoop(s) "
            f"(wall {walls[0]:.2f}-{walls[-1]:.2f} s for {runs[0]['simulated_s']:.1f} s simulated; "
            f"settling {min(r['settle_wall_s'] for r in runs):.2f} s of it; grains "
            f"{', '.join(str(r['grains']) for r in runs)})")


def run(quick: bool) -> list[dict]:
    runs = compare(1 if quick else 3)
    base, now = _factor(runs["all_dynamic"]), _factor(runs["current"])
    return [{"figure": "closed loop, whole planner scoop at s1, high volume (settle, loop, lift and hold)",
             "value": now, "unit": "x real time", "baseline": base, "ratio": now / base,
             "goal": ">= 1.5x (the whole command)", "met": now >= 1.5,
             "notes": "; ".join(line(n, r) for n, r in runs.items())}]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    for name, runs in compare(args.rounds).items():
        print(line(name, runs), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
