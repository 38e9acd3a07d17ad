"""Trace one learned scoop's contact force every control tick: where its peak comes from.

    python tools/trace_force.py --lstm LSTM --position s4 --bowl green --volume high --seed 26001 \
        [--dcae DCAE] [--hand-max-force 14] [--out trace.json]

Prints the outcome, the peak (the protective stop's filtered contact force) and the 8 largest ticks (t, |F|,
F xyz, the spoon head's position); `--out` writes every tick. `--hand-max-force` bounds the bilateral hand's
push (N; the demonstrator's 20 N by default), to tell a push from an impulse.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from workbench.execution.build import make_policy  # noqa: E402
from workbench.execution.loop import LoopConfig, run_episode  # noqa: E402
from workbench.sim.cell import CellConfig, ScoopCell  # noqa: E402
from workbench.sim.layout import position_cell  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lstm", required=True)
    parser.add_argument("--dcae", default=None, help="default: the one the LSTM records")
    parser.add_argument("--position", default="s1")
    parser.add_argument("--bowl", default="yellow")
    parser.add_argument("--volume", default="high")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hand-max-force", type=float, default=None)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    if args.hand_max_force is not None:
        import workbench.teleop.follower as follower

        # The loop builds its servo with the default hand (make_servo): a diagnostic swaps that default
        # (safety, bilateral, gains, pace) rather than adding a knob no run of record needs.
        bounded = replace(follower.DEMONSTRATOR_HAND, max_force=args.hand_max_force)
        follower.BilateralServo.__init__.__defaults__ = (None, None, bounded, True)
    ticks = []

    def on_tick(cell, t, action) -> None:
        force = np.asarray(cell.force_guard.filtered)[:3]
        ticks.append({"t": round(t, 3), "force": float(np.linalg.norm(force)), "xyz": np.round(force, 2).tolist(),
                      "tcp": np.round(cell.slave.tcp_pose()[0], 4).tolist()})

    config = CellConfig(bowl=args.bowl, volume=args.volume, seed=args.seed, **position_cell(args.position))
    with ScoopCell(config) as cell:
        policy = make_policy("learned", cell.camera, args.dcae, args.lstm)
        result = run_episode(cell, policy, LoopConfig(), hooks=[on_tick])
    forces = np.array([t["force"] for t in ticks])
    print(json.dumps({"success": result.outcome.success, "grains": result.outcome.in_spoon,
                      "peak_force": result.safety["peak_force"], "ticks": len(ticks),
                      "ticks_above_half_peak": int((forces > forces.max() / 2).sum()),
                      "p99_force": round(float(np.percentile(forces, 99)), 2)}))
    for tick in sorted(ticks, key=lambda t: -t["force"])[:8]:
        print(tick)
    if args.out is not None:
        args.out.write_text(json.dumps(ticks))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
