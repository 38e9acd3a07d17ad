"""`workbench eval confidence`: how well each confidence signal predicts that the learned policy fails."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.cli.paths import csv_list, input_file, number, output_dir
from workbench.cli.safety_options import add_force_limit, safety_from_args
from workbench.sim.layout import NAMED_POSITIONS

DEFAULT_GRID_STEP = 3  # 16 grid cells (0, 3, 6, 9 in each direction) beside the 7 named positions


def register(actions: argparse._SubParsersAction) -> None:
    p = actions.add_parser(
        "confidence", help="AUROC and lead time of each confidence signal for predicting a learned failure",
        description="Run the learned policy alone at each position, record every confidence signal at every "
                    "prediction tick, score each run by its physical outcome, and write DIR/confidence.json (per "
                    "signal: the AUROC of its maximum over the first T s for predicting failure, and the median "
                    "lead time from its threshold crossing to the moment the spoon first misses the bowl), "
                    "DIR/confidence.md and DIR/roc.png. The hybrid's placement rule is scored the same way. "
                    "Resumable: finished runs are kept in DIR/cases/ (stamped like compare's).",
        **examples("workbench eval confidence --lstm runs/demo/lstm.pt --trials 2 --workers 2 --out runs/confidence",
                   "# rescore the same runs over the first 3 s only (nothing reruns):",
                   "workbench eval confidence --lstm runs/demo/lstm.pt --trials 2 --horizon-s 3 --out runs/confidence"))
    p.add_argument("--lstm", type=Path, required=True, help="LSTM checkpoint")
    p.add_argument("--dcae", type=Path, help="DCAE checkpoint (default: the one the LSTM records)")
    p.add_argument("--positions", default=",".join(NAMED_POSITIONS),
                   help="comma-separated named positions and/or grid_I_J cells (default: s1..s7)")
    p.add_argument("--grid-step", type=int, default=DEFAULT_GRID_STEP, metavar="N",
                   help=f"add every N-th grid cell in each direction (1 = all 100; 0 = none; "
                        f"default: {DEFAULT_GRID_STEP})")
    p.add_argument("--trials", type=int, default=1, help="trials per position (default: 1; bowl and volume "
                                                         "alternate with the trial and the position)")
    p.add_argument("--seed", type=arg_types.seed, default=0, help="base seed of the runs (default: 0)")
    p.add_argument("--horizon-s", type=float, metavar="T",
                   help="score each signal by its maximum over the first T seconds (default: the whole run, 12 s)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default: 1)")
    add_force_limit(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="rerun the cases of OUT that were run with other inputs instead of refusing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workbench.eval.confidence import evaluate_confidence
    from workbench.eval.confidence_report import markdown_table
    from workbench.eval.evaluation import grid_positions
    from workbench.provenance import append_session, git_state

    input_file(args.lstm, "--lstm", "train it with `workbench train lstm`")
    input_file(args.dcae, "--dcae", "train it with `workbench train dcae`, or leave --dcae out")
    number(args.horizon_s, "--horizon-s", above=0)
    if args.grid_step < 0:
        number(args.grid_step, "--grid-step", at_least=0)
    positions = ([t.strip() for t in args.positions.split(",") if t.strip()] if args.grid_step
                 else csv_list(args.positions, "--positions", "s1,s4,grid_9_0"))
    if args.grid_step:
        positions += [p for p in grid_positions(args.grid_step) if p not in positions]
    output_dir(args.out)
    started, code = time.perf_counter(), git_state()
    print(f"{len(positions) * args.trials} learned runs: {len(positions)} positions x {args.trials} trial(s) "
          f"-> {args.out}")
    report = evaluate_confidence(args.lstm, args.dcae, positions, args.out, trials=args.trials, seed=args.seed,
                                 window_s=args.horizon_s, workers=args.workers, progress=tqdm,
                                 overwrite=args.overwrite, safety=safety_from_args(args))
    append_session(args.out, time.perf_counter() - started, code, workers=args.workers,
                   runs=len(positions) * args.trials)
    print(markdown_table(report), end="")
    for name in ("confidence.json", "confidence.md", "roc.png", "provenance.json"):
        print(f"wrote {args.out / name}")
    return 0
