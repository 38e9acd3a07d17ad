"""Does handing back to the learned policy help? The hybrid with and without hand-back, on the same cells.

    python benchmarks/hand_back.py --lstm runs/demo5/lstm.pt [--dcae DCAE.pt] [--positions s1,xy_0.51_0]
        [--seeds 4] [--patience 3,10] [--seed 0] [--out runs/hand_back]

The hybrid's confidence gate (its LSTM's gate file) hands over to the planner when a watched signal stays
above margin x threshold; with `hand_back_patience` N it hands back after N prediction ticks below the low
thresholds (the learned policy keeps being fed meanwhile). Each variant ("off" and each patience) runs at
every position for every seed, cells as `workbench compare` makes them (the same bowl, volume and seed for
every variant), one process; `OUT/hand_back.jsonl` gets a row per run (rerun: the rows there are kept) and
the table (success, grains per successful scoop, learned share, hand-backs) is printed and written to
`OUT/hand_back.md`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def run_one(case, lstm: Path, dcae: Path | None, patience: int | None) -> dict:
    from workbench.execution.build import make_policy
    from workbench.execution.loop import LoopConfig, run_episode
    from workbench.sim.cell import CellConfig, ScoopCell

    with ScoopCell(CellConfig(**case.cell_kwargs())) as cell:
        policy = make_policy("hybrid", cell.camera.calibration, dcae, lstm, hand_back_patience=patience)
        result = run_episode(cell, policy, LoopConfig())
        policy.close()
    kinds = [s["kind"] for s in result.switches]
    return {"variant": "off" if patience is None else f"patience {patience}", "position": case.position,
            "trial": case.trial, "seed": case.seed, "bowl": case.bowl, "volume": case.volume,
            "success": bool(result.outcome.success), "grains": int(result.outcome.in_spoon),
            "learned_share": float(result.learned_share), "hand_backs": kinds.count("hand_back"),
            "hand_overs": sum(k != "hand_back" for k in kinds),
            "protective_stops": len(result.safety["protective_stops"])}


def table(rows: list[dict]) -> str:
    lines = ["| hand-back | runs | success | grains per successful scoop | learned share | hand-backs | "
             "protective stops |", "|---|---|---|---|---|---|---|"]
    for variant in sorted({r["variant"] for r in rows}, key=lambda v: (v != "off", v)):
        mine = [r for r in rows if r["variant"] == variant]
        won = [r["grains"] for r in mine if r["success"]]
        per_success = f"{np.mean(won):.1f}" if won else "–"
        lines.append(f"| {variant} | {len(mine)} | {len(won)}/{len(mine)} | {per_success} | "
                     f"{100 * np.mean([r['learned_share'] for r in mine]):.0f} % | "
                     f"{sum(r['hand_backs'] for r in mine)} | {sum(r['protective_stops'] for r in mine)} |")
    return "\n".join(lines)


def main() -> None:
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from workbench.eval.evaluation import make_cases

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--lstm", type=Path, required=True)
    parser.add_argument("--dcae", type=Path)
    parser.add_argument("--positions", default="s1,xy_0.51_0,xy_0.49_0,xy_0.5_0.01,xy_0.5_-0.01")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--patience", default="3,10", help="hand-back patiences to try, ticks (off always runs)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/hand_back"))
    args = parser.parse_args()
    variants = [None] + [int(p) for p in args.patience.split(",") if p.strip()]
    cases = make_cases(["hybrid"], [p.strip() for p in args.positions.split(",") if p.strip()], args.seeds,
                       base_seed=args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "hand_back.jsonl"
    rows = [json.loads(line) for line in log.read_text().splitlines()] if log.is_file() else []
    done = {(r["variant"], r["position"], r["trial"]) for r in rows}
    todo = [(c, v) for c in cases for v in variants
            if ("off" if v is None else f"patience {v}", c.position, c.trial) not in done]
    start = time.perf_counter()
    for k, (case, patience) in enumerate(todo, 1):
        row = run_one(case, args.lstm, args.dcae, patience)
        rows.append(row)
        with log.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"[{k}/{len(todo)} {time.perf_counter() - start:.0f} s] {row['variant']} at {row['position']} "
              f"seed {row['seed']}: {'success' if row['success'] else 'failure'} ({row['grains']} grains, "
              f"learned {100 * row['learned_share']:.0f} %, {row['hand_backs']} hand-backs)", flush=True)
    text = table(rows)
    (args.out / "hand_back.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
