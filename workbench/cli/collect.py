"""`workbench collect`: the paper's demonstration sets, recorded by the scripted operator."""

from __future__ import annotations

import argparse
from pathlib import Path

from learners.episodes.spec import DEFAULT_RATE_HZ
from workbench.cli.paths import csv_list, number, output_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="record the paper's demonstration sets (experiment 1: 20, 2: 140) headless",
                       description="Record experiment 1 (20 demonstrations at s1, 5 per bowl x volume) or "
                                   "experiment 2 (140: 20 at each of s1..s7) with the scripted operator. "
                                   "Resumable: rerun the same command after an interruption.")
    p.add_argument("--experiment", type=int, choices=(1, 2), required=True)
    p.add_argument("--out", type=Path, required=True, help="HDF5 episode file to write (DEMOS.h5)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default: 1)")
    p.add_argument("--positions", help="comma-separated subset of positions, e.g. s1,s4")
    p.add_argument("--repetitions", type=int, default=5, help="demonstrations per bowl x volume (default: 5)")
    p.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help="recording rate in Hz (default: %(default)g)")
    p.add_argument("--seed", type=int, default=0, help="base seed of the collection (default: 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from workbench.data.collection import collect, experiment_plan

    positions = csv_list(args.positions, "--positions", "s1,s4") if args.positions is not None else None
    number(args.rate, "--rate", above=0)
    output_file(args.out, "--out", "DEMOS.h5")
    plan = experiment_plan(args.experiment, base_seed=args.seed, positions=positions, repetitions=args.repetitions)
    print(f"experiment {args.experiment}: {len(plan)} demonstrations -> {args.out} ({args.workers} workers)")
    summary = collect(plan, args.out, workers=args.workers, rate_hz=args.rate, progress=tqdm)
    print(summary.format())
    print(f"wrote {args.out}")
    return 0
