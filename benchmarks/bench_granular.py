"""Granular physics levers (issue 14), each against the physics before grain freezing in the same run.

The workload is the scripted demonstration at s1 (yellow bowl, high volume: 320 grains) over seeds
0..N-1: pour, settle, approach, insert, drag, level, lift, hold. For every variant it reports

- the physics rate: simulated seconds per CPU second spent inside `ScoopCell.step` (CPU time of this
  process, so other jobs on the shared cores weigh less than in wall time), settling included;
- the physics it must keep: grains at rest after settling (the largest grain speed, and whether
  settling hit its 3 s cap), grains through the bowl (below its floor inside its rim), grains inside
  the spoon (a contact with the slave deeper than 2 mm after the hold), and the grains-in-spoon
  distribution (mean +- standard deviation, min-max).

`python benchmarks/bench_granular.py --seeds 20 --variants all_dynamic current` runs it alone and prints
one line per variant; `benchmarks/run.py --only granular` runs the quick form (3 seeds).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _variants() -> dict:
    """Name -> (PhysicsConfig, a function applied to the built cell or None). `all_dynamic` is the physics
    before grain freezing (every grain simulated at every step), the baseline of every ratio."""
    from workbench.sim.cell import PhysicsConfig

    base, dynamic = PhysicsConfig(), PhysicsConfig.all_grains_dynamic()

    def grains(**kw):
        return lambda cell: [cell.client.changeDynamics(g, -1, **kw) for g in cell.grain_ids]

    def engine(**kw):
        return lambda cell: cell.client.setPhysicsEngineParameter(**kw)

    return {
        "all_dynamic": (dynamic, None),
        "current": (base, None),
        "freeze_far_6cm": (replace(base, freeze_radius=0.06), None),
        "freeze_far_3cm": (replace(base, freeze_radius=0.03), None),
        "dt120": (replace(dynamic, time_step=1 / 120), None),
        "dt160": (replace(dynamic, time_step=1 / 160), None),
        "solver5": (replace(dynamic, solver_iterations=5), None),
        "unsorted_pairs": (dynamic, engine(deterministicOverlappingPairs=0)),
        "grain_angular_damping": (dynamic, grains(angularDamping=0.5)),
        "grain_sleep_0.05": (dynamic, grains(sleepThreshold=0.05)),
    }


def scoop(seed: int, physics, pre=None) -> dict:
    """One scripted scoop at s1; physics CPU seconds, simulated seconds and the checks."""
    from workbench.sim.cell import CellConfig, ScoopCell
    from workbench.sim.outcome import count_grains
    from workbench.teleop.scripted import ScriptedOperator
    from workbench.teleop.session import record_demonstration

    with ScoopCell(CellConfig(volume="high", position="s1", seed=seed, physics=physics, renderer="tiny"),
                   settle=False) as cell:
        if pre is not None:
            pre(cell)
        cpu = [0.0]
        step = cell.step

        def timed_step(n: int = 1) -> None:
            start = time.process_time()
            step(n)
            cpu[0] += time.process_time() - start

        cell.step = timed_step
        settle_s = cell.settle()
        settle_cpu, settle_sim = cpu[0], cell.sim_time
        speeds = np.array([np.linalg.norm(cell.client.getBaseVelocity(g)[0]) for g in cell.grain_ids])
        demo = record_demonstration(cell, ScriptedOperator.for_cell(cell, seed))
        o = count_grains(cell)
        shape, p = cell.bowl_shape, cell.grain_positions()
        radial = np.hypot(p[:, 0] - cell.bowl_xy[0], p[:, 1] - cell.bowl_xy[1])
        through_bowl = int(((p[:, 2] < shape.floor - 0.001) & (radial < shape.top_radius)).sum())
        grains = set(cell.grain_ids)
        in_spoon_solid = len({pt[2] for pt in cell.client.getContactPoints(bodyA=cell.slave.body)
                              if pt[2] in grains and pt[8] < -0.002})
        return {"seed": seed, "in_spoon": demo.outcome.in_spoon, "spilled": o.spilled, "settle_s": settle_s,
                "settle_max_speed": float(speeds.max()), "through_bowl": through_bowl,
                "inside_spoon": in_spoon_solid, "sim_s": cell.sim_time, "physics_cpu_s": cpu[0],
                "scoop_sim_s": cell.sim_time - settle_sim, "scoop_cpu_s": cpu[0] - settle_cpu}


def summarise(name: str, runs: list[dict]) -> dict:
    grains = np.array([r["in_spoon"] for r in runs])
    sim, cpu = sum(r["sim_s"] for r in runs), sum(r["physics_cpu_s"] for r in runs)
    scoop_rtf = sum(r["scoop_sim_s"] for r in runs) / sum(r["scoop_cpu_s"] for r in runs)
    return {"variant": name, "seeds": len(runs), "rtf_cpu": sim / cpu, "scoop_rtf_cpu": scoop_rtf,
            "in_spoon_mean": float(grains.mean()), "in_spoon_std": float(grains.std(ddof=1)) if len(runs) > 1 else 0.0,
            "in_spoon_min": int(grains.min()), "in_spoon_max": int(grains.max()),
            "successes": int((grains >= 5).sum()),
            "settle_capped": sum(r["settle_s"] >= 3.0 - 1e-9 for r in runs),
            "settle_max_speed": max(r["settle_max_speed"] for r in runs),
            "through_bowl": sum(r["through_bowl"] for r in runs), "inside_spoon": sum(r["inside_spoon"] for r in runs),
            "spilled_mean": float(np.mean([r["spilled"] for r in runs]))}


def line(s: dict) -> str:
    return (f"{s['variant']:22s} {s['rtf_cpu']:.2f}x real time (physics CPU; {s['scoop_rtf_cpu']:.2f}x after "
            f"settling); grains in spoon "
            f"{s['in_spoon_mean']:.1f} +- {s['in_spoon_std']:.1f} ({s['in_spoon_min']}-{s['in_spoon_max']}, "
            f"{s['successes']}/{s['seeds']} successes); settle capped {s['settle_capped']}, max speed "
            f"{s['settle_max_speed']:.3f} m/s; through bowl {s['through_bowl']}, inside spoon {s['inside_spoon']}; "
            f"spilled {s['spilled_mean']:.1f}")


def compare(names: list[str], seeds: int) -> list[dict]:
    """Seeds outer, variants inner: each seed's variants run back to back (the machine's drift cancels)."""
    variants = _variants()
    runs = {n: [] for n in names}
    for seed in range(seeds):
        for n in names:
            physics, pre = variants[n]
            runs[n].append(scoop(seed, physics, pre))
    return [summarise(n, runs[n]) for n in names]


def run(quick: bool) -> list[dict]:
    names = ["all_dynamic", "current"]
    out = compare(names, 3 if quick else 20)
    base = out[0]
    figures = []
    for s in out:
        keeps = s["through_bowl"] == 0 and s["inside_spoon"] == 0 and s["settle_capped"] == 0 and \
            abs(s["in_spoon_mean"] - base["in_spoon_mean"]) <= max(base["in_spoon_std"], 1.0)
        figures.append({"figure": f"granular physics, scripted scoop at s1, high volume: {s['variant']}",
                        "value": s["rtf_cpu"], "unit": "x real time (physics CPU)", "baseline": base["rtf_cpu"],
                        "ratio": s["rtf_cpu"] / base["rtf_cpu"], "goal": ">= 2, same outcome statistics",
                        "met": s["rtf_cpu"] >= 2.0 and keeps, "notes": line(s)})
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--variants", nargs="+", default=["all_dynamic", "current"], choices=sorted(_variants()),
                        help="the first is the baseline (default: %(default)s)")
    parser.add_argument("--out", help="write the summaries as JSON here")
    args = parser.parse_args(argv)
    out = compare(args.variants, args.seeds)
    for s in out:
        print(line(s), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
