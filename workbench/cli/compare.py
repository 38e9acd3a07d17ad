"""`workbench compare`: learned vs hybrid vs planner over the named positions and the grid."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.cli.help import examples
from workbench.cli.paths import csv_list, input_file, output_dir
from workbench.cli.safety_options import add_force_limit, safety_from_args
from workbench.errors import UserError
from workbench.execution.build import POLICIES
from workbench.sim.layout import NAMED_POSITIONS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="compare learned / hybrid / planner execution over positions and the grid",
                       description="Run each policy at each position (named and grid cells) for N trials; write "
                                   "report.md, results.json and heatmap.png. Resumable: a finished run is kept when "
                                   "everything that determines it (policy, checkpoint fingerprints, seed, cell, "
                                   "loop) is unchanged; one with other inputs is refused (or rerun: --overwrite).",
                       **examples("workbench compare --policies learned,hybrid,planner --lstm runs/demo/lstm.pt "
                                  "--positions s1,s2,s5 --grid-step 3 --trials 2 --out runs/compare",
                                  "workbench compare --policies planner --positions s1,grid_3_7 --out runs/planner"))
    p.add_argument("--policies", default=",".join(POLICIES), help="comma-separated (default: all three)")
    p.add_argument("--positions", default=",".join(NAMED_POSITIONS),
                   help="comma-separated named positions and/or grid_I_J cells (default: s1..s7)")
    p.add_argument("--grid-step", type=int, default=0, metavar="K",
                   help="add every K-th grid cell in each direction (1 = all 100 cells; default: none)")
    p.add_argument("--trials", type=int, default=2, help="trials per policy and position (default: 2)")
    p.add_argument("--dcae", type=Path, help="DCAE checkpoint (default: the LSTM's)")
    p.add_argument("--lstm", type=Path, help="LSTM checkpoint (needed for learned and hybrid)")
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default: 2)")
    p.add_argument("--seed", type=int, default=0,
                   help="base seed: trial k at the i-th position runs with seed + 1000 k + i (default: 0)")
    add_force_limit(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="rerun the cases of OUT that were run with other inputs (checkpoints, seed, cell, loop) "
                        "instead of refusing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workbench.eval.evaluation import grid_positions, make_cases, run_cases, write_report
    from workbench.text import plural

    policies = csv_list(args.policies, "--policies", ",".join(POLICIES))
    for name in policies:
        if name not in POLICIES:
            raise UserError(f"unknown policy {name!r}: choose from {', '.join(POLICIES)}")
    if any(p != "planner" for p in policies) and args.lstm is None:
        raise UserError("learned and hybrid need --lstm LSTM.pt (train one with `workbench train lstm`)")
    for name in ("dcae", "lstm"):
        input_file(getattr(args, name), f"--{name}", f"train it with `workbench train {name}`")
    # With --grid-step the named positions may be left out (--positions ''); otherwise none is no comparison.
    positions = ([t.strip() for t in args.positions.split(",") if t.strip()] if args.grid_step
                 else csv_list(args.positions, "--positions", "s1,s4,grid_3_7"))
    if args.grid_step:
        positions += grid_positions(args.grid_step)
    cases = make_cases(policies, positions, args.trials, base_seed=args.seed)
    safety = safety_from_args(args)
    output_dir(args.out)
    print(f"{len(cases)} scoops: {', '.join(policies)} x {plural(len(positions), 'position')} x "
          f"{plural(args.trials, 'trial')} -> {args.out}")
    rows = run_cases(cases, args.out, args.dcae, args.lstm, workers=args.workers, progress=tqdm,
                     overwrite=args.overwrite, safety=safety)
    summary = write_report(rows, args.out)
    for policy, by_pos in sorted(summary.items()):
        s = by_pos["all"]
        print(f"{policy:8s} success {100 * s['success_rate']:5.1f} %  grains {s['grains']:5.1f}  "
              f"learned share {100 * s['learned_share']:5.1f} %  fallbacks {s['fallbacks']}  "
              f"peak force {s['peak_force']:.0f} N  protective stops {s['protective_stops']}")
    for name in ("report.md", "results.json", "heatmap.png"):
        print(f"wrote {args.out / name}")
    return 0
