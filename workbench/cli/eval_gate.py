"""`workbench eval gate`: choose the hybrid's confidence gate (margin, persistence, signals) on validation positions."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.cli import arg_types
from workbench.cli.help import examples
from workbench.cli.paths import csv_list, input_file, output_dir
from workbench.cli.safety_options import add_force_limit, safety_from_args
from workbench.errors import UserError


def _numbers(text: str, flag: str, kind):
    try:
        return tuple(kind(v) for v in csv_list(text, flag, "1.5,2,3"))
    except ValueError:
        raise UserError(f"{flag} {text!r}: give comma-separated numbers, e.g. 1.5,2,3") from None


def register(actions: argparse._SubParsersAction) -> None:
    p = actions.add_parser(
        "gate", help="choose the hybrid's confidence gate (margin, persistence, signals) on validation positions",
        description="Run the learned policy alone at validation positions (recorded as `eval confidence` records "
                    "them; its folder's cases are reused), replay the recorded signals through the hybrid's gate "
                    "for every signal set and (margin, persistence), and pick the one whose hand-overs best match "
                    "the failed runs (balanced accuracy). Writes DIR/gate.json, DIR/gate.md and DIR/provenance.json "
                    "(command, commit, machine); --save also writes LSTM.gate.json beside the checkpoint, which "
                    "`run`, `compare` and `demo` then use for the hybrid. Keep the validation positions out of the "
                    "comparison.",
        **examples("workbench eval gate --lstm runs/demo/lstm.pt --out runs/gate --workers 2 --save",
                   "# then compare the gates on positions the selection never saw:",
                   "workbench compare --lstm runs/demo/lstm.pt --policies learned,planner,hybrid,hybrid-placement,"
                   "hybrid-both --grid-step 1 --seeds 5 --out runs/compare"))
    p.add_argument("--lstm", type=Path, required=True, help="LSTM checkpoint")
    p.add_argument("--dcae", type=Path, help="DCAE checkpoint (default: the one the LSTM records)")
    p.add_argument("--positions", help="validation positions: s1..s7, grid_I_J, gridNxN_I_J or xy_X_Y (m), "
                                       "comma-separated (default: the 4x4 grid's 16 cells and four placements 1 cm "
                                       "from each demonstrated position: none of compare's default positions)")
    p.add_argument("--seeds", "--trials", dest="seeds", type=int, default=1,
                   help="seeds per position (default: 1)")
    p.add_argument("--seed", type=arg_types.seed, default=0, help="base seed (default: 0)")
    p.add_argument("--margins", default=None, help="margins to try, comma-separated (default: 1 to 8)")
    p.add_argument("--persistences", default=None, help="persistences to try, ticks (default: 1,2,3,4,5,6)")
    p.add_argument("--min-kept", type=float, default=0.0,
                   help="only gates that leave at least this share of the successful validation runs to the "
                        "learner (TNR), e.g. 0.7 for a learner that mostly succeeds (default: 0, balanced accuracy "
                        "alone)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default: 1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or Ray actors (an optional extra; default: local)")
    add_force_limit(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="rerun the cases of OUT that were run with other inputs instead of refusing")
    p.add_argument("--save", action="store_true", help="write the chosen values beside the LSTM (LSTM.gate.json)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workbench.eval import gate
    from workbench.execution.gate import settings_path
    from workbench.provenance import PROVENANCE, append_session, git_state

    input_file(args.lstm, "--lstm", "train it with `workbench train lstm`")
    input_file(args.dcae, "--dcae", "train it with `workbench train dcae`, or leave --dcae out")
    margins = gate.MARGINS if args.margins is None else _numbers(args.margins, "--margins", float)
    persistences = gate.PERSISTENCES if args.persistences is None else _numbers(args.persistences, "--persistences",
                                                                                 int)
    if args.positions is None:
        from learners.checkpoint import read_checkpoint
        from workbench.execution.build import demonstrated_positions

        positions = gate.default_validation_positions(demonstrated_positions(read_checkpoint(args.lstm, "lstm")))
    else:
        positions = csv_list(args.positions, "--positions", "grid4x4_0_0,xy_0.51_0")
    output_dir(args.out)
    started, code = time.perf_counter(), git_state()
    print(f"{len(positions) * args.seeds} learned runs at {len(positions)} validation positions x {args.seeds} "
          f"seed(s) -> {args.out}")
    report = gate.evaluate_gate(args.lstm, args.dcae, positions, args.out, trials=args.seeds, seed=args.seed,
                                workers=args.workers, progress=tqdm, overwrite=args.overwrite,
                                safety=safety_from_args(args), save=args.save, margins=margins,
                                persistences=persistences, backend=args.backend, min_kept=args.min_kept)
    append_session(args.out, time.perf_counter() - started, code, workers=args.workers,
                   runs=len(positions) * args.seeds)
    print((args.out / "gate.md").read_text(), end="")
    for name in ("gate.json", "gate.md", PROVENANCE):
        print(f"wrote {args.out / name}")
    if args.save:
        print(f"wrote {report['saved']}: the hybrid's confidence gate for this LSTM")
    else:
        print(f"not saved: add --save to write {settings_path(args.lstm)}, which the hybrid reads")
    return 0
